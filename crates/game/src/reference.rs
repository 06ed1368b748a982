//! A straightforward Mean Shift, for tests and as the benchmark's baseline: the iterate
//! is a full joint trajectory, updated in full every iteration, with no tricks. Same
//! mathematics as [`crate::MeanShift::fit`], so the same modes. Its weights are relative
//! to each window's best score (`exp(s_k - max over the window)`), which is the same
//! update as the fast path's scene-wide `exp(s_k - max s)` wherever those do not all
//! underflow; where they do (scores hundreds of nats apart), the fast path hands the fit
//! to this one.

use crate::error::{Error, Result};
use crate::mean_shift::{check_inputs, distance, MeanShift, MeanShiftResult, Mode};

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

/// The endpoints `[I * 2]` of one joint trajectory `[I, T, 2]`.
fn endpoint(trajectory: &[f32], n_agents: usize, n_steps: usize) -> Vec<f32> {
    (0..n_agents)
        .flat_map(|a| {
            let i = (a * n_steps + n_steps - 1) * 2;
            [trajectory[i], trajectory[i + 1]]
        })
        .collect()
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
    let end = |traj: &[f32]| endpoint(traj, n_agents, n_steps);
    let mut out = Vec::with_capacity(k);
    for seed in 0..k {
        let mut x = trajectories[seed * len..(seed + 1) * len].to_vec();
        for _ in 0..ms.max_iters() {
            evaluations += 1;
            let ex = end(&x);
            let inside: Vec<usize> = (0..k)
                .filter(|&j| distance(&ex, &end(&trajectories[j * len..(j + 1) * len]), n_agents) < ms.bandwidth())
                .collect();
            let Some(best) = inside.iter().map(|&j| scores[j]).reduce(f32::max) else { break };
            let mut next = vec![0f32; len];
            let mut total = 0f32;
            for &j in &inside {
                let w = (scores[j] - best).exp();
                total += w;
                for (n, v) in next.iter_mut().zip(&trajectories[j * len..(j + 1) * len]) {
                    *n += w * v;
                }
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

/// The reference converged points grouped into modes by the rules [`MeanShift::fit`]
/// documents, written here on their own (plain loops, no shared code with the fast
/// path's grouping): bit-identical points are one; distinct points, densest window first
/// (ties by coordinates), join the first earlier representative within the merge radius
/// or start a mode; a mode's score is its best member's and modes are ordered by score
/// (ties by the representative's coordinates); its trajectory is the kernel-weighted mean
/// of the candidates in its representative's window.
pub fn reference_fit(
    ms: &MeanShift,
    trajectories: &[f32],
    scores: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> Result<MeanShiftResult> {
    let (converged, evaluations) = climb(ms, trajectories, scores, n_agents, n_steps)?;
    let k = scores.len();
    let len = n_agents * n_steps * 2;
    let end = |j: usize| endpoint(&trajectories[j * len..(j + 1) * len], n_agents, n_steps);
    // Each candidate's kernel weight in the window at `point` relative to the window's
    // best (0 outside), and the window's log-mass `ln sum exp(s_j)` (what orders merging;
    // `-inf` for an empty window).
    let window = |point: &[f32]| -> (Vec<f32>, f64) {
        let inside: Vec<bool> = (0..k).map(|j| distance(point, &end(j), n_agents) < ms.bandwidth()).collect();
        let best = (0..k).filter(|&j| inside[j]).map(|j| scores[j]).fold(f32::NEG_INFINITY, f32::max);
        let w: Vec<f32> = (0..k).map(|j| if inside[j] { (scores[j] - best).exp() } else { 0.0 }).collect();
        let sum: f64 = w.iter().map(|&v| f64::from(v)).sum();
        (w, f64::from(best) + sum.ln())
    };
    let order_points = |a: &[f32], b: &[f32]| {
        a.iter().zip(b).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
    };
    // Distinct converged points (by their bits), in seed order, and each seed's.
    let mut distinct: Vec<&[f32]> = Vec::new();
    let mut seed_point = Vec::with_capacity(k);
    for point in &converged {
        let same = |p: &&[f32]| p.iter().zip(point).all(|(a, b)| a.to_bits() == b.to_bits());
        match distinct.iter().position(same) {
            Some(p) => seed_point.push(p),
            None => {
                seed_point.push(distinct.len());
                distinct.push(point);
            }
        }
    }
    let mass: Vec<f64> = distinct.iter().map(|p| window(p).1).collect();
    let mut by_mass: Vec<usize> = (0..distinct.len()).collect();
    by_mass.sort_by(|&a, &b| mass[b].total_cmp(&mass[a]).then_with(|| order_points(distinct[a], distinct[b])));
    let mut reps: Vec<usize> = Vec::new();
    let mut point_group = vec![0; distinct.len()];
    for &p in &by_mass {
        match reps.iter().position(|&r| distance(distinct[r], distinct[p], n_agents) < ms.merge_radius()) {
            Some(g) => point_group[p] = g,
            None => {
                point_group[p] = reps.len();
                reps.push(p);
            }
        }
    }
    let group_score = |g: usize| -> f32 {
        (0..k).filter(|&s| point_group[seed_point[s]] == g).map(|s| scores[s]).fold(f32::NEG_INFINITY, f32::max)
    };
    let mut by_score: Vec<usize> = (0..reps.len()).collect();
    by_score.sort_by(|&a, &b| {
        group_score(b).total_cmp(&group_score(a)).then_with(|| order_points(distinct[reps[a]], distinct[reps[b]]))
    });
    let labels: Vec<usize> =
        (0..k).map(|s| by_score.iter().position(|&g| g == point_group[seed_point[s]]).expect("a group")).collect();
    let modes = by_score
        .iter()
        .enumerate()
        .map(|(rank, &g)| {
            let (weights, _) = window(distinct[reps[g]]);
            let total: f32 = weights.iter().sum();
            let mut trajectory = vec![0f32; len];
            for (j, &w) in weights.iter().enumerate() {
                for (t, v) in trajectory.iter_mut().zip(&trajectories[j * len..(j + 1) * len]) {
                    *t += w / total * v;
                }
            }
            (total > 0.0 && trajectory.iter().all(|v| v.is_finite())).then(|| Mode {
                trajectory,
                endpoint: distinct[reps[g]].to_vec(),
                members: (0..k).filter(|&s| labels[s] == rank).collect(),
                score: group_score(g),
            })
        })
        .collect::<Option<Vec<Mode>>>();
    let converged = converged.concat();
    match modes {
        Some(modes) if converged.iter().all(|v| v.is_finite()) => {
            Ok(MeanShiftResult { modes, labels, converged, window_evaluations: evaluations })
        }
        // Finite inputs, yet a sum overflowed or a window lost its own points to f32.
        _ => Err(Error::Magnitude {
            what: "trajectories",
            largest: trajectories.iter().fold(0f32, |m, v| m.max(v.abs())),
            bandwidth: ms.bandwidth(),
        }),
    }
}
