//! `nashformer plot FILE --scenario ID --out PATH.png`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use nashformer_scene::{ReadOptions, ScenarioReader};

use nashformer_render::{render_scenario_with, PlotOptions};

/// Arguments of `plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// A TFRecord file (Scenario or tf.Example), a directory or a quoted pattern: the
    /// scenario is looked for in each of its files.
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
    /// An `analyze` input (joint samples, or `predict --samples`' predictions file) to draw
    /// over the scene; with --analysis, coloured
    /// by equilibrium label with the modes drawn thick. The scene with this scenario's id is used.
    #[arg(long, requires = "analysis")]
    samples: Option<PathBuf>,
    /// Add an enlarged inset of where the targets' paths meet (bottom right).
    #[arg(long)]
    inset: bool,
    /// The `analyze` output for --samples.
    #[arg(long, requires = "samples")]
    analysis: Option<PathBuf>,
}

/// The overlay for scene `id` from an analyze input and output.
fn overlay(
    samples: &std::path::Path,
    analysis: &std::path::Path,
    id: &str,
) -> anyhow::Result<nashformer_render::SampleOverlay> {
    let read = |p: &std::path::Path| -> anyhow::Result<serde_json::Value> {
        Ok(serde_json::from_str(&std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)?)
    };
    let (input, output) = (nashformer_train::analysis::read_input(samples)?, read(analysis)?);
    let find = |v: &serde_json::Value| v["scenes"].as_array().and_then(|s| s.iter().find(|x| x["id"] == id)).cloned();
    let scene_in = find(&input).with_context(|| format!("{}: no scene {id:?}", samples.display()))?;
    let scene_out = find(&output).with_context(|| format!("{}: no scene {id:?}", analysis.display()))?;
    let paths =
        |v: &serde_json::Value| -> anyhow::Result<Vec<Vec<Vec<[f32; 2]>>>> { Ok(serde_json::from_value(v.clone())?) };
    Ok(nashformer_render::SampleOverlay {
        samples: paths(&scene_in["trajectories"])?,
        labels: serde_json::from_value(scene_out["labels"].clone())?,
        modes: scene_out["modes"]
            .as_array()
            .map(|m| {
                m.iter()
                    .map(|x| serde_json::from_value::<Vec<Vec<[f32; 2]>>>(x["trajectory"].clone()))
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()?
            .unwrap_or_default(),
        mode_labels: Vec::new(),
        mode_weights: Vec::new(),
        caption: None,
    })
}

pub fn run(args: PlotArgs) -> anyhow::Result<ExitCode> {
    if !(400..=8000).contains(&args.width) {
        bail!("--width {} is out of range: use 400 to 8000 pixels", args.width);
    }
    if !(args.margin.is_finite() && (0.0..=500.0).contains(&args.margin)) {
        bail!("--margin {} is out of range: use 0 to 500 metres", args.margin);
    }
    if !args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) {
        bail!("--out {}: the picture is a PNG; name it .png", args.out.display());
    }
    let files = nashformer_train::data::tfrecord_files(std::slice::from_ref(&args.file))?;
    let mut seen = 0usize;
    for file in &files {
        for scenario in ScenarioReader::open(file, ReadOptions::default())? {
            let scenario = scenario?;
            if scenario.id == args.scenario {
                let options = PlotOptions { width: args.width, margin: args.margin, inset: args.inset };
                let layer = match (&args.samples, &args.analysis) {
                    (Some(s), Some(a)) => Some(overlay(s, a, &scenario.id)?),
                    _ => None,
                };
                let drawn = render_scenario_with(&scenario, &options, layer.as_ref(), &args.out)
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
    }
    bail!(
        "{}: no scenario with id {:?} among its {seen} scenario(s) (`nashformer inspect` lists them)",
        args.file.display(),
        args.scenario
    )
}
