//! Evaluating a trained predictor on held-out scenes, per sampling method: the WOMD joint
//! metrics of the chosen samples, their coverage (N_modes, H_Util, H_Yield, H_Follow,
//! H_TTC, paper eq. 18), ground-truth outcome recall where the benchmark's labels are
//! known, the coverage KL of the model's K samples, and how coverage and minADE grow with
//! the number of chosen samples (the paper's Fig. 5).

pub mod baselines;
pub mod ceiling;
pub mod labels;
pub mod predictions;
pub mod run;
mod summary;

use anyhow::Context;
use candle_core::Device;
use nashformer_baselines::SnapParams;
use nashformer_game::MeanShiftResult;
use nashformer_metrics::coverage::{coverage, distinct_labels, InteractionConfig};
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig, ScenarioPredictions};
use nashformer_model::NashFormer;
use nashformer_sampling::{JointSamples, Sampler};
use nashformer_scene::Scenario;
use nashformer_sim::SceneLabels;
use rayon::prelude::*;

use crate::data::Dataset;
use crate::game::{GameMeans, GameModule};
use predictions::{world_paths, JointPath, N_PREDICTIONS};

pub use labels::BenchmarkLabels;
pub use summary::{table, CurvePoint, EquilibriumMeans, EvalReport, SamplerReport};

use summary::{EquilibriumTotals, SamplerTotals};

/// Seconds between the full-resolution future steps.
const DT: f32 = 0.1;

/// What to evaluate and how.
pub struct EvalSettings<'a> {
    /// The sampling methods, each choosing [`N_PREDICTIONS`] of the K joint samples.
    pub samplers: Vec<Sampler>,
    /// Scenes per forward pass.
    pub batch_size: usize,
    /// The frozen utility model with Mean Shift: equilibrium labels (NES, N_modes, H_Util)
    /// and the coverage KL. Without it those are not reported.
    pub game: Option<&'a GameModule>,
    /// The benchmark's labels, for outcome recall (scenes without labels are not counted).
    pub labels: Option<&'a BenchmarkLabels>,
    /// Dataset indices of scenes whose selections are returned in full (for pictures).
    pub keep: Vec<usize>,
    /// Where the tensors live.
    pub device: Device,
    /// Redraw every sample's paths along their nearest lane routes before anything reads
    /// them (`eval --lane-snap`; a map prior, see [`nashformer_baselines::LaneSnapper`]).
    pub lane_snap: Option<SnapParams>,
}

/// One kept scene: every joint sample of the final layer, its label and each sampler's choice.
#[derive(Debug, Clone)]
pub struct SceneDetail {
    /// Index in the dataset.
    pub index: usize,
    /// The K samples in the world frame at every future step: `[K][2][F]`.
    pub samples: Vec<JointPath>,
    /// Each sample's equilibrium label, `[K]` (all 0 without a utility model).
    pub labels: Vec<usize>,
    /// Each sample's probability (softmax of its logit), `[K]`.
    pub probabilities: Vec<f32>,
    /// Number of equilibria Mean Shift found.
    pub n_equilibria: usize,
    /// Each sampler's chosen sample indices, in `samplers` order.
    pub chosen: Vec<Vec<usize>>,
}

/// Evaluates `model` on every scene of `data`.
pub fn evaluate(
    model: &NashFormer,
    data: &Dataset,
    settings: &EvalSettings,
    progress: &mut dyn FnMut(usize, usize),
) -> anyhow::Result<(EvalReport, Vec<SceneDetail>)> {
    if settings.batch_size == 0 {
        anyhow::bail!("the evaluation batch size must be at least 1");
    }
    let mut scorer = Scorer::new(settings)?;
    let mut means = GameMeans::default();
    for start in (0..data.len()).step_by(settings.batch_size) {
        let indices: Vec<usize> = (start..(start + settings.batch_size).min(data.len())).collect();
        add_scenes(model, data, &indices, &indices, settings, &mut scorer, &mut means)?;
        progress(indices.last().map_or(0, |i| i + 1), data.len());
    }
    Ok(scorer.finish(data.len(), &means))
}

/// [`evaluate`] on scenes that arrive in batches (a stream: memory holds one batch);
/// `each` sees every batch after it is scored (e.g. to score the baselines on the same
/// scenes). Scene indices (`settings.keep`, the details) count from the first scene of the
/// first batch. Returns the report, the kept scenes and the number of scenes.
pub fn evaluate_batches(
    model: &NashFormer,
    batches: &mut dyn Iterator<Item = anyhow::Result<Dataset>>,
    settings: &EvalSettings,
    each: &mut dyn FnMut(&Dataset) -> anyhow::Result<()>,
) -> anyhow::Result<(EvalReport, Vec<SceneDetail>, usize)> {
    let mut scorer = Scorer::new(settings)?;
    let mut means = GameMeans::default();
    let mut n = 0;
    for data in batches {
        let data = data?;
        let local: Vec<usize> = (0..data.len()).collect();
        let global: Vec<usize> = (n..n + data.len()).collect();
        add_scenes(model, &data, &local, &global, settings, &mut scorer, &mut means)?;
        each(&data)?;
        n += data.len();
    }
    let (report, details) = scorer.finish(n, &means);
    Ok((report, details, n))
}

/// Predicts and scores the scenes `local` of `data` (dataset indices `global`).
fn add_scenes(
    model: &NashFormer,
    data: &Dataset,
    local: &[usize],
    global: &[usize],
    settings: &EvalSettings,
    scorer: &mut Scorer,
    means: &mut GameMeans,
) -> anyhow::Result<()> {
    let (input, _, batch) = data.batch(local, model.config(), &settings.device)?;
    let out = model.forward_parallel(&input)?;
    let scenes = data.scenes(local);
    if let Some(game) = settings.game {
        means.add(game, &out, &batch, &scenes)?;
    }
    let pred = out.prediction();
    scorer.add_batch(&batch, &pred.trajectories, &pred.logits, &scenes, global)
}

/// What [`evaluate`] accumulates: every sampler's scores of the predictions it is given,
/// batch by batch. It reads a model's output tensors only, so that any predictions in that
/// form (a trained model's, or constructed ones in tests) go through the same frames,
/// 2 Hz sampling, selection and metrics.
pub struct Scorer<'a> {
    settings: &'a EvalSettings<'a>,
    totals: Vec<SamplerTotals>,
    equilibria: EquilibriumTotals,
    samples: EquilibriumTotals,
    details: Vec<SceneDetail>,
    /// Target paths snapped to a lane route, and target paths seen.
    snapped: (usize, usize),
}

impl<'a> Scorer<'a> {
    /// An empty accumulator for `settings`' samplers.
    pub fn new(settings: &'a EvalSettings<'a>) -> anyhow::Result<Self> {
        let has_lne = settings.game.is_some();
        let totals = settings
            .samplers
            .iter()
            .map(|_| SamplerTotals::new(MotionMetricsConfig::default(), N_PREDICTIONS, has_lne))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            settings,
            totals,
            equilibria: EquilibriumTotals::default(),
            samples: EquilibriumTotals::default(),
            details: Vec::new(),
            snapped: (0, 0),
        })
    }

    /// Scores one batch: `trajectories` `[B, 2, K, F, C]` (each view's own agent in its frame,
    /// x and y first) and `logits` `[B, K]` of the scenes `scenes` (dataset `indices`).
    pub fn add_batch(
        &mut self,
        batch: &nashformer_scene::Batch,
        trajectories: &candle_core::Tensor,
        logits: &candle_core::Tensor,
        scenes: &[(&Scenario, [usize; 2])],
        indices: &[usize],
    ) -> anyhow::Result<()> {
        let settings = self.settings;
        let mut full = world_paths(batch, trajectories)?;
        if let Some(params) = &settings.lane_snap {
            let counts: Vec<usize> = full
                .par_iter_mut()
                .zip(scenes)
                .map(|(paths, (scenario, pair))| predictions::snap_to_lanes(scenario, *pair, paths, params))
                .collect::<anyhow::Result<_>>()?;
            self.snapped.0 += counts.iter().sum::<usize>();
            self.snapped.1 += full.iter().map(|paths| 2 * paths.len()).sum::<usize>();
        }
        let probabilities = predictions::probabilities(logits)?;
        let coarse: Vec<_> = full.iter().map(|paths| predictions::prediction_steps(paths)).zip(probabilities).collect();
        // The equilibria of each scene's K samples, scenes in parallel.
        let fits: Vec<Option<MeanShiftResult>> = full
            .par_iter()
            .zip(scenes)
            .zip(&coarse)
            .map(|((paths, (scenario, pair)), (_, probs))| {
                settings.game.map(|g| g.equilibria(scenario, *pair, paths, probs)).transpose()
            })
            .collect::<anyhow::Result<_>>()?;
        for (j, (((modes, probs), paths), fit)) in coarse.into_iter().zip(full).zip(fits).enumerate() {
            let (scenario, pair) = scenes[j];
            let lne = fit.as_ref().map(|f| f.labels.as_slice());
            let scene_labels = settings.labels.and_then(|l| l.get(&scenario.id));
            if let Some(m) = scene_labels.and_then(|l| labels::scene_samples(l, scenario, &paths, DT)) {
                self.samples.add(&m);
            }
            if let (Some(fit), Some(l)) = (&fit, scene_labels) {
                if let Some(m) = labels::scene_equilibria(l, scenario, &fit.modes, paths[0][0].len(), DT) {
                    self.equilibria.add(&m);
                }
            }
            let chosen = score_scene(settings, scenario, pair, (&modes, &probs), &paths, lne, &mut self.totals)?;
            let index = indices[j];
            if settings.keep.contains(&index) {
                self.details.push(SceneDetail {
                    index,
                    labels: fit.as_ref().map_or_else(|| vec![0; paths.len()], |f| f.labels.clone()),
                    n_equilibria: fit.as_ref().map_or(1, |f| f.modes.len()),
                    probabilities: probs.clone(),
                    samples: paths,
                    chosen,
                });
            }
        }
        Ok(())
    }

    /// The report over `n_scenes` scenes, with the model's KL and equilibrium counts from
    /// `means`, and the kept scenes.
    pub fn finish(self, n_scenes: usize, means: &GameMeans) -> (EvalReport, Vec<SceneDetail>) {
        let report = EvalReport {
            n_scenes,
            coverage_kl: means.kl(),
            equilibria: means.equilibria(),
            equilibrium_outcomes: self.equilibria.means(),
            sample_outcomes: self.samples.means(),
            lane_snapped: (self.snapped.1 > 0).then(|| self.snapped.0 as f64 / self.snapped.1 as f64),
            samplers: self.settings.samplers.iter().zip(&self.totals).map(|(s, t)| t.report(s)).collect(),
        };
        (report, self.details)
    }
}

/// Scores every sampler's choices of one scene's samples (`modes` at the 2 Hz steps with
/// their probabilities, `paths` at every step, `lne` their equilibrium labels) into
/// `totals`; returns each sampler's full choice.
fn score_scene(
    settings: &EvalSettings,
    scenario: &Scenario,
    pair: [usize; 2],
    (modes, probs): (&[JointPath], &[f32]),
    paths: &[JointPath],
    lne: Option<&[usize]>,
    totals: &mut [SamplerTotals],
) -> anyhow::Result<Vec<Vec<usize>>> {
    let flat = crate::game::flatten(modes);
    let scene = Scene {
        scenario,
        pair,
        modes,
        samples: JointSamples::new(&flat, probs, 2, modes[0][0].len())?,
        paths,
        lne,
        labels: settings.labels.and_then(|l| l.get(&scenario.id)),
    };
    // The ground truth once per scene; each selection only replaces the prediction.
    let mut truth = ScenarioPredictions {
        scenario_id: scenario.id.clone(),
        objects: predictions::ground_truth(scenario),
        predictions: Vec::new(),
    };
    settings
        .samplers
        .iter()
        .zip(totals)
        .map(|(sampler, total)| score_sampler(sampler, &scene, &mut truth, total))
        .collect()
}

/// One scene as the samplers and the metrics read it.
struct Scene<'a> {
    scenario: &'a Scenario,
    pair: [usize; 2],
    /// The K samples at the 2 Hz prediction steps (what the samplers and WOMD metrics read).
    modes: &'a [JointPath],
    samples: JointSamples<'a>,
    /// The K samples at every future step (what the coverage labelers and recall read).
    paths: &'a [JointPath],
    /// Each sample's equilibrium label, with a utility model.
    lne: Option<&'a [usize]>,
    /// The benchmark's labels of the scene, if known.
    labels: Option<&'a SceneLabels>,
}

/// Scores one sampler's choices of 1..=N_PREDICTIONS samples of a scene into `total`
/// (`truth` holds the scene's ground truth); returns the indices of the full choice.
fn score_sampler(
    sampler: &Sampler,
    scene: &Scene,
    truth: &mut ScenarioPredictions,
    total: &mut SamplerTotals,
) -> anyhow::Result<Vec<usize>> {
    let context = || predictions::score_context(scene.scenario);
    let mut add = |acc: &mut MetricsAccumulator, indices: &[usize], weights: &[f32]| -> anyhow::Result<()> {
        let picked: Vec<JointPath> = indices.iter().map(|&k| scene.modes[k].clone()).collect();
        truth.predictions = vec![predictions::joint_prediction(scene.scenario, scene.pair, &picked, weights)];
        acc.add(truth).with_context(context)
    };
    for n in 1..N_PREDICTIONS {
        let chosen = sampler.select(&scene.samples, scene.lne, n)?;
        add(&mut total.curve[n - 1], &chosen.indices, &chosen.weights)?;
        if let Some(lne) = scene.lne {
            total.curve_modes[n - 1] +=
                distinct_labels(&chosen.indices.iter().map(|&k| lne[k]).collect::<Vec<_>>()) as f64;
        }
    }
    let chosen = sampler.select(&scene.samples, scene.lne, N_PREDICTIONS)?;
    add(&mut total.curve[N_PREDICTIONS - 1], &chosen.indices, &chosen.weights)?;
    add(&mut total.womd, &chosen.indices, &chosen.weights)?;
    let lne: Vec<usize> = match scene.lne {
        Some(l) => chosen.indices.iter().map(|&k| l[k]).collect(),
        None => vec![0; chosen.indices.len()],
    };
    if scene.lne.is_some() {
        total.curve_modes[N_PREDICTIONS - 1] += distinct_labels(&lne) as f64;
    }
    let fine: Vec<&JointPath> = chosen.indices.iter().map(|&k| &scene.paths[k]).collect();
    let values: Vec<f32> = fine.iter().flat_map(|p| p.iter().flat_map(|a| a.iter().flatten().copied())).collect();
    let n_steps = scene.paths[0][0].len();
    total.add_coverage(&coverage(&values, &chosen.weights, &lne, n_steps, DT, &InteractionConfig::default())?);
    if let Some(r) = scene.labels.and_then(|l| labels::scene_recall(l, scene.scenario, &fine, DT)) {
        total.add_recall(&r);
    }
    Ok(chosen.indices)
}
