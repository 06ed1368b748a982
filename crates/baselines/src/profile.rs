//! Speed profiles: constant deceleration down to a floor speed, then constant speed.

use crate::prediction::future_times;

/// Start at `initial_speed`, decelerate at `deceleration` until `final_speed`, then hold it.
///
/// Speeds never go below `final_speed` (so a braking profile stops and never reverses).
/// With `deceleration` 0 (or `final_speed >= initial_speed`) the speed is constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedProfile {
    /// Speed now (m/s, >= 0).
    pub initial_speed: f64,
    /// Deceleration (m/s^2, >= 0).
    pub deceleration: f64,
    /// The speed held once reached (m/s, >= 0).
    pub final_speed: f64,
}

impl SpeedProfile {
    /// Constant speed.
    pub fn constant(speed: f64) -> Self {
        Self { initial_speed: speed, deceleration: 0.0, final_speed: speed }
    }

    /// Braking at `deceleration` until standing still (constant speed when it is 0).
    pub fn braking(speed: f64, deceleration: f64) -> Self {
        let final_speed = if deceleration > 0.0 { 0.0 } else { speed };
        Self { initial_speed: speed, deceleration, final_speed }
    }

    /// Seconds until the final speed is reached (0 for a constant profile).
    pub fn transition_time(&self) -> f64 {
        if self.deceleration > 0.0 && self.final_speed < self.initial_speed {
            (self.initial_speed - self.final_speed) / self.deceleration
        } else {
            0.0
        }
    }

    /// Distance travelled after `t` seconds:
    /// `v0 t - a t^2 / 2` until the transition time `t1`, then `s(t1) + v_final (t - t1)`.
    pub fn distance_at(&self, t: f64) -> f64 {
        let t1 = self.transition_time();
        if t1 == 0.0 {
            return self.initial_speed * t;
        }
        let braking = t.min(t1);
        let during = self.initial_speed * braking - 0.5 * self.deceleration * braking * braking;
        during + self.final_speed * (t - braking)
    }

    /// Distances at future steps 1..=80, `[N_FUTURE_STEPS]`.
    pub fn distances(&self) -> Vec<f64> {
        future_times().map(|t| self.distance_at(t)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn braking_stops_and_stays() {
        // From 10 m/s at 1.5 m/s^2: stops at t = 10 / 1.5 = 6.667 s after
        // s = 10^2 / (2 * 1.5) = 33.333 m.
        let p = SpeedProfile::braking(10.0, 1.5);
        assert!((p.transition_time() - 20.0 / 3.0).abs() < 1e-12);
        assert!((p.distance_at(2.0) - (20.0 - 0.75 * 4.0)).abs() < 1e-12);
        assert!((p.distance_at(8.0) - 100.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn slowing_holds_the_floor_speed() {
        // 12 m/s down to 6 m/s at 1.5 m/s^2 takes 4 s and covers 12 * 4 - 0.75 * 16 = 36 m;
        // then 6 m/s for 4 s more: 36 + 24 = 60 m at 8 s.
        let p = SpeedProfile { initial_speed: 12.0, deceleration: 1.5, final_speed: 6.0 };
        assert!((p.distance_at(8.0) - 60.0).abs() < 1e-12);
        assert!((SpeedProfile::constant(7.0).distance_at(3.0) - 21.0).abs() < 1e-12);
    }
}
