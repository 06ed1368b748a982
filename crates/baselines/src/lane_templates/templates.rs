//! The fitted choice of joint templates, its parameters, and its JSON file.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::profile::SpeedProfile;

/// Parameters of the route search and the speed profiles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaneTemplateParams {
    /// Lanes farther than this from the agent (m) are not matched; with none matched the
    /// agent gets a straight line along its direction of motion. By default, this is 5.
    pub search_radius: f64,
    /// A lane matches only where its direction is within this of the agent's box heading
    /// (degrees). By default, this is 45.
    pub heading_tolerance_deg: f64,
    /// Besides the nearest matching lane, lanes at most this much farther (m) are matched
    /// too (overlapping connectors that start at the same place); parallel lanes are not.
    /// By default, this is 1.
    pub overlap_tolerance: f64,
    /// Routes kept per agent, straightest first. By default, this is 4.
    pub max_routes: usize,
    /// A route whose heading changes by less than this (degrees) is `straight`; more to
    /// the left is `left`, to the right `right` (U-turns included). By default, this is 30
    /// (the WOMD trajectory types' straight limit).
    pub straight_tolerance_deg: f64,
    /// A route covers the distance driven in 8 s at the current speed plus this (m).
    /// By default, this is 20.
    pub length_margin: f64,
    /// Two routes whose points at a quarter, half and all of that length are all within
    /// this (m) are one route. By default, this is 1.
    pub duplicate_distance: f64,
    /// The `slow` profile's deceleration (m/s^2). By default, this is 1.5.
    pub slow_deceleration: f64,
    /// The share of the current speed the `slow` profile slows to, then holds. By default,
    /// this is 0.5.
    pub slow_fraction: f64,
    /// The `stop` profile's deceleration (m/s^2), down to standing still. By default, this is 3.
    pub stop_deceleration: f64,
}

impl Default for LaneTemplateParams {
    fn default() -> Self {
        Self {
            search_radius: 5.0,
            heading_tolerance_deg: 45.0,
            overlap_tolerance: 1.0,
            max_routes: 4,
            straight_tolerance_deg: 30.0,
            length_margin: 20.0,
            duplicate_distance: 1.0,
            slow_deceleration: 1.5,
            slow_fraction: 0.5,
            stop_deceleration: 3.0,
        }
    }
}

impl LaneTemplateParams {
    /// Checks every value's range.
    pub fn check(&self) -> Result<()> {
        let positive = [
            ("search_radius", self.search_radius),
            ("heading_tolerance_deg", self.heading_tolerance_deg),
            ("straight_tolerance_deg", self.straight_tolerance_deg),
            ("duplicate_distance", self.duplicate_distance),
            ("slow_deceleration", self.slow_deceleration),
            ("stop_deceleration", self.stop_deceleration),
        ];
        let non_negative = [("overlap_tolerance", self.overlap_tolerance), ("length_margin", self.length_margin)];
        let bad = |field: &str, reason: String| Error::InvalidTemplates { field: format!("params.{field}"), reason };
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(field, format!("{value} is not a finite number > 0")));
            }
        }
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(field, format!("{value} is not a finite number >= 0")));
            }
        }
        if !(0.0..=1.0).contains(&self.slow_fraction) {
            return Err(bad("slow_fraction", format!("{} is not in [0, 1]", self.slow_fraction)));
        }
        if self.max_routes == 0 {
            return Err(bad("max_routes", "must be at least 1".into()));
        }
        Ok(())
    }
}

/// How an agent's speed evolves along its route.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProfileKind {
    /// Constant speed.
    Keep,
    /// Decelerate to a share of the current speed, then hold it.
    Slow,
    /// Decelerate to a stop.
    Stop,
}

impl ProfileKind {
    /// Every profile, in index order.
    pub const ALL: [ProfileKind; 3] = [ProfileKind::Keep, ProfileKind::Slow, ProfileKind::Stop];

    /// The profile from the current speed (m/s).
    pub fn speed_profile(self, speed: f64, params: &LaneTemplateParams) -> SpeedProfile {
        match self {
            ProfileKind::Keep => SpeedProfile::constant(speed),
            ProfileKind::Slow => SpeedProfile {
                initial_speed: speed,
                deceleration: params.slow_deceleration,
                final_speed: speed * params.slow_fraction,
            },
            ProfileKind::Stop => SpeedProfile::braking(speed, params.stop_deceleration),
        }
    }
}

/// Which way a route goes over the distance an agent covers in 8 s (plus the margin).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RouteClass {
    /// Heading change within `straight_tolerance_deg`.
    Straight,
    /// Turning left by more.
    Left,
    /// Turning right by more.
    Right,
}

impl RouteClass {
    /// Every class, in index order.
    pub const ALL: [RouteClass; 3] = [RouteClass::Straight, RouteClass::Left, RouteClass::Right];

    /// The class of a heading change (rad, left positive).
    pub fn of(heading_change: f64, params: &LaneTemplateParams) -> Self {
        if heading_change.abs() < params.straight_tolerance_deg.to_radians() {
            RouteClass::Straight
        } else if heading_change > 0.0 {
            RouteClass::Left
        } else {
            RouteClass::Right
        }
    }
}

/// One agent's part of a joint template: the straightest of its routes of a class, with
/// a speed profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentTemplate {
    /// Which way the route goes.
    pub route: RouteClass,
    /// The speed profile along it.
    pub profile: ProfileKind,
}

impl std::fmt::Display for AgentTemplate {
    /// `straight keep`, `left stop`, ...: the JSON names.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let route = match self.route {
            RouteClass::Straight => "straight",
            RouteClass::Left => "left",
            RouteClass::Right => "right",
        };
        let profile = match self.profile {
            ProfileKind::Keep => "keep",
            ProfileKind::Slow => "slow",
            ProfileKind::Stop => "stop",
        };
        write!(f, "{route} {profile}")
    }
}

/// A joint template: an [`AgentTemplate`] per target agent and a confidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTemplate {
    /// Agent 0's and agent 1's templates, in [`nashformer_scene::target_pair`] order.
    pub agents: [AgentTemplate; 2],
    /// The mode's confidence: the share of fitting scenes it was the nearest for.
    pub confidence: f64,
}

/// The most joint templates a [`Templates`] holds: every pair of (route class, profile).
pub const MAX_TEMPLATES: usize = (RouteClass::ALL.len() * ProfileKind::ALL.len()).pow(2);

/// The ranked joint templates of `lane-templates` (see [`crate::lane_templates()`] for how
/// a scene's six modes are taken from them).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Templates {
    /// The route search and profile parameters (fitted with, and used for, prediction).
    #[serde(default)]
    pub params: LaneTemplateParams,
    /// Scenes the fit counted (0 for [`Templates::default`]).
    pub n_fit_scenes: usize,
    /// Scenes the fit could not use (no target pair, or no logged future).
    #[serde(default)]
    pub n_skipped_scenes: usize,
    /// Distinct joint templates, most frequent first, at most [`MAX_TEMPLATES`]. Empty by
    /// default (unfitted): then every mode comes from the fill rule.
    pub templates: Vec<JointTemplate>,
}

impl Templates {
    /// Checks the parameters, the number of templates, that none repeats, and the
    /// confidences.
    pub fn check(&self) -> Result<()> {
        self.params.check()?;
        let bad = |field: String, reason: String| Error::InvalidTemplates { field, reason };
        if self.templates.len() > MAX_TEMPLATES {
            return Err(bad(
                "templates".into(),
                format!("has {} entries, at most {MAX_TEMPLATES}", self.templates.len()),
            ));
        }
        for (i, t) in self.templates.iter().enumerate() {
            if !(t.confidence.is_finite() && t.confidence >= 0.0) {
                return Err(bad(
                    format!("templates[{i}].confidence"),
                    format!("{} is not finite and >= 0", t.confidence),
                ));
            }
            if let Some(j) = self.templates[..i].iter().position(|u| u.agents == t.agents) {
                return Err(bad(format!("templates[{i}].agents"), format!("repeats templates[{j}].agents")));
            }
        }
        Ok(())
    }

    /// Reads and checks a templates file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.into(), source })?;
        let templates: Templates =
            serde_json::from_str(&text).map_err(|source| Error::Json { path: path.into(), source })?;
        templates.check()?;
        Ok(templates)
    }

    /// Writes the templates as pretty JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|source| Error::Json { path: path.into(), source })?;
        nashformer_scene::write_atomically(path, |mut file| {
            use std::io::Write;
            file.write_all(text.as_bytes())?;
            file.write_all(b"\n")?;
            file.sync_all()
        })?;
        Ok(())
    }
}
