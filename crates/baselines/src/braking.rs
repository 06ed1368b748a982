//! `cv-braking`: constant heading with constant-deceleration speed profiles, six joint
//! modes.
//!
//! Each target keeps its direction of motion and brakes at 0, 1.5 or 3 m/s^2 (stopping at
//! 0 speed, never reversing). Of the 3 x 3 joint pairs the six with the least total
//! deceleration are kept: in an interaction usually at most one agent gives way, so the
//! three pairs where both brake and one brakes hard (3 + 3, 1.5 + 3, 3 + 1.5 m/s^2) are
//! the least plausible and are dropped. The fixed confidences put neither braking first.

use nashformer_scene::Scenario;

use crate::error::Result;
use crate::prediction::JointPrediction;
use crate::profile::SpeedProfile;
use crate::start::{target_starts, AgentStart};

/// The decelerations of the profiles (m/s^2).
pub const DECELERATIONS: [f64; 3] = [0.0, 1.5, 3.0];

/// The kept joint modes as indices into [`DECELERATIONS`] (agent 0, agent 1), and their
/// confidences (summing to 1), in the order returned.
pub const BRAKING_MODES: [([usize; 2], f64); 6] =
    [([0, 0], 0.30), ([0, 1], 0.15), ([1, 0], 0.15), ([0, 2], 0.15), ([2, 0], 0.15), ([1, 1], 0.10)];

/// The six joint modes of [`BRAKING_MODES`].
pub fn constant_heading_braking(scenario: &Scenario) -> Result<Vec<JointPrediction>> {
    let (_, starts) = target_starts(scenario)?;
    let paths: [Vec<Vec<[f64; 2]>>; 2] = starts.map(|s| DECELERATIONS.iter().map(|&a| braking_line(&s, a)).collect());
    Ok(BRAKING_MODES
        .iter()
        .map(|&([a, b], confidence)| JointPrediction {
            confidence,
            trajectories: [paths[0][a].clone(), paths[1][b].clone()],
        })
        .collect())
}

fn braking_line(start: &AgentStart, deceleration: f64) -> Vec<[f64; 2]> {
    let [x, y] = start.position;
    let [dx, dy] = start.direction();
    SpeedProfile::braking(start.speed(), deceleration)
        .distances()
        .into_iter()
        .map(|s| [x + dx * s, y + dy * s])
        .collect()
}
