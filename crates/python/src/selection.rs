//! Choosing a few of K joint samples: NES (one per equilibrium first), NMS and FPS.

use nashformer_sampling::{fps, nes, nms, JointSamples, Selection};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::arrays::{to_numpy, Floats, Ints};
use crate::errors::value_error;
use crate::game::{per_sample, trajectories};

/// The indices a sampler chooses among the checked `[K, I, T, 2]` samples and their
/// `[K]` weights, int64 in the order chosen.
fn choose<'py>(
    py: Python<'py>,
    trajectories: &Floats<'py>,
    weights: &Floats<'py>,
    sampler: impl FnOnce(&JointSamples) -> PyResult<nashformer_sampling::Result<Selection>>,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let t = self::trajectories("trajectories", trajectories)?;
    let w = per_sample("weights", weights, t.k)?;
    let samples =
        JointSamples::new(&t.values, &w, t.agents, t.steps).map_err(|e| value_error(format!("weights: {e}")))?;
    let chosen = sampler(&samples)?.map_err(|e| value_error(e.to_string()))?;
    to_numpy(py, &[chosen.indices.len()], chosen.indices.iter().map(|&i| i as i64).collect())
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
    choose(py, &trajectories, &weights, |samples| {
        let labels = crate::game::labels("labels", &labels, samples.n_samples(), None)?;
        Ok(nes(samples, &labels, threshold, n_select))
    })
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
    choose(py, &trajectories, &weights, |samples| Ok(nms(samples, threshold, n_select)))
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
    choose(py, &trajectories, &weights, |samples| Ok(fps(samples, top_k, n_select)))
}
