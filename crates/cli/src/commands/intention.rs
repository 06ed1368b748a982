//! `nashformer intention-points --data FILES --k K --out FILE`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use nashformer_model::{intention_points, IntentionUnit, ModelConfig};

use nashformer_train::data::{tfrecord_files, Dataset};

/// Arguments of `intention-points`.
#[derive(Debug, clap::Args)]
pub struct IntentionArgs {
    /// Training data: Scenario TFRecord files or directories.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Number of joint intention points (the model's queries K).
    #[arg(long)]
    k: usize,
    /// Where to write the JSON (`points`: K x [x0, y0, x1, y1], each target in its own frame).
    #[arg(long)]
    out: PathBuf,
    /// The preset whose tokenizer cuts the scenes.
    #[arg(long, default_value = "tiny")]
    preset: String,
    /// k-means seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The points' unit: `metres`, or `current-speed` (seconds at each target's current
    /// speed; the model config's `intention_unit` must say the same). By default, the
    /// preset's.
    #[arg(long, value_enum)]
    unit: Option<Unit>,
}

/// `--unit` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Unit {
    Metres,
    CurrentSpeed,
}

pub fn run(args: IntentionArgs) -> anyhow::Result<ExitCode> {
    if args.k == 0 {
        bail!("--k must be at least 1");
    }
    let cfg = ModelConfig::preset(&args.preset)?;
    let data = Dataset::load(&tfrecord_files(&args.data)?, &cfg)?;
    let unit = match args.unit {
        Some(Unit::Metres) => IntentionUnit::Metres,
        Some(Unit::CurrentSpeed) => IntentionUnit::CurrentSpeed,
        None => cfg.intention_unit,
    };
    let pairs = data.endpoint_pairs(unit);
    if pairs.len() < args.k {
        bail!(
            "--k {}: only {} endpoint pairs in the data, so points would repeat; use --k {} or less, or more data",
            args.k,
            pairs.len(),
            pairs.len()
        );
    }
    let points = intention_points(&pairs, args.k, args.seed);
    let distance = data.mean_anchor_distance(&points, unit);
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "k": args.k, "seed": args.seed, "unit": unit.name(), "n_pairs": pairs.len(),
        "mean_distance_m": distance, "points": points
    }))?;
    nashformer_scene::write_atomically(&args.out, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    eprintln!(
        "{} points ({}) from {} endpoint pairs: the nearest is {:.2} m from a scene's endpoints on average",
        points.len(),
        unit.name(),
        pairs.len(),
        distance.unwrap_or(f64::NAN)
    );
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
