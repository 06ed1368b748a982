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

    /// The most iterations per seed.
    pub fn max_iters(&self) -> usize {
        self.max_iters
    }

    /// The convergence tolerance (m).
    pub fn tol(&self) -> f32 {
        self.tol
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
        check_inputs(trajectories, scores, n_agents, n_steps)?;
        let converged = self.converge(&endpoints(trajectories, scores.len(), n_agents, n_steps), scores, n_agents);
        self.modes_from(trajectories, scores, n_agents, n_steps, converged)
    }

    /// Runs Mean Shift on many scenes in parallel (rayon), one result per scene.
    pub fn fit_many(
        &self,
        scenes: &[(&[f32], &[f32])],
        n_agents: usize,
        n_steps: usize,
    ) -> Vec<Result<MeanShiftResult>> {
        use rayon::prelude::*;
        scenes.par_iter().map(|(t, s)| self.fit(t, s, n_agents, n_steps)).collect()
    }

    /// The hot loop: every seed climbs on the endpoints (`[K, I * 2]`), all seeds together;
    /// converged seeds are frozen. Endpoints are laid out per agent and coordinate
    /// (structure of arrays), scores exponentiated once, and no allocation happens inside
    /// the iterations. Returns each seed's converged endpoint `[K][I * 2]`.
    pub(crate) fn converge(&self, e: &[f32], scores: &[f32], n_agents: usize) -> Vec<Vec<f32>> {
        let k = scores.len();
        let dim = n_agents * 2;
        let kernel = Kernel::new(e, scores, n_agents, self.bandwidth);
        let mut x: Vec<f32> = e.to_vec();
        let mut active: Vec<usize> = (0..k).collect();
        let (mut dist, mut w) = (vec![0f32; k], vec![0f32; k]);
        let mut next = vec![0f32; dim];
        for _ in 0..self.max_iters {
            if active.is_empty() {
                break;
            }
            let mut still = 0;
            for idx in 0..active.len() {
                let s = active[idx];
                let xs = &mut x[s * dim..(s + 1) * dim];
                let total = kernel.weights(xs, &mut dist, &mut w);
                if total <= 0.0 {
                    continue;
                }
                kernel.mean(&w, total, &mut next);
                let shift = distance(xs, &next, n_agents);
                xs.copy_from_slice(&next);
                if shift >= self.tol {
                    active[still] = s;
                    still += 1;
                }
            }
            active.truncate(still);
        }
        x.chunks(dim).map(<[f32]>::to_vec).collect()
    }

    /// Groups converged points into modes (see the module doc) and forms each mode's
    /// full trajectory once from the weights at its point.
    pub(crate) fn modes_from(
        &self,
        trajectories: &[f32],
        scores: &[f32],
        n_agents: usize,
        n_steps: usize,
        converged: Vec<Vec<f32>>,
    ) -> Result<MeanShiftResult> {
        let k = scores.len();
        let kernel = Kernel::new(&endpoints(trajectories, k, n_agents, n_steps), scores, n_agents, self.bandwidth);
        let (mut dist, mut w) = (vec![0f32; k], vec![0f32; k]);
        let mass: Vec<f32> = converged.iter().map(|x| kernel.weights(x, &mut dist, &mut w)).collect();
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
                let total = kernel.weights(&converged[r], &mut dist, &mut w).max(f32::MIN_POSITIVE);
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

/// The Boltzmann-weighted flat kernel over K candidates' endpoints, laid out as a
/// structure of arrays for the inner loops.
pub(crate) struct Kernel {
    /// Coordinate `c` of agent `a` of candidate `j` at `soa[(2 a + c) k + j]`.
    soa: Vec<f32>,
    boltzmann: Vec<f32>,
    k: usize,
    n_agents: usize,
    /// The bandwidth times I: sums of per-agent distances are compared, no division.
    limit: f32,
}

impl Kernel {
    pub(crate) fn new(e: &[f32], scores: &[f32], n_agents: usize, bandwidth: f32) -> Self {
        let k = scores.len();
        let dim = n_agents * 2;
        let mut soa = vec![0f32; dim * k];
        for j in 0..k {
            for d in 0..dim {
                soa[d * k + j] = e[j * dim + d];
            }
        }
        let best = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let boltzmann = scores.iter().map(|&a| (a - best).exp()).collect();
        Self { soa, boltzmann, k, n_agents, limit: bandwidth * n_agents as f32 }
    }

    /// The weights at point `x` (`[I * 2]`) into `w` (`[K]`, `dist` is scratch); returns their sum.
    #[inline]
    pub(crate) fn weights(&self, x: &[f32], dist: &mut [f32], w: &mut [f32]) -> f32 {
        let k = self.k;
        dist.fill(0.0);
        for a in 0..self.n_agents {
            let (px, py) = (x[2 * a], x[2 * a + 1]);
            let (cx, cy) = (&self.soa[(2 * a) * k..(2 * a + 1) * k], &self.soa[(2 * a + 1) * k..(2 * a + 2) * k]);
            for ((d, &qx), &qy) in dist.iter_mut().zip(cx).zip(cy) {
                let (dx, dy) = (qx - px, qy - py);
                *d += (dx * dx + dy * dy).sqrt();
            }
        }
        let limit = self.limit;
        let mut total = 0f32;
        for ((wj, &d), &b) in w.iter_mut().zip(dist.iter()).zip(&self.boltzmann) {
            *wj = if d < limit { b } else { 0.0 };
            total += *wj;
        }
        total
    }

    /// The weighted mean of the endpoints under `w` into `out` (`[I * 2]`).
    #[inline]
    pub(crate) fn mean(&self, w: &[f32], total: f32, out: &mut [f32]) {
        let k = self.k;
        for (c, o) in out.iter_mut().enumerate() {
            let coords = &self.soa[c * k..(c + 1) * k];
            *o = coords.iter().zip(w).map(|(v, wj)| v * wj).sum::<f32>() / total;
        }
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
    let sum: f32 = (0..n_agents)
        .map(|i| {
            let (dx, dy) = (a[2 * i] - b[2 * i], a[2 * i + 1] - b[2 * i + 1]);
            (dx * dx + dy * dy).sqrt()
        })
        .sum();
    sum / n_agents as f32
}
