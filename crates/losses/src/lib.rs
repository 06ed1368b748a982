//! Training losses of the NashFormer predictor (paper III.D, MTR's losses).
//!
//! - [`gmm_nll`]: NLL of the ground truth under the positive joint mode's Gaussians
//!   (log sigma and rho clamped to [`LOG_SIGMA_RANGE`] and [`RHO_LIMIT`]).
//! - [`classification_loss`]: cross-entropy of the positive mode over the mode logits.
//! - [`velocity_loss`]: L1 of the positive mode's velocities.
//! - [`dense_future_loss`]: L1 of every agent's future from the encoder's dense head.
//! - [`positive_modes`]: the positive mode, nearest prediction (paper) or nearest
//!   intention point (MTR).
//! - [`total_loss`]: the weighted sum per decoder layer, averaged over layers.

mod classification;
mod dense;
mod gmm_nll;
mod positive;
mod targets;
mod total;
mod velocity;

pub use classification::classification_loss;
pub use dense::dense_future_loss;
pub use gmm_nll::{gmm_nll, LOG_SIGMA_RANGE, RHO_LIMIT};
pub use positive::{gather_positive, positive_modes, PositiveMode};
pub use targets::Targets;
pub use total::{total_loss, LossBreakdown, LossConfig};
pub use velocity::velocity_loss;
