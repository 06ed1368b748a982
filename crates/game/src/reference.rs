//! A straightforward Mean Shift, for tests and as the benchmark's baseline: the iterate
//! is a full joint trajectory, updated in full every iteration, with no tricks. Same
//! mathematics as [`crate::MeanShift::fit`], so the same modes.

use crate::error::Result;
use crate::mean_shift::{check_inputs, distance, MeanShift, MeanShiftResult};

/// Runs the reference Mean Shift: returns each seed's converged endpoint `[K][I * 2]`.
///
/// # Shapes
/// - `trajectories`: `[K, I, T, 2]`; `scores`: `[K]`.
pub fn reference_converged(
    ms: &MeanShift,
    trajectories: &[f32],
    scores: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> Result<Vec<Vec<f32>>> {
    Ok(climb(ms, trajectories, scores, n_agents, n_steps)?.0)
}

/// The converged endpoints and the number of window evaluations made.
fn climb(
    ms: &MeanShift,
    trajectories: &[f32],
    scores: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> Result<(Vec<Vec<f32>>, usize)> {
    check_inputs(trajectories, scores, n_agents, n_steps)?;
    let mut evaluations = 0;
    let k = scores.len();
    let len = n_agents * n_steps * 2;
    let end = |traj: &[f32]| -> Vec<f32> {
        (0..n_agents)
            .flat_map(|a| {
                let i = (a * n_steps + n_steps - 1) * 2;
                [traj[i], traj[i + 1]]
            })
            .collect()
    };
    let best = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut out = Vec::with_capacity(k);
    for seed in 0..k {
        let mut x = trajectories[seed * len..(seed + 1) * len].to_vec();
        for _ in 0..ms.max_iters() {
            evaluations += 1;
            let ex = end(&x);
            let mut next = vec![0f32; len];
            let mut total = 0f32;
            for j in 0..k {
                let candidate = &trajectories[j * len..(j + 1) * len];
                if distance(&ex, &end(candidate), n_agents) < ms.bandwidth() {
                    let w = (scores[j] - best).exp();
                    total += w;
                    for (n, v) in next.iter_mut().zip(candidate) {
                        *n += w * v;
                    }
                }
            }
            if total <= 0.0 {
                break;
            }
            next.iter_mut().for_each(|n| *n /= total);
            let shift = distance(&ex, &end(&next), n_agents);
            x = next;
            if shift < ms.tol() {
                break;
            }
        }
        out.push(end(&x));
    }
    Ok((out, evaluations))
}

/// The reference converged points grouped into modes as [`MeanShift::fit`] does.
pub fn reference_fit(
    ms: &MeanShift,
    trajectories: &[f32],
    scores: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> Result<MeanShiftResult> {
    let (converged, evaluations) = climb(ms, trajectories, scores, n_agents, n_steps)?;
    ms.group(trajectories, scores, n_agents, n_steps, converged.concat(), evaluations)
}
