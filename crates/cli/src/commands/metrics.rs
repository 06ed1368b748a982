//! `nashformer metrics --input FILE.json`, or `--predictions FILE --scenarios PATH...`:
//! WOMD joint metrics of any model's predictions.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use nashformer_metrics::womd::{JsonScenario, MetricsAccumulator, MetricsInput, MotionMetricsConfig};
use nashformer_train::predict::score::score_predictions;

/// Arguments of `metrics`.
#[derive(Debug, clap::Args)]
pub struct MetricsArgs {
    /// JSON with `config` (optional overrides of the challenge config) and `scenarios`
    /// (ground-truth `objects` and joint `predictions`); see docs/evaluation.md.
    #[arg(long, required_unless_present = "predictions", conflicts_with_all = ["predictions", "scenarios"])]
    input: Option<PathBuf>,
    /// A predictions file (`nashformer predict`'s JSON lines) to score against --scenarios.
    #[arg(long, requires = "scenarios")]
    predictions: Option<PathBuf>,
    /// The scenario files (or directories, patterns) holding the predictions' ground truth.
    #[arg(long, num_args = 1.., requires = "predictions")]
    scenarios: Vec<PathBuf>,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<ExitCode> {
    match (&args.input, &args.predictions) {
        (Some(input), _) => score_input(input),
        (None, Some(predictions)) => {
            let scored = score_predictions(predictions, &args.scenarios, MotionMetricsConfig::default())?;
            if scored.n_unpredicted > 0 {
                eprintln!(
                    "note: {} of {} scenarios have no prediction and are not scored",
                    scored.n_unpredicted,
                    scored.n_unpredicted + scored.n_scored
                );
            }
            println!("{}", serde_json::to_string_pretty(&scored.report)?);
            Ok(ExitCode::SUCCESS)
        }
        (None, None) => bail!("give --input FILE.json, or --predictions FILE with --scenarios PATH..."),
    }
}

/// Scores a metrics input JSON.
fn score_input(path: &Path) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    // The top level first (unknown keys named), then each scenario on its own, so that an
    // error names the scenario it is in.
    let Some(scenarios) = value.get("scenarios").and_then(serde_json::Value::as_array) else {
        bail!("{}: not a metrics input: needs a \"scenarios\" array (docs/evaluation.md)", path.display());
    };
    let mut top = value.clone();
    top["scenarios"] = serde_json::json!([]);
    let input: MetricsInput =
        serde_json::from_value(top).with_context(|| format!("{}: not a metrics input", path.display()))?;
    let mut acc = MetricsAccumulator::new(input.config).with_context(|| format!("{}: config", path.display()))?;
    let n_scenarios = scenarios.len();
    let mut unpredicted = 0usize;
    for (i, scenario) in scenarios.iter().enumerate() {
        let id = scenario.get("scenario_id").and_then(serde_json::Value::as_str).unwrap_or("without an id");
        let at = || format!("{}: scenarios[{i}] (scenario {id:?})", path.display());
        let scenario: JsonScenario = serde_json::from_value(scenario.clone()).with_context(at)?;
        let typed = scenario.into_typed().with_context(at)?;
        unpredicted += usize::from(typed.predictions.is_empty());
        acc.add(&typed).with_context(|| format!("{}: scenarios[{i}]", path.display()))?;
    }
    if unpredicted == n_scenarios {
        bail!(
            "{}: none of its {n_scenarios} scenario(s) has a prediction, so there is nothing to score",
            path.display()
        );
    }
    if unpredicted > 0 {
        eprintln!("note: {unpredicted} of {n_scenarios} scenarios have no prediction and are not scored");
    }
    println!("{}", serde_json::to_string_pretty(&acc.report())?);
    Ok(ExitCode::SUCCESS)
}
