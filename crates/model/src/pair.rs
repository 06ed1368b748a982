//! The two targets' paths of one joint mode against each other (DESIGN 4, the decoder's
//! pair features): where the paths come closest, when each agent gets there, and how close
//! the agents come at the same time.
//!
//! Who passes a conflict point first, and by how much, is what a joint mode is about; the
//! pair attention of the decoder mixes the two agents' queries, but the geometry of their
//! paths is left for it to work out from embeddings. These features give it directly,
//! computed from the previous layer's predicted paths (detached; for the first layer the
//! reference paths), so that a later layer can time the agent that yields against the one
//! that passes.

use crate::reference::STEP_SECONDS;

/// Values per view and query: see [`pair_features`].
pub const PAIR_FEATURES: usize = 8;

/// Future steps between the path points compared (0.2 s).
pub const PAIR_STRIDE: usize = 2;

/// Distances in units of this many metres, and capped at [`DISTANCE_CAP`] of them.
const DISTANCE_UNIT: f32 = 10.0;
/// The cap on distance features, in [`DISTANCE_UNIT`]s (50 m).
const DISTANCE_CAP: f32 = 5.0;
/// Path lengths in units of this many metres.
const LENGTH_UNIT: f32 = 50.0;

/// The future steps compared, besides the current position: every [`PAIR_STRIDE`]-th,
/// ending at the last of `f`.
fn sampled_steps(f: usize) -> Vec<usize> {
    ((f - 1) % PAIR_STRIDE..f).step_by(PAIR_STRIDE).collect()
}

/// Fills `points` with the compared points of a path (`[F, 2]` flat): the agent's
/// current position (the origin of its frame) and each of `steps`, moved by `to_frame`.
fn sample_into(points: &mut Vec<[f32; 2]>, path: &[f32], steps: &[usize], to_frame: impl Fn([f32; 2]) -> [f32; 2]) {
    points.clear();
    points.push(to_frame([0.0, 0.0]));
    points.extend(steps.iter().map(|&t| to_frame([path[2 * t], path[2 * t + 1]])));
}

/// Length of the sampled path up to (and including) point `i`.
fn length_to(points: &[[f32; 2]], i: usize) -> f32 {
    points[..=i].windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
}

/// The pair features of every view and joint mode. For view `v` (own agent) and its
/// partner `v ^ 1` (the other target), with the partner's path of the same mode moved
/// into `v`'s frame by `other_pose`:
///
/// 0. the paths' closest approach regardless of time, `min_ij |P_i - Q_j|`, in 10 m
///    (capped at 5);
/// 1. when the own agent reaches its point of it (s / horizon);
/// 2. when the other does (s / horizon);
/// 3. 2 minus 1 (positive: the own agent gets there first);
/// 4. the agents' closest approach at the same time, `min_t |P_t - Q_t|`, in 10 m
///    (capped at 5);
/// 5. when (s / horizon);
/// 6. the own path's length to its closest-approach point (in 50 m);
/// 7. the other's (in 50 m).
///
/// Points are the current positions and every second step; a tie goes to the earliest
/// own point, then the earliest other point.
///
/// # Shapes
/// - `paths`: `[V, K, F, 2]` flat (each view's own agent's path in its frame, `V` even,
///   views `2b` and `2b + 1` the two targets of scene `b`); `other_pose`: `[V, 4]` flat
///   (the other target's x, y, sin and cos of heading in the view's frame); returns
///   `[V, K, PAIR_FEATURES]` flat
pub fn pair_features(paths: &[f32], other_pose: &[f32], k: usize, f: usize) -> Vec<f32> {
    let v = other_pose.len() / 4;
    let horizon = f as f32 * STEP_SECONDS;
    let steps = sampled_steps(f);
    // Seconds from now to each compared point, over the horizon.
    let times: Vec<f32> =
        std::iter::once(0.0).chain(steps.iter().map(|&t| (t + 1) as f32 * STEP_SECONDS)).map(|s| s / horizon).collect();
    let (mut own, mut moved) = (Vec::with_capacity(times.len()), Vec::with_capacity(times.len()));
    let d2 = |a: [f32; 2], b: [f32; 2]| {
        let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
        dx * dx + dy * dy
    };
    let mut out = vec![0f32; v * k * PAIR_FEATURES];
    for view in 0..v {
        let partner = view ^ 1;
        let pose = &other_pose[view * 4..view * 4 + 4];
        let (x, y, sin, cos) = (pose[0], pose[1], pose[2], pose[3]);
        for q in 0..k {
            sample_into(&mut own, &paths[(view * k + q) * f * 2..][..f * 2], &steps, |p| p);
            sample_into(&mut moved, &paths[(partner * k + q) * f * 2..][..f * 2], &steps, |p| {
                [x + cos * p[0] - sin * p[1], y + sin * p[0] + cos * p[1]]
            });
            let (mut best, mut bi, mut bj) = (f32::INFINITY, 0, 0);
            for (i, &p) in own.iter().enumerate() {
                for (j, &o) in moved.iter().enumerate() {
                    let d = d2(p, o);
                    if d < best {
                        (best, bi, bj) = (d, i, j);
                    }
                }
            }
            let (mut same, mut st) = (f32::INFINITY, 0);
            for (t, (&p, &o)) in own.iter().zip(&moved).enumerate() {
                let d = d2(p, o);
                if d < same {
                    (same, st) = (d, t);
                }
            }
            let row = &mut out[(view * k + q) * PAIR_FEATURES..][..PAIR_FEATURES];
            row.copy_from_slice(&[
                (best.sqrt() / DISTANCE_UNIT).min(DISTANCE_CAP),
                times[bi],
                times[bj],
                times[bj] - times[bi],
                (same.sqrt() / DISTANCE_UNIT).min(DISTANCE_CAP),
                times[st],
                length_to(&own, bi) / LENGTH_UNIT,
                length_to(&moved, bj) / LENGTH_UNIT,
            ]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight path along +x at `speed` m/s from the origin, `f` steps.
    fn straight(speed: f32, f: usize) -> Vec<f32> {
        (1..=f).flat_map(|t| [speed * t as f32 * STEP_SECONDS, 0.0]).collect()
    }

    #[test]
    fn two_agents_crossing_at_right_angles_meet_where_their_paths_do() {
        // Agent A at the origin heading +x at 10 m/s; agent B at (30, -20) heading +y
        // (pi / 2) at 5 m/s. Their paths cross at (30, 0): A gets there at 3.0 s after 30 m,
        // B at 4.0 s after 20 m (both on the sampled grid of 0.2 s). At the same time their
        // distance is |(10t - 30, 5t - 20)|, least at t = (300 + 100) / 125 = 3.2 s, where it
        // is |(2, -4)| = 4.472 m.
        let f = 80;
        let (k, mut paths) = (1, straight(10.0, f));
        paths.extend(straight(5.0, f));
        // View 0 sees B at (30, -20) heading +y; view 1 (B's frame, B heading +x) sees A at
        // (20, 30) heading -y (sin -1, cos 0).
        let pose = [30.0, -20.0, 1.0, 0.0, 20.0, 30.0, -1.0, 0.0];
        let out = pair_features(&paths, &pose, k, f);
        let a = &out[..PAIR_FEATURES];
        let want_a = [0.0, 3.0 / 8.0, 4.0 / 8.0, 1.0 / 8.0, 0.4472, 3.2 / 8.0, 30.0 / 50.0, 20.0 / 50.0];
        for (i, (got, want)) in a.iter().zip(want_a).enumerate() {
            assert!((got - want).abs() < 1e-4, "feature {i}: {got} against {want}");
        }
        // B's view is A's with the roles swapped.
        let b = &out[PAIR_FEATURES..];
        let want_b = [0.0, 4.0 / 8.0, 3.0 / 8.0, -1.0 / 8.0, 0.4472, 3.2 / 8.0, 20.0 / 50.0, 30.0 / 50.0];
        for (i, (got, want)) in b.iter().zip(want_b).enumerate() {
            assert!((got - want).abs() < 1e-4, "feature {i}: {got} against {want}");
        }
    }

    #[test]
    fn distances_are_capped_and_every_mode_is_its_own() {
        // Scene 1: A and B drive parallel, 100 m apart (B at (0, 100) in A's frame, the
        // same heading). Mode 0: both at 10 m/s; mode 1: B stands still. Every distance is
        // over the 50 m cap; in mode 1 A is nearest B at its start (x = 0).
        let f = 80;
        let still = vec![0.0f32; f * 2];
        let mut paths = straight(10.0, f);
        paths.extend(straight(10.0, f));
        paths.extend(straight(10.0, f));
        paths.extend(&still);
        let pose = [0.0, 100.0, 0.0, 1.0, 0.0, -100.0, 0.0, 1.0];
        let out = pair_features(&paths, &pose, 2, f);
        for mode in 0..2 {
            let row = &out[mode * PAIR_FEATURES..(mode + 1) * PAIR_FEATURES];
            assert_eq!((row[0], row[4]), (DISTANCE_CAP, DISTANCE_CAP), "mode {mode}: {row:?}");
        }
        assert_eq!(out[PAIR_FEATURES + 1], 0.0);
        // Scene 2: B stands 10 m ahead of A, facing it (heading pi: sin 0, cos -1, from
        // either side); A drives into it at 10 m/s and is there at 1.0 s.
        let pose = [10.0, 0.0, 0.0, -1.0, 10.0, 0.0, 0.0, -1.0];
        let mut paths = straight(10.0, f);
        paths.extend(&still);
        let out = pair_features(&paths, &pose, 1, f);
        // A's view: its point at 1.0 s meets B's first (all of B's points are the same).
        let want_a = [0.0, 1.0 / 8.0, 0.0, -1.0 / 8.0, 0.0, 1.0 / 8.0, 10.0 / 50.0, 0.0];
        // B's view: its start meets A's point at 1.0 s.
        let want_b = [0.0, 0.0, 1.0 / 8.0, 1.0 / 8.0, 0.0, 1.0 / 8.0, 0.0, 10.0 / 50.0];
        for (view, want) in [want_a, want_b].into_iter().enumerate() {
            let row = &out[view * PAIR_FEATURES..(view + 1) * PAIR_FEATURES];
            for (i, (got, want)) in row.iter().zip(want).enumerate() {
                assert!((got - want).abs() < 1e-4, "view {view} feature {i}: {got} against {want}");
            }
        }
    }

    #[test]
    fn the_sampled_points_end_at_the_last_step() {
        let f = 80;
        let steps = sampled_steps(f);
        assert_eq!(steps.len(), f / PAIR_STRIDE);
        assert_eq!((steps[0], steps[steps.len() - 1]), (1, f - 1));
        let mut points = Vec::new();
        sample_into(&mut points, &straight(1.0, f), &steps, |p| p);
        assert_eq!(points.len(), 1 + f / PAIR_STRIDE);
        assert_eq!(points[0], [0.0, 0.0]);
        assert!((points[points.len() - 1][0] - 8.0).abs() < 1e-5);
        // An odd horizon starts at the first step.
        assert_eq!(sampled_steps(5), vec![0, 2, 4]);
    }
}
