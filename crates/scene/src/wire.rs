//! A minimal protobuf wire-format reader over a byte slice, for the fast decoder.
//!
//! It follows prost's decoding rules exactly (varints of at most 10 bytes, tag 0
//! rejected, groups skipped when unknown, last value wins for scalars), so that the
//! fast decoder and prost agree on every input.

/// Wire types.
pub(crate) const VARINT: u8 = 0;
pub(crate) const FIXED64: u8 = 1;
pub(crate) const LEN: u8 = 2;
pub(crate) const START_GROUP: u8 = 3;
pub(crate) const END_GROUP: u8 = 4;
pub(crate) const FIXED32: u8 = 5;

/// Nested groups deeper than this are rejected (bounded stack on hostile input).
const MAX_GROUP_DEPTH: u32 = 64;

/// Why bytes are not a valid message.
pub(crate) type WireResult<T> = Result<T, String>;

/// A cursor over one message's bytes.
pub(crate) struct Wire<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Wire<'a> {
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.pos >= self.buf.len()
    }

    #[inline]
    pub fn varint(&mut self) -> WireResult<u64> {
        if let Some(&b) = self.buf.get(self.pos) {
            if b < 0x80 {
                self.pos += 1;
                return Ok(u64::from(b));
            }
        }
        self.varint_slow()
    }

    fn varint_slow(&mut self) -> WireResult<u64> {
        let mut value = 0u64;
        for i in 0..10 {
            let Some(&b) = self.buf.get(self.pos) else { return Err("invalid varint".into()) };
            self.pos += 1;
            if i == 9 && b > 1 {
                return Err("invalid varint".into());
            }
            value |= u64::from(b & 0x7f) << (7 * i);
            if b < 0x80 {
                return Ok(value);
            }
        }
        Err("invalid varint".into())
    }

    /// The next key as (field number, wire type).
    #[inline]
    pub fn key(&mut self) -> WireResult<(u32, u8)> {
        let key = self.varint()?;
        if key > u64::from(u32::MAX) {
            return Err(format!("invalid key value: {key}"));
        }
        let wire_type = (key & 7) as u8;
        if wire_type > FIXED32 {
            return Err(format!("invalid wire type value: {wire_type}"));
        }
        let field = (key >> 3) as u32;
        if field == 0 {
            return Err("invalid tag value: 0".into());
        }
        Ok((field, wire_type))
    }

    #[inline]
    pub fn fixed64(&mut self) -> WireResult<u64> {
        let bytes = self.buf.get(self.pos..self.pos + 8).ok_or("buffer underflow")?;
        self.pos += 8;
        Ok(u64::from_le_bytes(bytes.try_into().expect("8 bytes")))
    }

    #[inline]
    pub fn fixed32(&mut self) -> WireResult<u32> {
        let bytes = self.buf.get(self.pos..self.pos + 4).ok_or("buffer underflow")?;
        self.pos += 4;
        Ok(u32::from_le_bytes(bytes.try_into().expect("4 bytes")))
    }

    /// A length-delimited field's bytes.
    #[inline]
    pub fn bytes(&mut self) -> WireResult<&'a [u8]> {
        let len = self.varint()?;
        let remaining = (self.buf.len() - self.pos) as u64;
        if len > remaining {
            return Err("buffer underflow".into());
        }
        let start = self.pos;
        self.pos += len as usize;
        Ok(&self.buf[start..self.pos])
    }

    /// Skips a field of an unknown number.
    pub fn skip(&mut self, field: u32, wire_type: u8) -> WireResult<()> {
        self.skip_nested(field, wire_type, 0)
    }

    fn skip_nested(&mut self, field: u32, wire_type: u8, depth: u32) -> WireResult<()> {
        match wire_type {
            VARINT => self.varint().map(drop),
            FIXED64 => self.fixed64().map(drop),
            FIXED32 => self.fixed32().map(drop),
            LEN => self.bytes().map(drop),
            START_GROUP => loop {
                if depth >= MAX_GROUP_DEPTH {
                    return Err("recursion limit reached".into());
                }
                if self.is_empty() {
                    return Err("buffer underflow".into());
                }
                let (inner, inner_type) = self.key()?;
                if inner_type == END_GROUP {
                    if inner != field {
                        return Err("unexpected end group tag".into());
                    }
                    return Ok(());
                }
                self.skip_nested(inner, inner_type, depth + 1)?;
            },
            _ => Err("unexpected end group tag".into()),
        }
    }
}

/// The error for a known field with the wrong wire type (prost's wording).
pub(crate) fn wrong_type(expected: u8, actual: u8) -> String {
    format!("invalid wire type: {actual} (expected {expected})")
}

/// Checks a scalar field's wire type.
#[inline]
pub(crate) fn expect(wire_type: u8, expected: u8) -> WireResult<()> {
    if wire_type == expected {
        Ok(())
    } else {
        Err(wrong_type(expected, wire_type))
    }
}

/// Appends a repeated varint field's values (packed or not).
pub(crate) fn repeated_varint<T>(
    w: &mut Wire,
    wire_type: u8,
    out: &mut Vec<T>,
    convert: impl Fn(u64) -> T,
) -> WireResult<()> {
    match wire_type {
        VARINT => out.push(convert(w.varint()?)),
        LEN => {
            let mut packed = Wire::new(w.bytes()?);
            while !packed.is_empty() {
                out.push(convert(packed.varint()?));
            }
        }
        other => return Err(wrong_type(VARINT, other)),
    }
    Ok(())
}

/// Appends a repeated double field's values (packed or not).
pub(crate) fn repeated_double(w: &mut Wire, wire_type: u8, out: &mut Vec<f64>) -> WireResult<()> {
    match wire_type {
        FIXED64 => out.push(f64::from_bits(w.fixed64()?)),
        LEN => {
            let bytes = w.bytes()?;
            if bytes.len() % 8 != 0 {
                return Err("invalid packed length".into());
            }
            out.extend(bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))));
        }
        other => return Err(wrong_type(FIXED64, other)),
    }
    Ok(())
}

/// Appends a repeated float field's values (packed or not).
pub(crate) fn repeated_float(w: &mut Wire, wire_type: u8, out: &mut Vec<f32>) -> WireResult<()> {
    match wire_type {
        FIXED32 => out.push(f32::from_bits(w.fixed32()?)),
        LEN => {
            let bytes = w.bytes()?;
            if bytes.len() % 4 != 0 {
                return Err("invalid packed length".into());
            }
            out.extend(bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))));
        }
        other => return Err(wrong_type(FIXED32, other)),
    }
    Ok(())
}

/// Walks one message's fields: `visit(w, field, wire_type)` reads a field it knows and
/// returns `Ok(true)`, or returns `Ok(false)` and the field is skipped.
#[inline]
pub(crate) fn for_each_field<'a>(
    bytes: &'a [u8],
    mut visit: impl FnMut(&mut Wire<'a>, u32, u8) -> WireResult<bool>,
) -> WireResult<()> {
    let mut w = Wire::new(bytes);
    while !w.is_empty() {
        let (field, wt) = w.key()?;
        if !visit(&mut w, field, wt)? {
            w.skip(field, wt)?;
        }
    }
    Ok(())
}
