//! Trains and evaluates a tiny predictor through the library, no command line: generates
//! a small split of the built-in benchmark, trains the `tiny` preset, evaluates it with
//! NMS (2.5 m) against the non-learned baselines on held-out scenes, and prints both tables.
//!
//! `cargo run --release -p nashformer-train --example tiny -- [DIR] [STEPS]` (by default a
//! temporary directory and 300 steps, about a minute on 2 cores).

use std::path::{Path, PathBuf};

use nashformer_sim::{generate, GenerateOptions, SimConfig};
use nashformer_train::config::TrainConfig;
use nashformer_train::evaluation::baselines::table as baseline_table;
use nashformer_train::evaluation::run::{evaluate_run, EvalJob, EvalRun};
use nashformer_train::evaluation::table;
use nashformer_train::predictor::TrainRun;
use nashformer_train::train_predictor;

/// Generates `n_scenes` benchmark scenes into `dir` with `seed`.
pub fn split(dir: &Path, n_scenes: u64, seed: u64) -> anyhow::Result<PathBuf> {
    let opts = GenerateOptions {
        out: dir.to_path_buf(),
        n_scenes,
        seed,
        shard_size: 500,
        config: SimConfig::default(),
        overwrite: true,
    };
    generate(&opts, &mut |_, _| {})?;
    Ok(dir.to_path_buf())
}

/// Trains a tiny predictor for `steps` steps in `dir/run` and evaluates it on `dir/test`.
pub fn train_and_evaluate(dir: &Path, train_scenes: u64, test_scenes: u64, steps: usize) -> anyhow::Result<EvalRun> {
    let train = split(&dir.join("train"), train_scenes, 0)?;
    let test = split(&dir.join("test"), test_scenes, 1)?;
    let mut cfg = TrainConfig::preset("tiny")?;
    cfg.model.n_queries = 16;
    cfg.model.tokenizer.max_map_segments = 32;
    cfg.optim.steps = steps;
    cfg.optim.warmup_steps = (steps / 20).max(1);
    cfg.optim.checkpoint_every = steps;
    let run = train_predictor(TrainRun::new(cfg, vec![train], dir.join("run")))?;
    evaluate_run(&EvalJob::new(run, vec![test]))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let temp = std::env::temp_dir().join(format!("nashformer-tiny-{}", std::process::id()));
    let dir = args.first().map_or(temp, PathBuf::from);
    let steps = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let run = train_and_evaluate(&dir, 1000, 100, steps)?;
    println!("step {} of {}:", run.step, dir.join("run").display());
    print!("{}", table(&run.report));
    print!("{}", baseline_table(&run.baselines));
    println!("eval.json: {}", run.out.display());
    Ok(())
}
