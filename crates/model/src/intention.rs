//! Joint intention points: k-means over the training set's joint endpoint pairs.

use nashformer_scene::token::{agent_channel as ac, FUTURE_CHANNELS};
use nashformer_scene::{SceneTokens, TargetView};
use serde::{Deserialize, Serialize};

/// The speed below which [`IntentionUnit::CurrentSpeed`] scales as if the agent drove at
/// this many m/s, so that a standing agent's anchors do not all sit on it.
pub const ANCHOR_MIN_SPEED: f32 = 2.0;

/// What one unit of an intention point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntentionUnit {
    /// Metres in the agent's frame, the same anchors in every scene (MTR). A config
    /// without the field reads this.
    #[default]
    Metres,
    /// Seconds at the agent's current speed (at least [`ANCHOR_MIN_SPEED`]): a point
    /// `(x, y)` is the anchor `(x v, y v)` m, so that the anchors of a fast and a slow
    /// agent span the same share of where each can get, and the k-means centres spend
    /// themselves on where agents go (routes, who yields) rather than on how fast scenes are.
    CurrentSpeed,
}

impl IntentionUnit {
    /// The name configs use (`metres`, `current_speed`).
    pub fn name(self) -> &'static str {
        match self {
            IntentionUnit::Metres => "metres",
            IntentionUnit::CurrentSpeed => "current_speed",
        }
    }

    /// Metres per unit for an agent moving at `speed` m/s.
    pub fn metres_per_unit(self, speed: f32) -> f32 {
        match self {
            IntentionUnit::Metres => 1.0,
            IntentionUnit::CurrentSpeed => speed.max(ANCHOR_MIN_SPEED),
        }
    }
}

/// The view's own agent's speed (m/s) at its last observed history step (0 when none is
/// observed), as [`crate::ModelInput::target_state`] reads it.
pub fn current_speed(view: &TargetView) -> f32 {
    let h = view.agents_valid.len().checked_div(view.n_agents).unwrap_or(0);
    let Some(step) = (0..h).rev().find(|&t| view.agents_valid[t]) else { return 0.0 };
    let channels = view.agents.len() / (view.n_agents * h);
    let row = &view.agents[step * channels..(step + 1) * channels];
    let after = ac::TIME_ONE_HOT + h;
    row[after + ac::after_time::VX].hypot(row[after + ac::after_time::VY])
}

/// A scene's joint endpoint: each target's last observed future position in its own
/// frame, `[x0, y0, x1, y1]`, in `unit`; `None` when a target has no observed future.
pub fn endpoint_pair(tokens: &SceneTokens, unit: IntentionUnit) -> Option<[f32; 4]> {
    let mut out = [0f32; 4];
    for (i, view) in tokens.views.iter().enumerate() {
        let f = view.future_valid.len() / 2;
        let last = (0..f).rev().find(|&t| view.future_valid[t])?;
        let scale = unit.metres_per_unit(current_speed(view));
        out[2 * i] = view.future[last * FUTURE_CHANNELS] / scale;
        out[2 * i + 1] = view.future[last * FUTURE_CHANNELS + 1] / scale;
    }
    Some(out)
}

/// The distance (m) from a scene's ground-truth endpoints to its nearest joint intention
/// point, the mean over both targets of each one's distance to its anchor, the nearest
/// by that mean (the positive rule's cost); `None` when a target has no observed future.
pub fn nearest_anchor_distance(tokens: &SceneTokens, points: &[[f32; 4]], unit: IntentionUnit) -> Option<f32> {
    let mut ends = [[0f32; 2]; 2];
    let mut scales = [1f32; 2];
    for (i, view) in tokens.views.iter().enumerate() {
        let f = view.future_valid.len() / 2;
        let last = (0..f).rev().find(|&t| view.future_valid[t])?;
        ends[i] = [view.future[last * FUTURE_CHANNELS], view.future[last * FUTURE_CHANNELS + 1]];
        scales[i] = unit.metres_per_unit(current_speed(view));
    }
    let cost = |p: &[f32; 4]| {
        (0..2).map(|i| (p[2 * i] * scales[i] - ends[i][0]).hypot(p[2 * i + 1] * scales[i] - ends[i][1])).sum::<f32>()
            / 2.0
    };
    points.iter().map(cost).min_by(f32::total_cmp)
}

/// `k` centres of `points` by k-means (k-means++ seeding, then Lloyd's iterations until
/// no assignment changes or 100 rounds), deterministic for `seed`. With fewer distinct
/// points than `k`, centres repeat.
pub fn intention_points(points: &[[f32; 4]], k: usize, seed: u64) -> Vec<[f32; 4]> {
    if points.is_empty() || k == 0 {
        return vec![[0.0; 4]; k];
    }
    let mut rng = crate::rng::XorShift64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let mut uniform = move || rng.uniform_f64();
    let d2 = |a: &[f32; 4], b: &[f32; 4]| a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>();
    let mut centres = vec![points[(uniform() * points.len() as f64) as usize % points.len()]];
    let mut nearest: Vec<f64> = points.iter().map(|p| d2(p, &centres[0])).collect();
    while centres.len() < k {
        let total: f64 = nearest.iter().sum();
        let next = if total <= 0.0 {
            centres[centres.len() % centres.len().max(1)]
        } else {
            let mut x = uniform() * total;
            let mut chosen = points.len() - 1;
            for (i, &w) in nearest.iter().enumerate() {
                if x < w {
                    chosen = i;
                    break;
                }
                x -= w;
            }
            points[chosen]
        };
        for (n, p) in nearest.iter_mut().zip(points) {
            *n = n.min(d2(p, &next));
        }
        centres.push(next);
    }
    let mut assignment = vec![usize::MAX; points.len()];
    for _ in 0..100 {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let best = (0..k).min_by(|&a, &b| d2(p, &centres[a]).total_cmp(&d2(p, &centres[b]))).expect("k > 0");
            if assignment[i] != best {
                assignment[i] = best;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&[f32; 4]> =
                points.iter().zip(&assignment).filter(|(_, &a)| a == c).map(|(p, _)| p).collect();
            if members.is_empty() {
                continue;
            }
            for j in 0..4 {
                centre[j] = members.iter().map(|m| f64::from(m[j])).sum::<f64>() as f32 / members.len() as f32;
            }
        }
    }
    centres
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn k_means_finds_separated_clusters() {
        // Three tight clusters around (0,0,0,0), (10,0,10,0), (0,20,0,20).
        let mut points = Vec::new();
        for i in 0..30 {
            let e = (i % 5) as f32 * 0.1;
            points.push([e, 0.0, e, 0.0]);
            points.push([10.0 + e, 0.0, 10.0, e]);
            points.push([0.0, 20.0 + e, 0.0, 20.0]);
        }
        let mut centres = intention_points(&points, 3, 7);
        centres.sort_by(|a, b| (a[0] + a[1]).total_cmp(&(b[0] + b[1])));
        assert!((centres[0][0] - 0.2).abs() < 1e-4 && centres[0][1].abs() < 1e-6);
        assert!((centres[1][0] - 10.2).abs() < 1e-4);
        assert!((centres[2][1] - 20.2).abs() < 1e-4);
        assert_eq!(intention_points(&points, 3, 7), intention_points(&points, 3, 7), "deterministic for a seed");
    }
}
