//! Predictions of a batch in the world frame, scored with the WOMD metrics.

use anyhow::Context;
use candle_core::{Tensor, D};
use nashformer_baselines::{LaneSnapper, SnapParams};
use nashformer_metrics::womd::{JointMode, JointPrediction, ObjectTrack, ObjectType, ScenarioPredictions, TrackState};
use nashformer_scene::{Batch, Scenario};

/// Joint modes scored per scene (the challenge's maximum).
pub const N_PREDICTIONS: usize = 6;

/// The WOMD object type of a track.
fn object_type(t: nashformer_scene::ObjectType) -> ObjectType {
    match t {
        nashformer_scene::ObjectType::Vehicle => ObjectType::Vehicle,
        nashformer_scene::ObjectType::Pedestrian => ObjectType::Pedestrian,
        nashformer_scene::ObjectType::Cyclist => ObjectType::Cyclist,
        nashformer_scene::ObjectType::Other => ObjectType::Other,
        nashformer_scene::ObjectType::Unset => ObjectType::Unset,
    }
}

/// Ground truth of every track of a scenario, as the metrics read it.
pub fn ground_truth(scenario: &Scenario) -> Vec<ObjectTrack> {
    scenario
        .tracks
        .iter()
        .map(|t| ObjectTrack {
            object_id: i64::from(t.id),
            object_type: object_type(t.object_type),
            states: t
                .states
                .iter()
                .map(|s| TrackState {
                    x: s.x as f32,
                    y: s.y as f32,
                    length: s.length,
                    width: s.width,
                    heading: s.heading,
                    vx: s.vx,
                    vy: s.vy,
                    valid: s.valid,
                })
                .collect(),
        })
        .collect()
}

/// One joint mode: each target's `[16]` (x, y) points at the 2 Hz prediction steps.
pub type JointPath = [Vec<[f32; 2]>; 2];

/// A scene's K joint modes and their probabilities.
pub type SceneModes = (Vec<JointPath>, Vec<f32>);

/// Every mode of a batch in world coordinates at the future steps `steps`, per scene:
/// `[B][K]` joint paths of `steps.len()` points per target (`trajectories`: `[B, 2, K, F, C]`
/// in each target's frame).
pub fn world_points(batch: &Batch, trajectories: &Tensor, steps: &[usize]) -> anyhow::Result<Vec<Vec<JointPath>>> {
    let (b, _, k, f, c) = trajectories.dims5()?;
    let v = trajectories.detach().flatten_all()?.to_vec1::<f32>()?;
    let path = |scene: usize, a: usize, m: usize| -> Vec<[f32; 2]> {
        let frame = batch.frames[scene * 2 + a];
        steps
            .iter()
            .map(|&t| {
                let i = ((((scene * 2 + a) * k + m) * f) + t) * c;
                let (x, y) = frame.to_world(f64::from(v[i]), f64::from(v[i + 1]));
                [x as f32, y as f32]
            })
            .collect()
    };
    Ok((0..b).map(|scene| (0..k).map(|m| [path(scene, 0, m), path(scene, 1, m)]).collect()).collect())
}

/// Every mode of a batch in world coordinates at every future step, per scene: `[B][K][2][F]`.
pub fn world_paths(batch: &Batch, trajectories: &Tensor) -> anyhow::Result<Vec<Vec<JointPath>>> {
    let f = trajectories.dims5()?.3;
    world_points(batch, trajectories, &(0..f).collect::<Vec<_>>())
}

/// The 2 Hz prediction steps among `n_future` future steps at 10 Hz: every fifth step
/// from the fifth (indices 4, 9, ..., 79 of 80).
fn two_hz_steps(n_future: usize) -> impl Iterator<Item = usize> {
    (0..n_future / 5).map(|s| 5 * s + 4)
}

/// Joint paths at every future step subsampled to the 2 Hz prediction steps: the points
/// [`world_modes`] gives for the same modes.
pub fn prediction_steps(paths: &[JointPath]) -> Vec<JointPath> {
    let at = |path: &[[f32; 2]]| -> Vec<[f32; 2]> { two_hz_steps(path.len()).map(|t| path[t]).collect() };
    paths.iter().map(|p| [at(&p[0]), at(&p[1])]).collect()
}

/// Each scene's mode probabilities, the softmax of `logits` (`[B, K]`, detached): `[B][K]`.
pub fn probabilities(logits: &Tensor) -> anyhow::Result<Vec<Vec<f32>>> {
    Ok(candle_nn::ops::softmax(&logits.detach(), D::Minus1)?.to_vec2::<f32>()?)
}

/// Redraws each target's path of every joint sample along its nearest lane route
/// ([`LaneSnapper`]; paths farther than the tolerance from every route are kept as they
/// are). Returns how many of the `2 K` target paths were snapped.
pub fn snap_to_lanes(
    scenario: &Scenario,
    pair: [usize; 2],
    paths: &mut [JointPath],
    params: &SnapParams,
) -> anyhow::Result<usize> {
    let snapper = LaneSnapper::new(scenario, &pair, params).with_context(|| format!("scenario {}", scenario.id))?;
    let mut snapped = 0;
    for sample in paths.iter_mut() {
        for (agent, path) in sample.iter_mut().enumerate() {
            let points: Vec<[f64; 2]> = path.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
            if let Some(s) = snapper.snap(agent, &points) {
                *path = s.points.iter().map(|p| [p[0] as f32, p[1] as f32]).collect();
                snapped += 1;
            }
        }
    }
    Ok(snapped)
}

/// Joint modes of a batch in world coordinates at the 2 Hz prediction steps, per scene (all
/// K modes), with their probabilities (softmax of `logits`, `[B, K]`).
pub fn world_modes(batch: &Batch, trajectories: &Tensor, logits: &Tensor) -> anyhow::Result<Vec<SceneModes>> {
    let steps: Vec<usize> = two_hz_steps(trajectories.dims5()?.3).collect();
    Ok(world_points(batch, trajectories, &steps)?.into_iter().zip(probabilities(logits)?).collect())
}

/// The metrics input of one scene from its chosen modes.
pub fn scenario_predictions(
    scenario: &Scenario,
    pair: [usize; 2],
    modes: &[JointPath],
    weights: &[f32],
) -> ScenarioPredictions {
    ScenarioPredictions {
        scenario_id: scenario.id.clone(),
        objects: ground_truth(scenario),
        predictions: vec![joint_prediction(scenario, pair, modes, weights)],
    }
}

/// The target pair's joint prediction from chosen modes and their weights.
pub fn joint_prediction(
    scenario: &Scenario,
    pair: [usize; 2],
    modes: &[JointPath],
    weights: &[f32],
) -> JointPrediction {
    JointPrediction {
        object_ids: pair.iter().map(|&i| i64::from(scenario.tracks[i].id)).collect(),
        modes: modes
            .iter()
            .zip(weights)
            .map(|(m, &w)| JointMode { confidence: w, trajectories: vec![m[0].clone(), m[1].clone()] })
            .collect(),
    }
}

/// The indices of the `n` most probable modes, most probable first.
pub fn top_modes(probabilities: &[f32], n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..probabilities.len()).collect();
    order.sort_by(|&a, &b| probabilities[b].total_cmp(&probabilities[a]).then(a.cmp(&b)));
    order.truncate(n);
    order
}

/// Context for errors while scoring.
pub fn score_context(scenario: &Scenario) -> String {
    format!("scoring scenario {}", scenario.id)
}

/// Mean minADE, minFDE and miss rate over the reported breakdowns.
pub fn headline(report: &nashformer_metrics::womd::MetricsReport) -> serde_json::Value {
    serde_json::json!({
        "min_ade": report.mean.min_ade,
        "min_fde": report.mean.min_fde,
        "miss_rate": report.mean.miss_rate,
        "map": report.mean.map,
    })
}

/// Adds a scene's selection to the accumulator.
pub fn add_scene(
    acc: &mut nashformer_metrics::womd::MetricsAccumulator,
    scenario: &Scenario,
    pair: [usize; 2],
    modes: &[JointPath],
    weights: &[f32],
) -> anyhow::Result<()> {
    acc.add(&scenario_predictions(scenario, pair, modes, weights)).with_context(|| score_context(scenario))
}
