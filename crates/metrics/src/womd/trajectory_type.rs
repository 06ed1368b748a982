//! Trajectory types of a ground-truth track, as the current Waymo toolkit classifies them.

use serde::{Deserialize, Serialize};

use super::input::TrackState;

/// The eight trajectory types; `RightUTurn` is merged into `RightTurn` for mAP buckets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryType {
    /// Barely moves.
    Stationary,
    /// Keeps its heading and lane.
    Straight,
    /// Keeps its heading, ends left of its start line.
    StraightLeft,
    /// Keeps its heading, ends right of its start line.
    StraightRight,
    /// Turns left past perpendicular, ending behind its start.
    LeftUTurn,
    /// Turns left.
    LeftTurn,
    /// Turns right past perpendicular, ending behind its start.
    RightUTurn,
    /// Turns right.
    RightTurn,
}

impl TrajectoryType {
    /// All types in the toolkit's enum order.
    pub const ALL: [TrajectoryType; 8] = [
        TrajectoryType::Stationary,
        TrajectoryType::Straight,
        TrajectoryType::StraightLeft,
        TrajectoryType::StraightRight,
        TrajectoryType::LeftUTurn,
        TrajectoryType::LeftTurn,
        TrajectoryType::RightUTurn,
        TrajectoryType::RightTurn,
    ];

    /// The index in [`TrajectoryType::ALL`].
    pub fn index(self) -> usize {
        Self::ALL.iter().position(|&t| t == self).expect("listed")
    }

    /// The priority a joint pair uses to take one type (higher wins): stationary,
    /// straight, straight-right, straight-left, right turn, left turn, left U-turn,
    /// right U-turn.
    pub fn priority(self) -> u8 {
        match self {
            TrajectoryType::Stationary => 0,
            TrajectoryType::Straight => 1,
            TrajectoryType::StraightRight => 2,
            TrajectoryType::StraightLeft => 3,
            TrajectoryType::RightTurn => 4,
            TrajectoryType::LeftTurn => 5,
            TrajectoryType::LeftUTurn => 6,
            TrajectoryType::RightUTurn => 7,
        }
    }

    /// The mAP bucket: right U-turns count as right turns.
    pub fn bucket(self) -> TrajectoryType {
        if self == TrajectoryType::RightUTurn {
            TrajectoryType::RightTurn
        } else {
            self
        }
    }
}

/// Thresholds of the classifier (the toolkit's values).
const MAX_STATIONARY_SPEED: f32 = 2.0;
const MAX_STATIONARY_DISPLACEMENT: f32 = 3.0;
const MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT: f32 = 2.5;
const MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN: f32 = 0.0;
const MAX_STRAIGHT_HEADING_DIFF: f32 = std::f32::consts::PI / 6.0;

fn normalize_angle(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let w = a - TAU * ((a + PI) / TAU).floor();
    if w >= PI {
        w - TAU
    } else {
        w
    }
}

/// Classifies a track from its state at `current` (must be valid) and its last valid
/// state after it; `None` when either is missing.
///
/// Stationary: the larger of the two speeds < 2 m/s and the displacement < 3 m. Else,
/// with the displacement in the start frame (+y left) and the heading change wrapped to
/// [-pi, pi): |heading change| < pi/6 is straight (|dy| < 2.5 m), straight-right (dy < 0)
/// or straight-left; else dy < 0 is a right U-turn (dx < 0) or right turn, and dy >= 0 a
/// left U-turn (dx < 0) or left turn.
pub fn classify_track(states: &[TrackState], current: usize) -> Option<TrajectoryType> {
    let start = states.get(current).filter(|s| s.valid)?;
    let end = states.iter().skip(current + 1).rev().find(|s| s.valid)?;
    let (ddx, ddy) = (end.x - start.x, end.y - start.y);
    let displacement = ddx.hypot(ddy);
    let heading_diff = normalize_angle(end.heading - start.heading);
    let (s, c) = start.heading.sin_cos();
    let (dx, dy) = (c * ddx + s * ddy, -s * ddx + c * ddy);
    let max_speed = start.vx.hypot(start.vy).max(end.vx.hypot(end.vy));
    use TrajectoryType as T;
    Some(if max_speed < MAX_STATIONARY_SPEED && displacement < MAX_STATIONARY_DISPLACEMENT {
        T::Stationary
    } else if heading_diff.abs() < MAX_STRAIGHT_HEADING_DIFF {
        if dy.abs() < MAX_LATERAL_DISPLACEMENT_FOR_STRAIGHT {
            T::Straight
        } else if dy < 0.0 {
            T::StraightRight
        } else {
            T::StraightLeft
        }
    } else if dy < 0.0 {
        if dx < -MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN {
            T::RightUTurn
        } else {
            T::RightTurn
        }
    } else if dx < -MIN_LONGITUDINAL_DISPLACEMENT_FOR_U_TURN {
        T::LeftUTurn
    } else {
        T::LeftTurn
    })
}
