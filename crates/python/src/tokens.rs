//! `tokenize`: a scenario as the model's agent-centric inputs, for users who bring their
//! own network.

use nashformer_scene::token::{map_channel::MAP_CHANNELS, FUTURE_CHANNELS};
use nashformer_scene::{tokenize_pair, TargetView, TokenizerConfig};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::arrays::to_numpy;
use crate::errors::{scene_error, value_error};
use crate::json::{from_py_json, to_value};
use crate::scenario::Scenario;

/// The tokenizer's config: its defaults with the keys of `overrides` replaced (an unknown
/// key or a bad value is a `ValueError` naming it).
pub fn tokenizer_config(overrides: Option<&Bound<'_, PyDict>>) -> PyResult<TokenizerConfig> {
    let mut value = to_value(&TokenizerConfig::default())?;
    if let Some(overrides) = overrides {
        let given = from_py_json(overrides.as_any(), "config")?;
        let (Some(base), Some(given)) = (value.as_object_mut(), given.as_object()) else {
            return Err(value_error("config: must be a dict of the tokenizer's settings"));
        };
        // An unknown key reaches serde, which names it and the known ones.
        base.extend(given.iter().map(|(k, v)| (k.clone(), v.clone())));
    }
    serde_json::from_value(value).map_err(|e| value_error(format!("config: {e}")))
}

/// The target pair: `pair` checked (two distinct tracks, both valid at the current step;
/// a `ValueError` naming `pair` otherwise), or the scenario's own (`ScenarioError` when it
/// has none).
pub fn pair_of(py: Python<'_>, s: &nashformer_scene::Scenario, pair: Option<(usize, usize)>) -> PyResult<[usize; 2]> {
    let Some((a, b)) = pair else {
        return nashformer_scene::target_pair(s).map_err(|e| scene_error(py, &e));
    };
    let now = s.current_time_index;
    for i in [a, b] {
        if !s.tracks.get(i).and_then(|t| t.states.get(now)).is_some_and(|st| st.valid) {
            return Err(value_error(format!(
                "pair: track {i} is {} ({} tracks)",
                if i < s.tracks.len() { format!("not valid at the current step {now}") } else { "out of range".into() },
                s.tracks.len()
            )));
        }
    }
    if a == b {
        return Err(value_error(format!("pair: both targets are track {a}")));
    }
    Ok([a, b])
}

/// One target's view as a dict of arrays.
fn view_dict<'py>(py: Python<'py>, v: &TargetView, cfg: &TokenizerConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (a, h, s, p, f) = (v.n_agents, cfg.n_history, v.n_segments, cfg.points_per_segment, cfg.n_future);
    let (c_a, c_m, c_f) = (cfg.agent_channels(), MAP_CHANNELS, FUTURE_CHANNELS);
    d.set_item("frame", (v.frame.x, v.frame.y, v.frame.z, v.frame.heading))?;
    let indices: Vec<i64> = v.agent_track_indices.iter().map(|&i| i as i64).collect();
    d.set_item("agent_track_indices", to_numpy(py, &[a], indices)?)?;
    d.set_item("agents", to_numpy(py, &[a, h, c_a], v.agents.clone())?)?;
    d.set_item("agents_valid", to_numpy(py, &[a, h], v.agents_valid.clone())?)?;
    d.set_item("map", to_numpy(py, &[s, p, c_m], v.map.clone())?)?;
    d.set_item("map_valid", to_numpy(py, &[s, p], v.map_valid.clone())?)?;
    let features: Vec<i64> = v.map_feature_indices.iter().map(|&i| i as i64).collect();
    d.set_item("map_feature_indices", to_numpy(py, &[s], features)?)?;
    d.set_item("future", to_numpy(py, &[2, f, c_f], v.future.clone())?)?;
    d.set_item("future_valid", to_numpy(py, &[2, f], v.future_valid.clone())?)?;
    if cfg.agent_futures {
        d.set_item("agents_future", to_numpy(py, &[a, f, c_f], v.agents_future.clone())?)?;
        d.set_item("agents_future_valid", to_numpy(py, &[a, f], v.agents_future_valid.clone())?)?;
    }
    Ok(d)
}

/// The model's inputs for a scenario's target pair (its `target_pair` unless `pair` names
/// two track indices): a dict with `scenario_id`, `target_track_indices` and `views`, one
/// per target, each in that target's frame (see the stub for the arrays and channels).
/// `config` overrides the tokenizer's defaults (`max_agents`, `max_map_segments`, ...).
#[pyfunction]
#[pyo3(signature = (scenario, config = None, pair = None))]
pub fn tokenize<'py>(
    py: Python<'py>,
    scenario: &Scenario,
    config: Option<&Bound<'py, PyDict>>,
    pair: Option<(usize, usize)>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = tokenizer_config(config)?;
    let s = &scenario.inner;
    let pair = pair_of(py, s, pair)?;
    let tokens = py.detach(|| tokenize_pair(s, pair, &cfg)).map_err(|e| scene_error(py, &e))?;
    let out = PyDict::new(py);
    out.set_item("scenario_id", &tokens.scenario_id)?;
    out.set_item("target_track_indices", (tokens.target_track_indices[0], tokens.target_track_indices[1]))?;
    let views = PyList::empty(py);
    for v in &tokens.views {
        views.append(view_dict(py, v, &cfg)?)?;
    }
    out.set_item("views", views)?;
    Ok(out)
}
