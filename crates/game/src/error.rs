//! Errors of the game crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can be wrong with game-module inputs or parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter breaks its rule.
    #[error("invalid Mean Shift parameter {name} = {value}: {reason}")]
    Param {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: String,
        /// The rule.
        reason: &'static str,
    },
    /// Arrays disagree in shape.
    #[error("shape mismatch: {what} has {got} values, expected {expected} ({shape})")]
    Shape {
        /// Which array.
        what: &'static str,
        /// Values expected.
        expected: usize,
        /// Values given.
        got: usize,
        /// The shape in words.
        shape: String,
    },
    /// A value is NaN or infinite.
    #[error("{what}[{index}] = {value} is not finite")]
    NotFinite {
        /// Which array.
        what: &'static str,
        /// Where.
        index: usize,
        /// The value.
        value: f32,
    },
    /// Finite values so large that Mean Shift's weighted sums overflow f32, or that f32
    /// cannot resolve the bandwidth between them.
    #[error(
        "{what} hold values as large as {largest:e}: too large for Mean Shift in f32 at a {bandwidth} m bandwidth (its sums overflow or its windows lose their points); positions must be metres of a scene"
    )]
    Magnitude {
        /// Which array.
        what: &'static str,
        /// The largest magnitude in it.
        largest: f32,
        /// The bandwidth (m).
        bandwidth: f32,
    },
    /// A utility-model config value breaks its rule.
    #[error("invalid utility config {field} = {value}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Its value.
        value: String,
        /// The rule.
        reason: &'static str,
    },
    /// There is nothing to work on.
    #[error("{0}")]
    Empty(&'static str),
}
