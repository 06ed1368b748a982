//! The first decoder layer's reference paths (DESIGN 4, outputs relative to the anchor).
//!
//! A query's positions are predicted as offsets from a path that already leaves the agent
//! along its heading at its current speed and ends at the query's anchor at the last
//! step: a quadratic Bezier curve from the agent (at the origin of its frame, heading +x)
//! through the control point `(max(a_x, 0) / 2, 0)` to the anchor `a`, walked with a
//! constant acceleration from the current speed `v0` that covers the chord `|a|` in the
//! horizon `T`, or, when `|a| < v0 T / 2` (the agent would have to reverse), a constant
//! deceleration that stops at the anchor.

/// Seconds between future steps.
pub const STEP_SECONDS: f32 = 0.1;

/// The share of the chord covered at time `t` (s): constant acceleration from `v0`
/// (m/s) that covers `chord` (m) in `horizon` (s), or a stop at `chord` when that would
/// need a reversal.
fn share_covered(t: f32, v0: f32, chord: f32, horizon: f32) -> f32 {
    if chord <= 1e-3 {
        return 1.0;
    }
    let v0 = v0.max(0.0);
    if chord >= 0.5 * v0 * horizon {
        let accel = 2.0 * (chord - v0 * horizon) / (horizon * horizon);
        ((v0 * t + 0.5 * accel * t * t) / chord).clamp(0.0, 1.0)
    } else {
        let stop = 2.0 * chord / v0;
        let left = (1.0 - t / stop).max(0.0);
        1.0 - left * left
    }
}

/// Reference paths of every view and query.
///
/// # Shapes
/// - `anchors`: `[V, K, 2]` flat (each view's own agent's anchor in its frame);
///   `speeds`: `[V]` (current speed, m/s); returns `[V, K, F, 2]` flat
pub fn reference_paths(anchors: &[f32], speeds: &[f32], n_future: usize) -> Vec<f32> {
    let n_views = speeds.len();
    let k = anchors.len() / (2 * n_views.max(1));
    let horizon = n_future as f32 * STEP_SECONDS;
    let mut out = Vec::with_capacity(n_views * k * n_future * 2);
    for (view, &v0) in speeds.iter().enumerate() {
        for q in 0..k {
            let (ax, ay) = (anchors[(view * k + q) * 2], anchors[(view * k + q) * 2 + 1]);
            let control = 0.5 * ax.max(0.0);
            let chord = ax.hypot(ay);
            for step in 0..n_future {
                let tau = share_covered((step + 1) as f32 * STEP_SECONDS, v0, chord, horizon);
                let (w1, w2) = (2.0 * (1.0 - tau) * tau, tau * tau);
                out.push(w1 * control + w2 * ax);
                out.push(w2 * ay);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A straight anchor 60 m ahead at 5 m/s over 8 s: a = 2 (60 - 40) / 64 = 0.625 m/s^2,
    /// so x(t) = 5 t + 0.3125 t^2 (x(2) = 11.25, x(8) = 60), y = 0.
    #[test]
    fn a_straight_anchor_is_reached_with_constant_acceleration() {
        let path = reference_paths(&[60.0, 0.0], &[5.0], 80);
        for (step, want) in [(19, 11.25f32), (79, 60.0), (39, 5.0 * 4.0 + 0.3125 * 16.0)] {
            assert!((path[step * 2] - want).abs() < 1e-3, "x at step {step}: {} != {want}", path[step * 2]);
            assert!(path[step * 2 + 1].abs() < 1e-6);
        }
    }

    /// 10 m ahead at 10 m/s: stopping at the anchor takes t_s = 2 s, s(t) = 10 (1 - (1 - t/2)^2):
    /// s(1) = 7.5, and 10 from 2 s on.
    #[test]
    fn a_near_anchor_is_a_stop() {
        let path = reference_paths(&[10.0, 0.0], &[10.0], 80);
        assert!((path[9 * 2] - 7.5).abs() < 1e-4, "{}", path[18]);
        assert!((path[30 * 2] - 10.0).abs() < 1e-6);
        assert!((path[79 * 2] - 10.0).abs() < 1e-6);
    }

    /// A left turn to (20, 20): the curve leaves along +x (its first points have y much
    /// smaller than x: tangent (1, 0) at the start, control point (10, 0)) and ends at the
    /// anchor; at tau = 1/2 it is at 0.5 * (10, 0) + 0.25 * (20, 20) = (10, 5).
    #[test]
    fn a_turn_leaves_along_the_heading_and_ends_at_the_anchor() {
        let path = reference_paths(&[20.0, 20.0, 5.0, 0.0], &[4.0, 4.0], 80);
        assert!(path[1] < 0.2 * path[0], "start ({}, {})", path[0], path[1]);
        assert!((path[79 * 2] - 20.0).abs() < 1e-4 && (path[79 * 2 + 1] - 20.0).abs() < 1e-4);
        let chord = 20f32.hypot(20.0);
        let half = (1..=80).find(|&s| share_covered(s as f32 * 0.1, 4.0, chord, 8.0) >= 0.5).unwrap();
        let tau = share_covered(half as f32 * 0.1, 4.0, chord, 8.0);
        let want = [2.0 * (1.0 - tau) * tau * 10.0 + tau * tau * 20.0, tau * tau * 20.0];
        assert!((path[(half - 1) * 2] - want[0]).abs() < 1e-4 && (path[(half - 1) * 2 + 1] - want[1]).abs() < 1e-4);
        assert_eq!(path.len(), 2 * 80 * 2);
    }
}
