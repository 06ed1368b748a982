//! Longitudinal motion along a path: an IDM-style controller with bounded acceleration
//! and jerk, a speed profile that slows for curves, stop lines that hold an agent, and
//! car following.

use crate::path::Path;

/// Time step (s): WOMD's 10 Hz.
pub const DT: f64 = 0.1;

/// Bounds of the longitudinal controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest acceleration (m/s^2).
    pub accel: f64,
    /// Comfortable deceleration (m/s^2), used by the speed profile and IDM.
    pub comfort_decel: f64,
    /// Largest deceleration (m/s^2).
    pub max_decel: f64,
    /// Largest |jerk| (m/s^3).
    pub jerk: f64,
    /// Largest lateral acceleration in curves (m/s^2).
    pub lateral_accel: f64,
    /// IDM time headway (s).
    pub headway: f64,
    /// IDM standstill gap (m).
    pub min_gap: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            accel: 2.5,
            comfort_decel: 2.0,
            max_decel: 6.0,
            jerk: 8.0,
            lateral_accel: 2.5,
            headway: 1.2,
            min_gap: 2.0,
        }
    }
}

/// Largest speed (m/s) at each 0.5 m of a path: the desired speed, capped in curves by
/// the lateral acceleration limit and slowed ahead of them at the comfortable deceleration.
#[derive(Debug, Clone)]
pub struct SpeedProfile {
    v: Vec<f64>,
}

const PROFILE_STEP: f64 = 0.5;

impl SpeedProfile {
    /// The profile of `path` for an agent wanting `desired` m/s.
    pub fn new(path: &Path, desired: f64, limits: &Limits) -> Self {
        let n = (path.length() / PROFILE_STEP) as usize + 1;
        let curvature: Vec<f64> = (0..n).map(|i| path.curvature(i as f64 * PROFILE_STEP).abs()).collect();
        let mut v: Vec<f64> = (0..n)
            .map(|i| {
                // The largest curvature within 1.5 m either side: the estimate averages over 2 m.
                let k = curvature[i.saturating_sub(3)..(i + 4).min(n)].iter().copied().fold(0.0, f64::max);
                if k > 1e-4 {
                    desired.min((limits.lateral_accel / k).sqrt())
                } else {
                    desired
                }
            })
            .collect();
        for i in (0..n.saturating_sub(1)).rev() {
            v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * limits.comfort_decel * PROFILE_STEP).sqrt());
        }
        Self { v }
    }

    /// The lower of two profiles of paths that share their start (an agent that may take
    /// either route drives to both until they part).
    pub fn min(&self, other: &SpeedProfile) -> SpeedProfile {
        let n = self.v.len().max(other.v.len());
        let at = |p: &SpeedProfile, i: usize| p.v[i.min(p.v.len() - 1)];
        SpeedProfile { v: (0..n).map(|i| at(self, i).min(at(other, i))).collect() }
    }

    /// The speed cap at arc length `s` (the last value beyond the end).
    pub fn at(&self, s: f64) -> f64 {
        let i = ((s.max(0.0) / PROFILE_STEP) as usize).min(self.v.len() - 1);
        self.v[i]
    }
}

/// Largest lateral acceleration (m/s^2) a realised motion may reach; beyond it an
/// outcome is not physically drivable.
pub const MAX_LATERAL_ACCEL: f64 = 4.0;

/// Whether `motion` along `path` keeps its lateral acceleration within [`MAX_LATERAL_ACCEL`].
pub fn drivable(path: &Path, motion: &[MotionState]) -> bool {
    motion.iter().all(|m| m.v * m.v * path.curvature(m.s).abs() <= MAX_LATERAL_ACCEL)
}

/// A point the agent must not pass while a condition holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopLine {
    /// Arc length of the line (the front of the agent stops short of it).
    pub s: f64,
    /// The line holds at least until this time (s from the first simulated step).
    pub until: f64,
    /// And until the agent has stood still (< 0.1 m/s) within 3 m of it this long (s).
    pub hold_stopped: f64,
}

/// The leader an agent follows: its rear bumper's arc length on the follower's path at
/// every step, and its speed.
#[derive(Debug, Clone)]
pub struct LeaderTrack {
    /// Rear arc length per step, in the follower's path coordinates (NaN: no leader then).
    pub rear_s: Vec<f64>,
    /// Speed per step.
    pub v: Vec<f64>,
    /// Keep behind the leader even when it is behind (a merge: the follower must let it in
    /// first); otherwise a leader behind the follower is ignored.
    pub virtual_leader: bool,
}

/// One step of an agent's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionState {
    /// Arc length of the agent's centre.
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Acceleration (m/s^2).
    pub a: f64,
}

/// What an agent drives to.
#[derive(Debug, Clone, Copy)]
pub struct Driver<'a> {
    /// Its speed profile.
    pub profile: &'a SpeedProfile,
    /// Half its length: stop lines and gaps are measured from its front.
    pub half_length: f64,
    /// Lines it must not pass while they hold.
    pub stops: &'a [StopLine],
    /// The vehicle it follows, if any.
    pub leader: Option<&'a LeaderTrack>,
    /// Its controller's bounds.
    pub limits: &'a Limits,
}

/// Simulates `n_steps` steps after `start` (which is step 0 of the result); `noise()`
/// (m/s^2) is added to every acceleration command.
pub fn simulate(
    start: MotionState,
    n_steps: usize,
    driver: &Driver,
    noise: &mut dyn FnMut() -> f64,
) -> Vec<MotionState> {
    let Driver { profile, half_length, stops, leader, limits } = *driver;
    let mut out = Vec::with_capacity(n_steps + 1);
    out.push(start);
    let mut state = start;
    let mut released: Vec<bool> = vec![false; stops.len()];
    let mut stopped_for: Vec<f64> = vec![0.0; stops.len()];
    for step in 0..n_steps {
        let t = step as f64 * DT;
        let front = state.s + half_length;
        // Look a second ahead so that IDM's lag does not carry the agent into a curve too fast.
        let v0 = profile.at(front).min(profile.at(front + state.v)).max(0.1);
        let mut interaction: f64 = 0.0;
        let sqrt_ab = (limits.accel * limits.comfort_decel).sqrt();
        // IDM's interaction term; stop lines use a short headway (no car to keep time behind).
        let mut obstacle = |gap: f64, obstacle_v: f64, min_gap: f64, headway: f64| {
            let dv = state.v - obstacle_v;
            let desired = min_gap + (state.v * headway + state.v * dv / (2.0 * sqrt_ab)).max(0.0);
            let gap = gap.max(0.05);
            interaction = interaction.max((desired / gap).powi(2));
        };
        for (i, line) in stops.iter().enumerate() {
            if released[i] || front > line.s + 0.5 {
                released[i] = true;
                continue;
            }
            if state.v < 0.1 && line.s - front < 3.0 {
                stopped_for[i] += DT;
            }
            if t >= line.until && stopped_for[i] >= line.hold_stopped {
                released[i] = true;
                continue;
            }
            obstacle(line.s - front, 0.0, 0.5, 0.5);
        }
        if let Some(leader) = leader {
            if let (Some(&rear), Some(&lv)) = (leader.rear_s.get(step), leader.v.get(step)) {
                if rear.is_finite() && (leader.virtual_leader || rear > front - 1.0) {
                    obstacle(rear - front, lv, limits.min_gap, limits.headway);
                }
            }
        }
        let free = 1.0 - (state.v / v0).powi(4);
        let mut a = limits.accel * (free - interaction) + noise();
        a = a.clamp(-limits.max_decel, limits.accel);
        a = a.clamp(state.a - limits.jerk * DT, state.a + limits.jerk * DT);
        let mut v = state.v + a * DT;
        if v < 0.0 {
            v = 0.0;
            a = -state.v / DT;
        }
        let s = state.s + 0.5 * (state.v + v) * DT;
        state = MotionState { s, v, a };
        out.push(state);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight() -> Path {
        Path::new(&[[0.0, 0.0], [400.0, 0.0]], 0.5)
    }

    #[test]
    fn cruises_to_the_desired_speed_within_bounds() {
        let limits = Limits::default();
        let profile = SpeedProfile::new(&straight(), 15.0, &limits);
        let run = simulate(
            MotionState { s: 0.0, v: 5.0, a: 0.0 },
            150,
            &Driver { profile: &profile, half_length: 2.3, stops: &[], leader: None, limits: &limits },
            &mut || 0.0,
        );
        assert!((run.last().unwrap().v - 15.0).abs() < 0.5, "{:?}", run.last());
        for w in run.windows(2) {
            assert!(w[1].a <= limits.accel + 1e-9 && w[1].a >= -limits.max_decel - 1e-9);
            assert!((w[1].a - w[0].a).abs() <= limits.jerk * DT + 1e-9);
        }
    }

    #[test]
    fn stops_at_a_line_and_goes_when_released() {
        let limits = Limits::default();
        let profile = SpeedProfile::new(&straight(), 12.0, &limits);
        // 12 m/s with the line 40 m ahead: a smooth stop takes about 2 * 40 / 12 = 6.7 s.
        let line = StopLine { s: 40.0, until: 8.0, hold_stopped: 0.0 };
        let run = simulate(
            MotionState { s: 0.0, v: 12.0, a: 0.0 },
            120,
            &Driver { profile: &profile, half_length: 2.3, stops: &[line], leader: None, limits: &limits },
            &mut || 0.0,
        );
        let at_8s = run[80];
        assert!(at_8s.s + 2.3 <= 40.0 && at_8s.v < 1.0, "{at_8s:?}");
        // Held until 8 s (step 80): the front never crosses the line before then.
        let past = run.iter().take(81).position(|m| m.s + 2.3 > 40.05);
        assert!(past.is_none(), "past the line while held, at step {past:?}");
        assert!(run[120].s > 45.0, "released after 8 s: {:?}", run[120]);
    }
}
