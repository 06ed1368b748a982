//! K weighted joint samples and the distance between two of them.

use crate::error::{Error, Result};

/// K joint trajectory samples of I agents over T steps, with a weight each.
///
/// # Shapes
/// - `trajectories`: `[n_samples, n_agents, n_steps, 2]` (x, y), row-major.
/// - `weights`: `[n_samples]`, finite and non-negative (probabilities or any scores >= 0).
#[derive(Debug, Clone, Copy)]
pub struct JointSamples<'a> {
    trajectories: &'a [f32],
    weights: &'a [f32],
    n_samples: usize,
    n_agents: usize,
    n_steps: usize,
}

impl<'a> JointSamples<'a> {
    /// Checks shapes and values.
    pub fn new(trajectories: &'a [f32], weights: &'a [f32], n_agents: usize, n_steps: usize) -> Result<Self> {
        let n_samples = weights.len();
        let expected = n_samples * n_agents * n_steps * 2;
        if trajectories.len() != expected || n_agents == 0 || n_steps == 0 {
            return Err(Error::Shape {
                what: "trajectories",
                expected,
                got: trajectories.len(),
                shape: format!("[{n_samples} samples, {n_agents} agents, {n_steps} steps, 2]"),
            });
        }
        if let Some((index, &value)) = weights.iter().enumerate().find(|(_, w)| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::BadWeight { index, value });
        }
        if let Some((index, &value)) = trajectories.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Error::BadCoordinate { index, value });
        }
        Ok(Self { trajectories, weights, n_samples, n_agents, n_steps })
    }

    /// K.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// I.
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// T.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// The weights, `[K]`.
    pub fn weights(&self) -> &'a [f32] {
        self.weights
    }

    /// Sample `k`'s trajectory, `[I, T, 2]`.
    pub fn trajectory(&self, k: usize) -> &'a [f32] {
        let len = self.n_agents * self.n_steps * 2;
        &self.trajectories[k * len..(k + 1) * len]
    }

    /// Endpoint `(x, y)` of agent `i` in sample `k`.
    pub fn endpoint(&self, k: usize, i: usize) -> [f32; 2] {
        let at = ((k * self.n_agents + i) * self.n_steps + self.n_steps - 1) * 2;
        [self.trajectories[at], self.trajectories[at + 1]]
    }

    /// The distance DESIGN 5.2 uses everywhere: the mean over agents of the Euclidean
    /// distance between the two samples' endpoints (m).
    pub fn endpoint_distance(&self, a: usize, b: usize) -> f32 {
        let sum: f32 = (0..self.n_agents)
            .map(|i| {
                let (p, q) = (self.endpoint(a, i), self.endpoint(b, i));
                (p[0] - q[0]).hypot(p[1] - q[1])
            })
            .sum();
        sum / self.n_agents as f32
    }

    /// Sample indices by weight, highest first; equal weights keep index order.
    pub fn by_weight(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.n_samples).collect();
        order.sort_by(|&a, &b| self.weights[b].total_cmp(&self.weights[a]).then(a.cmp(&b)));
        order
    }
}

/// The chosen samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Indices into the K samples, in the order chosen.
    pub indices: Vec<usize>,
    /// Their weights renormalised to sum to 1 (uniform when they sum to 0), `[indices.len()]`.
    pub weights: Vec<f32>,
}

impl Selection {
    /// Builds a selection from chosen indices, renormalising their weights.
    pub fn from_indices(samples: &JointSamples, indices: Vec<usize>) -> Self {
        let total: f32 = indices.iter().map(|&k| samples.weights[k]).sum();
        let weights = if total > 0.0 {
            indices.iter().map(|&k| samples.weights[k] / total).collect()
        } else {
            vec![1.0 / indices.len().max(1) as f32; indices.len()]
        };
        Self { indices, weights }
    }
}
