//! `nashformer metrics --input FILE.json`: WOMD joint metrics of any model's predictions.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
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
    let n_scenarios = input.scenarios.len();
    let mut unpredicted = 0usize;
    for (i, scenario) in input.scenarios.into_iter().enumerate() {
        let typed = scenario.into_typed().with_context(|| format!("{}: scenarios[{i}]", args.input.display()))?;
        unpredicted += usize::from(typed.predictions.is_empty());
        acc.add(&typed).with_context(|| format!("{}: scenarios[{i}]", args.input.display()))?;
    }
    if unpredicted == n_scenarios {
        bail!(
            "{}: none of its {n_scenarios} scenario(s) has a prediction, so there is nothing to score",
            args.input.display()
        );
    }
    if unpredicted > 0 {
        eprintln!("note: {unpredicted} of {n_scenarios} scenarios have no prediction and are not scored");
    }
    println!("{}", serde_json::to_string_pretty(&acc.report())?);
    Ok(ExitCode::SUCCESS)
}
