//! `nashformer eval --checkpoint RUN_DIR --data FILES [--sampling nms ...]
//! [--baseline-fit FILES | --baseline-fit TEMPLATES.json]`: the model's table, then the
//! baselines' on the same scenes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail};
use candle_core::Device;
use nashformer_baselines::Templates;
use nashformer_sampling::Sampler;

use super::baseline::{resolve_templates, TemplateSource};
use nashformer_train::config::GameConfig;
use nashformer_train::data::{tfrecord_files, Dataset};
use nashformer_train::evaluation::baselines::{self, BaselineScore};
use nashformer_train::evaluation::{self, BenchmarkLabels, EvalSettings};
use nashformer_train::game::GameModule;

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
    #[arg(long, default_value_t = 10.0)]
    bandwidth: f32,
    /// The lane-templates baseline's templates: scenario files or directories to fit them
    /// on (their logged futures, no labels), or one templates JSON from `baseline
    /// --save-templates`. Without it, the unfitted default templates.
    #[arg(long, num_args = 1..)]
    baseline_fit: Vec<PathBuf>,
}

/// A sampling method from `nms[:THRESHOLD_M]`, `fps[:TOP_K]` or `nes[:THRESHOLD_M]`.
pub fn parse_sampler(spec: &str) -> anyhow::Result<Sampler> {
    let (name, value) = spec.split_once(':').map_or((spec, None), |(n, v)| (n, Some(v)));
    let number = |default: f32| -> anyhow::Result<f32> {
        value.map_or(Ok(default), |v| v.parse::<f32>().map_err(|_| anyhow!("--sampling {spec}: {v:?} is not a number")))
    };
    Ok(match name {
        "nms" => Sampler::Nms { threshold: number(2.5)? },
        "fps" => Sampler::Fps { top_k: number(24.0)? as usize },
        "nes" => Sampler::Nes { threshold: number(10.0)? },
        other => bail!("--sampling {other:?}: use nms[:THRESHOLD_M] or fps[:TOP_K]"),
    })
}

pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let samplers = args.sampling.iter().map(|s| parse_sampler(s)).collect::<anyhow::Result<Vec<_>>>()?;
    if args.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let device: Device = nashformer_train::parse_device(&args.device)?;
    let (model, cfg, step) = nashformer_train::load_trained(&args.checkpoint, &device)?;
    let data = Dataset::load(&tfrecord_files(&args.data)?, &cfg.model)?;
    let needs_labels = samplers.iter().any(|s| matches!(s, Sampler::Nes { .. }));
    let utility_dir = args.utility.clone().or_else(|| cfg.game.as_ref().map(|g| g.utility.clone()));
    let game = match utility_dir {
        Some(utility) => {
            // The run's target-histogram temperature, so that the KL is the one it trained on.
            let (rho, scale) = cfg.game.as_ref().map_or((1.0, Default::default()), |g| (g.rho, g.scale));
            let game = GameConfig { utility, gamma: 0.0, bandwidth: args.bandwidth, rho, scale };
            Some(GameModule::load(&game)?)
        }
        None if needs_labels => {
            bail!("--sampling nes needs equilibrium labels: give --utility DIR (a `train-utility` output)")
        }
        None => None,
    };
    let labels = BenchmarkLabels::find(&args.data)?;
    // Before the model's evaluation, so that a bad --baseline-fit fails at once.
    let template_source = TemplateSource::from_inputs(&args.baseline_fit);
    let templates = resolve_templates(&template_source)?;
    eprintln!(
        "evaluating step {} of {} on {} scenes{}",
        step,
        args.checkpoint.display(),
        data.len(),
        if !labels.is_empty() {
            format!(" ({} with benchmark labels: outcome recall)", labels.len())
        } else {
            String::new()
        }
    );
    let settings = EvalSettings {
        samplers,
        batch_size: args.batch_size,
        game: game.as_ref(),
        labels: (!labels.is_empty()).then_some(&labels),
        keep: Vec::new(),
        device,
    };
    let mut progress = nashformer_train::progress::Progress::stderr();
    let (report, _) = evaluation::evaluate(&model, &data, &settings, &mut |done, total| {
        progress.update(&format!("  {done}/{total} scenes"))
    })?;
    progress.finish();
    print!("{}", evaluation::table(&report));
    let baseline_scores = score_baselines(&data, &templates)?;
    print!("{}", baselines::table(&baseline_scores));
    let out = args.out.unwrap_or_else(|| args.checkpoint.join("eval.json"));
    let text = serde_json::to_string_pretty(&report_json(
        step,
        &report,
        &baseline_scores,
        template_origin(&template_source, &templates),
    )?)?;
    nashformer_scene::write_atomically(&out, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    eprintln!("report: {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// eval.json: the model's report per sampling method, then the baselines'.
fn report_json(
    step: usize,
    report: &evaluation::EvalReport,
    baselines: &[BaselineScore],
    templates: serde_json::Value,
) -> anyhow::Result<serde_json::Value> {
    let results: serde_json::Map<String, serde_json::Value> = report
        .samplers
        .iter()
        .map(|s| Ok((s.sampler.clone(), serde_json::to_value(s)?)))
        .collect::<anyhow::Result<_>>()?;
    Ok(serde_json::json!({
        "checkpoint_step": step,
        "n_scenes": report.n_scenes,
        "coverage_kl": report.coverage_kl,
        "equilibria": report.equilibria,
        "results": results,
        "baselines": baselines,
        "baseline_templates": templates,
    }))
}

/// The baselines scored on exactly the scenes the model was (the dataset's: scenes
/// without a target pair are out of both).
fn score_baselines(data: &Dataset, templates: &Templates) -> anyhow::Result<Vec<BaselineScore>> {
    let scores = baselines::score_all(&data.scenarios, templates)?;
    if let Some(s) = scores.iter().find(|s| s.n_scenes != data.len()) {
        bail!(
            "baseline {} scored {} scenes, the model {}: they must be the same scenes",
            s.kind,
            s.n_scenes,
            data.len()
        );
    }
    Ok(scores)
}

/// Where the lane templates came from, for eval.json.
fn template_origin(source: &TemplateSource, templates: &Templates) -> serde_json::Value {
    let source = match source {
        TemplateSource::Default => serde_json::json!("default"),
        TemplateSource::File(path) => serde_json::json!({ "file": path }),
        TemplateSource::Fit(inputs) => serde_json::json!({ "fit": inputs }),
    };
    serde_json::json!({ "source": source, "n_fit_scenes": templates.n_fit_scenes })
}
