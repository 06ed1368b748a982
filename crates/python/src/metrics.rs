//! `womd_metrics`: the official WOMD joint metrics (minADE, minFDE, miss rate, overlap
//! rate, mAP, soft mAP) of arrays in the official metrics op's layout, or of a
//! predictions file against scenario files: the dict `nashformer metrics` prints.

use std::path::PathBuf;

use nashformer_metrics::womd::{
    first_repeat, JointMode, JointPrediction, MetricsAccumulator, MetricsReport, MotionMetricsConfig, ObjectTrack,
    ObjectType, ScenarioPredictions, TrackState,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{checked, require_dim, require_shape, values_of, Bytes, Floats, Ints};
use crate::errors::{app_error, value_error};
use crate::json::{from_py_json, to_py, to_value};
use crate::scenario::PathsArg;

/// The challenge config with the keys of `config` replaced (unknown keys named).
fn metrics_config(config: Option<&Bound<'_, PyDict>>) -> PyResult<MotionMetricsConfig> {
    match config {
        None => Ok(MotionMetricsConfig::default()),
        Some(c) => {
            serde_json::from_value(from_py_json(c.as_any(), "config")?).map_err(|e| value_error(format!("config: {e}")))
        }
    }
}

fn womd_type(code: i64, at: [usize; 2]) -> Result<ObjectType, String> {
    Ok(match code {
        0 => ObjectType::Unset,
        1 => ObjectType::Vehicle,
        2 => ObjectType::Pedestrian,
        3 => ObjectType::Cyclist,
        4 => ObjectType::Other,
        _ => return Err(format!("object_type{at:?}: {code} is not a WOMD type code (0 to 4)")),
    })
}

/// A report as Python objects, as the CLI prints it.
fn report<'py>(py: Python<'py>, report: &MetricsReport) -> PyResult<Bound<'py, PyAny>> {
    to_py(py, &to_value(report)?)
}

/// The WOMD joint metrics of a batch in the official metrics op's layout (B scenarios,
/// M joint predictions of N agents each, K modes, T prediction steps at 2 Hz, A ground-
/// truth agents over the 91 track steps). Returns the dict `nashformer metrics` prints:
/// `breakdown` (object type x measurement step) and `mean`.
#[pyfunction]
#[pyo3(signature = (
    prediction_trajectory, prediction_score, ground_truth_trajectory, ground_truth_is_valid,
    prediction_ground_truth_indices, object_type, *, prediction_ground_truth_indices_mask = None,
    object_id = None, scenario_id = None, config = None,
))]
#[allow(clippy::too_many_arguments)]
pub fn womd_metrics<'py>(
    py: Python<'py>,
    prediction_trajectory: Floats<'py>,
    prediction_score: Floats<'py>,
    ground_truth_trajectory: Floats<'py>,
    // Read as bytes (0 false, anything else true): a NumPy bool byte is not always 0 or 1.
    ground_truth_is_valid: Bytes<'py>,
    prediction_ground_truth_indices: Ints<'py>,
    object_type: Ints<'py>,
    prediction_ground_truth_indices_mask: Option<Bytes<'py>>,
    object_id: Option<Ints<'py>>,
    scenario_id: Option<Vec<String>>,
    config: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let cfg = metrics_config(config)?;
    let traj = checked("prediction_trajectory", &prediction_trajectory, "[B, M, K, N, T, 2]")?;
    let [b, m, k, n, t, _] = traj.shape[..] else { unreachable!("six axes checked") };
    require_dim("prediction_trajectory", &traj.shape, 5, 2, "[B, M, K, N, T, 2]")?;
    let score = checked("prediction_score", &prediction_score, "[B, M, K]")?;
    require_shape("prediction_score", "[B, M, K]", &score.shape, &[b, m, k])?;
    // Invalid states may hold anything (NaN padding too); the metrics check valid ones.
    let gt = values_of("ground_truth_trajectory", &ground_truth_trajectory, "[B, A, T_gt, 7]")?;
    let [gb, a, t_gt, seven] = gt.shape[..] else { unreachable!("four axes checked") };
    if gb != b || seven != 7 {
        return Err(value_error(format!(
            "ground_truth_trajectory: has shape {:?}, expected [B, A, T_gt, 7] with B = {b} (x, y, length, width, heading, vx, vy)",
            gt.shape
        )));
    }
    let valid = values_of("ground_truth_is_valid", &ground_truth_is_valid, "[B, A, T_gt]")?;
    require_shape("ground_truth_is_valid", "[B, A, T_gt]", &valid.shape, &[b, a, t_gt])?;
    let indices = values_of("prediction_ground_truth_indices", &prediction_ground_truth_indices, "[B, M, N]")?;
    require_shape("prediction_ground_truth_indices", "[B, M, N]", &indices.shape, &[b, m, n])?;
    let mask = match &prediction_ground_truth_indices_mask {
        None => None,
        Some(mask) => {
            let mask = values_of("prediction_ground_truth_indices_mask", mask, "[B, M, N]")?;
            require_shape("prediction_ground_truth_indices_mask", "[B, M, N]", &mask.shape, &[b, m, n])?;
            Some(mask.values)
        }
    };
    let types = values_of("object_type", &object_type, "[B, A]")?;
    require_shape("object_type", "[B, A]", &types.shape, &[b, a])?;
    let ids = match &object_id {
        None => None,
        Some(ids) => {
            let ids = values_of("object_id", ids, "[B, A]")?;
            require_shape("object_id", "[B, A]", &ids.shape, &[b, a])?;
            Some(ids.values)
        }
    };
    if let Some(names) = &scenario_id {
        if names.len() != b {
            return Err(value_error(format!("scenario_id: has {} ids for B = {b} scenarios", names.len())));
        }
    }
    let inputs = Batch {
        dims: Dims { m, k, n, t, a, t_gt },
        trajectories: &traj.values,
        scores: &score.values,
        ground_truth: &gt.values,
        valid: &valid.values,
        indices: &indices.values,
        mask: mask.as_deref(),
        types: &types.values,
        ids: ids.as_deref(),
        scenario_id: scenario_id.as_deref(),
        obstacle_steps: std::iter::once(cfg.track_history_samples)
            .chain((0..cfg.n_prediction_steps()).map(|p| cfg.track_step(p)))
            .filter(|&ts| ts < t_gt)
            .collect(),
    };
    // Scenes are read from NumPy's memory with the interpreter held, so that no Python
    // code can change it meanwhile.
    let acc = score_in_order(&cfg, &inputs, b).map_err(value_error)?;
    report(py, &acc.report())
}

/// The WOMD joint metrics of a predictions file (`nashformer predict`'s JSON lines, or
/// any model's in that format) against the scenario files holding the ground truth:
/// `nashformer metrics --predictions FILE --scenarios PATH...`.
#[pyfunction]
#[pyo3(signature = (predictions, scenarios, config = None))]
pub fn womd_metrics_from_files<'py>(
    py: Python<'py>,
    predictions: PathBuf,
    scenarios: PathsArg,
    config: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyAny>> {
    let cfg = metrics_config(config)?;
    let scored = py
        .detach(|| nashformer_train::predict::score::score_predictions(&predictions, &scenarios.0, cfg))
        .map_err(|e| app_error(py, &e))?;
    report(py, &scored.report)
}

/// The metrics of the batch's `b` scenes, every sum formed in the order one scene after
/// the other gives (as `nashformer metrics` does). With at most one joint prediction per
/// scenario (WOMD's interactive challenge), each scenario adds at most one value to each
/// of a breakdown's sums, so scenarios are converted and scored in parallel, each on its
/// own in one task (its tracks freed before the thread takes the next, so memory stays
/// warm), and the accumulators merged in order: every sum is then formed in the same
/// order as one after the other. With more, they are converted in parallel and scored
/// one after the other. An error is the first refused scenario's (in order); its message
/// names the scenario.
fn score_in_order(cfg: &MotionMetricsConfig, inputs: &Batch, b: usize) -> Result<MetricsAccumulator, String> {
    use rayon::prelude::*;
    let text = |e: nashformer_metrics::Error| e.to_string();
    let mut acc = MetricsAccumulator::new(cfg.clone()).map_err(text)?;
    if inputs.dims.m > 1 {
        let built: Vec<Result<ScenarioPredictions, String>> = (0..b).into_par_iter().map(|s| inputs.scene(s)).collect();
        for scenario in built {
            acc.add(&scenario?).map_err(text)?;
        }
        return Ok(acc);
    }
    let each: Vec<Result<MetricsAccumulator, String>> = (0..b)
        .into_par_iter()
        .map(|s| {
            let scenario = inputs.scene(s)?;
            let mut one = MetricsAccumulator::new(cfg.clone()).map_err(text)?;
            one.add(&scenario).map_err(text)?;
            Ok(one)
        })
        .collect();
    for one in each {
        acc.merge(&one?);
    }
    Ok(acc)
}

/// The batch's sizes: M joint predictions of N agents with K modes of T steps; A agents
/// over T_gt track steps.
#[derive(Clone, Copy)]
struct Dims {
    m: usize,
    k: usize,
    n: usize,
    t: usize,
    a: usize,
    t_gt: usize,
}

/// The checked arrays of a batch, row-major.
struct Batch<'a> {
    dims: Dims,
    trajectories: &'a [f32],
    scores: &'a [f32],
    ground_truth: &'a [f32],
    valid: &'a [u8],
    indices: &'a [i64],
    mask: Option<&'a [u8]>,
    types: &'a [i64],
    ids: Option<&'a [i64]>,
    scenario_id: Option<&'a [String]>,
    /// The track steps the metrics read of an obstacle: the current one first, then each
    /// prediction step's.
    obstacle_steps: Vec<usize>,
}

impl Batch<'_> {
    /// Scene `s` as the metrics read it, with only what they read: the agents of its joint
    /// predictions whole, the others valid at the current step (obstacles) at the current
    /// and the predicted steps, the rest (never an obstacle; a batch's padding) left out.
    /// The numbers are those of every agent given whole.
    fn scene(&self, s: usize) -> Result<ScenarioPredictions, String> {
        let Dims { m, k, n, t, a, t_gt } = self.dims;
        let id_of = |agent: usize| self.ids.map_or(agent as i64, |ids| ids[s * a + agent]);
        let chosen = |p: usize| -> Vec<usize> {
            (0..n).filter(|&j| self.mask.is_none_or(|mask| mask[(s * m + p) * n + j] != 0)).collect()
        };
        let mut predicted = vec![false; a];
        let mut predictions = Vec::with_capacity(m);
        for p in 0..m {
            let agents = chosen(p);
            if agents.is_empty() {
                continue;
            }
            let mut object_ids = Vec::with_capacity(agents.len());
            for &j in &agents {
                let index = self.indices[(s * m + p) * n + j];
                if index < 0 || index as usize >= a {
                    return Err(format!(
                        "prediction_ground_truth_indices[{s}, {p}, {j}]: {index} is not an agent index (A = {a})"
                    ));
                }
                predicted[index as usize] = true;
                object_ids.push(id_of(index as usize));
            }
            let modes = (0..k)
                .map(|mode| JointMode {
                    confidence: self.scores[(s * m + p) * k + mode],
                    trajectories: agents
                        .iter()
                        .map(|&j| {
                            let base = ((((s * m + p) * k + mode) * n + j) * t) * 2;
                            self.trajectories[base..base + 2 * t].chunks(2).map(|xy| [xy[0], xy[1]]).collect()
                        })
                        .collect(),
                })
                .collect();
            predictions.push(JointPrediction { object_ids, modes });
        }
        let state = |row: &[f32], valid: bool| TrackState {
            x: row[0],
            y: row[1],
            length: row[2],
            width: row[3],
            heading: row[4],
            vx: row[5],
            vy: row[6],
            valid,
        };
        let finite = |row: &[f32]| row.iter().fold(true, |ok, v| ok & v.is_finite());
        let mut objects = Vec::with_capacity(a);
        // Every agent's id that the metrics would read, with its agent index.
        let (mut ids, mut agents) = (Vec::with_capacity(a), Vec::with_capacity(a));
        for (agent, &is_predicted) in predicted.iter().enumerate() {
            let valid = &self.valid[(s * a + agent) * t_gt..][..t_gt];
            let ever_valid = valid.iter().fold(false, |any, &v| any | (v != 0));
            if !(ever_valid || is_predicted) {
                // Never valid and in no prediction (a batch's padding): nothing to check or
                // score, and its values are not read.
                continue;
            }
            let rows = &self.ground_truth[(s * a + agent) * t_gt * 7..][..t_gt * 7];
            // The metrics' own rule, checked here for every agent (also those left out
            // below) and named by the arrays' indices: a branch-free pass over all the
            // agent's values first (invalid states included, a plain vector reduction);
            // only where one is not finite, the valid states one by one.
            if !finite(rows) {
                if let Some(step) = rows.chunks_exact(7).zip(valid).position(|(row, &v)| v != 0 && !finite(row)) {
                    return Err(format!(
                        "ground_truth_trajectory[{s}, {agent}, {step}]: a valid state has a non-finite value"
                    ));
                }
            }
            let id = id_of(agent);
            ids.push(id);
            agents.push(agent);
            let states: Vec<TrackState> = if is_predicted {
                rows.chunks(7).zip(valid).map(|(row, &v)| state(row, v != 0)).collect()
            } else if self.obstacle_steps.first().is_some_and(|&now| valid[now] != 0) {
                // An obstacle: the metrics read it at the current step and the predicted
                // steps only; its other states stay invalid (never read).
                let mut states = vec![TrackState::default(); t_gt];
                for &ts in &self.obstacle_steps {
                    states[ts] = state(&rows[ts * 7..][..7], valid[ts] != 0);
                }
                states
            } else {
                // Not valid now and in no prediction: nobody's obstacle, never scored.
                continue;
            };
            let object_type = womd_type(self.types[s * a + agent], [s, agent])?;
            objects.push(ObjectTrack { object_id: id, object_type, states });
        }
        if let Some((later, earlier)) = first_repeat(&ids) {
            let (agent, earlier, id) = (agents[later], agents[earlier], ids[later]);
            return Err(format!("object_id[{s}, {agent}]: {id} is also the id of agent {earlier} of the scene"));
        }
        let scenario_id = self.scenario_id.map_or_else(|| s.to_string(), |names| names[s].clone());
        Ok(ScenarioPredictions { scenario_id, objects, predictions })
    }
}
