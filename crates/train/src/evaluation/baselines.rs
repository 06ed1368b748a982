//! Scoring the non-learned baselines (`nashformer-baselines`) with the WOMD joint
//! metrics, on the path `eval` scores models: the ground truth of every track
//! ([`predictions::ground_truth`]), the target pair's joint modes at the 2 Hz prediction
//! points ([`predictions::joint_prediction`]) and one [`MetricsAccumulator`] with the
//! challenge configuration.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use nashformer_baselines::{
    fit_templates, predict, BaselineKind, Error as BaselineError, LaneTemplateParams, Templates,
};
use nashformer_metrics::womd::{
    JsonScenario, MetricsAccumulator, MetricsReport, MotionMetricsConfig, ScenarioPredictions,
};
use nashformer_scene::Scenario;
use rayon::prelude::*;
use serde::Serialize;

use crate::data::tfrecord_files;
use crate::evaluation::predictions::{self, JointPath};

/// A baseline's predictions on a list of scenarios and their scores.
pub struct BaselineRun {
    /// Ground truth and the baseline's joint prediction of every scored scenario, in the
    /// order given.
    pub predictions: Vec<ScenarioPredictions>,
    /// The scores.
    pub score: BaselineScore,
}

/// The headline WOMD numbers of a baseline (the mean over the report's rows) and the
/// full report.
#[derive(Debug, Clone, Serialize)]
pub struct BaselineScore {
    /// Which baseline.
    pub kind: BaselineKind,
    /// Scenarios scored.
    pub n_scenes: usize,
    /// Scenarios without a target pair, not scored.
    pub n_skipped: usize,
    /// Mean minADE (m).
    pub min_ade: Option<f32>,
    /// Mean minFDE (m).
    pub min_fde: Option<f32>,
    /// Mean miss rate.
    pub miss_rate: Option<f32>,
    /// Mean mAP.
    pub map: Option<f32>,
    /// By object type and horizon.
    pub report: MetricsReport,
}

/// Predicts every scenario with `kind` (`templates` for `lane-templates`; the unfitted
/// default without) and scores the predictions. Scenarios without a target pair are
/// skipped and counted; one without the WOMD layout (91 steps, current step 10) is an error.
pub fn run_baseline(
    kind: BaselineKind,
    scenarios: &[Scenario],
    templates: Option<&Templates>,
) -> anyhow::Result<BaselineRun> {
    let (predictions, n_skipped) = predict_all(kind, scenarios, templates)?;
    let mut totals = KindTotals::new(kind)?;
    totals.add(&predictions, n_skipped)?;
    Ok(BaselineRun { predictions, score: totals.score() })
}

/// `kind`'s predictions of `scenarios` (in parallel) and how many had no target pair.
fn predict_all(
    kind: BaselineKind,
    scenarios: &[Scenario],
    templates: Option<&Templates>,
) -> anyhow::Result<(Vec<ScenarioPredictions>, usize)> {
    let scored: Vec<Option<ScenarioPredictions>> =
        scenarios.par_iter().map(|s| scenario_predictions(kind, s, templates)).collect::<anyhow::Result<_>>()?;
    let n_skipped = scored.iter().filter(|s| s.is_none()).count();
    Ok((scored.into_iter().flatten().collect(), n_skipped))
}

/// One baseline's running metrics.
struct KindTotals {
    kind: BaselineKind,
    acc: MetricsAccumulator,
    n_scenes: usize,
    n_skipped: usize,
}

impl KindTotals {
    fn new(kind: BaselineKind) -> anyhow::Result<Self> {
        Ok(Self { kind, acc: MetricsAccumulator::new(MotionMetricsConfig::default())?, n_scenes: 0, n_skipped: 0 })
    }

    fn add(&mut self, predictions: &[ScenarioPredictions], n_skipped: usize) -> anyhow::Result<()> {
        for p in predictions {
            self.acc.add(p).with_context(|| format!("scoring scenario {}", p.scenario_id))?;
        }
        self.n_scenes += predictions.len();
        self.n_skipped += n_skipped;
        Ok(())
    }

    fn score(&self) -> BaselineScore {
        let report = self.acc.report();
        BaselineScore {
            kind: self.kind,
            n_scenes: self.n_scenes,
            n_skipped: self.n_skipped,
            min_ade: report.mean.min_ade,
            min_fde: report.mean.min_fde,
            miss_rate: report.mean.miss_rate,
            map: report.mean.map,
            report,
        }
    }
}

/// Every baseline ([`BaselineKind::ALL`], in that order) scored on scenarios given in
/// batches (a stream), lane templates from `templates`.
pub struct BaselineTotals<'a> {
    templates: &'a Templates,
    kinds: Vec<KindTotals>,
}

impl<'a> BaselineTotals<'a> {
    /// No scenario scored yet.
    pub fn new(templates: &'a Templates) -> anyhow::Result<Self> {
        Ok(Self {
            templates,
            kinds: BaselineKind::ALL.into_iter().map(KindTotals::new).collect::<anyhow::Result<_>>()?,
        })
    }

    /// Predicts and scores `scenarios` with every baseline.
    pub fn add(&mut self, scenarios: &[Scenario]) -> anyhow::Result<()> {
        for totals in &mut self.kinds {
            let (predictions, n_skipped) = predict_all(totals.kind, scenarios, Some(self.templates))?;
            totals.add(&predictions, n_skipped)?;
        }
        Ok(())
    }

    /// Each baseline's score over everything added.
    pub fn scores(&self) -> Vec<BaselineScore> {
        self.kinds.iter().map(KindTotals::score).collect()
    }
}

/// Every baseline ([`BaselineKind::ALL`], in that order) scored on `scenarios`, lane
/// templates from `templates`: the rows every evaluation shows beside a model's.
pub fn score_all(scenarios: &[Scenario], templates: &Templates) -> anyhow::Result<Vec<BaselineScore>> {
    let mut totals = BaselineTotals::new(templates)?;
    totals.add(scenarios)?;
    Ok(totals.scores())
}

/// A plain-text table of baseline scores: the WOMD columns of [`crate::evaluation::table`]
/// and the scenes scored.
pub fn table(scores: &[BaselineScore]) -> String {
    let g = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut out =
        format!("{:<14} {:>7} {:>7} {:>6} {:>6} {:>7}\n", "baseline", "minADE", "minFDE", "MR", "mAP", "scenes");
    for s in scores {
        out += &format!(
            "{:<14} {:>7} {:>7} {:>6} {:>6} {:>7}\n",
            s.kind.name(),
            g(s.min_ade),
            g(s.min_fde),
            g(s.miss_rate),
            g(s.map),
            s.n_scenes
        );
    }
    out
}

/// One scenario's ground truth and the baseline's joint prediction, `None` when it has
/// no target pair.
pub fn scenario_predictions(
    kind: BaselineKind,
    scenario: &Scenario,
    templates: Option<&Templates>,
) -> anyhow::Result<Option<ScenarioPredictions>> {
    let cfg = MotionMetricsConfig::default();
    if scenario.n_steps() != cfg.n_track_states() || scenario.current_time_index != cfg.track_history_samples {
        bail!(
            "scenario {:?} has {} steps with current step {}; the WOMD metrics need {} steps with current step {}",
            scenario.id,
            scenario.n_steps(),
            scenario.current_time_index,
            cfg.n_track_states(),
            cfg.track_history_samples
        );
    }
    let modes = match predict(kind, scenario, templates) {
        Ok(modes) => modes,
        Err(BaselineError::NoTargetPair { .. }) => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("{kind} on scenario {:?}", scenario.id)),
    };
    let pair = nashformer_scene::target_pair(scenario)?;
    let to_f32 =
        |points: Vec<[f64; 2]>| -> Vec<[f32; 2]> { points.into_iter().map(|[x, y]| [x as f32, y as f32]).collect() };
    let paths: Vec<JointPath> = modes.iter().map(|m| m.at_prediction_steps().map(to_f32)).collect();
    let weights: Vec<f32> = modes.iter().map(|m| m.confidence as f32).collect();
    Ok(Some(predictions::scenario_predictions(scenario, pair, &paths, &weights)))
}

/// Every scenario of `inputs` (files, and directories by their `*.tfrecord` files), in order.
pub fn load_scenarios(inputs: &[PathBuf]) -> anyhow::Result<Vec<Scenario>> {
    let mut scenarios = Vec::new();
    for file in tfrecord_files(inputs)? {
        scenarios.extend(nashformer_scene::read_scenarios(&file)?);
    }
    Ok(scenarios)
}

/// Writes predictions as the JSON input of `nashformer metrics` (`{"scenarios": [...]}`),
/// atomically.
pub fn write_metrics_input(path: &Path, predictions: &[ScenarioPredictions]) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct MetricsFile {
        scenarios: Vec<JsonScenario>,
    }
    let file = MetricsFile { scenarios: predictions.iter().map(JsonScenario::from_typed).collect() };
    nashformer_scene::write_atomically(path, |f| {
        let mut writer = BufWriter::new(f);
        serde_json::to_writer(&mut writer, &file)?;
        writer.write_all(b"\n")?;
        writer.into_inner().map_err(|e| e.into_error())?.sync_all()
    })?;
    Ok(())
}

/// Where the lane templates come from.
#[derive(Debug, Clone)]
pub enum TemplateSource {
    /// [`Templates::default`], unfitted.
    Default,
    /// A templates JSON written by `--save-templates`.
    File(PathBuf),
    /// Fitted on these scenario files or directories.
    Fit(Vec<PathBuf>),
}

impl TemplateSource {
    /// What a `--fit`-style argument names: nothing (the default), one `.json` file
    /// (saved templates), or scenario files and directories to fit on.
    pub fn from_inputs(inputs: &[PathBuf]) -> Self {
        match inputs {
            [] => TemplateSource::Default,
            [file] if file.extension().is_some_and(|e| e == "json") => TemplateSource::File(file.clone()),
            inputs => TemplateSource::Fit(inputs.to_vec()),
        }
    }
}

/// The lane templates to predict with, said on stderr.
pub fn resolve_templates(source: &TemplateSource) -> anyhow::Result<Templates> {
    let templates = match source {
        TemplateSource::Default => {
            eprintln!("lane templates: the unfitted default");
            Templates::default()
        }
        TemplateSource::File(path) => {
            let templates = Templates::load(path)?;
            eprintln!("lane templates: {} (fitted on {} scenes)", path.display(), templates.n_fit_scenes);
            templates
        }
        TemplateSource::Fit(inputs) => {
            let templates = fit_templates(&load_scenarios(inputs)?, &LaneTemplateParams::default())?;
            eprintln!(
                "lane templates: fitted on {} scenes ({} skipped)",
                templates.n_fit_scenes, templates.n_skipped_scenes
            );
            templates
        }
    };
    Ok(templates)
}
