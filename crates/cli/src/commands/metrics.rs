//! `nashformer metrics --input FILE.json`: WOMD joint metrics of any model's predictions.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use nashformer_metrics::womd::{MetricsAccumulator, MetricsInput};

/// Arguments of `metrics`.
#[derive(Debug, clap::Args)]
pub struct MetricsArgs {
    /// JSON with `config` (optional overrides of the challenge config) and `scenarios`
    /// (ground-truth `objects` and joint `predictions`); see docs/metrics.md.
    #[arg(long)]
    input: PathBuf,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let input: MetricsInput =
        serde_json::from_str(&text).with_context(|| format!("{}: not a metrics input", args.input.display()))?;
    let mut acc = MetricsAccumulator::new(input.config).with_context(|| format!("{}: config", args.input.display()))?;
    for (i, scenario) in input.scenarios.into_iter().enumerate() {
        let typed = scenario.into_typed().with_context(|| format!("{}: scenarios[{i}]", args.input.display()))?;
        acc.add(&typed).with_context(|| format!("{}: scenarios[{i}]", args.input.display()))?;
    }
    println!("{}", serde_json::to_string_pretty(&acc.report())?);
    Ok(ExitCode::SUCCESS)
}
