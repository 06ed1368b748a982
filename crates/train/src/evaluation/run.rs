//! A trained run evaluated end to end (what `nashformer eval` runs): the model's report
//! per sampling method, the baselines on the same scenes, and `eval.json`.

use std::path::PathBuf;

use anyhow::bail;
use candle_core::Device;
use nashformer_baselines::Templates;
use nashformer_sampling::Sampler;

use super::baselines::{resolve_templates, BaselineScore, BaselineTotals, TemplateSource};
use super::{evaluate_batches, BenchmarkLabels, EvalReport, EvalSettings};
use crate::config::{GameConfig, DEFAULT_BANDWIDTH};
use crate::data::{corrupt_note, tfrecord_files, SceneStream};
use crate::game::GameModule;
use crate::progress::Progress;

/// What to evaluate and where to write it.
#[derive(Debug, Clone)]
pub struct EvalJob {
    /// A run directory written by training (its newest checkpoint and config are used).
    pub checkpoint: PathBuf,
    /// Scenario files or directories to evaluate on.
    pub data: Vec<PathBuf>,
    /// The sampling methods.
    pub samplers: Vec<Sampler>,
    /// Scenes per forward pass.
    pub batch_size: usize,
    /// Where the tensors live.
    pub device: Device,
    /// A utility model for equilibrium labels (NES, N_modes, H_Util) and the coverage KL;
    /// by default the one the run was trained with, if any.
    pub utility: Option<PathBuf>,
    /// Mean Shift bandwidth (m) for the equilibrium labels.
    pub bandwidth: f32,
    /// Mean Shift's window weights; by default the run's (eq. 12's for runs without one).
    pub kernel: Option<nashformer_game::KernelWeights>,
    /// The least probability mass an equilibrium must hold; by default the run's (0, every
    /// mode, for runs without one).
    pub min_mass: Option<f32>,
    /// Score the equilibria's candidates from every this many steps (1, every step, by
    /// default: evaluation sums eq. 11 exactly, whatever the run trained with).
    pub score_every: Option<usize>,
    /// Where the lane-templates baseline's templates come from.
    pub templates: TemplateSource,
    /// Where to write the JSON report (by default `checkpoint/eval.json`).
    pub out: Option<PathBuf>,
    /// Step over corrupt records, counting them.
    pub skip_corrupt: bool,
    /// Redraw the samples along their nearest lane routes before selection and scoring.
    pub lane_snap: Option<nashformer_baselines::SnapParams>,
}

impl EvalJob {
    /// NMS (2.5 m) on `data`, batches of 16 on the CPU, the run's utility model if any, the
    /// default bandwidth, the unfitted lane templates, `eval.json` in the run directory.
    pub fn new(checkpoint: PathBuf, data: Vec<PathBuf>) -> Self {
        Self {
            checkpoint,
            data,
            samplers: vec![Sampler::Nms { threshold: 2.5 }],
            batch_size: 16,
            device: Device::Cpu,
            utility: None,
            bandwidth: DEFAULT_BANDWIDTH,
            kernel: None,
            min_mass: None,
            score_every: None,
            templates: TemplateSource::Default,
            out: None,
            skip_corrupt: false,
            lane_snap: None,
        }
    }
}

/// What an evaluation found, as written to `eval.json`.
pub struct EvalRun {
    /// The checkpoint's step.
    pub step: usize,
    /// The model's report.
    pub report: EvalReport,
    /// The baselines on the same scenes.
    pub baselines: Vec<BaselineScore>,
    /// Where `eval.json` was written.
    pub out: PathBuf,
}

/// Evaluates the newest checkpoint of `job.checkpoint` on `job.data`, scores the
/// baselines on the same scenes, and writes `eval.json` atomically.
pub fn evaluate_run(job: &EvalJob) -> anyhow::Result<EvalRun> {
    if job.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let (model, cfg, step) = crate::load_trained(&job.checkpoint, &job.device)?;
    let options = nashformer_scene::ReadOptions { skip_corrupt: job.skip_corrupt, ..Default::default() };
    let files = tfrecord_files(&job.data)?;
    let game = game_module(job, cfg.game.as_ref())?;
    let labels = BenchmarkLabels::find(&job.data)?;
    // Before the model's evaluation, so that a bad template source fails at once.
    let templates = resolve_templates(&job.templates)?;
    let recall = if labels.is_empty() {
        String::new()
    } else {
        format!(" ({} scenes with benchmark labels: outcome recall)", labels.len())
    };
    eprintln!("evaluating step {step} of {} on {} file(s){recall}", job.checkpoint.display(), files.len());
    let settings = EvalSettings {
        samplers: job.samplers.clone(),
        batch_size: job.batch_size,
        game: game.as_ref(),
        labels: (!labels.is_empty()).then_some(&labels),
        keep: Vec::new(),
        device: job.device.clone(),
        lane_snap: job.lane_snap.clone(),
    };
    // Streamed: memory holds one batch of scenes, whatever the data's size.
    let mut stream = SceneStream::new(&files, &cfg.model.tokenizer, options);
    let mut baselines = BaselineTotals::new(&templates)?;
    let mut progress = Progress::stderr();
    let mut done = 0;
    let (report, _, n_scenes) = {
        let mut batches = std::iter::from_fn(|| stream.next_batch(job.batch_size));
        evaluate_batches(&model, &mut batches, &settings, &mut |data| {
            baselines.add(&data.scenarios)?;
            done += data.len();
            progress.update(&format!("  {done} scenes"));
            Ok(())
        })?
    };
    progress.finish();
    if n_scenes == 0 {
        bail!("no scenario with a target pair in {} file(s)", files.len());
    }
    let no_pair = match stream.skipped_no_pair() {
        0 => String::new(),
        n => format!(", {n} without an interactive target pair skipped"),
    };
    eprintln!("scored on {n_scenes} scenes{no_pair}{}", corrupt_note(stream.skipped_corrupt()));
    let baseline_scores = checked_baselines(baselines.scores(), n_scenes)?;
    let out = job.out.clone().unwrap_or_else(|| job.checkpoint.join("eval.json"));
    let json = report_json(step, &report, &baseline_scores, template_origin(&job.templates, &templates))?;
    let text = serde_json::to_string_pretty(&json)?;
    nashformer_scene::write_atomically(&out, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    Ok(EvalRun { step, report, baselines: baseline_scores, out })
}

/// The utility model with Mean Shift for the equilibrium labels and the KL, at the run's
/// target-histogram settings (so that the KL is the one it trained on).
fn game_module(job: &EvalJob, trained: Option<&GameConfig>) -> anyhow::Result<Option<GameModule>> {
    let needs_labels = job.samplers.iter().any(|s| matches!(s, Sampler::Nes { .. }));
    let options = GameOptions { kernel: job.kernel, min_mass: job.min_mass, score_every: job.score_every };
    load_game(job.utility.clone(), job.bandwidth, options, needs_labels, trained)
}

/// The equilibria's settings an evaluation may override.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct GameOptions {
    /// Mean Shift's window weights (by default the run's).
    pub kernel: Option<nashformer_game::KernelWeights>,
    /// The least probability mass an equilibrium must hold (by default the run's).
    pub min_mass: Option<f32>,
    /// Steps between scored steps (by default 1: every step).
    pub score_every: Option<usize>,
}

/// The utility model `utility` (by default the run's, `trained`) with Mean Shift at
/// `bandwidth` and `options`; an error when there is none and `needs_labels` (NES).
pub(crate) fn load_game(
    utility: Option<PathBuf>,
    bandwidth: f32,
    GameOptions { kernel, min_mass, score_every }: GameOptions,
    needs_labels: bool,
    trained: Option<&GameConfig>,
) -> anyhow::Result<Option<GameModule>> {
    match utility.or_else(|| trained.map(|g| g.utility.clone())) {
        Some(utility) => {
            let trained = trained.cloned().unwrap_or_else(|| GameConfig::new(&utility));
            let kernel = kernel.unwrap_or(trained.kernel);
            let min_mass = min_mass.unwrap_or(trained.min_mass);
            let score_every = score_every.unwrap_or(1);
            let game = GameConfig { utility, gamma: 0.0, bandwidth, kernel, min_mass, score_every, ..trained };
            game.check()?;
            Ok(Some(GameModule::load(&game)?))
        }
        None if needs_labels => {
            bail!("--sampling nes needs equilibrium labels: give --utility DIR (a `train-utility` output)")
        }
        None => Ok(None),
    }
}

/// eval.json: the model's report (each sampling method under `results`, by name), then
/// the baselines'.
fn report_json(
    step: usize,
    report: &EvalReport,
    baselines: &[BaselineScore],
    templates: serde_json::Value,
) -> anyhow::Result<serde_json::Value> {
    let results: serde_json::Map<String, serde_json::Value> = report
        .samplers
        .iter()
        .map(|s| Ok((s.sampler.clone(), serde_json::to_value(s)?)))
        .collect::<anyhow::Result<_>>()?;
    let mut json = serde_json::to_value(report)?;
    let fields = json.as_object_mut().expect("a report serializes as an object");
    fields.remove("samplers");
    fields.insert("results".into(), results.into());
    fields.insert("checkpoint_step".into(), step.into());
    fields.insert("baselines".into(), serde_json::to_value(baselines)?);
    fields.insert("baseline_templates".into(), templates);
    Ok(json)
}

/// The baselines' scores, checked to cover exactly the `n_scenes` scenes the model was
/// scored on (scenes without a target pair are out of both).
fn checked_baselines(scores: Vec<BaselineScore>, n_scenes: usize) -> anyhow::Result<Vec<BaselineScore>> {
    if let Some(s) = scores.iter().find(|s| s.n_scenes != n_scenes) {
        bail!("baseline {} scored {} scenes, the model {n_scenes}: they must be the same scenes", s.kind, s.n_scenes);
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
