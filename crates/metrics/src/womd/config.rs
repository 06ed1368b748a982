//! The metric configuration: the WOMD challenge's by default.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// One horizon at which errors are measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepConfig {
    /// Index into the prediction steps (0-based; 15 is the last of 16 at 2 Hz = 8 s).
    pub measurement_step: usize,
    /// Largest lateral error (m, at speed scale 1) that still matches.
    pub lateral_miss_threshold: f32,
    /// Largest longitudinal error (m, at speed scale 1) that still matches.
    pub longitudinal_miss_threshold: f32,
}

/// Rates, lengths and thresholds of the WOMD motion metrics.
///
/// By default, this is the challenge configuration: tracks at 10 Hz with 10 history
/// samples, the current one and 80 future samples; predictions at 2 Hz (16 points, at
/// track steps 15, 20, ..., 90); at most 6 joint predictions; thresholds scaled by the
/// ground-truth speed at the current step from 0.5 (<= 1.4 m/s) to 1.0 (>= 11 m/s); and
/// measurements at prediction steps 5, 9, 15 (3, 5, 8 s) with lateral / longitudinal
/// thresholds 1.0 / 2.0, 1.8 / 3.6, 3.0 / 6.0 m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionMetricsConfig {
    /// Track sampling rate (Hz).
    pub track_steps_per_second: usize,
    /// Prediction sampling rate (Hz); must divide the track rate.
    pub prediction_steps_per_second: usize,
    /// History samples before the current one.
    pub track_history_samples: usize,
    /// Future samples after the current one.
    pub track_future_samples: usize,
    /// Speeds at or below this (m/s) use `speed_scale_lower`.
    pub speed_lower_bound: f32,
    /// Speeds at or above this (m/s) use `speed_scale_upper`.
    pub speed_upper_bound: f32,
    /// Threshold scale at low speed.
    pub speed_scale_lower: f32,
    /// Threshold scale at high speed.
    pub speed_scale_upper: f32,
    /// Joint predictions considered per group (the first ones given).
    pub max_predictions: usize,
    /// The horizons measured.
    pub step_configurations: Vec<StepConfig>,
}

impl Default for MotionMetricsConfig {
    fn default() -> Self {
        let step = |measurement_step, lateral_miss_threshold, longitudinal_miss_threshold| StepConfig {
            measurement_step,
            lateral_miss_threshold,
            longitudinal_miss_threshold,
        };
        Self {
            track_steps_per_second: 10,
            prediction_steps_per_second: 2,
            track_history_samples: 10,
            track_future_samples: 80,
            speed_lower_bound: 1.4,
            speed_upper_bound: 11.0,
            speed_scale_lower: 0.5,
            speed_scale_upper: 1.0,
            max_predictions: 6,
            step_configurations: vec![step(5, 1.0, 2.0), step(9, 1.8, 3.6), step(15, 3.0, 6.0)],
        }
    }
}

impl MotionMetricsConfig {
    /// Track steps per prediction step (5 by default).
    pub fn step_ratio(&self) -> usize {
        self.track_steps_per_second / self.prediction_steps_per_second.max(1)
    }

    /// Number of prediction steps (16 by default).
    pub fn n_prediction_steps(&self) -> usize {
        self.track_future_samples / self.step_ratio().max(1)
    }

    /// Number of track states per object (91 by default).
    pub fn n_track_states(&self) -> usize {
        self.track_history_samples + 1 + self.track_future_samples
    }

    /// The track step of prediction step `s`: `(s + 1) * ratio + history` (15 + 5 s by default).
    pub fn track_step(&self, s: usize) -> usize {
        (s + 1) * self.step_ratio() + self.track_history_samples
    }

    /// The threshold scale for a ground-truth speed (m/s), linear between the bounds.
    pub fn speed_scale(&self, speed: f32) -> f32 {
        if speed < self.speed_lower_bound {
            self.speed_scale_lower
        } else if speed > self.speed_upper_bound {
            self.speed_scale_upper
        } else {
            let f = (speed - self.speed_lower_bound) / (self.speed_upper_bound - self.speed_lower_bound);
            self.speed_scale_lower + (self.speed_scale_upper - self.speed_scale_lower) * f
        }
    }

    /// Checks every value, naming the first that is wrong.
    pub fn check(&self) -> Result<()> {
        let bad = |field: &str, reason: String| Err(Error::Config { field: field.to_string(), reason });
        if self.prediction_steps_per_second == 0
            || self.track_steps_per_second == 0
            || self.track_steps_per_second % self.prediction_steps_per_second != 0
        {
            return bad(
                "prediction_steps_per_second",
                format!(
                    "{} must be positive and divide track_steps_per_second ({})",
                    self.prediction_steps_per_second, self.track_steps_per_second
                ),
            );
        }
        if self.track_future_samples % self.step_ratio() != 0 || self.track_future_samples == 0 {
            return bad(
                "track_future_samples",
                format!("{} must be a positive multiple of {}", self.track_future_samples, self.step_ratio()),
            );
        }
        let finite = [self.speed_lower_bound, self.speed_upper_bound, self.speed_scale_lower, self.speed_scale_upper];
        if finite.iter().any(|v| !v.is_finite()) || self.speed_lower_bound >= self.speed_upper_bound {
            return bad("speed_lower_bound", "speed bounds and scales must be finite with lower < upper".into());
        }
        if self.max_predictions == 0 {
            return bad("max_predictions", "must be at least 1".into());
        }
        if self.step_configurations.is_empty() {
            return bad("step_configurations", "needs at least one measurement step".into());
        }
        for (i, s) in self.step_configurations.iter().enumerate() {
            if s.measurement_step >= self.n_prediction_steps() {
                return bad(
                    &format!("step_configurations[{i}].measurement_step"),
                    format!(
                        "{} is past the last prediction step {}",
                        s.measurement_step,
                        self.n_prediction_steps() - 1
                    ),
                );
            }
            let positive = |v: f32| v.is_finite() && v > 0.0;
            if !(positive(s.lateral_miss_threshold) && positive(s.longitudinal_miss_threshold)) {
                return bad(&format!("step_configurations[{i}]"), "miss thresholds must be positive and finite".into());
            }
        }
        Ok(())
    }
}
