//! `nashformer plot FILE --scenario ID --out PATH.png`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use nashformer_scene::{ReadOptions, ScenarioReader};

use crate::render::{render_scenario, PlotOptions};

/// Arguments of `plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// A Scenario TFRecord file.
    file: PathBuf,
    /// The id of the scenario to draw (as `inspect` prints it).
    #[arg(long)]
    scenario: String,
    /// Where to write the PNG.
    #[arg(long)]
    out: PathBuf,
    /// Picture width in pixels.
    #[arg(long, default_value_t = 1600)]
    width: u32,
    /// Metres of context drawn around the target pair's trajectories.
    #[arg(long, default_value_t = 25.0)]
    margin: f64,
}

pub fn run(args: PlotArgs) -> anyhow::Result<ExitCode> {
    if !(400..=8000).contains(&args.width) {
        bail!("--width {} is out of range: use 400 to 8000 pixels", args.width);
    }
    if !(args.margin.is_finite() && (0.0..=500.0).contains(&args.margin)) {
        bail!("--margin {} is out of range: use 0 to 500 metres", args.margin);
    }
    let reader = ScenarioReader::open(&args.file, ReadOptions::default())?;
    let mut seen = 0usize;
    for scenario in reader {
        let scenario = scenario?;
        if scenario.id == args.scenario {
            let options = PlotOptions { width: args.width, margin: args.margin };
            let drawn = render_scenario(&scenario, &options, &args.out)
                .with_context(|| format!("drawing scenario {} to {}", scenario.id, args.out.display()))?;
            if !drawn.labels {
                eprintln!(
                    "note: no TrueType font found, so the picture has no text; set NASHFORMER_FONT to a .ttf file"
                );
            }
            println!("{}", args.out.display());
            return Ok(ExitCode::SUCCESS);
        }
        seen += 1;
    }
    bail!(
        "{}: no scenario with id {:?} among its {seen} scenario(s) (`nashformer inspect` lists them)",
        args.file.display(),
        args.scenario
    )
}
