//! `nashformer export-batch --checkpoint RUN_DIR --data FILES --out FILE [--scenes N]`.

use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_train::export::export_batch;

/// Arguments of `export-batch`.
#[derive(Debug, clap::Args)]
pub struct ExportBatchArgs {
    /// A run directory written by `train` (its newest checkpoint and config).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scenario TFRecord files or directories; the first scenes with a target pair are used.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Scenes in the batch.
    #[arg(long, default_value_t = 8)]
    scenes: usize,
    /// The safetensors file to write (inputs, targets, outputs, losses, gradients; see
    /// docs/model.md, "Cross-checks").
    #[arg(long)]
    out: PathBuf,
}

pub fn run(args: ExportBatchArgs) -> anyhow::Result<ExitCode> {
    let done = export_batch(&args.checkpoint, &args.data, args.scenes, &args.out)?;
    eprintln!("{} scenes of step {}: loss {:.6}, {} tensors", done.n_scenes, done.step, done.loss, done.n_tensors);
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
