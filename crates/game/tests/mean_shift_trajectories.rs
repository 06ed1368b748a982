//! Mean Shift's mode trajectories over long trajectories (the vector blocks of the
//! formation), and bad values inside them.

use nashformer_game::*;

fn lcg(state: &mut u64) -> f32 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

/// `k` candidates of `n_agents` agents over `n_steps` steps: endpoints in three
/// clusters 30 m apart and 3 m wide (so with a 10 m bandwidth no candidate lies near a
/// window's edge), paths bending on the way; random scores.
fn scene(seed: u64, k: usize, n_agents: usize, n_steps: usize) -> (Vec<f32>, Vec<f32>) {
    let mut s = seed;
    let mut traj = Vec::with_capacity(k * n_agents * n_steps * 2);
    for c in 0..k {
        let cluster = (c % 3) as f32;
        for a in 0..n_agents {
            let end = [30.0 * cluster + 3.0 * lcg(&mut s), 5.0 * a as f32 + 3.0 * lcg(&mut s)];
            let bend = 4.0 * (lcg(&mut s) - 0.5);
            for t in 1..=n_steps {
                let f = t as f32 / n_steps as f32;
                traj.extend_from_slice(&[f * end[0], f * end[1] + bend * f * (1.0 - f)]);
            }
        }
    }
    let scores = (0..k).map(|_| 3.0 * lcg(&mut s)).collect();
    (traj, scores)
}

/// A mode's trajectory, computed here in f64 from the definition: the Boltzmann-weighted
/// mean (weights `exp(A_j - max A)`) of the trajectories whose endpoints lie within
/// the bandwidth of the mode's endpoint (mean over agents of the Euclidean distances).
fn expected(traj: &[f32], scores: &[f32], endpoint: &[f32], n_agents: usize, n_steps: usize, b: f64) -> Vec<f64> {
    let len = n_agents * n_steps * 2;
    let best = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let (mut sum, mut mass) = (vec![0f64; len], 0f64);
    for (j, &score) in scores.iter().enumerate() {
        let d: f64 = (0..n_agents)
            .map(|a| {
                let at = j * len + (a * n_steps + n_steps - 1) * 2;
                let dx = traj[at] as f64 - endpoint[2 * a] as f64;
                let dy = traj[at + 1] as f64 - endpoint[2 * a + 1] as f64;
                (dx * dx + dy * dy).sqrt()
            })
            .sum::<f64>()
            / n_agents as f64;
        if d < b {
            let w = (score as f64 - best).exp();
            mass += w;
            for (s, &v) in sum.iter_mut().zip(&traj[j * len..(j + 1) * len]) {
                *s += w * v as f64;
            }
        }
    }
    sum.iter().map(|s| s / mass).collect()
}

/// Trajectory lengths of 80 steps (whole vectors), 7 (values past the last whole
/// vector) and 3 (shorter than a vector), for one and two agents, each input placed at
/// all 16 positions in a cache line: every mode's trajectory is the weighted mean of its
/// window within 1e-4 m, and bitwise the same at every position and on the baseline
/// build.
#[test]
fn mode_trajectories_are_the_weighted_means_of_their_windows() {
    let ms = MeanShift::params(10.0).check().unwrap();
    for n_agents in 1..=2 {
        for n_steps in [80, 7, 3] {
            let (traj, scores) = scene(5 * n_steps as u64 + n_agents as u64, 45, n_agents, n_steps);
            let first = ms.fit(&traj, &scores, n_agents, n_steps).unwrap();
            assert_eq!(first.modes.len(), 3, "{n_agents} agents, {n_steps} steps");
            for mode in &first.modes {
                let want = expected(&traj, &scores, &mode.endpoint, n_agents, n_steps, 10.0);
                for (t, (&got, &want)) in mode.trajectory.iter().zip(&want).enumerate() {
                    assert!(
                        (got as f64 - want).abs() < 1e-4,
                        "{n_agents} agents, {n_steps} steps, value {t}: {got} vs {want}"
                    );
                }
            }
            let bits = |fit: &MeanShiftResult| {
                fit.modes.iter().flat_map(|m| m.trajectory.iter().map(|v| v.to_bits())).collect::<Vec<_>>()
            };
            let baseline = ms.fit_baseline(&traj, &scores, n_agents, n_steps).unwrap();
            assert_eq!(bits(&first), bits(&baseline), "{n_agents} agents, {n_steps} steps: baseline");
            for shift in 1..16 {
                let mut buffer = vec![0f32; shift];
                buffer.extend_from_slice(&traj);
                let moved = ms.fit(&buffer[shift..], &scores, n_agents, n_steps).unwrap();
                assert_eq!(bits(&first), bits(&moved), "{n_agents} agents, {n_steps} steps, shift {shift}");
            }
        }
    }
}

/// A NaN or an infinity anywhere in a long trajectory is named by its index: inside a
/// window's trajectory (at its start, before and after the first vector boundary, in
/// the middle and at its end) and in a candidate that no window holds (a score so low
/// that its weight is 0), at every position in a cache line.
#[test]
fn a_bad_value_in_a_long_trajectory_is_named() {
    let ms = MeanShift::params(10.0).check().unwrap();
    let (n_agents, n_steps, k) = (2, 80, 20);
    let len = n_agents * n_steps * 2;
    let (traj, mut scores) = scene(3, k, n_agents, n_steps);
    // Candidate 7 weighs nothing: it is in no window.
    scores[7] = -1000.0;
    let at = |c: usize, i: usize| c * len + i;
    let places = [at(4, 0), at(4, 5), at(4, 13), at(4, 160), at(4, len - 1), at(7, 0), at(7, 200), at(k - 1, len - 1)];
    for shift in 0..16 {
        for (n, &index) in places.iter().enumerate() {
            let mut buffer = vec![0f32; shift];
            buffer.extend_from_slice(&traj);
            buffer[shift + index] = if n % 2 == 0 { f32::NAN } else { f32::INFINITY };
            let err = ms.fit(&buffer[shift..], &scores, n_agents, n_steps).unwrap_err();
            assert!(
                matches!(err, Error::NotFinite { what: "trajectories", index: i, .. } if i == index),
                "shift {shift}, index {index}: {err}"
            );
        }
    }
    // Finite values whose weighted sums overflow (every point but the last two of each
    // candidate) are named as such, not returned as infinite modes.
    let huge: Vec<f32> = traj.iter().enumerate().map(|(i, &v)| if i % len < len - 4 { 3.0e38 } else { v }).collect();
    let err = ms.fit(&huge, &scores, n_agents, n_steps).unwrap_err();
    assert!(matches!(err, Error::Magnitude { what: "trajectories", .. }), "{err}");
}
