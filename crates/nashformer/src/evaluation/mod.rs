//! Evaluating a trained predictor on held-out scenes, per sampling method: the WOMD joint
//! metrics of the chosen samples, their coverage (N_modes, H_Util, H_Yield, H_Follow,
//! H_TTC, paper eq. 18), ground-truth outcome recall where the benchmark's labels are
//! known, the coverage KL of the model's K samples, and how coverage and minADE grow with
//! the number of chosen samples (the paper's Fig. 5).

pub mod labels;
mod summary;

use candle_core::Device;
use nashformer_game::MeanShiftResult;
use nashformer_metrics::coverage::{coverage, InteractionConfig};
use nashformer_metrics::womd::MotionMetricsConfig;
use nashformer_model::NashFormer;
use nashformer_sampling::{JointSamples, Sampler};
use rayon::prelude::*;

use crate::train::coverage::{world_paths, Coverage};
use crate::train::data::Dataset;
use crate::train::evaluate::{self, JointPath, N_PREDICTIONS};

pub use labels::BenchmarkLabels;
pub use summary::{table, CurvePoint, EvalReport, SamplerReport};

use summary::SamplerTotals;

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
    pub game: Option<&'a Coverage>,
    /// The benchmark's labels, for outcome recall (scenes without labels are not counted).
    pub labels: Option<&'a BenchmarkLabels>,
    /// Dataset indices of scenes whose selections are returned in full (for pictures).
    pub keep: Vec<usize>,
    /// Where the tensors live.
    pub device: Device,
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
    let cfg = model.config();
    let metrics_cfg = MotionMetricsConfig::default;
    let mut totals: Vec<SamplerTotals> =
        settings.samplers.iter().map(|_| SamplerTotals::new(metrics_cfg(), N_PREDICTIONS)).collect::<Result<_, _>>()?;
    let (mut kl_sum, mut equilibria_sum, mut n_kl) = (0.0f64, 0.0f64, 0usize);
    let interaction = InteractionConfig::default();
    let mut details = Vec::new();
    for start in (0..data.len()).step_by(settings.batch_size) {
        let indices: Vec<usize> = (start..(start + settings.batch_size).min(data.len())).collect();
        let (input, _, batch) = data.batch(&indices, cfg, &settings.device)?;
        let out = model.forward(&input)?;
        let scenes: Vec<_> =
            indices.iter().map(|&i| (&data.scenarios[i], data.tokens[i].target_track_indices)).collect();
        if let Some(game) = settings.game {
            let (kl, equilibria) = game.loss_and_modes(&out, &batch, &scenes)?;
            kl_sum += f64::from(kl.to_scalar::<f32>()?) * indices.len() as f64;
            equilibria_sum += equilibria * indices.len() as f64;
            n_kl += indices.len();
        }
        let pred = out.prediction();
        let coarse = evaluate::world_modes(&batch, &pred.trajectories, &pred.logits)?;
        let full = world_paths(&batch, &pred.trajectories)?;
        // The equilibria of each scene's K samples, scenes in parallel.
        let fits: Vec<Option<MeanShiftResult>> = full
            .par_iter()
            .zip(&scenes)
            .map(|(paths, (scenario, pair))| settings.game.map(|g| g.equilibria(scenario, *pair, paths)).transpose())
            .collect::<anyhow::Result<_>>()?;
        for (j, (((modes, probs), paths), fit)) in coarse.into_iter().zip(full).zip(fits).enumerate() {
            let (scenario, pair) = scenes[j];
            let n_coarse = modes[0][0].len();
            let flat: Vec<f32> =
                modes.iter().flat_map(|m| m.iter().flat_map(|a| a.iter().flatten().copied())).collect();
            let samples = JointSamples::new(&flat, &probs, 2, n_coarse)?;
            let lne = fit.as_ref().map(|f| f.labels.as_slice());
            let scene_labels = settings.labels.and_then(|l| l.get(&scenario.id));
            let mut chosen_all = Vec::new();
            for (sampler, total) in settings.samplers.iter().zip(&mut totals) {
                for n in 1..=N_PREDICTIONS {
                    let chosen = sampler.select(&samples, lne, n)?;
                    let picked: Vec<JointPath> = chosen.indices.iter().map(|&k| modes[k].clone()).collect();
                    evaluate::add_scene(&mut total.curve[n - 1], scenario, pair, &picked, &chosen.weights)?;
                    if let Some(lne) = lne {
                        let distinct = nashformer_metrics::coverage::distinct_labels(
                            &chosen.indices.iter().map(|&k| lne[k]).collect::<Vec<_>>(),
                        );
                        total.curve_modes[n - 1] += distinct as f64;
                    }
                    if n < N_PREDICTIONS {
                        continue;
                    }
                    evaluate::add_scene(&mut total.womd, scenario, pair, &picked, &chosen.weights)?;
                    let fine: Vec<&JointPath> = chosen.indices.iter().map(|&k| &paths[k]).collect();
                    let values: Vec<f32> =
                        fine.iter().flat_map(|p| p.iter().flat_map(|a| a.iter().flatten().copied())).collect();
                    let labels: Vec<usize> = match lne {
                        Some(l) => chosen.indices.iter().map(|&k| l[k]).collect(),
                        None => vec![0; chosen.indices.len()],
                    };
                    let c = coverage(&values, &chosen.weights, &labels, paths[0][0].len(), DT, &interaction)?;
                    total.add_coverage(&c, lne.is_some());
                    if let Some(l) = scene_labels {
                        if let Some(r) = labels::scene_recall(l, scenario, &fine, DT) {
                            total.add_recall(&r);
                        }
                    }
                    chosen_all.push(chosen.indices.clone());
                }
            }
            total_scenes(&mut totals);
            let index = indices[j];
            if settings.keep.contains(&index) {
                details.push(SceneDetail {
                    index,
                    labels: fit.as_ref().map_or_else(|| vec![0; paths.len()], |f| f.labels.clone()),
                    n_equilibria: fit.as_ref().map_or(1, |f| f.modes.len()),
                    samples: paths,
                    chosen: chosen_all,
                });
            }
        }
        progress(indices.last().map_or(0, |i| i + 1), data.len());
    }
    let report = EvalReport {
        n_scenes: data.len(),
        coverage_kl: (n_kl > 0).then(|| kl_sum / n_kl as f64),
        equilibria: (n_kl > 0).then(|| equilibria_sum / n_kl as f64),
        samplers: settings.samplers.iter().zip(&totals).map(|(s, t)| t.report(s)).collect(),
    };
    Ok((report, details))
}

fn total_scenes(totals: &mut [SamplerTotals]) {
    for t in totals {
        t.n_scenes += 1;
    }
}
