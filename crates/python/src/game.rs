//! The game module: Mean Shift's local Nash equilibria, nearest-LNE labels, the target
//! and predicted histograms, the coverage loss with its gradient, and the utility model's
//! cumulative advantages.

use std::path::PathBuf;

use candle_core::{Device, Var};
use nashformer_game::{keep_heavy_modes, KernelWeights, MeanShift, Mode, PredictedHistogram};
use numpy::PyArrayDyn;
use pyo3::prelude::*;

use crate::arrays::{checked, require_shape, to_numpy, values_of, Doubles, Floats, Ints};
use crate::errors::{app_error, value_error};
use crate::json::option;
use crate::scenario::Scenario;

/// `[K, I, T, 2]` trajectories checked, with their sizes.
pub struct Trajectories {
    /// Row-major values.
    pub values: Vec<f32>,
    /// K.
    pub k: usize,
    /// I.
    pub agents: usize,
    /// T.
    pub steps: usize,
}

/// Reads `[K, I, T, 2]` trajectories named `name`.
pub fn trajectories(name: &str, array: &Floats<'_>) -> PyResult<Trajectories> {
    let c = checked(name, array, "[K, I, T, 2]")?;
    let [k, agents, steps, two] = c.shape[..] else { unreachable!("four axes checked") };
    if two != 2 || agents == 0 || steps == 0 {
        return Err(value_error(format!("{name}: has shape {:?}, expected [K, I, T, 2] with I, T >= 1", c.shape)));
    }
    Ok(Trajectories { values: c.values.into_owned(), k, agents, steps })
}

/// A `[K]` vector named `name` for `k` trajectories.
pub fn per_sample(name: &str, array: &Floats<'_>, k: usize) -> PyResult<Vec<f32>> {
    let c = checked(name, array, "[K]")?;
    if c.shape[0] != k {
        return Err(value_error(format!("{name}: has {} values for K = {k} trajectories", c.shape[0])));
    }
    Ok(c.values.into_owned())
}

/// `[K]` labels named `name`, each below `n_modes` when given.
pub fn labels(name: &str, array: &Ints<'_>, k: usize, n_modes: Option<usize>) -> PyResult<Vec<usize>> {
    let c = values_of(name, array, "[K]")?;
    if c.shape[0] != k {
        return Err(value_error(format!("{name}: has {} labels for K = {k} trajectories", c.shape[0])));
    }
    c.values
        .iter()
        .enumerate()
        .map(|(i, &l)| match usize::try_from(l) {
            Ok(l) if n_modes.is_none_or(|m| l < m) => Ok(l),
            _ => Err(value_error(format!(
                "{name}[{i}]: {l} is not a mode index{}",
                n_modes.map_or(String::new(), |m| format!(" (0 to {})", m.saturating_sub(1)))
            ))),
        })
        .collect()
}

/// What `mean_shift` finds: M equilibria of K candidates.
#[pyclass(module = "nashformer", frozen)]
pub struct MeanShiftResult {
    modes: Vec<Mode>,
    labels: Vec<usize>,
    converged: Vec<f32>,
    agents: usize,
    steps: usize,
}

#[pymethods]
impl MeanShiftResult {
    /// The equilibria's joint trajectories, by score (highest first), float32 `[M, I, T, 2]`.
    #[getter]
    fn modes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let values = self.modes.iter().flat_map(|m| m.trajectory.iter().copied()).collect();
        to_numpy(py, &[self.modes.len(), self.agents, self.steps, 2], values)
    }

    /// Their endpoints (the converged points), float32 `[M, I, 2]`.
    #[getter]
    fn endpoints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let values = self.modes.iter().flat_map(|m| m.endpoint.iter().copied()).collect();
        to_numpy(py, &[self.modes.len(), self.agents, 2], values)
    }

    /// Each equilibrium's score: its best member's cumulative advantage, float32 `[M]`.
    #[getter]
    fn scores<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        to_numpy(py, &[self.modes.len()], self.modes.iter().map(|m| m.score).collect())
    }

    /// The candidates whose seeds converged to each equilibrium: M int64 arrays.
    #[getter]
    fn members<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyArrayDyn<i64>>>> {
        self.modes
            .iter()
            .map(|m| to_numpy(py, &[m.members.len()], m.members.iter().map(|&i| i as i64).collect()))
            .collect()
    }

    /// Each candidate's equilibrium index, int64 `[K]`.
    #[getter]
    fn labels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
        to_numpy(py, &[self.labels.len()], self.labels.iter().map(|&l| l as i64).collect())
    }

    /// Each seed's converged endpoints, float32 `[K, I, 2]`.
    #[getter]
    fn converged<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        to_numpy(py, &[self.labels.len(), self.agents, 2], self.converged.clone())
    }

    fn __len__(&self) -> usize {
        self.modes.len()
    }

    fn __repr__(&self) -> String {
        format!("MeanShiftResult(equilibria={}, candidates={})", self.modes.len(), self.labels.len())
    }
}

/// Mean Shift over K joint candidates (paper eq. 12): every candidate seeds a walker that
/// moves to the weighted mean of the candidates whose endpoints lie within `bandwidth`
/// (m, mean over agents of the endpoint distance) until it stops; converged points closer
/// than `merge_radius` (half the bandwidth by default) are one equilibrium. `kernel`
/// weighs a candidate by `exp(A_k - max A)` of its raw advantage (`"advantages"`, eq. 12),
/// of the scene's standardised ones (`"standardized"`), or not at all (`"flat"`). With
/// `min_mass` > 0 only the equilibria whose members hold at least that share of
/// `probabilities` (`[K]`, the predictor's) are kept, the other candidates relabelled to
/// their nearest kept one (`game.min_mass` of training; 0.05 there by default).
#[pyfunction]
#[pyo3(signature = (trajectories, scores, bandwidth = 10.0, *, kernel = "advantages", max_iters = 50, tol = 1e-3, merge_radius = None, probabilities = None, min_mass = 0.0))]
#[allow(clippy::too_many_arguments)]
pub fn mean_shift(
    py: Python<'_>,
    trajectories: Floats<'_>,
    scores: Floats<'_>,
    bandwidth: f32,
    kernel: &str,
    max_iters: usize,
    tol: f32,
    merge_radius: Option<f32>,
    probabilities: Option<Floats<'_>>,
    min_mass: f32,
) -> PyResult<MeanShiftResult> {
    let t = self::trajectories("trajectories", &trajectories)?;
    let scores = per_sample("scores", &scores, t.k)?;
    let probabilities = match probabilities {
        Some(p) => Some(per_sample("probabilities", &p, t.k)?),
        None if min_mass == 0.0 => None,
        None => return Err(value_error(format!("min_mass = {min_mass} needs the candidates' probabilities ([K])"))),
    };
    let weights: KernelWeights = option("kernel", kernel)?;
    let mut params = MeanShift::params(bandwidth).max_iters(max_iters).tol(tol);
    if let Some(r) = merge_radius {
        params = params.merge_radius(r);
    }
    let ms = params.check().map_err(|e| value_error(e.to_string()))?;
    let fit = py
        .detach(|| {
            let fit = ms.fit_weighted(&t.values, &scores, weights, t.agents, t.steps)?;
            match &probabilities {
                // Checked even at 0 (a no-op then): the threshold's range, the probabilities' values.
                Some(p) => keep_heavy_modes(fit, p, min_mass, &t.values, t.agents, t.steps),
                None => Ok(fit),
            }
        })
        .map_err(|e| value_error(e.to_string()))?;
    Ok(MeanShiftResult {
        modes: fit.modes,
        labels: fit.labels,
        converged: fit.converged,
        agents: t.agents,
        steps: t.steps,
    })
}

/// Equilibria to label against: a `MeanShiftResult` (its converged endpoints) or mode
/// trajectories `[M, I, T, 2]` (their last steps).
pub enum Equilibria<'py> {
    /// A fit.
    Fit(PyRef<'py, MeanShiftResult>),
    /// Trajectories.
    Trajectories(Floats<'py>),
}

impl<'a, 'py> FromPyObject<'a, 'py> for Equilibria<'py> {
    type Error = PyErr;

    fn extract(object: pyo3::Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(fit) = object.extract::<PyRef<'py, MeanShiftResult>>() {
            return Ok(Equilibria::Fit(fit));
        }
        object.extract::<Floats<'py>>().map(Equilibria::Trajectories).map_err(|_| {
            pyo3::exceptions::PyTypeError::new_err("modes: expected a MeanShiftResult or an array [M, I, T, 2]")
        })
    }
}

/// Each trajectory's nearest equilibrium by endpoint distance (paper eq. 13; ties go to
/// the lower index): int64 `[K]`.
#[pyfunction]
pub fn nearest_lne_labels<'py>(
    py: Python<'py>,
    modes: Equilibria<'py>,
    trajectories: Floats<'py>,
) -> PyResult<Bound<'py, PyArrayDyn<i64>>> {
    let t = self::trajectories("trajectories", &trajectories)?;
    let equilibria: Vec<Mode> = match &modes {
        Equilibria::Fit(fit) => {
            if fit.agents != t.agents {
                return Err(value_error(format!(
                    "trajectories: have {} agents, the equilibria {}",
                    t.agents, fit.agents
                )));
            }
            fit.modes.clone()
        }
        Equilibria::Trajectories(array) => {
            let m = self::trajectories("modes", array)?;
            if m.agents != t.agents {
                return Err(value_error(format!("trajectories: have {} agents, modes {}", t.agents, m.agents)));
            }
            (0..m.k)
                .map(|j| {
                    let trajectory = m.values[j * m.agents * m.steps * 2..][..m.agents * m.steps * 2].to_vec();
                    let endpoint = (0..m.agents)
                        .flat_map(|i| trajectory[(i * m.steps + m.steps - 1) * 2..][..2].to_vec())
                        .collect();
                    Mode { trajectory, endpoint, members: Vec::new(), score: 0.0 }
                })
                .collect()
        }
    };
    if equilibria.is_empty() {
        return Err(value_error("modes: no equilibria to label against (M = 0)"));
    }
    let labels = nashformer_game::nearest_modes(&equilibria, &t.values, t.agents, t.steps)
        .map_err(|e| value_error(e.to_string()))?;
    to_numpy(py, &[labels.len()], labels.into_iter().map(|l| l as i64).collect())
}

/// The target histogram `q*_m = softmax_m(rho A_m)` (paper eq. 14) of the equilibria's
/// scores; `scale="standardized"` first standardises them over the scene (the training's
/// default), `"raw"` uses them as they are (eq. 14 literally; `nashformer analyze`).
#[pyfunction]
#[pyo3(signature = (mode_scores, rho = 1.0, scale = "raw"))]
pub fn target_histogram<'py>(
    py: Python<'py>,
    mode_scores: Floats<'py>,
    rho: f32,
    scale: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let c = checked("mode_scores", &mode_scores, "[M]")?;
    if c.values.is_empty() {
        return Err(value_error("mode_scores: is empty (M = 0)"));
    }
    if !rho.is_finite() {
        return Err(value_error(format!("rho: {rho} is not finite")));
    }
    let scaled = option::<nashformer_game::AdvantageScale>("scale", scale)?.apply(&c.values);
    let q = nashformer_game::target_histogram(&scaled, rho);
    to_numpy(py, &[q.len()], q)
}

/// The predicted histogram: each equilibrium's share of the candidates' weights
/// (probabilities summed per label, normalised), float32 `[n_modes]`.
#[pyfunction]
pub fn predicted_histogram<'py>(
    py: Python<'py>,
    labels: Ints<'py>,
    weights: Floats<'py>,
    n_modes: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    if n_modes == 0 {
        return Err(value_error("n_modes: must be at least 1"));
    }
    let w = checked("weights", &weights, "[K]")?;
    if let Some(i) = w.values.iter().position(|&x| x < 0.0) {
        return Err(value_error(format!("weights[{i}]: {} is negative", w.values[i])));
    }
    let l = self::labels("labels", &labels, w.values.len(), Some(n_modes))?;
    let q = nashformer_game::predicted_histogram(&l, &w.values, n_modes);
    to_numpy(py, &[q.len()], q)
}

/// The coverage loss `L_cov = mean_b KL(q_b || q*_b)` (paper eq. 17) and its gradient with
/// respect to the logits, in float64: `(value, grad [B, K])`. `labels[b, k]` is candidate
/// k's equilibrium, `q_star[b]` scene b's target histogram `[M_b]`.
#[pyfunction]
#[pyo3(signature = (logits, labels, q_star, variant = "summed_probabilities"))]
pub fn coverage_loss<'py>(
    py: Python<'py>,
    logits: Doubles<'py>,
    labels: Ints<'py>,
    q_star: Vec<Floats<'py>>,
    variant: &str,
) -> PyResult<(f64, Bound<'py, PyArrayDyn<f64>>)> {
    let variant: PredictedHistogram = option("variant", variant)?;
    let z = checked("logits", &logits, "[B, K]")?;
    let [b, k] = z.shape[..] else { unreachable!("two axes checked") };
    if b == 0 || k == 0 {
        return Err(value_error(format!("logits: has shape {:?}, expected [B, K] with B, K >= 1", z.shape)));
    }
    let l = values_of("labels", &labels, "[B, K]")?;
    require_shape("labels", "[B, K]", &l.shape, &[b, k])?;
    if q_star.len() != b {
        return Err(value_error(format!("q_star: has {} histograms for B = {b} scenes", q_star.len())));
    }
    let mut targets = Vec::with_capacity(b);
    let mut scene_labels = Vec::with_capacity(b);
    for (s, q) in q_star.iter().enumerate() {
        let q = checked(&format!("q_star[{s}]"), q, "[M]")?.values.into_owned();
        if q.is_empty() {
            return Err(value_error(format!("q_star[{s}]: is empty (M = 0)")));
        }
        if let Some(i) = q.iter().position(|&x| x < 0.0) {
            return Err(value_error(format!("q_star[{s}][{i}]: {} is negative", q[i])));
        }
        let total: f32 = q.iter().sum();
        if (total - 1.0).abs() > 1e-3 {
            return Err(value_error(format!("q_star[{s}]: sums to {total}, not 1 (a histogram over the equilibria)")));
        }
        let row: Vec<usize> = l.values[s * k..(s + 1) * k]
            .iter()
            .enumerate()
            .map(|(c, &label)| match usize::try_from(label) {
                Ok(v) if v < q.len() => Ok(v),
                _ => Err(value_error(format!(
                    "labels[{s}, {c}]: {label} is not an index into q_star[{s}] ({} modes)",
                    q.len()
                ))),
            })
            .collect::<PyResult<_>>()?;
        scene_labels.push(row);
        targets.push(q);
    }
    let internal = |e: candle_core::Error| value_error(format!("coverage_loss: {e}"));
    // A copy: the logits may be a live parameter that another thread changes once the
    // interpreter is released.
    let logits = z.values.into_owned();
    let (value, grad) = py
        .detach(|| -> candle_core::Result<(f64, Vec<f64>)> {
            let var = Var::from_vec(logits, (b, k), &Device::Cpu)?;
            let loss = nashformer_game::coverage_loss(var.as_tensor(), &scene_labels, &targets, variant)?;
            let grads = loss.backward()?;
            let grad = match grads.get(var.as_tensor()) {
                Some(g) => g.flatten_all()?.to_vec1::<f64>()?,
                None => vec![0.0; b * k],
            };
            Ok((loss.to_scalar::<f64>()?, grad))
        })
        .map_err(internal)?;
    Ok((value, to_numpy(py, &[b, k], grad)?))
}

/// A trained utility model (the game module's advantage model, paper eq. 10).
#[pyclass(module = "nashformer", frozen)]
pub struct UtilityModel {
    model: nashformer_game::UtilityModel,
    dir: PathBuf,
}

#[pymethods]
impl UtilityModel {
    /// Loads a utility model from a `train-utility` output directory (or a run directory
    /// holding one in `utility/`).
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Self> {
        let (model, _) = nashformer_train::load_utility(&dir, &Device::Cpu).map_err(|e| app_error(py, &e))?;
        Ok(Self { model, dir })
    }

    /// The cumulative advantages `A(tau) = sum_t sum_i A^i(x_t, u_t)` (paper eq. 11) of K
    /// candidate joint futures of the scenario's target pair (its `target_pair` unless
    /// `pair` names two track indices): `candidates` float `[K, 2, T, 2]`, both targets'
    /// world positions at the T steps after the current one, `dt` s apart. float32 `[K]`.
    /// With `every` > 1 the sum is taken from the steps 0, every, 2 every, ... only, each
    /// standing for `every` steps (an estimate at `1 / every` of the cost).
    #[pyo3(signature = (scenario, candidates, dt = 0.1, pair = None, every = 1))]
    fn cumulative_advantages<'py>(
        &self,
        py: Python<'py>,
        scenario: &Scenario,
        candidates: Floats<'py>,
        dt: f32,
        pair: Option<(usize, usize)>,
        every: usize,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let t = self::trajectories("candidates", &candidates)?;
        if t.agents != 2 {
            return Err(value_error(format!(
                "candidates: have {} agents, expected the 2 targets [K, 2, T, 2]",
                t.agents
            )));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(value_error(format!("dt: {dt} must be a finite number of seconds > 0")));
        }
        let s = &scenario.inner;
        let pair = crate::tokens::pair_of(py, s, pair)?;
        let rows = nashformer_game::joint_candidates(&t.values, t.steps);
        let scores = py
            .detach(|| {
                nashformer_game::cumulative_advantages_every(&self.model, s, pair, &rows, dt, every, &Device::Cpu)
            })
            .map_err(|e| value_error(format!("cumulative_advantages: {e}")))?;
        to_numpy(py, &[scores.len()], scores)
    }

    /// The model's config (hidden width, action ranges, grid).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        crate::json::to_py(py, &crate::json::to_value(self.model.config())?)
    }

    fn __repr__(&self) -> String {
        format!("UtilityModel({:?})", self.dir.display().to_string())
    }
}
