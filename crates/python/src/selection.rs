//! Choosing a few of K joint samples: NES (one per equilibrium first), NMS and FPS.

use nashformer_sampling::{fps, nes, nms, JointSamples, Selection};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::arrays::{to_numpy, Floats, Ints};
use crate::errors::value_error;
use crate::game::{labels, per_sample, trajectories};

fn indices<'py>(
    py: Python<'py>,
    chosen: nashformer_sampling::Result<Selection>,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let chosen = chosen.map_err(|e| value_error(e.to_string()))?;
    to_numpy(py, &[chosen.indices.len()], chosen.indices.iter().map(|&i| i as i64).collect())
}

fn samples<'a>(t: &'a crate::game::Trajectories, w: &'a [f32]) -> PyResult<JointSamples<'a>> {
    JointSamples::new(&t.values, w, t.agents, t.steps).map_err(|e| value_error(format!("weights: {e}")))
}

/// Non-Equilibrium Suppression: `n_select` sample indices, greedily by weight taking one
/// sample per equilibrium label first, then by NMS at `threshold` (m), then by weight.
/// int64 `[min(n_select, K)]`, in the order chosen.
#[pyfunction]
#[pyo3(signature = (trajectories, weights, labels, threshold = 10.0, n_select = 6))]
pub fn nes_select<'py>(
    py: Python<'py>,
    trajectories: Floats<'py>,
    weights: Floats<'py>,
    labels: Ints<'py>,
    threshold: f32,
    n_select: usize,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let t = self::trajectories("trajectories", &trajectories)?;
    let w = per_sample("weights", &weights, t.k)?;
    let l = self::labels("labels", &labels, t.k, None)?;
    indices(py, nes(&samples(&t, &w)?, &l, threshold, n_select))
}

/// Non-maximum suppression: `n_select` sample indices greedily by weight, skipping any
/// sample whose endpoints lie within `threshold` (m) of one chosen; filled by weight when
/// fewer survive.
#[pyfunction]
#[pyo3(signature = (trajectories, weights, threshold = 2.5, n_select = 6))]
pub fn nms_select<'py>(
    py: Python<'py>,
    trajectories: Floats<'py>,
    weights: Floats<'py>,
    threshold: f32,
    n_select: usize,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let t = self::trajectories("trajectories", &trajectories)?;
    let w = per_sample("weights", &weights, t.k)?;
    indices(py, nms(&samples(&t, &w)?, threshold, n_select))
}

/// Farthest point sampling over the `top_k` highest-weight samples: the best first, then
/// repeatedly the one farthest from everything chosen.
#[pyfunction]
#[pyo3(signature = (trajectories, weights, top_k = 64, n_select = 6))]
pub fn fps_select<'py>(
    py: Python<'py>,
    trajectories: Floats<'py>,
    weights: Floats<'py>,
    top_k: usize,
    n_select: usize,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let t = self::trajectories("trajectories", &trajectories)?;
    let w = per_sample("weights", &weights, t.k)?;
    indices(py, fps(&samples(&t, &w)?, top_k, n_select))
}
