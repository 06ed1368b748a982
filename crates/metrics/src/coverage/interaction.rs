//! Post-hoc interaction labelers on a joint pair of trajectories (never used in training).
//!
//! Each labeler reads two agents' positions over time (`[T, 2]` each, at `dt` seconds a
//! step, all steps valid) and returns a category:
//! - [`yield_label`]: do the two paths cross, and if so who reaches the crossing first
//!   (the other yields);
//! - [`follow_label`]: does one drive behind the other along the other's path;
//! - [`ttc_bin`]: how close to a collision the pair comes, by minimum time-to-collision.

use serde::{Deserialize, Serialize};

/// Thresholds of the labelers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InteractionConfig {
    /// Paths closer than this (m, segment to segment) share a conflict point. By default, this is 1.0.
    pub conflict_radius: f32,
    /// Paths are extended straight ahead this far (m) to find where a waiting agent would
    /// cross. By default, this is 20.
    pub extension: f32,
    /// A follower heads within this angle (degrees) of the leader's earlier path. By default, this is 30.
    pub crossing_angle_deg: f32,
    /// A follower is within this distance (m) of the leader's earlier path. By default, this is 1.5.
    pub follow_radius: f32,
    /// Following must last at least this long (s). By default, this is 2.0.
    pub min_follow_time: f32,
    /// Agents are discs of this radius (m) for time-to-collision. By default, this is 1.0.
    pub agent_radius: f32,
    /// Upper edges (s) of the TTC bins; one bin more holds "no collision course within the
    /// last edge". By default, this is [1.5, 3.0, 6.0].
    pub ttc_edges: [f32; 3],
    /// Agents slower than this (m/s) count as stopped when finding directions. By default, this is 0.5.
    pub min_speed: f32,
}

impl Default for InteractionConfig {
    fn default() -> Self {
        Self {
            conflict_radius: 1.0,
            extension: 20.0,
            crossing_angle_deg: 30.0,
            follow_radius: 1.5,
            min_follow_time: 2.0,
            agent_radius: 1.0,
            ttc_edges: [1.5, 3.0, 6.0],
            min_speed: 0.5,
        }
    }
}

/// Outcome of the yield labeler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YieldLabel {
    /// The paths do not cross.
    NoConflict,
    /// Agent 1 reaches the conflict point first: agent 0 yields to agent 1.
    FirstYields,
    /// Agent 0 reaches the conflict point first: agent 1 yields to agent 0.
    SecondYields,
}

/// Outcome of the follow labeler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FollowLabel {
    /// Neither follows the other.
    None,
    /// Agent 0 drives behind agent 1.
    FirstFollows,
    /// Agent 1 drives behind agent 0.
    SecondFollows,
}

fn point(traj: &[f32], t: usize) -> [f32; 2] {
    [traj[2 * t], traj[2 * t + 1]]
}

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Unit direction of travel at step `t` (from neighbouring steps), if moving.
fn direction(traj: &[f32], t: usize, dt: f32, min_speed: f32) -> Option<[f32; 2]> {
    let n = traj.len() / 2;
    let (a, b) = if t + 1 < n { (t, t + 1) } else { (t.saturating_sub(1), t) };
    if a == b {
        return None;
    }
    let (p, q) = (point(traj, a), point(traj, b));
    let d = dist(p, q);
    (d / (dt * (b - a) as f32) >= min_speed).then(|| [(q[0] - p[0]) / d, (q[1] - p[1]) / d])
}

/// Who passes the two paths' conflict point first.
///
/// Each path is extended straight ahead by `extension` metres (where an agent that waits
/// would go next). The conflict point is where agent 0's path (in order) first comes
/// within `conflict_radius` of agent 1's (segment to segment): a crossing or a merge.
/// Agents that start in the same lane, one on the other's path, only follow each other:
/// no conflict. The agent that reaches the conflict point at the earlier step passes
/// first (an extension counts as after the horizon; ties: agent 0); the other yields.
pub fn yield_label(a: &[f32], b: &[f32], dt: f32, cfg: &InteractionConfig) -> YieldLabel {
    let n = a.len().min(b.len()) / 2;
    if n < 2 {
        return YieldLabel::NoConflict;
    }
    let near_path = |p: [f32; 2], path: &[f32]| {
        (0..n - 1).any(|t| {
            segment_distance2(p, point(path, t), point(path, t + 1)) < cfg.conflict_radius * cfg.conflict_radius
        })
    };
    if near_path(point(a, 0), b) || near_path(point(b, 0), a) {
        return YieldLabel::NoConflict;
    }
    let (ea, eb) = (extended(a, n, dt, cfg), extended(b, n, dt, cfg));
    let r2 = cfg.conflict_radius * cfg.conflict_radius;
    for s in 0..ea.len() - 1 {
        let closest = (0..eb.len() - 1)
            .map(|t| (segments_distance2(ea[s], ea[s + 1], eb[t], eb[t + 1]), t))
            .filter(|&(d, _)| d < r2)
            .min_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((_, t)) = closest {
            if s >= n - 1 && t >= n - 1 {
                // Both only on their extensions: neither got there in the horizon.
                return YieldLabel::NoConflict;
            }
            return if s <= t { YieldLabel::SecondYields } else { YieldLabel::FirstYields };
        }
    }
    YieldLabel::NoConflict
}

/// The path's points, then points every metre along its last direction for
/// `extension` metres (none when it ends standing still).
fn extended(path: &[f32], n: usize, dt: f32, cfg: &InteractionConfig) -> Vec<[f32; 2]> {
    let mut out: Vec<[f32; 2]> = (0..n).map(|t| point(path, t)).collect();
    let last = out[n - 1];
    // The direction of the last metre or more of travel.
    if let Some(back) = out.iter().rev().find(|p| dist(**p, last) >= 1.0).copied() {
        let d = dist(back, last);
        let u = [(last[0] - back[0]) / d, (last[1] - back[1]) / d];
        let steps = cfg.extension.max(0.0).ceil() as usize;
        out.extend((1..=steps).map(|k| [last[0] + u[0] * k as f32, last[1] + u[1] * k as f32]));
    }
    let _ = dt;
    out
}

/// Squared distance between segments `p0..p1` and `q0..q1` (0 when they cross).
fn segments_distance2(p0: [f32; 2], p1: [f32; 2], q0: [f32; 2], q1: [f32; 2]) -> f32 {
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let (d1, d2) = (cross(q0, q1, p0), cross(q0, q1, p1));
    let (d3, d4) = (cross(p0, p1, q0), cross(p0, p1, q1));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0)) && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0)) {
        return 0.0;
    }
    segment_distance2(p0, q0, q1)
        .min(segment_distance2(p1, q0, q1))
        .min(segment_distance2(q0, p0, p1))
        .min(segment_distance2(q1, p0, p1))
}

/// Whether one agent drives behind the other along the other's path.
///
/// Agent F follows leader L when, for at least `min_follow_time` worth of steps, F is
/// within `follow_radius` of the path L drove earlier (its segments up to that step),
/// moving in a direction within `crossing_angle_deg` of L's on that segment. The agent
/// with more such steps is the follower (ties: none).
pub fn follow_label(a: &[f32], b: &[f32], dt: f32, cfg: &InteractionConfig) -> FollowLabel {
    // Paths whose bounding boxes are farther apart than the radius never meet.
    let bounds = |t: &[f32]| {
        t.chunks_exact(2).fold([f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY], |b, p| {
            [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])]
        })
    };
    let (ba, bb) = (bounds(a), bounds(b));
    let r = cfg.follow_radius;
    if ba[0] > bb[2] + r || bb[0] > ba[2] + r || ba[1] > bb[3] + r || bb[1] > ba[3] + r {
        return FollowLabel::None;
    }
    let cos_limit = cfg.crossing_angle_deg.to_radians().cos();
    let r2 = cfg.follow_radius * cfg.follow_radius;
    let steps_behind = |follower: &[f32], leader: &[f32]| -> usize {
        let n = follower.len().min(leader.len()) / 2;
        // The leader's moving segments: start, end, unit direction.
        let segments: Vec<Option<Segment>> = (0..n.saturating_sub(1))
            .map(|s| {
                let (q0, q1) = (point(leader, s), point(leader, s + 1));
                let length = dist(q0, q1);
                (length / dt >= cfg.min_speed).then(|| (q0, q1, [(q1[0] - q0[0]) / length, (q1[1] - q0[1]) / length]))
            })
            .collect();
        (1..n)
            .filter(|&t| {
                let Some(u) = direction(follower, t, dt, cfg.min_speed) else { return false };
                let p = point(follower, t);
                segments[..t.min(segments.len())]
                    .iter()
                    .flatten()
                    .any(|&(q0, q1, v)| u[0] * v[0] + u[1] * v[1] > cos_limit && segment_distance2(p, q0, q1) < r2)
            })
            .count()
    };
    let need = (cfg.min_follow_time / dt).ceil() as usize;
    let (a_behind, b_behind) = (steps_behind(a, b), steps_behind(b, a));
    match (a_behind >= need, b_behind >= need) {
        (true, false) => FollowLabel::FirstFollows,
        (false, true) => FollowLabel::SecondFollows,
        (true, true) if a_behind > b_behind => FollowLabel::FirstFollows,
        (true, true) if b_behind > a_behind => FollowLabel::SecondFollows,
        _ => FollowLabel::None,
    }
}

/// A moving leader segment: start, end, unit direction.
type Segment = ([f32; 2], [f32; 2], [f32; 2]);

/// Squared distance from `p` to the segment `q0..q1`.
fn segment_distance2(p: [f32; 2], q0: [f32; 2], q1: [f32; 2]) -> f32 {
    let d = [q1[0] - q0[0], q1[1] - q0[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let f = if len2 > 0.0 { (((p[0] - q0[0]) * d[0] + (p[1] - q0[1]) * d[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (x, y) = (p[0] - q0[0] - f * d[0], p[1] - q0[1] - f * d[1]);
    x * x + y * y
}

/// The minimum time-to-collision (s) over the horizon, `None` when never on a collision course.
///
/// At every step both agents are extrapolated at constant velocity (finite differences);
/// the TTC is the first time their centres come within `2 * agent_radius`, and 0 when
/// they already are.
pub fn min_ttc(a: &[f32], b: &[f32], dt: f32, cfg: &InteractionConfig) -> Option<f32> {
    let n = a.len().min(b.len()) / 2;
    let reach = 2.0 * cfg.agent_radius;
    let mut best: Option<f32> = None;
    for t in 0..n {
        let (pa, pb) = (point(a, t), point(b, t));
        let rel = [pb[0] - pa[0], pb[1] - pa[1]];
        let ttc = if rel[0].hypot(rel[1]) < reach {
            Some(0.0)
        } else if t + 1 < n {
            let (qa, qb) = (point(a, t + 1), point(b, t + 1));
            let vel = [((qb[0] - pb[0]) - (qa[0] - pa[0])) / dt, ((qb[1] - pb[1]) - (qa[1] - pa[1])) / dt];
            // |rel + vel * s| = reach: a s^2 + 2 h s + c = 0 with a = |vel|^2, h = rel.vel, c = |rel|^2 - reach^2 > 0.
            let qa2 = vel[0] * vel[0] + vel[1] * vel[1];
            let h = rel[0] * vel[0] + rel[1] * vel[1];
            let c = rel[0] * rel[0] + rel[1] * rel[1] - reach * reach;
            let disc = h * h - qa2 * c;
            (qa2 > 0.0 && h < 0.0 && disc >= 0.0).then(|| (-h - disc.sqrt()) / qa2)
        } else {
            None
        };
        if let Some(v) = ttc {
            best = Some(best.map_or(v, |b: f32| b.min(v)));
        }
    }
    best
}

/// The TTC bin: index of the first edge the minimum TTC is below, else the last bin.
pub fn ttc_bin(a: &[f32], b: &[f32], dt: f32, cfg: &InteractionConfig) -> usize {
    match min_ttc(a, b, dt, cfg) {
        Some(v) => cfg.ttc_edges.iter().position(|&e| v < e).unwrap_or(cfg.ttc_edges.len()),
        None => cfg.ttc_edges.len(),
    }
}
