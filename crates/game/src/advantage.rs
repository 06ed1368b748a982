//! Cumulative advantage of candidate joint trajectories (paper eq. 11):
//! `A(tau) = sum_t sum_i A^i(x_t, u_t)` over the two target agents, the other agents
//! following a constant-velocity extrapolation of their current state.

use candle_core::{Device, Tensor};
use nashformer_scene::Scenario;

use crate::features::{action, lane_index, state_features, Kinematic, STATE_DIM};
use crate::utility::UtilityModel;

fn kinematic(s: &nashformer_scene::ObjectState) -> Kinematic {
    Kinematic { x: s.x as f32, y: s.y as f32, heading: s.heading, speed: s.speed() }
}

/// The states along a path of positions starting after `start`, `dt` s apart: speed and
/// heading from the displacement to the next point (the last point keeps the previous).
fn path_states(start: &Kinematic, path: &[[f32; 2]], dt: f32) -> Vec<Kinematic> {
    let mut out = Vec::with_capacity(path.len() + 1);
    out.push(*start);
    let mut heading = start.heading;
    let mut points = vec![[start.x, start.y]];
    points.extend_from_slice(path);
    for t in 1..points.len() {
        let next = points.get(t + 1).copied();
        let (dx, dy) = match next {
            Some(n) => (n[0] - points[t][0], n[1] - points[t][1]),
            None => (points[t][0] - points[t - 1][0], points[t][1] - points[t - 1][1]),
        };
        let d = dx.hypot(dy);
        if d > 0.05 {
            heading = dy.atan2(dx);
        }
        out.push(Kinematic { x: points[t][0], y: points[t][1], heading, speed: d / dt });
    }
    out
}

/// Joint candidates given flat, `[K, 2, T, 2]` row-major, as [`cumulative_advantages`]
/// takes them: `[K][2][T]` positions.
pub fn joint_candidates(flat: &[f32], n_steps: usize) -> Vec<[Vec<[f32; 2]>; 2]> {
    let agent = |rows: &[f32]| -> Vec<[f32; 2]> { rows.chunks_exact(2).map(|p| [p[0], p[1]]).collect() };
    flat.chunks_exact(2 * n_steps * 2).map(|c| [agent(&c[..n_steps * 2]), agent(&c[n_steps * 2..])]).collect()
}

/// Cumulative advantages of K candidates for the target pair of `scenario`, from every
/// step ([`cumulative_advantages_every`] with `every = 1`).
///
/// # Shapes
/// - `candidates`: `[K][2][T]` world-frame positions of both targets at the `T` steps
///   after the current one (`dt` s apart); returns `[K]`.
pub fn cumulative_advantages(
    model: &UtilityModel,
    scenario: &Scenario,
    pair: [usize; 2],
    candidates: &[[Vec<[f32; 2]>; 2]],
    dt: f32,
    device: &Device,
) -> candle_core::Result<Vec<f32>> {
    cumulative_advantages_every(model, scenario, pair, candidates, dt, 1, device)
}

/// Cumulative advantages of K candidates, the sum over time taken from the steps
/// `t = 0, every, 2 every, ...` only, each standing for the `every` steps from it (its
/// advantages times `every`): an estimate of the full sum at `1 / every` of its cost. Each
/// scored step's state and action are those of the full sum (the action from the 10 Hz
/// difference to the next point), so `every = 1` is the sum over every step exactly.
/// Candidates may differ in length; each is scored over its own steps.
///
/// # Shapes
/// - `candidates`: `[K][2][T]` world-frame positions of both targets at the `T` steps
///   after the current one (`dt` s apart); returns `[K]`.
///
/// # Errors
/// Where `every` is 0.
pub fn cumulative_advantages_every(
    model: &UtilityModel,
    scenario: &Scenario,
    pair: [usize; 2],
    candidates: &[[Vec<[f32; 2]>; 2]],
    dt: f32,
    every: usize,
    device: &Device,
) -> candle_core::Result<Vec<f32>> {
    if every == 0 {
        candle_core::bail!("every = 0: must be at least 1 step between scored steps");
    }
    let now = scenario.current_time_index;
    let lanes = lane_index(scenario);
    let current: [Kinematic; 2] = pair.map(|i| kinematic(&scenario.tracks[i].states[now]));
    let previous: [Option<Kinematic>; 2] =
        pair.map(|i| now.checked_sub(1).map(|p| &scenario.tracks[i].states[p]).filter(|s| s.valid).map(kinematic));
    let others: Vec<Kinematic> = scenario
        .tracks
        .iter()
        .enumerate()
        .filter(|(i, t)| !pair.contains(i) && t.states[now].valid)
        .map(|(_, t)| kinematic(&t.states[now]))
        .collect();
    let extrapolate = |k: &Kinematic, steps: usize| {
        let d = k.speed * dt * steps as f32;
        Kinematic { x: k.x + d * k.heading.cos(), y: k.y + d * k.heading.sin(), ..*k }
    };
    let longest = candidates.iter().map(|c| c[0].len().min(c[1].len())).max().unwrap_or(0);
    // The other agents at each scored step `t` (at `t / every`): the same for every candidate.
    let rest: Vec<Vec<Kinematic>> =
        (0..longest).step_by(every).map(|t| others.iter().map(|k| extrapolate(k, t)).collect()).collect();
    let scored_rows = 2 * longest.div_ceil(every) * candidates.len();
    let mut features = Vec::with_capacity(scored_rows * STATE_DIM);
    let mut actions = Vec::with_capacity(scored_rows * 2);
    let mut rows_per_candidate = Vec::with_capacity(candidates.len());
    let cfg = model.config();
    for candidate in candidates {
        let states = [path_states(&current[0], &candidate[0], dt), path_states(&current[1], &candidate[1], dt)];
        let steps = states[0].len().min(states[1].len()) - 1;
        rows_per_candidate.push(2 * steps.div_ceil(every));
        for t in (0..steps).step_by(every) {
            for i in 0..2 {
                let me = &states[i][t];
                let prev = if t == 0 { previous[i] } else { Some(states[i][t - 1]) };
                state_features(me, prev.as_ref(), Some(&states[1 - i][t]), &rest[t / every], &lanes, dt, &mut features);
                actions.extend_from_slice(&cfg.clamp(action(me, &states[i][t + 1], dt)));
            }
        }
    }
    let n = actions.len() / 2;
    if n == 0 {
        return Ok(vec![0.0; candidates.len()]);
    }
    let x = Tensor::from_vec(features, (n, STATE_DIM), device)?;
    let u = Tensor::from_vec(actions, (n, 2), device)?;
    let a = model.advantage_values(&x, &u)?;
    let mut start = 0;
    Ok(rows_per_candidate
        .iter()
        .map(|&rows| {
            let sum: f32 = a[start..start + rows].iter().sum();
            start += rows;
            sum * every as f32
        })
        .collect())
}
