//! `nashformer train`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};

use nashformer_model::IntentionUnit;
use nashformer_train::checkpoint;
use nashformer_train::config::{GameConfig, TrainConfig};
use nashformer_train::data::tfrecord_files;
use nashformer_train::predictor::{train_predictor as run, TrainRun};

/// Arguments of `train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// A model preset: tiny, small or paper (ignored with --config or --resume).
    #[arg(long, default_value = "tiny")]
    preset: String,
    /// A JSON training config (unknown keys are rejected).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Training data: Scenario TFRecord files or directories of them (e.g. from `generate`).
    #[arg(long, required_unless_present = "print_config", num_args = 1..)]
    data: Vec<PathBuf>,
    /// Validation data, scored with the WOMD metrics.
    #[arg(long, num_args = 1..)]
    val: Vec<PathBuf>,
    /// The run directory: config.json, metrics.jsonl, checkpoint/.
    #[arg(long, required_unless_present = "print_config")]
    out: Option<PathBuf>,
    /// Seed (overrides the config's).
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the run in --out from its checkpoint, with its saved config.
    #[arg(long)]
    resume: bool,
    /// Start again in --out, removing the run there (its checkpoints and log).
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// Continue another run in --out: start from RUN_DIR's newest checkpoint (its weights,
    /// optimizer state, step and data order) with RUN_DIR's config and this command's
    /// --utility, --gamma and --steps applied, e.g. the coverage loss switched on for a
    /// trained base predictor's last steps. The model, the rest of the schedule and the seed
    /// stay RUN_DIR's; RUN_DIR is left as it was.
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["resume", "overwrite", "config", "intention_points"])]
    branch_from: Option<PathBuf>,
    /// Stop after this many optimiser steps in all (a checkpoint is written there).
    #[arg(long)]
    max_steps: Option<usize>,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Step over corrupt records of --data and --val, counting them.
    #[arg(long)]
    skip_corrupt: bool,
    /// A frozen utility model (`train-utility`'s output) for the coverage loss.
    #[arg(long)]
    utility: Option<PathBuf>,
    /// Weight of the coverage loss (10 by default with --utility; 0 measures it only).
    #[arg(long, requires = "utility")]
    gamma: Option<f64>,
    /// The coverage loss's equilibria: only those whose members hold at least this share
    /// of the predictor's probability (0.05 by default; 0 keeps every mode Mean Shift finds).
    #[arg(long, requires = "utility")]
    min_mass: Option<f32>,
    /// The coverage loss scores its candidates from every this many steps, each standing
    /// for as many (1 by default: every step, eq. 11 exactly; above 1 cheaper, but it trains
    /// differently, docs/game.md).
    #[arg(long, requires = "utility")]
    score_every: Option<usize>,
    /// Temperature of the coverage loss's target `q* = softmax(rho z_m)` over the
    /// equilibria's standardised advantages (0.1 by default; 1 is eq. 14's; towards 0 the
    /// target is uniform over the equilibria).
    #[arg(long, requires = "utility")]
    rho: Option<f32>,
    /// Intention points from `nashformer intention-points` (by default computed from --data).
    #[arg(long)]
    intention_points: Option<PathBuf>,
    /// Optimiser steps of the run (overrides the config's `optim.steps`; a resumed run
    /// keeps its saved config).
    #[arg(long, conflicts_with = "resume")]
    steps: Option<usize>,
    /// Scenes per step (overrides the config's `optim.batch_size`).
    #[arg(long, conflicts_with = "resume")]
    batch_size: Option<usize>,
    /// Stream the training data through a seeded shuffle buffer of this many scenes, so
    /// that memory holds the buffer and not the dataset (overrides `optim.shuffle_buffer`;
    /// 0 holds every scene in memory, the default). `--resume` continues the same order.
    #[arg(long, conflicts_with = "resume")]
    shuffle_buffer: Option<usize>,
    /// Print the resolved config (the preset or --config with every other flag applied,
    /// every key written out) as JSON, a starting template for --config, and exit.
    #[arg(long)]
    print_config: bool,
}

pub fn run_cli(args: TrainArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = match (&args.config, &args.branch_from) {
        (_, Some(from)) => {
            let found = checkpoint::latest(from)
                .with_context(|| format!("--branch-from: {} has no checkpoint", from.display()))?;
            checkpoint::load_config(&found)?
        }
        (Some(path), None) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            serde_json::from_str::<TrainConfig>(&text)
                .with_context(|| format!("{}: invalid training config", path.display()))?
        }
        (None, None) => TrainConfig::preset(&args.preset)?,
    };
    if let Some(seed) = args.seed {
        cfg.seed = seed;
    }
    if let Some(path) = &args.intention_points {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
        cfg.model.intention_points = serde_json::from_value(value["points"].clone())
            .with_context(|| format!("{}: `points` must be a list of [x0, y0, x1, y1]", path.display()))?;
        cfg.model.n_queries = cfg.model.intention_points.len();
        // The points' unit comes with them (files written before units existed are metres).
        cfg.model.intention_unit = match value.get("unit") {
            None => IntentionUnit::Metres,
            Some(u) => serde_json::from_value(u.clone()).with_context(|| {
                format!("{}: `unit` must be \"metres\" or \"current_speed\", not {u}", path.display())
            })?,
        };
    }
    if let Some(utility) = &args.utility {
        let mut game = GameConfig::new(utility);
        game.gamma = args.gamma.unwrap_or(game.gamma);
        game.min_mass = args.min_mass.unwrap_or(game.min_mass);
        game.score_every = args.score_every.unwrap_or(game.score_every);
        game.rho = args.rho.unwrap_or(game.rho);
        cfg.game = Some(game);
    }
    if let Some(steps) = args.steps {
        cfg.optim.steps = steps;
    }
    if let Some(batch_size) = args.batch_size {
        cfg.optim.batch_size = batch_size;
    }
    if let Some(buffer) = args.shuffle_buffer {
        cfg.optim.shuffle_buffer = buffer;
    }
    if args.max_steps == Some(0) {
        bail!("--max-steps must be at least 1");
    }
    cfg.check()?;
    if args.print_config {
        let text = serde_json::to_string_pretty(&cfg)? + "\n";
        // A closed pipe (`| head`) is not an error.
        match std::io::Write::write_all(&mut std::io::stdout(), text.as_bytes()) {
            Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.into()),
            _ => return Ok(ExitCode::SUCCESS),
        }
    }
    let out = args.out.context("--out is required")?;
    let mut resume = args.resume;
    if let Some(from) = &args.branch_from {
        let step = checkpoint::branch(from, &out, &cfg)?;
        eprintln!("branched from {} at step {step}", from.display());
        resume = true;
    }
    let job = TrainRun {
        cfg,
        train_files: tfrecord_files(&args.data)?,
        val_files: tfrecord_files(&args.val)?,
        out,
        resume,
        overwrite: args.overwrite,
        max_steps: args.max_steps,
        device: nashformer_train::parse_device(&args.device)?,
        skip_corrupt: args.skip_corrupt,
    };
    let out = run(job)?;
    println!("{}", out.display());
    Ok(ExitCode::SUCCESS)
}
