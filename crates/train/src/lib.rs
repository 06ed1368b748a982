//! NashFormer's training and evaluation as a library: what `nashformer train`,
//! `train-utility` and `eval` run, callable from Rust without the command line.
//!
//! - [`config`]: the training configuration, its checks and the one place for defaults.
//! - [`data`]: scenario files read, tokenized and batched; the seeded epoch order.
//! - [`stream`]: training files streamed through a seeded shuffle buffer (memory bounded
//!   by the buffer, not the dataset), resumable from a checkpoint.
//! - [`optimizer`], [`init`], [`checkpoint`], [`learner`]: AdamW with its state in the
//!   open, the seeded initialisation, atomic checkpoints, and the one training loop
//!   (resume, logging, non-finite stop, progress) that both models run.
//! - [`predictor`]: [`train_predictor`], validation and [`load_trained`].
//! - [`utility`]: the game module's utility model: [`train_utility`], [`load_utility`].
//! - [`game`]: the coverage loss's batch assembly (Mean Shift on a batch's samples, labels,
//!   `KL(q || q*)`).
//! - [`evaluation`]: WOMD metrics, coverage, outcome recall, curves; the baselines' scores.
//! - [`export`]: one batch's inputs, outputs, losses and gradients for an independent
//!   implementation to check against.
//! - [`predict`]: a run's predictions streamed out: the predictions file (JSON lines) and
//!   the Waymo interaction challenge's submission.
//! - [`analysis`]: the game analysis of any model's joint predictions (JSON in, JSON out).
//!
//! ```no_run
//! use nashformer_train::{config::TrainConfig, predictor::TrainRun, train_predictor};
//!
//! let mut cfg = TrainConfig::preset("tiny")?;
//! cfg.optim.steps = 200;
//! let run = TrainRun::new(cfg, vec!["data/gen/train".into()], "runs/tiny".into());
//! train_predictor(run)?;
//! # anyhow::Ok(())
//! ```

pub mod analysis;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod device;
pub mod evaluation;
pub mod export;
pub mod game;
pub mod init;
pub mod learner;
pub mod optimizer;
pub mod predict;
pub mod predictor;
pub mod progress;
pub mod stream;
pub mod utility;

pub use device::parse_device;
pub use predictor::{load_trained, load_trained_sized, train_predictor};
pub use utility::{load_utility, train_utility};
