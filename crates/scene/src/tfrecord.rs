//! TFRecord framing: `u64 LE length | u32 masked crc32c(length) | payload | u32 masked crc32c(payload)`.
//!
//! The reader streams: one record in memory at a time, in a buffer the caller owns and
//! reuses. A length field is checked against the cap and against the bytes left in the
//! file before anything is allocated.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, RecordLocation, Result};

/// By default, records longer than this (256 MiB) are rejected before allocation.
pub const DEFAULT_MAX_RECORD_LEN: u64 = 256 << 20;

const HEADER_LEN: u64 = 12;
const FOOTER_LEN: u64 = 4;
const MASK_DELTA: u32 = 0xa282_ead8;

/// The masked CRC32C that TFRecord stores: `((crc >> 15) | (crc << 17)) + 0xa282ead8`.
pub fn masked_crc32c(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(MASK_DELTA)
}

/// One record's place in its file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordInfo {
    /// Zero-based index of the record among the records read so far (skipped ones count).
    pub index: u64,
    /// Byte offset of the record's length field.
    pub offset: u64,
    /// Payload length in bytes.
    pub len: u64,
}

/// Where a record of payload length `len` starting at `offset` ends (saturating, so that
/// a corrupt length near `u64::MAX` compares as past any file's end).
fn record_end(offset: u64, len: u64) -> u64 {
    offset.saturating_add(HEADER_LEN).saturating_add(len).saturating_add(FOOTER_LEN)
}

/// Streaming TFRecord reader over any seekable byte source.
pub struct RecordReader<R> {
    inner: R,
    path: PathBuf,
    file_len: u64,
    pos: u64,
    index: u64,
    max_record_len: u64,
    /// The underlying stream may not be at `pos` (after an error or a skip scan).
    needs_seek: bool,
}

impl RecordReader<std::io::BufReader<std::fs::File>> {
    /// Opens a file. A directory or an unreadable file is an [`Error::Io`] naming it.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(Error::io(
                path,
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "is a directory, not a TFRecord file"),
            ));
        }
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        Self::new(std::io::BufReader::with_capacity(1 << 20, file), path)
    }
}

impl<R: Read + Seek> RecordReader<R> {
    /// Wraps a reader positioned at the start of a TFRecord stream; `path` names it in errors.
    pub fn new(mut inner: R, path: impl Into<PathBuf>) -> Result<Self> {
        let path = path.into();
        let file_len = inner.seek(SeekFrom::End(0)).map_err(|e| Error::io(&path, e))?;
        inner.seek(SeekFrom::Start(0)).map_err(|e| Error::io(&path, e))?;
        Ok(Self { inner, path, file_len, pos: 0, index: 0, max_record_len: DEFAULT_MAX_RECORD_LEN, needs_seek: false })
    }

    /// Sets the record length cap. By default, this is [`DEFAULT_MAX_RECORD_LEN`].
    pub fn with_max_record_len(mut self, max_record_len: u64) -> Self {
        self.max_record_len = max_record_len;
        self
    }

    /// The file's name as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The byte offset of the next record.
    pub fn position(&self) -> u64 {
        self.pos
    }

    /// Moves to the record at byte `offset`, which is the `index`-th of the file (both
    /// as [`RecordReader::location`] gave them earlier): reading resumes there.
    pub fn seek_record(&mut self, offset: u64, index: u64) {
        self.pos = offset;
        self.index = index;
        self.needs_seek = true;
    }

    /// The total size of the input in bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }

    /// The location of the record that starts at the current position.
    pub fn location(&self) -> RecordLocation {
        RecordLocation { path: self.path.clone(), record_index: self.index, byte_offset: self.pos }
    }

    /// Reads the next record's payload into `buf` (replacing its contents).
    ///
    /// Returns `Ok(None)` at a clean end of file. On error the reader stays at the bad
    /// record; call [`RecordReader::skip_bad_record`] to move past it.
    pub fn read_next(&mut self, buf: &mut Vec<u8>) -> Result<Option<RecordInfo>> {
        if self.needs_seek {
            self.seek_to(self.pos)?;
            self.needs_seek = false;
        }
        let result = self.read_at_pos(buf);
        if result.is_err() {
            self.needs_seek = true;
        }
        result
    }

    fn read_at_pos(&mut self, buf: &mut Vec<u8>) -> Result<Option<RecordInfo>> {
        let at = self.location();
        let available = self.file_len.saturating_sub(self.pos);
        if available == 0 {
            return Ok(None);
        }
        let header = self.read_header(&at, available)?;
        let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
        let stored = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
        let computed = masked_crc32c(&header[..8]);
        if stored != computed {
            return Err(Error::CrcMismatch { at, what: "length", stored, computed });
        }
        if len > self.max_record_len {
            return Err(Error::RecordTooLong { at, length: len, cap: self.max_record_len });
        }
        let body_available = available - HEADER_LEN;
        // Saturating: a length near u64::MAX (under a cap that allows it) must not wrap.
        if len.saturating_add(FOOTER_LEN) > body_available {
            return Err(Error::Truncated {
                at,
                what: "payload and its CRC",
                needed: len.saturating_add(FOOTER_LEN),
                available: body_available,
            });
        }
        buf.clear();
        buf.reserve(len as usize);
        // read_to_end fills spare capacity without zeroing it first.
        let got = (&mut self.inner).take(len).read_to_end(buf).map_err(|e| Error::io(&self.path, e))?;
        if got as u64 != len {
            let available = got as u64;
            return Err(Error::Truncated {
                at,
                what: "payload (the file shrank while being read)",
                needed: len,
                available,
            });
        }
        let mut footer = [0u8; 4];
        self.inner.read_exact(&mut footer).map_err(|e| Error::io(&self.path, e))?;
        let stored = u32::from_le_bytes(footer);
        let computed = masked_crc32c(buf);
        if stored != computed {
            return Err(Error::CrcMismatch { at, what: "payload", stored, computed });
        }
        let info = RecordInfo { index: self.index, offset: self.pos, len };
        self.pos += HEADER_LEN + len + FOOTER_LEN;
        self.index += 1;
        Ok(Some(info))
    }

    /// Moves past the record that just failed to read, for `skip_corrupt` reading.
    ///
    /// When the record's framing can be trusted (its length CRC matched) this jumps over
    /// it; otherwise it scans forward for the next offset with a valid length CRC, a length
    /// within the cap and room for the record. Returns `false` when nothing is left.
    pub fn skip_bad_record(&mut self) -> Result<bool> {
        self.index += 1;
        self.needs_seek = true;
        if let Some(next) = self.framed_record_end(self.pos)? {
            self.pos = next;
            self.seek_to(self.pos)?;
            return Ok(self.pos < self.file_len);
        }
        match self.scan_for_header(self.pos + 1)? {
            Some(found) => {
                self.pos = found;
                Ok(true)
            }
            None => {
                self.pos = self.file_len;
                Ok(false)
            }
        }
    }

    /// The first offset at or after `from` holding a plausible record header, scanning
    /// the file in chunks (each candidate costs one 8-byte CRC).
    fn scan_for_header(&mut self, from: u64) -> Result<Option<u64>> {
        const CHUNK: usize = 1 << 16;
        let mut window = vec![0u8; CHUNK + HEADER_LEN as usize];
        let mut start = from;
        while start + HEADER_LEN + FOOTER_LEN <= self.file_len {
            let n = ((self.file_len - start) as usize).min(window.len());
            self.seek_to(start)?;
            self.inner.read_exact(&mut window[..n]).map_err(|e| Error::io(&self.path, e))?;
            let n_candidates = n.saturating_sub(HEADER_LEN as usize - 1).min(CHUNK);
            for i in 0..n_candidates {
                let header = &window[i..i + HEADER_LEN as usize];
                let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
                let stored = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
                let offset = start + i as u64;
                if stored == masked_crc32c(&header[..8])
                    && len <= self.max_record_len
                    && record_end(offset, len) <= self.file_len
                {
                    return Ok(Some(offset));
                }
            }
            start += n_candidates.max(1) as u64;
        }
        Ok(None)
    }

    /// The end of the record at `offset` if its header is intact and it fits in the file.
    fn framed_record_end(&mut self, offset: u64) -> Result<Option<u64>> {
        if !self.plausible_header(offset)? {
            return Ok(None);
        }
        let len = self.peek_len(offset)?;
        Ok(Some(record_end(offset, len)))
    }

    fn plausible_header(&mut self, offset: u64) -> Result<bool> {
        if offset + HEADER_LEN + FOOTER_LEN > self.file_len {
            return Ok(false);
        }
        self.seek_to(offset)?;
        let mut header = [0u8; 12];
        self.inner.read_exact(&mut header).map_err(|e| Error::io(&self.path, e))?;
        let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
        let stored = u32::from_le_bytes(header[8..12].try_into().expect("4 bytes"));
        Ok(stored == masked_crc32c(&header[..8])
            && len <= self.max_record_len
            && record_end(offset, len) <= self.file_len)
    }

    fn peek_len(&mut self, offset: u64) -> Result<u64> {
        self.seek_to(offset)?;
        let mut len = [0u8; 8];
        self.inner.read_exact(&mut len).map_err(|e| Error::io(&self.path, e))?;
        Ok(u64::from_le_bytes(len))
    }

    fn read_header(&mut self, at: &RecordLocation, available: u64) -> Result<[u8; 12]> {
        if available < HEADER_LEN {
            return Err(Error::Truncated { at: at.clone(), what: "length and its CRC", needed: HEADER_LEN, available });
        }
        let mut header = [0u8; 12];
        self.inner.read_exact(&mut header).map_err(|e| Error::io(&self.path, e))?;
        Ok(header)
    }

    fn seek_to(&mut self, offset: u64) -> Result<()> {
        self.inner.seek(SeekFrom::Start(offset)).map_err(|e| Error::io(&self.path, e))?;
        Ok(())
    }
}

/// Streaming TFRecord writer.
pub struct RecordWriter<W> {
    inner: W,
    n_records: u64,
}

impl<W: Write> RecordWriter<W> {
    /// Wraps a byte sink.
    pub fn new(inner: W) -> Self {
        Self { inner, n_records: 0 }
    }

    /// Appends one record.
    pub fn write_record(&mut self, payload: &[u8]) -> std::io::Result<()> {
        let len = (payload.len() as u64).to_le_bytes();
        self.inner.write_all(&len)?;
        self.inner.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.inner.write_all(payload)?;
        self.inner.write_all(&masked_crc32c(payload).to_le_bytes())?;
        self.n_records += 1;
        Ok(())
    }

    /// Records written so far.
    pub fn n_records(&self) -> u64 {
        self.n_records
    }

    /// Flushes and returns the sink.
    pub fn into_inner(mut self) -> std::io::Result<W> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn framed(payloads: &[&[u8]]) -> Vec<u8> {
        let mut writer = RecordWriter::new(Vec::new());
        for p in payloads {
            writer.write_record(p).unwrap();
        }
        writer.into_inner().unwrap()
    }

    #[test]
    fn masked_crc_of_known_input() {
        // CRC32C("123456789") = 0xe3069283 (the standard check value); masked by hand:
        // rotr(0xe3069283, 15) = 0x2507c60d, + 0xa282ead8 = 0xc78ab0e5.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn round_trip_and_clean_eof() {
        let bytes = framed(&[b"abc", b"", b"hello world"]);
        let mut reader = RecordReader::new(Cursor::new(bytes), "<memory>").unwrap();
        let mut buf = Vec::new();
        let mut got = Vec::new();
        while let Some(info) = reader.read_next(&mut buf).unwrap() {
            got.push((info.index, info.offset, buf.clone()));
        }
        assert_eq!(got[0], (0, 0, b"abc".to_vec()));
        assert_eq!(got[1], (1, 19, Vec::new()));
        assert_eq!(got[2], (2, 35, b"hello world".to_vec()));
    }

    #[test]
    fn huge_length_is_rejected_before_allocation() {
        let mut bytes = framed(&[b"abc"]);
        let len = (1u64 << 60).to_le_bytes();
        bytes[..8].copy_from_slice(&len);
        bytes[8..12].copy_from_slice(&masked_crc32c(&len).to_le_bytes());
        let mut reader = RecordReader::new(Cursor::new(bytes), "x.tfrecord").unwrap();
        let err = reader.read_next(&mut Vec::new()).unwrap_err();
        assert!(matches!(err, Error::RecordTooLong { length, .. } if length == 1 << 60), "{err}");
        assert!(err.to_string().contains("x.tfrecord: record 0 at byte offset 0"), "{err}");
    }

    #[test]
    fn resync_after_corrupt_length() {
        let mut bytes = framed(&[b"first", b"second", b"third"]);
        bytes[21 + 2] ^= 0x40; // inside the second record's length field
        let mut reader = RecordReader::new(Cursor::new(bytes), "<memory>").unwrap();
        let mut buf = Vec::new();
        assert!(reader.read_next(&mut buf).unwrap().is_some());
        let err = reader.read_next(&mut buf).unwrap_err();
        assert!(matches!(err, Error::CrcMismatch { what: "length", .. }), "{err}");
        assert!(reader.skip_bad_record().unwrap());
        reader.read_next(&mut buf).unwrap().unwrap();
        assert_eq!(buf, b"third");
        assert!(reader.read_next(&mut buf).unwrap().is_none());
    }

    /// Corrupt bytes anywhere (seeded flips of a five-record file): every record read and
    /// every skip past a bad one moves the reader strictly forward, so reading a corrupt
    /// file with skipping always ends.
    #[test]
    fn skipping_always_moves_forward() {
        let clean = framed(&[b"first", b"second record", b"", b"a longer fourth record", b"fifth"]);
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..300 {
            let mut bytes = clean.clone();
            for _ in 0..1 + case % 4 {
                let at = (next() % bytes.len() as u64) as usize;
                bytes[at] ^= 1 << (next() % 8);
            }
            let mut reader = RecordReader::new(Cursor::new(bytes.clone()), "<memory>").unwrap();
            let mut buf = Vec::new();
            let mut steps = 0;
            loop {
                let before = reader.position();
                let moved = match reader.read_next(&mut buf) {
                    Ok(Some(_)) => true,
                    Ok(None) => break,
                    Err(_) => match reader.skip_bad_record() {
                        Ok(true) => true,
                        Ok(false) => break,
                        Err(e) => panic!("case {case}: skipping failed: {e}"),
                    },
                };
                assert!(moved && reader.position() > before, "case {case}: stuck at {before}");
                assert!(reader.position() <= bytes.len() as u64, "case {case}");
                steps += 1;
                assert!(steps <= bytes.len(), "case {case}: more steps than bytes");
            }
        }
    }

    #[test]
    fn truncated_tail_is_named() {
        let bytes = framed(&[b"first", b"second"]);
        for cut in 22..bytes.len() {
            let mut reader = RecordReader::new(Cursor::new(bytes[..cut].to_vec()), "<memory>").unwrap();
            let mut buf = Vec::new();
            reader.read_next(&mut buf).unwrap().unwrap();
            let err = reader.read_next(&mut buf).unwrap_err();
            assert!(matches!(err, Error::Truncated { .. }), "cut {cut}: {err}");
        }
    }
}
