//! `cv`: constant velocity from the current state, one joint mode.

use nashformer_scene::Scenario;

use crate::error::Result;
use crate::prediction::{future_times, JointPrediction};
use crate::start::{target_starts, AgentStart};

/// One joint mode, confidence 1: each target at `position + velocity * t` (the velocity
/// of [`crate::agent_start`]).
pub fn constant_velocity(scenario: &Scenario) -> Result<Vec<JointPrediction>> {
    let (_, starts) = target_starts(scenario)?;
    Ok(vec![JointPrediction { confidence: 1.0, trajectories: starts.map(|s| straight_line(&s)) }])
}

fn straight_line(start: &AgentStart) -> Vec<[f64; 2]> {
    let [x, y] = start.position;
    let [vx, vy] = start.velocity;
    future_times().map(|t| [x + vx * t, y + vy * t]).collect()
}
