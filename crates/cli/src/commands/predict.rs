//! `nashformer predict --checkpoint RUN --data PATH... --out FILE [--sampling METHOD]
//! [--samples]`, or `--format submission --out DIR` with the submission's metadata.

use std::path::PathBuf;
use std::process::ExitCode;

use nashformer_train::config::DEFAULT_BANDWIDTH;
use nashformer_train::predict::submission::SubmissionMetadata;
use nashformer_train::predict::{predict, PredictFormat, PredictJob};

use super::eval::{parse_kernel, parse_sampler, Kernel};

/// Arguments of `predict`.
#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// A run directory written by `train` (its newest checkpoint).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scenario TFRecord files, directories, or quoted patterns such as
    /// 'validation_interactive.tfrecord-*'.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// The predictions file (json: one JSON object per line) or the submission's folder.
    #[arg(long)]
    out: PathBuf,
    /// json (a predictions file, what `metrics --predictions` and `analyze` read) or
    /// submission (a Waymo interaction challenge submission: shards and submission.tar.gz).
    #[arg(long, value_enum, default_value = "json")]
    format: Format,
    /// The sampling method choosing 6 of the K joint samples: nms[:THRESHOLD_M] (2.5 m by
    /// default), fps[:TOP_K], nes[:THRESHOLD_M] (needs a utility model).
    #[arg(long, default_value = "nms")]
    sampling: String,
    /// Also write all K samples with their logits and probabilities (and, with a utility
    /// model, their scores and equilibrium labels): what `analyze` and `plot --samples` read.
    #[arg(long)]
    samples: bool,
    /// Replace a submission folder's files (without it, a folder with files is refused).
    #[arg(long)]
    overwrite: bool,
    /// Scenes per forward pass.
    #[arg(long, default_value_t = 16)]
    batch_size: usize,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// A utility model (by default the run's, where NES or --samples use one).
    #[arg(long)]
    utility: Option<PathBuf>,
    /// Mean Shift bandwidth (m) for the equilibrium labels.
    #[arg(long, default_value_t = DEFAULT_BANDWIDTH)]
    bandwidth: f32,
    /// Mean Shift's window weights (see `eval --help`); by default the run's.
    #[arg(long, value_enum)]
    kernel: Option<Kernel>,
    /// Keep only the equilibria whose members hold at least this share of the predictor's
    /// probability, the rest relabelled to their nearest kept one (NES, N_modes, the
    /// equilibria's outcomes). By default, the run's (0: every mode Mean Shift finds).
    #[arg(long)]
    min_mass: Option<f32>,
    /// Step over corrupt records, counting them.
    #[arg(long)]
    skip_corrupt: bool,
    /// Redraw every sample's target paths along their nearest lane route before selection
    /// (see `eval --help`), where every point is within MAX_DEVIATION_M (3 m by default).
    #[arg(long, value_name = "MAX_DEVIATION_M", num_args = 0..=1, default_missing_value = "3")]
    lane_snap: Option<f64>,
    /// Submission: the email registered at waymo.com/open.
    #[arg(long, required_if_eq("format", "submission"))]
    account_name: Option<String>,
    /// Submission: a short, unique method name.
    #[arg(long, required_if_eq("format", "submission"))]
    method_name: Option<String>,
    /// Submission: authors, comma-separated.
    #[arg(long, value_delimiter = ',')]
    authors: Vec<String>,
    /// Submission: the authors' affiliation.
    #[arg(long)]
    affiliation: Option<String>,
    /// Submission: a brief description of the method.
    #[arg(long)]
    description: Option<String>,
    /// Submission: a link to a paper or page describing the method.
    #[arg(long)]
    method_link: Option<String>,
    /// Submission: the model uses the dataset's lidar data.
    #[arg(long)]
    uses_lidar_data: bool,
    /// Submission: the model uses the dataset's camera data.
    #[arg(long)]
    uses_camera_data: bool,
    /// Submission: the model was pre-trained from public open-source models.
    #[arg(long)]
    uses_public_model_pretraining: bool,
    /// Submission: the names of those public models, comma-separated.
    #[arg(long, value_delimiter = ',')]
    public_model_names: Vec<String>,
    /// Submission: scenarios per binary shard.
    #[arg(long, default_value_t = 2000)]
    scenarios_per_shard: usize,
    /// Submission: write it without the input's scenarios that have no interactive target
    /// pair (refused by default: the server rejects a submission that lacks scenarios of
    /// its split).
    #[arg(long)]
    allow_missing: bool,
}

/// `--format` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    Json,
    Submission,
}

pub fn run(args: PredictArgs) -> anyhow::Result<ExitCode> {
    let format = match args.format {
        Format::Json => PredictFormat::Json,
        Format::Submission => PredictFormat::Submission {
            metadata: Box::new(SubmissionMetadata {
                account_name: args.account_name.unwrap_or_default(),
                method_name: args.method_name.unwrap_or_default(),
                authors: args.authors,
                affiliation: args.affiliation,
                description: args.description,
                method_link: args.method_link,
                uses_lidar_data: args.uses_lidar_data,
                uses_camera_data: args.uses_camera_data,
                uses_public_model_pretraining: args.uses_public_model_pretraining,
                public_model_names: args.public_model_names,
                num_model_parameters: String::new(),
            }),
            scenarios_per_shard: args.scenarios_per_shard,
            allow_missing: args.allow_missing,
        },
    };
    let job = PredictJob {
        overwrite: args.overwrite,
        format,
        sampler: parse_sampler(&args.sampling)?,
        samples: args.samples,
        batch_size: args.batch_size,
        device: nashformer_train::parse_device(&args.device)?,
        utility: args.utility,
        bandwidth: args.bandwidth,
        kernel: args.kernel.map(parse_kernel),
        min_mass: args.min_mass,
        skip_corrupt: args.skip_corrupt,
        lane_snap: super::eval::lane_snap_params(args.lane_snap)?,
        ..PredictJob::new(args.checkpoint, args.data, args.out)
    };
    let summary = predict(&job)?;
    if summary.n_no_target_pair > 0 {
        eprintln!(
            "note: {} scenario(s) without an interactive target pair were not predicted, e.g. {}",
            summary.n_no_target_pair,
            summary.no_target_pair.join(", ")
        );
    }
    if summary.skipped_corrupt > 0 {
        eprintln!("note: {} corrupt record(s) skipped (--skip-corrupt)", summary.skipped_corrupt);
    }
    for shard in &summary.shards {
        eprintln!("shard: {}", shard.display());
    }
    eprintln!(
        "{} scenario(s) predicted with step {} ({} parameters)",
        summary.n_predicted, summary.step, summary.n_parameters
    );
    println!("{}", summary.out.display());
    Ok(ExitCode::SUCCESS)
}
