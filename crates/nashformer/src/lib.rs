//! NashFormer: game-theoretic, semantically diverse joint trajectory prediction.
//!
//! This facade only re-exports the workspace's library crates; the `nashformer` command
//! is the `nashformer-cli` crate.
//!
//! - [`scene`]: the Scenario model, native WOMD TFRecord IO, tokenization and batching.
//! - [`sim`]: the built-in interactive benchmark generator.
//! - [`model`]: the joint transformer predictor (candle); [`losses`]: its training losses.
//! - [`game`]: Mean Shift over joint trajectories, nearest-LNE labels, histograms, the coverage loss.
//! - [`sampling`]: choosing S joint samples from K: FPS, NMS, NES.
//! - [`metrics`]: official WOMD joint metrics and the paper's coverage metrics.
//! - [`baselines`]: non-learned predictors (constant velocity, braking, lane templates).
//! - [`train`]: training the predictor and the utility model, checkpoints, evaluation.
//! - `render` and `study` (with the `render` feature): pictures, and the ablation study
//!   that `nashformer demo` runs.
//!
//! ```
//! use nashformer::scene::testdata::synthetic_crossing;
//!
//! let scenario = synthetic_crossing(0);
//! let tokens = nashformer::scene::tokenize(&scenario, &Default::default()).unwrap();
//! assert_eq!(tokens.target_track_indices, [0, 1]);
//! ```

pub use nashformer_baselines as baselines;
pub use nashformer_game as game;
pub use nashformer_losses as losses;
pub use nashformer_metrics as metrics;
pub use nashformer_model as model;
#[cfg(feature = "render")]
pub use nashformer_render as render;
pub use nashformer_sampling as sampling;
pub use nashformer_scene as scene;
pub use nashformer_sim as sim;
#[cfg(feature = "render")]
pub use nashformer_study as study;
pub use nashformer_train as train;
