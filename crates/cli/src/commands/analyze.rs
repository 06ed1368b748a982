//! `nashformer analyze --input FILE.json [--bandwidth B] [--utility DIR]`: the game
//! analysis (Mean Shift modes, nearest-LNE labels, histograms, NES) on predictions from
//! any model.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use nashformer_train::analysis::analyze;
use serde_json::Value;

/// Arguments of `analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// JSON: `{"bandwidth"?, "rho"?, "n_select"?, "scenes": [{"id", "trajectories": [K][I][T][2], "weights"?: [K], "scores"?: [K]}]}`.
    #[arg(long)]
    input: PathBuf,
    /// Mean Shift bandwidth in metres (overrides the input's; 10 by default).
    #[arg(long)]
    bandwidth: Option<f32>,
    /// A utility model checkpoint to score trajectories that come without scores.
    #[arg(long)]
    utility: Option<PathBuf>,
}

pub fn run(args: AnalyzeArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let input: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", args.input.display()))?;
    let utility = args
        .utility
        .as_ref()
        .map(|dir| nashformer_train::load_utility(dir, &candle_core::Device::Cpu).map(|(m, _)| m))
        .transpose()?;
    let out = analyze(&input, &args.input.display().to_string(), args.bandwidth, utility.as_ref())?;
    println!("{}", serde_json::to_string(&out)?);
    Ok(ExitCode::SUCCESS)
}
