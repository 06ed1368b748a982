//! The game module (DESIGN 5): local Nash equilibria of joint predictions.
//!
//! - [`UtilityModel`]: `A(x, u) = Q(x, u) - V(x)` over agents' joint-state [`features`]
//!   and actions, trained with the IRL loss on logged trajectories.
//! - [`MeanShift`]: Mean Shift over K joint trajectories with Boltzmann weights of their
//!   cumulative advantages; plain slices in, [`MeanShiftResult`] (modes, labels) out.
//! - [`nearest_modes`]: nearest-LNE labels of any trajectories.
//! - [`target_histogram`] (`q* = softmax(rho A_m)`), [`predicted_histogram`].
//! - [`coverage_loss`]: `KL(q || q*)` with gradients into the mode logits.
//!
//! ```
//! use nashformer_game::MeanShift;
//!
//! // Four one-agent, one-step candidates: two near (0, 0), two near (30, 0).
//! let trajectories = [0.0, 0.0, 1.0, 0.0, 30.0, 0.0, 31.0, 0.0];
//! let fit = MeanShift::params(10.0).check().unwrap().fit(&trajectories, &[0.0, 0.0, 1.0, 0.0], 1, 1).unwrap();
//! assert_eq!(fit.modes.len(), 2);
//! assert_eq!(fit.labels, vec![1, 1, 0, 0]);
//! ```

mod advantage;
mod coverage_loss;
mod error;
mod exp;
pub mod features;
mod labels;
mod mean_shift;
mod pruning;
mod reference;
mod utility;

pub use advantage::{cumulative_advantages, cumulative_advantages_every, joint_candidates};
pub use coverage_loss::coverage_loss;
pub use error::{Error, Result};
pub use labels::{nearest_modes, predicted_histogram, target_histogram, AdvantageScale, PredictedHistogram};
pub use mean_shift::{distance, KernelWeights, MeanShift, MeanShiftParams, MeanShiftResult, Mode};
pub use pruning::keep_heavy_modes;
pub use reference::{reference_converged, reference_fit};
pub use utility::plain::with_values;
pub use utility::{UtilityConfig, UtilityModel};
