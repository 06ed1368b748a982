//! The built-in benchmark's ceiling: what a predictor that knew each scene's outcomes
//! would score. Given a scene's map and history its future is one of its feasible
//! outcomes, each a fixed joint trajectory (docs/benchmark.md); predicting the most
//! probable ones exactly, with their probabilities as confidences, is the best any 6
//! joint modes can do on average. It reads the generator's hidden state (each driver's
//! desired speed, the game's outcomes), so it bounds the learned predictors from above;
//! it is not a predictor.

use anyhow::Context;
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig};
use nashformer_scene::target_pair;
use nashformer_sim::{generate_scene, generate_scene_as, SimConfig};
use rayon::prelude::*;
use serde::Serialize;

use super::labels::scene_recall;
use super::predictions::{scenario_predictions, JointPath};

/// The ceiling's scores on a split.
#[derive(Debug, Clone, Serialize)]
pub struct CeilingScore {
    /// Scenes scored.
    pub n_scenes: usize,
    /// Joint modes per scene: its most probable outcomes.
    pub n_modes: usize,
    /// Mean minADE (m) of the official joint metrics.
    pub min_ade: Option<f32>,
    /// Mean minFDE (m).
    pub min_fde: Option<f32>,
    /// Mean miss rate.
    pub miss_rate: Option<f32>,
    /// Mean mAP.
    pub map: Option<f32>,
    /// Mean outcome recall of the modes (outcomes with probability >= 0.05).
    pub recall: Option<f64>,
    /// The same, probability-weighted.
    pub weighted_recall: Option<f64>,
}

/// One scene's most probable `n_modes` outcomes as joint modes: the metrics input and the
/// outcome recall of their full-rate futures.
fn scene(
    cfg: &SimConfig,
    seed: u64,
    index: u64,
    n_modes: usize,
) -> anyhow::Result<(nashformer_metrics::womd::ScenarioPredictions, Option<(f64, f64)>)> {
    let scene = generate_scene(cfg, seed, index)?;
    let ids = scene.labels.target_ids;
    let pair = target_pair(&scene.scenario)?;
    let mut outcomes: Vec<_> = scene.labels.outcomes.iter().collect();
    outcomes.sort_by(|a, b| b.probability.total_cmp(&a.probability));
    outcomes.truncate(n_modes);
    let futures: Vec<JointPath> = outcomes
        .iter()
        .map(|o| Ok(generate_scene_as(cfg, seed, index, &o.name)?.target_futures()))
        .collect::<anyhow::Result<_>>()?;
    // The metrics take the targets in `target_pair`'s order, at the 2 Hz prediction steps.
    let ordered = |f: &JointPath| -> JointPath {
        let first = usize::from(scene.scenario.tracks[pair[0]].id != ids[0]);
        let two_hz = |p: &Vec<[f32; 2]>| p.iter().skip(4).step_by(5).copied().collect();
        [two_hz(&f[first]), two_hz(&f[1 - first])]
    };
    let paths: Vec<JointPath> = futures.iter().map(ordered).collect();
    let weights: Vec<f32> = outcomes.iter().map(|o| o.probability as f32).collect();
    let chosen: Vec<&JointPath> = futures.iter().collect();
    let recall = scene_recall(&scene.labels, &scene.scenario, &chosen, 0.1)
        .map(|r| (f64::from(r.recall), f64::from(r.weighted_recall)));
    Ok((scenario_predictions(&scene.scenario, pair, &paths, &weights), recall))
}

/// The ceiling on scenes `0..n_scenes` of the split generated with `seed` under `cfg`
/// (what `nashformer generate --seed SEED --scenes N` writes), `n_modes` modes a scene.
pub fn score_ceiling(cfg: &SimConfig, seed: u64, n_scenes: u64, n_modes: usize) -> anyhow::Result<CeilingScore> {
    let scored: Vec<_> = (0..n_scenes)
        .into_par_iter()
        .map(|index| scene(cfg, seed, index, n_modes).with_context(|| format!("the ceiling of scene {index}")))
        .collect::<anyhow::Result<_>>()?;
    let mut acc = MetricsAccumulator::new(MotionMetricsConfig::default())?;
    let (mut recall, mut weighted, mut n_recall) = (0.0, 0.0, 0usize);
    for (predictions, r) in &scored {
        acc.add(predictions).with_context(|| format!("scoring the ceiling of {}", predictions.scenario_id))?;
        if let Some((plain, w)) = r {
            recall += plain;
            weighted += w;
            n_recall += 1;
        }
    }
    let mean = acc.report().mean;
    let per = |sum: f64| (n_recall > 0).then(|| sum / n_recall as f64);
    Ok(CeilingScore {
        n_scenes: scored.len(),
        n_modes,
        min_ade: mean.min_ade,
        min_fde: mean.min_fde,
        miss_rate: mean.miss_rate,
        map: mean.map,
        recall: per(recall),
        weighted_recall: per(weighted),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outcomes_themselves_score_near_perfectly() {
        // 20 scenes of the demo's test seed: the most probable outcomes hold the drawn one
        // in nearly every scene (0.011 miss rate over 300, examples/outcome_oracle), and
        // each outcome's own future realises its class (crates/sim/tests/recall.rs).
        let c = score_ceiling(&SimConfig::default(), 2, 20, 6).unwrap();
        assert_eq!((c.n_scenes, c.n_modes), (20, 6));
        assert!(c.min_ade.unwrap() < 0.3, "{c:?}");
        assert!(c.miss_rate.unwrap() <= 0.05, "{c:?}");
        assert!(c.weighted_recall.unwrap() >= 0.95, "{c:?}");
        // One mode: the most probable outcome alone misses where another was drawn.
        let one = score_ceiling(&SimConfig::default(), 2, 20, 1).unwrap();
        assert!(one.min_ade.unwrap() > c.min_ade.unwrap(), "{one:?} against {c:?}");
    }
}
