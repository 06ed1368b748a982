//! Errors of the metrics crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can be wrong with metric inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Arrays disagree in shape.
    #[error("shape mismatch in {what}: expected {expected}, got {got}")]
    Shape {
        /// Which input.
        what: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// An input breaks a rule; names the scenario and the field.
    #[error("scenario {scenario_id:?}: {field}: {reason}")]
    Input {
        /// The scenario.
        scenario_id: String,
        /// The field, e.g. `predictions[0].joint[2].trajectories[1]`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A configuration value is out of range.
    #[error("invalid metrics config {field}: {reason}")]
    Config {
        /// The field.
        field: String,
        /// The rule it breaks.
        reason: String,
    },
}
