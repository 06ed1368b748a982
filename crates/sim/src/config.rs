//! Generator settings.

use serde::{Deserialize, Serialize};

use crate::layout::LayoutKind;

/// What the generator makes. Every field has a default; JSON configs may give any subset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Layouts, used in turn (scene `i` gets `layouts[i % len]`). By default, all three.
    pub layouts: Vec<LayoutKind>,
    /// Boltzmann temperatures are drawn log-uniformly from this range (payoff units).
    /// By default, this is [0.1, 1.2].
    pub temperature: [f64; 2],
    /// Chance that a target's route is uncertain (two candidate routes). By default, this is 0.5.
    pub route_choice_probability: f64,
    /// Chance that a target has a follower in its lane. By default, this is 0.5.
    pub follower_probability: f64,
    /// Most other vehicles (exiting or parked). By default, this is 4.
    pub max_other_vehicles: usize,
    /// Most pedestrians on the sidewalks. By default, this is 2.
    pub max_pedestrians: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            layouts: LayoutKind::ALL.to_vec(),
            temperature: [0.1, 1.2],
            route_choice_probability: 0.5,
            follower_probability: 0.5,
            max_other_vehicles: 4,
            max_pedestrians: 2,
        }
    }
}

impl SimConfig {
    /// Checks the values, naming the first bad one.
    pub fn check(&self) -> Result<(), crate::Error> {
        let bad = |field: &'static str, reason: String| Err(crate::Error::InvalidConfig { field, reason });
        if self.layouts.is_empty() {
            return bad("layouts", "needs at least one layout".into());
        }
        let [lo, hi] = self.temperature;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return bad("temperature", format!("[{lo}, {hi}] must be positive with lower <= upper"));
        }
        for (name, p) in [
            ("route_choice_probability", self.route_choice_probability),
            ("follower_probability", self.follower_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(name, format!("{p} is not a probability"));
            }
        }
        Ok(())
    }
}
