//! Reading and writing WOMD `Scenario` TFRecord files.
//!
//! [`ScenarioReader`] streams a file one record at a time; in `skip_corrupt` mode it
//! steps over bad records and counts them. [`write_scenarios`] writes a file atomically.

use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use prost::Message;

use crate::convert::{scenario_from_proto, scenario_to_proto};
use crate::error::{Error, RecordLocation, Result};
use crate::proto;
use crate::scenario::Scenario;
use crate::tfrecord::{RecordReader, RecordWriter, DEFAULT_MAX_RECORD_LEN};

/// How to read a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadOptions {
    /// Records longer than this are rejected before allocation. By default, this is 256 MiB.
    pub max_record_len: u64,
    /// Skip bad records (counting them) instead of stopping at the first. By default, this is false.
    pub skip_corrupt: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self { max_record_len: DEFAULT_MAX_RECORD_LEN, skip_corrupt: false }
    }
}

/// Most skipped-record errors a reader keeps for reporting; later ones are only counted.
const MAX_KEPT_SKIP_ERRORS: usize = 64;

/// Streams the scenarios of one TFRecord file.
///
/// Iterating yields `Result<Scenario>`; without `skip_corrupt` the first error ends the
/// iteration.
pub struct ScenarioReader<R = std::io::BufReader<std::fs::File>> {
    records: RecordReader<R>,
    options: ReadOptions,
    buf: Vec<u8>,
    finished: bool,
    n_skipped: u64,
    skip_errors: Vec<Error>,
    last: Option<RecordLocation>,
}

impl ScenarioReader {
    /// Opens a file for reading.
    pub fn open(path: impl AsRef<Path>, options: ReadOptions) -> Result<Self> {
        let records = RecordReader::open(path)?.with_max_record_len(options.max_record_len);
        Ok(Self::from_records(records, options))
    }
}

impl<R: Read + Seek> ScenarioReader<R> {
    /// Reads from any seekable source; `path` names it in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>, options: ReadOptions) -> Result<Self> {
        let records = RecordReader::new(inner, path)?.with_max_record_len(options.max_record_len);
        Ok(Self::from_records(records, options))
    }

    fn from_records(records: RecordReader<R>, options: ReadOptions) -> Self {
        Self { records, options, buf: Vec::new(), finished: false, n_skipped: 0, skip_errors: Vec::new(), last: None }
    }

    /// Records skipped as corrupt so far (only in `skip_corrupt` mode).
    pub fn n_skipped(&self) -> u64 {
        self.n_skipped
    }

    /// The errors of the first skipped records (at most 64 are kept).
    pub fn skip_errors(&self) -> &[Error] {
        &self.skip_errors
    }

    /// Where the record of the scenario read last starts (`None` before the first).
    pub fn last_record(&self) -> Option<&RecordLocation> {
        self.last.as_ref()
    }

    /// Where the next record starts: reading from here (after [`ScenarioReader::seek`])
    /// continues with the same record.
    pub fn next_record(&self) -> RecordLocation {
        self.records.location()
    }

    /// Continues reading at a record of this file found earlier
    /// ([`ScenarioReader::last_record`] or [`ScenarioReader::next_record`]).
    pub fn seek(&mut self, at: &RecordLocation) {
        self.records.seek_record(at.byte_offset, at.record_index);
        self.finished = false;
    }

    /// Reads the next record's raw payload (no decoding), for tools that copy records.
    pub fn next_payload(&mut self) -> Option<Result<(RecordLocation, &[u8])>> {
        let at = self.records.location();
        match self.records.read_next(&mut self.buf) {
            Ok(Some(_)) => Some(Ok((at, &self.buf))),
            Ok(None) => None,
            Err(e) => Some(Err(e)),
        }
    }

    fn read_one(&mut self) -> Option<Result<Scenario>> {
        let at = self.records.location();
        match self.records.read_next(&mut self.buf) {
            Ok(None) => None,
            Ok(Some(_)) => {
                let decoded = decode_scenario(&self.buf, &at);
                if decoded.is_ok() {
                    self.last = Some(at);
                }
                Some(decoded)
            }
            Err(e) => Some(Err(e)),
        }
    }
}

impl<R: Read + Seek> Iterator for ScenarioReader<R> {
    type Item = Result<Scenario>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.finished {
            match self.read_one() {
                None => self.finished = true,
                Some(Ok(s)) => return Some(Ok(s)),
                Some(Err(e)) if self.options.skip_corrupt && !matches!(e, Error::Io { .. }) => {
                    self.n_skipped += 1;
                    // A payload that failed to decode was read whole: the framing is
                    // already past it. Framing errors need the reader to move on.
                    if matches!(e, Error::Decode { .. } | Error::TfExample { .. } | Error::Invalid { .. }) {
                        push_skip(&mut self.skip_errors, e);
                        continue;
                    }
                    push_skip(&mut self.skip_errors, e);
                    match self.records.skip_bad_record() {
                        Ok(true) => {}
                        Ok(false) => self.finished = true,
                        Err(e) => {
                            self.finished = true;
                            return Some(Err(e));
                        }
                    }
                }
                Some(Err(e)) => {
                    self.finished = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

fn push_skip(kept: &mut Vec<Error>, e: Error) {
    if kept.len() < MAX_KEPT_SKIP_ERRORS {
        kept.push(e);
    }
}

/// Decodes one record's payload into a validated [`Scenario`]: a
/// `waymo.open_dataset.Scenario`, or a WOMD motion `tf.Example` (recognised by its nesting,
/// [`crate::tf_example`]).
pub fn decode_scenario(payload: &[u8], at: &RecordLocation) -> Result<Scenario> {
    if looks_like_tf_example(payload) {
        return crate::tf_example::decode_tf_example(payload, at);
    }
    let raw = crate::fast_decode::decode_raw(payload).map_err(|reason| Error::Decode { at: at.clone(), reason })?;
    raw.finish(at)
}

/// Decodes one record's payload through prost's structs: the reference path that
/// [`decode_scenario`]'s fast decoder is tested against. Same results, about half the speed.
pub fn decode_scenario_with_prost(payload: &[u8], at: &RecordLocation) -> Result<Scenario> {
    if looks_like_tf_example(payload) {
        return crate::tf_example::decode_tf_example(payload, at);
    }
    let wire = proto::Scenario::decode(payload).map_err(|e| Error::Decode { at: at.clone(), reason: e.to_string() })?;
    scenario_from_proto(wire, at)
}

/// Encodes a scenario as a `waymo.open_dataset.Scenario` payload.
pub fn encode_scenario(scenario: &Scenario) -> Vec<u8> {
    scenario_to_proto(scenario).encode_to_vec()
}

/// Reads every scenario of a file (convenience for small files; prefer [`ScenarioReader`]).
pub fn read_scenarios(path: impl AsRef<Path>) -> Result<Vec<Scenario>> {
    ScenarioReader::open(path, ReadOptions::default())?.collect()
}

/// Writes scenarios to a TFRecord file atomically: a temporary file beside `path` is
/// written, synced and renamed over it, so a crash never leaves a partial file.
pub fn write_scenarios<'a>(path: impl AsRef<Path>, scenarios: impl IntoIterator<Item = &'a Scenario>) -> Result<u64> {
    let path = path.as_ref();
    write_atomically(path, |file| {
        let mut writer = RecordWriter::new(BufWriter::new(file));
        for s in scenarios {
            writer.write_record(&encode_scenario(s))?;
        }
        let n = writer.n_records();
        writer.into_inner()?.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        Ok(n)
    })
}

/// Runs `write` on a fresh temporary file next to `path`, then renames it into place.
/// On any error the temporary file is removed and `path` is untouched.
pub fn write_atomically<T>(path: &Path, write: impl FnOnce(std::fs::File) -> std::io::Result<T>) -> Result<T> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file path")))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let result = std::fs::File::create(&tmp).and_then(write);
    match result {
        Ok(value) => {
            std::fs::rename(&tmp, path).map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                Error::io(path, e)
            })?;
            Ok(value)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(Error::io(path, e))
        }
    }
}

/// True when `payload` has the nesting of a `tf.Example`: field 1 (Features) holding
/// field-1 map entries whose first field is a string key.
///
/// A `Scenario`'s field 1 is an unpacked repeated double (wire type 1), so a real
/// Scenario never matches the first byte `0x0a`, unless its writer packed the
/// timestamps; then the inner bytes are doubles, which fail the nested checks.
fn looks_like_tf_example(payload: &[u8]) -> bool {
    fn len_field(bytes: &[u8], tag: u8) -> Option<(&[u8], &[u8])> {
        let (&first, rest) = bytes.split_first()?;
        if first != tag {
            return None;
        }
        let (len, rest) = read_varint(rest)?;
        let len = usize::try_from(len).ok()?;
        (len <= rest.len()).then(|| rest.split_at(len))
    }
    let Some((features, rest)) = len_field(payload, 0x0a) else {
        return false;
    };
    if !rest.is_empty() {
        return false;
    }
    let Some((entry, _)) = len_field(features, 0x0a) else {
        return false;
    };
    let Some((key, _)) = len_field(entry, 0x0a) else {
        return false;
    };
    !key.is_empty() && key.iter().all(|b| b.is_ascii_graphic())
}

fn read_varint(bytes: &[u8]) -> Option<(u64, &[u8])> {
    let mut value = 0u64;
    for (i, &b) in bytes.iter().enumerate().take(10) {
        value |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return Some((value, &bytes[i + 1..]));
        }
    }
    None
}

/// Writes raw payloads as TFRecords to any sink (for tests and tools that copy records).
pub fn write_payloads<W: Write>(sink: W, payloads: impl IntoIterator<Item = impl AsRef<[u8]>>) -> std::io::Result<W> {
    let mut writer = RecordWriter::new(sink);
    for p in payloads {
        writer.write_record(p.as_ref())?;
    }
    writer.into_inner()
}
