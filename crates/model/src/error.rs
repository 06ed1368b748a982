//! Errors of the model crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong building or running the model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A tensor operation failed (usually a shape mismatch).
    #[error("tensor: {0}")]
    Candle(#[from] candle_core::Error),
    /// A configuration value is out of range.
    #[error("invalid model config {field} = {value}: {reason}")]
    Config {
        /// The field.
        field: String,
        /// Its value.
        value: String,
        /// The rule it breaks.
        reason: String,
    },
    /// Inputs disagree with the config.
    #[error("input {what}: expected {expected}, got {got}")]
    Input {
        /// Which input.
        what: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
}
