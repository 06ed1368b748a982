//! Choosing S joint samples from K weighted ones (DESIGN 6).
//!
//! [`JointSamples`] wraps plain arrays (`[K, I, T, 2]` trajectories, `[K]` weights) from
//! any model. [`fps`], [`nms`] and [`nes`] return a [`Selection`]: indices in the order
//! chosen and their renormalised weights. [`Sampler`] names a method and its parameter,
//! as configs and reports do. All distances are DESIGN's endpoint distance: the mean over
//! agents of the Euclidean distance between endpoints.
//!
//! ```
//! use nashformer_sampling::{nms, JointSamples};
//!
//! // Three one-agent, one-step samples: two nearly equal, one far away.
//! let trajectories = [0.0, 0.0, 0.5, 0.0, 20.0, 0.0];
//! let weights = [0.5, 0.3, 0.2];
//! let samples = JointSamples::new(&trajectories, &weights, 1, 1).unwrap();
//! let chosen = nms(&samples, 2.5, 2).unwrap();
//! assert_eq!(chosen.indices, vec![0, 2]);
//! assert!((chosen.weights[0] - 0.5 / 0.7).abs() < 1e-6);
//! ```

mod error;
mod fps;
mod nes;
mod nms;
mod samples;

pub use error::{Error, Result};
pub use fps::fps;
pub use nes::nes;
pub use nms::nms;
pub use samples::{JointSamples, Selection};

use serde::{Deserialize, Serialize};

/// A sampling method with its parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Sampler {
    /// Farthest point sampling over the `top_k` highest-weight samples.
    Fps {
        /// How many of the highest-weight samples FPS chooses among (12 and 24 in the paper).
        top_k: usize,
    },
    /// Non-maximum suppression.
    Nms {
        /// Suppression distance in metres (2.5 and 10 in the paper).
        threshold: f32,
    },
    /// Non-Equilibrium Suppression (needs LNE labels).
    Nes {
        /// The NMS distance used once every label is taken (10 m in the paper).
        threshold: f32,
    },
}

impl Sampler {
    /// A short name for tables: `FPS top 24`, `NMS 2.5`, `NES 10`.
    pub fn label(&self) -> String {
        match self {
            Sampler::Fps { top_k } => format!("FPS top {top_k}"),
            Sampler::Nms { threshold } => format!("NMS {threshold}"),
            Sampler::Nes { threshold } => format!("NES {threshold}"),
        }
    }

    /// Runs the method. `labels` (LNE label per sample) is required by NES only.
    pub fn select(&self, samples: &JointSamples, labels: Option<&[usize]>, n_select: usize) -> Result<Selection> {
        match *self {
            Sampler::Fps { top_k } => fps(samples, top_k, n_select),
            Sampler::Nms { threshold } => nms(samples, threshold, n_select),
            Sampler::Nes { threshold } => {
                let labels = labels.ok_or(Error::Param {
                    name: "labels",
                    value: "none".into(),
                    reason: "NES needs the nearest-LNE label of every sample",
                })?;
                nes(samples, labels, threshold, n_select)
            }
        }
    }
}
