//! `nashformer intention-points --data FILES --k K --out FILE`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use nashformer_model::{intention_points, ModelConfig};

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
}

pub fn run(args: IntentionArgs) -> anyhow::Result<ExitCode> {
    if args.k == 0 {
        bail!("--k must be at least 1");
    }
    let cfg = ModelConfig::preset(&args.preset)?;
    let data = Dataset::load(&tfrecord_files(&args.data)?, &cfg)?;
    let pairs = data.endpoint_pairs();
    if pairs.len() < args.k {
        bail!(
            "--k {}: only {} endpoint pairs in the data, so points would repeat; use --k {} or less, or more data",
            args.k,
            pairs.len(),
            pairs.len()
        );
    }
    let points = intention_points(&pairs, args.k, args.seed);
    let text = serde_json::to_string_pretty(
        &serde_json::json!({ "k": args.k, "seed": args.seed, "n_pairs": pairs.len(), "points": points }),
    )?;
    nashformer_scene::write_atomically(&args.out, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
