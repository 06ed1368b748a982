//! Where a target agent starts: its current position, velocity and heading.

use nashformer_scene::{ObjectState, ObjectType, Scenario};

use crate::error::{Error, Result};
use crate::prediction::DT;

/// Below this speed (m/s) the direction of motion is taken from the box heading.
const MIN_MOVING_SPEED: f64 = 1e-3;

/// A target agent at the current step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentStart {
    /// World-frame position (m).
    pub position: [f64; 2],
    /// World-frame velocity (m/s): the logged one, or finite differences when that is
    /// missing (see [`agent_start`]).
    pub velocity: [f64; 2],
    /// The box heading (rad).
    pub box_heading: f64,
    /// The agent's type.
    pub object_type: ObjectType,
}

impl AgentStart {
    /// Speed (m/s).
    pub fn speed(&self) -> f64 {
        self.velocity[0].hypot(self.velocity[1])
    }

    /// Unit vector of the direction of motion: along the velocity, or along the box
    /// heading when the agent stands still.
    pub fn direction(&self) -> [f64; 2] {
        let speed = self.speed();
        if speed > MIN_MOVING_SPEED {
            [self.velocity[0] / speed, self.velocity[1] / speed]
        } else {
            [self.box_heading.cos(), self.box_heading.sin()]
        }
    }
}

/// The start of track `track_index` at the scenario's current step.
///
/// The velocity is the logged (vx, vy) when it is finite and not zero; otherwise the
/// finite difference of the last two valid states up to the current step (over their
/// timestamps, or `DT` per step when the timestamps do not increase); zero when there is
/// only one. The current state must be valid with a finite position.
pub fn agent_start(scenario: &Scenario, track_index: usize) -> Result<AgentStart> {
    let now = scenario.current_time_index;
    let track = scenario.tracks.get(track_index).ok_or_else(|| Error::NoSuchTrack {
        scenario_id: scenario.id.clone(),
        track_index,
        n_tracks: scenario.tracks.len(),
    })?;
    let bad = |reason: &str| Error::BadState {
        scenario_id: scenario.id.clone(),
        track_id: track.id,
        step: now,
        reason: reason.into(),
    };
    let current = track.states.get(now).filter(|s| s.valid).ok_or_else(|| bad("no valid state"))?;
    if !(current.x.is_finite() && current.y.is_finite()) {
        return Err(bad("the position is not finite"));
    }
    let logged = [f64::from(current.vx), f64::from(current.vy)];
    let velocity = if logged.iter().all(|v| v.is_finite()) && logged != [0.0, 0.0] {
        logged
    } else {
        differenced_velocity(scenario, &track.states[..=now])
    };
    let box_heading = if current.heading.is_finite() { f64::from(current.heading) } else { 0.0 };
    Ok(AgentStart { position: [current.x, current.y], velocity, box_heading, object_type: track.object_type })
}

/// (x, y) difference of the last two valid finite states of `history` over their time gap.
fn differenced_velocity(scenario: &Scenario, history: &[ObjectState]) -> [f64; 2] {
    let mut valid = history.iter().enumerate().rev().filter(|(_, s)| s.valid && s.x.is_finite() && s.y.is_finite());
    let (Some((later, b)), Some((earlier, a))) = (valid.next(), valid.next()) else {
        return [0.0, 0.0];
    };
    let logged_gap = match (scenario.timestamps.get(earlier), scenario.timestamps.get(later)) {
        (Some(t0), Some(t1)) => t1 - t0,
        _ => 0.0,
    };
    let gap = if logged_gap > 0.0 && logged_gap.is_finite() { logged_gap } else { (later - earlier) as f64 * DT };
    [(b.x - a.x) / gap, (b.y - a.y) / gap]
}

/// The interactive target pair ([`nashformer_scene::target_pair`]) and both agents' starts.
pub fn target_starts(scenario: &Scenario) -> Result<([usize; 2], [AgentStart; 2])> {
    let pair = nashformer_scene::target_pair(scenario).map_err(|e| match e {
        nashformer_scene::Error::NoTargetPair { scenario_id, reason } => Error::NoTargetPair { scenario_id, reason },
        other => Error::Scene(other),
    })?;
    Ok((pair, [agent_start(scenario, pair[0])?, agent_start(scenario, pair[1])?]))
}
