//! The error type of the scene crate.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Where in a TFRecord file something went wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordLocation {
    /// The file being read (or `<memory>` for in-memory input).
    pub path: PathBuf,
    /// Zero-based index of the record in the file.
    pub record_index: u64,
    /// Byte offset of the record's first byte (its length field) in the file.
    pub byte_offset: u64,
}

impl std::fmt::Display for RecordLocation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: record {} at byte offset {}", self.path.display(), self.record_index, self.byte_offset)
    }
}

/// What can go wrong reading, writing, validating or tokenizing scenarios.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An operating-system IO error on a named file.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file ends inside a record.
    #[error("{at}: truncated record: {what} needs {needed} bytes but only {available} remain")]
    Truncated {
        /// Where.
        at: RecordLocation,
        /// Which part of the record was cut off.
        what: &'static str,
        /// Bytes the part needs.
        needed: u64,
        /// Bytes left in the file.
        available: u64,
    },
    /// A masked CRC32C did not match.
    #[error("{at}: {what} CRC mismatch (stored {stored:#010x}, computed {computed:#010x})")]
    CrcMismatch {
        /// Where.
        at: RecordLocation,
        /// `"length"` or `"payload"`.
        what: &'static str,
        /// The CRC stored in the file.
        stored: u32,
        /// The CRC of the bytes read.
        computed: u32,
    },
    /// A record's length field exceeds the configured cap; nothing was allocated.
    #[error("{at}: record length {length} bytes exceeds the cap of {cap} bytes (if the file is genuine, raise the cap: `--max-record-len` of `inspect`, `ReadOptions::max_record_len` in the library)")]
    RecordTooLong {
        /// Where.
        at: RecordLocation,
        /// The length field's value.
        length: u64,
        /// The configured cap.
        cap: u64,
    },
    /// The payload is not a decodable `waymo.open_dataset.Scenario`.
    #[error("{at}: payload is not a waymo.open_dataset.Scenario: {reason}")]
    Decode {
        /// Where.
        at: RecordLocation,
        /// What the decoder said.
        reason: String,
    },
    /// The payload is a `tf.Example` (WOMD's other format) that does not hold a WOMD
    /// motion example.
    #[error("{at}: a tf.Example (WOMD's tf_example format) that is not a WOMD motion example: {reason}")]
    TfExample {
        /// Where.
        at: RecordLocation,
        /// What is missing or wrong, naming the feature.
        reason: String,
    },
    /// The payload decoded but breaks a rule of the Scenario format.
    #[error("{at}: scenario {scenario_id:?}: {field}: {reason}")]
    Invalid {
        /// Where.
        at: RecordLocation,
        /// The scenario's id (may be empty).
        scenario_id: String,
        /// The offending field, e.g. `tracks[3].states`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A scenario has no pair of target agents to predict jointly.
    #[error("scenario {scenario_id:?}: no interactive target pair: {reason}")]
    NoTargetPair {
        /// The scenario's id.
        scenario_id: String,
        /// Why none was found.
        reason: String,
    },
    /// A configuration value is out of its valid range.
    #[error("invalid config value {field} = {value}: {reason}")]
    Config {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: String,
        /// The rule it breaks.
        reason: String,
    },
    /// Arrays given to a function disagree in shape.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: String,
        /// The shape expected.
        expected: String,
        /// The shape given.
        got: String,
    },
}

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
}
