//! Errors of the sampling crate.

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can be wrong with sampling inputs.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An array's length does not match the shape given.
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
    /// A weight is negative, NaN or infinite.
    #[error("weights[{index}] = {value} is not a finite non-negative number")]
    BadWeight {
        /// Which sample.
        index: usize,
        /// Its weight.
        value: f32,
    },
    /// A trajectory coordinate is NaN or infinite.
    #[error("trajectories[{index}] = {value} is not finite")]
    BadCoordinate {
        /// Flat index into the trajectories.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// A parameter is out of range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    Param {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: String,
        /// The rule.
        reason: &'static str,
    },
}
