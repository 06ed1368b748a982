//! `nashformer eval --checkpoint RUN_DIR --data FILES [--sampling nms ...]
//! [--baseline-fit FILES | --baseline-fit TEMPLATES.json]`: the model's table, then the
//! baselines' on the same scenes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail};
use nashformer_game::KernelWeights;
use nashformer_sampling::Sampler;
use nashformer_train::config::DEFAULT_BANDWIDTH;
use nashformer_train::evaluation::baselines::{self, TemplateSource};
use nashformer_train::evaluation::run::{evaluate_run, EvalJob};
use nashformer_train::evaluation::table;

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A run directory written by `train` (its config is used).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scenario TFRecord files or directories to evaluate on.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Sampling methods: nms[:THRESHOLD_M] (2.5 m by default), fps[:TOP_K] (24 by default),
    /// nes[:THRESHOLD_M] (10 m by default; needs a utility model).
    #[arg(long, num_args = 1.., default_values_t = vec!["nms".to_string()])]
    sampling: Vec<String>,
    /// Where to write the JSON report (by default RUN_DIR/eval.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Scenes per forward pass.
    #[arg(long, default_value_t = 16)]
    batch_size: usize,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// A utility model: equilibrium labels for NES and the coverage metrics, and the
    /// coverage KL (by default the one the run was trained with, if any).
    #[arg(long)]
    utility: Option<PathBuf>,
    /// Mean Shift bandwidth (m) for the equilibrium labels (NES, N_modes, H_Util).
    #[arg(long, default_value_t = DEFAULT_BANDWIDTH)]
    bandwidth: f32,
    /// What weights a sample inside Mean Shift's window: advantages (eq. 12 as written),
    /// standardized (the scene's advantages standardised) or flat (none). By default, the
    /// run's (advantages for runs without one).
    #[arg(long, value_enum)]
    kernel: Option<Kernel>,
    /// Keep only the equilibria whose members hold at least this share of the predictor's
    /// probability, the rest relabelled to their nearest kept one (NES, N_modes, the
    /// equilibria's outcomes). By default, the run's (0: every mode Mean Shift finds).
    #[arg(long)]
    min_mass: Option<f32>,
    /// Score the equilibria's candidates from every this many steps, each standing for as
    /// many (1 by default: every step, eq. 11 exactly, whatever the run trained with).
    #[arg(long)]
    score_every: Option<usize>,
    /// The lane-templates baseline's templates: scenario files or directories to fit them
    /// on (their logged futures, no labels), or one templates JSON from `baseline
    /// --save-templates`. Without it, the unfitted default templates.
    #[arg(long, num_args = 1..)]
    baseline_fit: Vec<PathBuf>,
    /// Step over corrupt records, counting them.
    #[arg(long)]
    skip_corrupt: bool,
    /// Redraw every sample's target paths along their nearest lane route before selection
    /// and scoring, where every point is within MAX_DEVIATION_M (3 m by default) of it: the
    /// predicted progress kept, the lateral error removed (a map prior; paths off every
    /// route, and non-vehicles, are kept as they are).
    #[arg(long, value_name = "MAX_DEVIATION_M", num_args = 0..=1, default_missing_value = "3")]
    lane_snap: Option<f64>,
}

/// A sampling method from `nms[:THRESHOLD_M]`, `fps[:TOP_K]` or `nes[:THRESHOLD_M]`.
pub fn parse_sampler(spec: &str) -> anyhow::Result<Sampler> {
    let (name, value) = spec.split_once(':').map_or((spec, None), |(n, v)| (n, Some(v)));
    let number = |default: f32| -> anyhow::Result<f32> {
        value.map_or(Ok(default), |v| v.parse::<f32>().map_err(|_| anyhow!("--sampling {spec}: {v:?} is not a number")))
    };
    let positive = |default: f32| -> anyhow::Result<f32> {
        let v = number(default)?;
        if !(v.is_finite() && v > 0.0) {
            bail!("--sampling {spec}: the threshold must be a positive number of metres");
        }
        Ok(v)
    };
    Ok(match name {
        "nms" => Sampler::Nms { threshold: positive(2.5)? },
        "nes" => Sampler::Nes { threshold: positive(10.0)? },
        "fps" => {
            let k = number(24.0)?;
            if !(k >= 1.0 && k.fract() == 0.0 && k <= 1e6) {
                bail!("--sampling {spec}: TOP_K must be a whole number of samples, at least 1");
            }
            Sampler::Fps { top_k: k as usize }
        }
        other => bail!("--sampling {other:?}: use nms[:THRESHOLD_M], fps[:TOP_K] or nes[:THRESHOLD_M]"),
    })
}

/// The sampling methods of `specs`, each at most once.
fn parse_samplers(specs: &[String]) -> anyhow::Result<Vec<Sampler>> {
    let mut samplers: Vec<Sampler> = Vec::with_capacity(specs.len());
    for spec in specs {
        let sampler = parse_sampler(spec)?;
        if samplers.iter().any(|s| s.label() == sampler.label()) {
            bail!("--sampling {spec}: {} is given twice", sampler.label());
        }
        samplers.push(sampler);
    }
    Ok(samplers)
}

/// `--kernel` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Kernel {
    Advantages,
    Standardized,
    Flat,
}

/// The window weights a `--kernel` value names.
pub fn parse_kernel(kernel: Kernel) -> KernelWeights {
    match kernel {
        Kernel::Advantages => KernelWeights::Advantages,
        Kernel::Standardized => KernelWeights::Standardized,
        Kernel::Flat => KernelWeights::Flat,
    }
}

/// Lane-snapping parameters with the tolerance `max_deviation` (m), checked.
pub fn lane_snap_params(max_deviation: Option<f64>) -> anyhow::Result<Option<nashformer_baselines::SnapParams>> {
    max_deviation
        .map(|m| {
            let params = nashformer_baselines::SnapParams { max_deviation: m, ..Default::default() };
            params.check().map_err(|e| anyhow!("--lane-snap {m}: {e}"))?;
            Ok(params)
        })
        .transpose()
}

pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let job = EvalJob {
        samplers: parse_samplers(&args.sampling)?,
        batch_size: args.batch_size,
        device: nashformer_train::parse_device(&args.device)?,
        utility: args.utility,
        bandwidth: args.bandwidth,
        kernel: args.kernel.map(parse_kernel),
        min_mass: args.min_mass,
        score_every: args.score_every,
        templates: TemplateSource::from_inputs(&args.baseline_fit),
        out: args.out,
        skip_corrupt: args.skip_corrupt,
        lane_snap: lane_snap_params(args.lane_snap)?,
        ..EvalJob::new(args.checkpoint, args.data)
    };
    let run = evaluate_run(&job)?;
    print!("{}", table(&run.report));
    print!("{}", baselines::table(&run.baselines));
    eprintln!("report: {}", run.out.display());
    Ok(ExitCode::SUCCESS)
}
