//! Metrics for joint trajectory predictions from any model.
//!
//! - [`womd`]: the official WOMD joint metrics (minADE, minFDE, miss rate, overlap rate,
//!   mAP, soft mAP) by object type and horizon, with the challenge configuration by default.
//! - [`coverage`]: the paper's semantic diversity metrics (N_modes, H_Util, H_Yield,
//!   H_Follow, H_TTC) with post-hoc interaction labelers, and outcome recall.
//!
//! Inputs are plain arrays and small structs, so any model's predictions can be scored.

pub mod coverage;
mod error;
pub mod womd;

pub use error::{Error, Result};
