//! Mean Shift over joint trajectories (DESIGN 5.2, paper eq. 12, interpreted).
//!
//! Every candidate is a seed; a seed moves to the Boltzmann-weighted mean of the
//! candidates within the bandwidth, `w_k = exp(A_k - max_j A_j) 1{d(x, tau_k) < b}`,
//! until it stops moving. The kernel reads endpoints only, so the iteration runs on the
//! `I x 2` endpoint numbers; a mode's full trajectory is formed once, from the weights
//! at its converged point. Converged points closer than the merge radius are one mode;
//! its score is the largest member score (the max-pooling of eq. 13).

use serde::Serialize;

use crate::error::{Error, Result};

/// Mean Shift parameters, checked by [`MeanShiftParams::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShiftParams {
    bandwidth: f32,
    max_iters: usize,
    tol: f32,
    merge_radius: Option<f32>,
}

impl MeanShiftParams {
    /// The most iterations per seed. By default, this is 50.
    pub fn max_iters(mut self, max_iters: usize) -> Self {
        self.max_iters = max_iters;
        self
    }

    /// A seed has converged when it moves less than this (m). By default, this is 1e-3.
    pub fn tol(mut self, tol: f32) -> Self {
        self.tol = tol;
        self
    }

    /// Converged points closer than this (m) are one mode. By default, this is half the bandwidth.
    pub fn merge_radius(mut self, merge_radius: f32) -> Self {
        self.merge_radius = Some(merge_radius);
        self
    }

    /// Validates the parameters.
    pub fn check(self) -> Result<MeanShift> {
        let positive = |name: &'static str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::Param { name, value: v.to_string(), reason: "must be a finite number > 0" })
            }
        };
        positive("bandwidth", self.bandwidth)?;
        positive("tol", self.tol)?;
        if self.max_iters == 0 {
            return Err(Error::Param { name: "max_iters", value: "0".into(), reason: "must be at least 1" });
        }
        let merge_radius = self.merge_radius.unwrap_or(self.bandwidth / 2.0);
        if !(merge_radius.is_finite() && merge_radius >= 0.0) {
            return Err(Error::Param {
                name: "merge_radius",
                value: merge_radius.to_string(),
                reason: "must be a finite number >= 0",
            });
        }
        Ok(MeanShift { bandwidth: self.bandwidth, max_iters: self.max_iters, tol: self.tol, merge_radius })
    }
}

/// Validated Mean Shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShift {
    bandwidth: f32,
    max_iters: usize,
    tol: f32,
    merge_radius: f32,
}

/// A local Nash equilibrium found by Mean Shift.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mode {
    /// Its joint trajectory, `[I, T, 2]`.
    pub trajectory: Vec<f32>,
    /// Its endpoints, `[I, 2]`.
    pub endpoint: Vec<f32>,
    /// The candidates whose seeds converged here.
    pub members: Vec<usize>,
    /// The largest member score.
    pub score: f32,
}

/// What [`MeanShift::fit`] finds.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanShiftResult {
    /// The modes, by score (highest first; ties by endpoint).
    pub modes: Vec<Mode>,
    /// Each candidate's mode index, `[K]`.
    pub labels: Vec<usize>,
    /// Each seed's converged endpoints, `[K][I * 2]`.
    pub converged: Vec<Vec<f32>>,
}

impl MeanShift {
    /// Parameters with the given bandwidth (m): 10 m in the paper.
    #[allow(clippy::new_ret_no_self)]
    pub fn params(bandwidth: f32) -> MeanShiftParams {
        MeanShiftParams { bandwidth, max_iters: 50, tol: 1e-3, merge_radius: None }
    }

    /// The bandwidth.
    pub fn bandwidth(&self) -> f32 {
        self.bandwidth
    }

    /// Runs Mean Shift on K candidates.
    ///
    /// # Shapes
    /// - `trajectories`: `[K, I, T, 2]`; `scores`: `[K]` (cumulative advantages A_k).
    pub fn fit(
        &self,
        trajectories: &[f32],
        scores: &[f32],
        n_agents: usize,
        n_steps: usize,
    ) -> Result<MeanShiftResult> {
        let k = scores.len();
        check_inputs(trajectories, scores, n_agents, n_steps)?;
        let e = endpoints(trajectories, k, n_agents, n_steps);
        let dim = n_agents * 2;
        let best = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let boltzmann: Vec<f32> = scores.iter().map(|&a| (a - best).exp()).collect();
        let weights_at = |x: &[f32], out: &mut Vec<f32>| {
            out.clear();
            out.extend((0..k).map(|j| {
                if distance(x, &e[j * dim..(j + 1) * dim], n_agents) < self.bandwidth {
                    boltzmann[j]
                } else {
                    0.0
                }
            }));
        };
        let mut w = Vec::with_capacity(k);
        let mut converged: Vec<Vec<f32>> = Vec::with_capacity(k);
        let mut mass = Vec::with_capacity(k);
        for seed in 0..k {
            let mut x = e[seed * dim..(seed + 1) * dim].to_vec();
            let mut next = vec![0f32; dim];
            for _ in 0..self.max_iters {
                weights_at(&x, &mut w);
                let total: f32 = w.iter().sum();
                if total <= 0.0 {
                    break;
                }
                next.fill(0.0);
                for (j, &wj) in w.iter().enumerate().filter(|(_, &wj)| wj > 0.0) {
                    for (n, v) in next.iter_mut().zip(&e[j * dim..(j + 1) * dim]) {
                        *n += wj * v;
                    }
                }
                next.iter_mut().for_each(|n| *n /= total);
                let shift = distance(&x, &next, n_agents);
                std::mem::swap(&mut x, &mut next);
                if shift < self.tol {
                    break;
                }
            }
            weights_at(&x, &mut w);
            mass.push(w.iter().sum::<f32>());
            converged.push(x);
        }
        // Merge, densest converged points first (ties by coordinates): order-independent.
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| mass[b].total_cmp(&mass[a]).then_with(|| lexicographic(&converged[a], &converged[b])));
        let mut reps: Vec<usize> = Vec::new();
        let mut seed_mode = vec![0usize; k];
        for &s in &order {
            match reps.iter().position(|&r| distance(&converged[r], &converged[s], n_agents) < self.merge_radius) {
                Some(m) => seed_mode[s] = m,
                None => {
                    seed_mode[s] = reps.len();
                    reps.push(s);
                }
            }
        }
        let len = n_agents * n_steps * 2;
        let mut modes: Vec<Mode> = reps
            .iter()
            .enumerate()
            .map(|(m, &r)| {
                weights_at(&converged[r], &mut w);
                let total: f32 = w.iter().sum::<f32>().max(f32::MIN_POSITIVE);
                let mut trajectory = vec![0f32; len];
                for (j, &wj) in w.iter().enumerate().filter(|(_, &wj)| wj > 0.0) {
                    for (t, v) in trajectory.iter_mut().zip(&trajectories[j * len..(j + 1) * len]) {
                        *t += wj * v / total;
                    }
                }
                let members: Vec<usize> = (0..k).filter(|&s| seed_mode[s] == m).collect();
                let score = members.iter().map(|&s| scores[s]).fold(f32::NEG_INFINITY, f32::max);
                Mode { trajectory, endpoint: converged[r].clone(), members, score }
            })
            .collect();
        // Modes by score, then endpoint; relabel the candidates to match.
        let mut mode_order: Vec<usize> = (0..modes.len()).collect();
        mode_order.sort_by(|&a, &b| {
            modes[b]
                .score
                .total_cmp(&modes[a].score)
                .then_with(|| lexicographic(&modes[a].endpoint, &modes[b].endpoint))
        });
        let mut new_index = vec![0usize; modes.len()];
        for (new, &old) in mode_order.iter().enumerate() {
            new_index[old] = new;
        }
        let labels = seed_mode.iter().map(|&m| new_index[m]).collect();
        let mut sorted = Vec::with_capacity(modes.len());
        for &old in &mode_order {
            sorted.push(std::mem::replace(
                &mut modes[old],
                Mode { trajectory: vec![], endpoint: vec![], members: vec![], score: 0.0 },
            ));
        }
        Ok(MeanShiftResult { modes: sorted, labels, converged })
    }
}

fn lexicographic(a: &[f32], b: &[f32]) -> std::cmp::Ordering {
    a.iter().zip(b).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
}

/// Checks shapes and values of Mean Shift or labelling inputs.
pub(crate) fn check_inputs(trajectories: &[f32], scores: &[f32], n_agents: usize, n_steps: usize) -> Result<()> {
    let k = scores.len();
    if k == 0 {
        return Err(Error::Empty("no candidate trajectories (K = 0)"));
    }
    let expected = k * n_agents * n_steps * 2;
    if trajectories.len() != expected || n_agents == 0 || n_steps == 0 {
        return Err(Error::Shape {
            what: "trajectories",
            expected,
            got: trajectories.len(),
            shape: format!("[{k} candidates, {n_agents} agents, {n_steps} steps, 2]"),
        });
    }
    if let Some((index, &value)) = trajectories.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NotFinite { what: "trajectories", index, value });
    }
    if let Some((index, &value)) = scores.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NotFinite { what: "scores", index, value });
    }
    Ok(())
}

/// Endpoints of every candidate, `[K, I * 2]`.
pub(crate) fn endpoints(trajectories: &[f32], k: usize, n_agents: usize, n_steps: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(k * n_agents * 2);
    for c in 0..k {
        for a in 0..n_agents {
            let at = ((c * n_agents + a) * n_steps + n_steps - 1) * 2;
            out.extend_from_slice(&trajectories[at..at + 2]);
        }
    }
    out
}

/// DESIGN's distance: the mean over agents of the Euclidean distance between endpoints.
pub fn distance(a: &[f32], b: &[f32], n_agents: usize) -> f32 {
    let sum: f32 = (0..n_agents).map(|i| (a[2 * i] - b[2 * i]).hypot(a[2 * i + 1] - b[2 * i + 1])).sum();
    sum / n_agents as f32
}
