//! `nashformer analyze --input FILE.json [--bandwidth B] [--utility DIR]`: the game
//! analysis (Mean Shift modes, nearest-LNE labels, histograms, NES) on predictions from
//! any model.

use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_train::analysis::{analyze, read_input};

/// Arguments of `analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// JSON: `{"bandwidth"?, "rho"?, "n_select"?, "min_mass"?, "scenes": [{"id", "trajectories": [K][I][T][2], "weights"?: [K], "scores"?: [K]}]}`,
    /// or a predictions file from `predict --samples` (JSON lines).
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
    let input = read_input(&args.input)?;
    let utility = args
        .utility
        .as_ref()
        .map(|dir| nashformer_train::load_utility(dir, &candle_core::Device::Cpu).map(|(m, _)| m))
        .transpose()?;
    let out = analyze(&input, &args.input.display().to_string(), args.bandwidth, utility.as_ref())?;
    println!("{}", serde_json::to_string(&out)?);
    Ok(ExitCode::SUCCESS)
}
