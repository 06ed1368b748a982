//! Tokenizer sizes and geometry settings.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How a scene is cut into agent-centric inputs (DESIGN 3.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenizerConfig {
    /// Most agents per target view (both targets included). By default, this is 64.
    pub max_agents: usize,
    /// History steps per agent, ending at the current step. By default, this is 11.
    pub n_history: usize,
    /// Future steps of the targets after the current step. By default, this is 80.
    pub n_future: usize,
    /// Most map segments per target view. By default, this is 256.
    pub max_map_segments: usize,
    /// Points per map segment. By default, this is 20.
    pub points_per_segment: usize,
    /// Polylines break where consecutive points are farther apart (m). By default, this is 1.0.
    pub break_distance: f64,
    /// Map segments are ranked by distance to the point this far ahead of the agent (m).
    /// By default, this is 30.0.
    pub map_center_ahead: f64,
    /// What the segments' distance is measured to. By default, this is `point`.
    #[serde(default)]
    pub map_ranking: MapRanking,
    /// The ranking point also moves this many seconds of the target's current speed
    /// further ahead (0: a fixed distance), so that a fast target's map reaches as far
    /// along its path as a slow one's. By default, this is 0.
    #[serde(default)]
    pub map_center_seconds: f64,
    /// Polygon edges (crosswalks, speed bumps, driveways) are resampled at this spacing (m)
    /// so that they survive the break rule. By default, this is 0.5.
    pub polygon_spacing: f64,
    /// Also write every agent's future (for dense future prediction). By default, this is false.
    #[serde(default)]
    pub agent_futures: bool,
}

/// How map segments are ranked for a view (nearest first, `max_map_segments` kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapRanking {
    /// By the distance of the segment's centroid to the point `map_center_ahead` (plus
    /// `map_center_seconds` of the current speed) ahead of the target.
    #[default]
    Point,
    /// By its distance to the straight line from the target to that point: the map
    /// along the whole way a target would go at its current heading.
    Ray,
}

impl Default for TokenizerConfig {
    fn default() -> Self {
        Self {
            max_agents: 64,
            n_history: 11,
            n_future: 80,
            max_map_segments: 256,
            points_per_segment: 20,
            break_distance: 1.0,
            map_center_ahead: 30.0,
            map_center_seconds: 0.0,
            map_ranking: MapRanking::Point,
            polygon_spacing: 0.5,
            agent_futures: false,
        }
    }
}

impl TokenizerConfig {
    /// Checks every value, naming the first that is out of range.
    pub fn check(&self) -> Result<()> {
        let positive = |field: &'static str, value: usize, min: usize| {
            if value < min {
                return Err(Error::Config {
                    field,
                    value: value.to_string(),
                    reason: format!("must be at least {min}"),
                });
            }
            Ok(())
        };
        positive("max_agents", self.max_agents, 2)?;
        positive("n_history", self.n_history, 2)?;
        positive("n_future", self.n_future, 1)?;
        positive("max_map_segments", self.max_map_segments, 1)?;
        positive("points_per_segment", self.points_per_segment, 2)?;
        let metres = |field: &'static str, value: f64| {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::Config {
                    field,
                    value: value.to_string(),
                    reason: "must be a positive number of metres".into(),
                });
            }
            Ok(())
        };
        metres("break_distance", self.break_distance)?;
        metres("polygon_spacing", self.polygon_spacing)?;
        if !self.map_center_ahead.is_finite() {
            return Err(Error::Config {
                field: "map_center_ahead",
                value: self.map_center_ahead.to_string(),
                reason: "must be finite".into(),
            });
        }
        if !(self.map_center_seconds.is_finite() && self.map_center_seconds >= 0.0) {
            return Err(Error::Config {
                field: "map_center_seconds",
                value: self.map_center_seconds.to_string(),
                reason: "must be a non-negative number of seconds".into(),
            });
        }
        if self.polygon_spacing > self.break_distance {
            return Err(Error::Config {
                field: "polygon_spacing",
                value: self.polygon_spacing.to_string(),
                reason: format!(
                    "must not exceed break_distance ({}), or polygons would be broken into single points",
                    self.break_distance
                ),
            });
        }
        Ok(())
    }

    /// Channels per agent history step: `19 + n_history` (see [`crate::token::agent_channel`]).
    pub fn agent_channels(&self) -> usize {
        agent_channel::TIME_ONE_HOT + self.n_history + 8
    }
}

/// Channel layout of an agent history step (`agents[.., .., c]`).
///
/// `x, y, z, length, width, height, type one-hot (vehicle, pedestrian, cyclist), is_target,
/// is_sdc, time one-hot (n_history), time_s, sin heading, cos heading, vx, vy, ax, ay, valid`.
/// Positions, headings, velocities and accelerations are in the target's frame; time is
/// seconds relative to the current step (<= 0).
pub mod agent_channel {
    /// x (m).
    pub const X: usize = 0;
    /// y (m).
    pub const Y: usize = 1;
    /// z (m), relative to the target's z.
    pub const Z: usize = 2;
    /// Box length (m).
    pub const LENGTH: usize = 3;
    /// Box width (m).
    pub const WIDTH: usize = 4;
    /// Box height (m).
    pub const HEIGHT: usize = 5;
    /// Start of the 3-wide object-type one-hot (vehicle, pedestrian, cyclist).
    pub const TYPE_ONE_HOT: usize = 6;
    /// 1 for both target agents.
    pub const IS_TARGET: usize = 9;
    /// 1 for the self-driving car.
    pub const IS_SDC: usize = 10;
    /// Start of the `n_history`-wide time one-hot.
    pub const TIME_ONE_HOT: usize = 11;
    /// Offsets after the time one-hot: add `TIME_ONE_HOT + n_history`.
    pub mod after_time {
        /// Time in seconds relative to now.
        pub const TIME_S: usize = 0;
        /// sin of the relative heading.
        pub const SIN_HEADING: usize = 1;
        /// cos of the relative heading.
        pub const COS_HEADING: usize = 2;
        /// Velocity x (m/s).
        pub const VX: usize = 3;
        /// Velocity y (m/s).
        pub const VY: usize = 4;
        /// Acceleration x (m/s^2), from finite differences of velocity.
        pub const AX: usize = 5;
        /// Acceleration y (m/s^2).
        pub const AY: usize = 6;
        /// 1 where the step is observed.
        pub const VALID: usize = 7;
    }
}

/// Channel layout of a map point (`map[.., .., c]`), `MAP_CHANNELS` wide:
/// `x, y, z, tangent x, y, z, normal x, y, type id, previous x, previous y, valid, speed
/// limit`. The first [`LEGACY_MAP_CHANNELS`](map_channel::LEGACY_MAP_CHANNELS) are the
/// layout before the speed limit was added; a model trained on them reads only those.
pub mod map_channel {
    /// x (m).
    pub const X: usize = 0;
    /// y (m).
    pub const Y: usize = 1;
    /// z (m), relative to the target's z.
    pub const Z: usize = 2;
    /// Unit tangent x (towards the next point).
    pub const TX: usize = 3;
    /// Unit tangent y.
    pub const TY: usize = 4;
    /// Unit tangent z.
    pub const TZ: usize = 5;
    /// Normal x (= -tangent y).
    pub const NX: usize = 6;
    /// Normal y (= tangent x).
    pub const NY: usize = 7;
    /// Map type id (see [`crate::token::map_type_id`]), as a float.
    pub const TYPE_ID: usize = 8;
    /// Previous point x (the point itself at a polyline's start).
    pub const PREV_X: usize = 9;
    /// Previous point y.
    pub const PREV_Y: usize = 10;
    /// 1 for real points, 0 for padding.
    pub const VALID: usize = 11;
    /// The lane's speed limit (m/s; WOMD's `speed_limit_mph` converted); 0 where unknown
    /// (a lane without one, or one that is not finite) and on every other map type.
    pub const SPEED_LIMIT: usize = 12;
    /// Number of channels.
    pub const MAP_CHANNELS: usize = 13;
    /// Number of channels before [`SPEED_LIMIT`] was added (the same first channels).
    pub const LEGACY_MAP_CHANNELS: usize = 12;
}

/// Channels per future step of a target: `x, y, vx, vy` in the view's frame.
pub const FUTURE_CHANNELS: usize = 4;
