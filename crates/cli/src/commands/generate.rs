//! `nashformer generate --out DIR --scenes N --seed S`: the built-in interactive benchmark.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{anyhow, bail};
use nashformer_sim::{generate, GenerateOptions, LayoutKind, SimConfig};

/// Arguments of `generate`.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// Output directory: WOMD Scenario shards, labels.jsonl, manifest.json.
    #[arg(long)]
    out: PathBuf,
    /// Number of scenes.
    #[arg(long, default_value_t = 1000)]
    scenes: u64,
    /// Seed; the same seed writes byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Comma-separated layouts: four_way, t_junction, merge (all by default).
    #[arg(long, value_delimiter = ',')]
    layouts: Vec<String>,
    /// Scenes per TFRecord shard.
    #[arg(long, default_value_t = 500)]
    shard_size: u64,
    /// Write into a directory that already holds files (an earlier split's shards are
    /// replaced); without it such a directory is refused.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: GenerateArgs) -> anyhow::Result<ExitCode> {
    let mut config = SimConfig::default();
    if !args.layouts.is_empty() {
        config.layouts = args
            .layouts
            .iter()
            .map(|name| {
                LayoutKind::from_name(name)
                    .ok_or_else(|| anyhow!("--layouts: unknown layout {name:?} (use four_way, t_junction, merge)"))
            })
            .collect::<anyhow::Result<_>>()?;
    }
    if args.scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    let opts = GenerateOptions {
        out: args.out.clone(),
        n_scenes: args.scenes,
        seed: args.seed,
        shard_size: args.shard_size,
        config,
        overwrite: args.overwrite,
    };
    eprintln!("generating {} scenes (seed {}) into {}", args.scenes, args.seed, args.out.display());
    let started = Instant::now();
    let mut progress = nashformer_train::progress::Progress::stderr();
    let summary = generate(&opts, &mut |done, total| {
        let rate = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
        progress.update(&format!("  {done}/{total} scenes, {rate:.0} scenes/s"));
    })?;
    progress.finish();
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "wrote {} shard(s), {} and manifest.json in {secs:.2} s ({:.0} scenes/s)",
        summary.shard_paths.len(),
        summary.labels_path.display(),
        args.scenes as f64 / secs
    );
    if !summary.removed.is_empty() {
        eprintln!("removed {} shard(s) of an earlier run in {}", summary.removed.len(), args.out.display());
    }
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
