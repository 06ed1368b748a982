//! Nearest-LNE labels and the semantic histograms (paper eqs. 13–16).

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::mean_shift::{check_inputs, distance, endpoints, Mode};

/// Each trajectory's nearest mode by endpoint distance (ties: the lower mode index).
///
/// # Shapes
/// - `trajectories`: `[K, I, T, 2]`; returns `[K]`.
pub fn nearest_modes(modes: &[Mode], trajectories: &[f32], n_agents: usize, n_steps: usize) -> Result<Vec<usize>> {
    let k = trajectories.len() / (n_agents * n_steps * 2).max(1);
    check_inputs(trajectories, &vec![0.0; k], n_agents, n_steps)?;
    if modes.is_empty() {
        return Err(crate::error::Error::Empty("no modes to label against"));
    }
    let e = endpoints(trajectories, k, n_agents, n_steps);
    let dim = n_agents * 2;
    Ok((0..k)
        .map(|c| {
            let x = &e[c * dim..(c + 1) * dim];
            (0..modes.len())
                .min_by(|&a, &b| {
                    distance(x, &modes[a].endpoint, n_agents).total_cmp(&distance(x, &modes[b].endpoint, n_agents))
                })
                .expect("modes")
        })
        .collect())
}

/// How the equilibria's cumulative advantages enter the target histogram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdvantageScale {
    /// `A_m` as they are (eq. 14 literally). Cumulative advantages sum log densities over
    /// every step of both agents, so their spread between equilibria is often hundreds of
    /// thousands on a learned predictor's samples, and `softmax(rho A_m)` is one-hot for
    /// any `rho` near 1.
    Raw,
    /// `(A_m - mean) / std` over the scene's equilibria (0 when they are all equal): `rho`
    /// then sets how much more the best equilibrium gets in units of the scene's spread.
    /// This is the default.
    #[default]
    Standardized,
}

impl AdvantageScale {
    /// The mode scores as the target histogram reads them.
    pub fn apply(self, mode_scores: &[f32]) -> Vec<f32> {
        match self {
            AdvantageScale::Raw => mode_scores.to_vec(),
            AdvantageScale::Standardized => {
                let n = mode_scores.len().max(1) as f64;
                let mean = mode_scores.iter().map(|&a| f64::from(a)).sum::<f64>() / n;
                let var = mode_scores.iter().map(|&a| (f64::from(a) - mean).powi(2)).sum::<f64>() / n;
                let std = var.sqrt();
                mode_scores
                    .iter()
                    .map(|&a| if std > 0.0 { ((f64::from(a) - mean) / std) as f32 } else { 0.0 })
                    .collect()
            }
        }
    }
}

/// The target histogram `q*_m = softmax_m(rho A_m)`; `rho -> 0` is uniform.
pub fn target_histogram(mode_scores: &[f32], rho: f32) -> Vec<f32> {
    let best = mode_scores.iter().map(|&a| rho * a).fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f32> = mode_scores.iter().map(|&a| (rho * a - best).exp()).collect();
    let total: f32 = e.iter().sum();
    e.iter().map(|v| v / total).collect()
}

/// How the predicted histogram is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PredictedHistogram {
    /// The predictor's mode probabilities summed per label (the caption of the paper's
    /// Fig. 4). This is the default.
    #[default]
    SummedProbabilities,
    /// Eq. (16): a softmax over labels of the summed logits of their members.
    SummedLogits,
}

/// The predicted histogram from per-candidate weights (probabilities) and labels.
pub fn predicted_histogram(labels: &[usize], weights: &[f32], n_modes: usize) -> Vec<f32> {
    let mut q = vec![0f32; n_modes];
    for (&l, &w) in labels.iter().zip(weights) {
        q[l] += w;
    }
    let total: f32 = q.iter().sum();
    if total > 0.0 {
        q.iter_mut().for_each(|v| *v /= total);
    }
    q
}
