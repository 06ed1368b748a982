//! `nashformer train-utility --data FILES --out DIR`: the game module's utility model,
//! trained with the IRL loss on logged trajectories.

use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_game::UtilityConfig;
use nashformer_train::data::tfrecord_files;
use nashformer_train::utility::{train_utility, UtilityJob};

/// Arguments of `train-utility`.
#[derive(Debug, clap::Args)]
pub struct TrainUtilityArgs {
    /// Scenario TFRecord files or directories with logged trajectories.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Held-out files: reports the logged actions' log-likelihood against perturbed ones.
    #[arg(long, num_args = 1..)]
    val: Vec<PathBuf>,
    /// Output directory: `utility/` (weights.safetensors, config.json) and metrics.jsonl.
    #[arg(long)]
    out: PathBuf,
    /// Hidden width of the state and action networks.
    #[arg(long, default_value_t = UtilityConfig::default().hidden)]
    hidden: usize,
    /// Points per action dimension of the grid the utility is normalised over (a grid of
    /// `grid x grid` (acceleration, yaw rate) actions).
    #[arg(long, default_value_t = UtilityConfig::default().grid)]
    grid: usize,
    /// Optimiser steps.
    #[arg(long, default_value_t = 400)]
    steps: usize,
    /// (state, action) pairs per step.
    #[arg(long, default_value_t = 2048)]
    batch_size: usize,
    /// Learning rate (AdamW).
    #[arg(long, default_value_t = 3e-3)]
    learning_rate: f64,
    /// Seed of the initialisation and the data order.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Continue the run in --out from its checkpoint, with its saved settings.
    #[arg(long)]
    resume: bool,
    /// Start again in --out, removing the run there (its checkpoints and log).
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// Write a checkpoint (weights, optimizer state, step) every this many steps.
    #[arg(long, default_value_t = 100)]
    checkpoint_every: usize,
    /// Stop after this many steps in all (a checkpoint is written there; no model is
    /// installed until the run is complete).
    #[arg(long)]
    max_steps: Option<usize>,
}

pub fn run(args: TrainUtilityArgs) -> anyhow::Result<ExitCode> {
    let job = UtilityJob {
        data: tfrecord_files(&args.data)?,
        val: tfrecord_files(&args.val)?,
        out: args.out,
        utility: UtilityConfig { hidden: args.hidden, grid: args.grid, ..UtilityConfig::default() },
        steps: args.steps,
        batch_size: args.batch_size,
        learning_rate: args.learning_rate,
        seed: args.seed,
        resume: args.resume,
        overwrite: args.overwrite,
        checkpoint_every: args.checkpoint_every,
        max_steps: args.max_steps,
    };
    train_utility(&job)?;
    println!("{}", job.out.display());
    Ok(ExitCode::SUCCESS)
}
