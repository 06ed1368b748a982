//! The world-frame scenario model (DESIGN 3.1), mirroring WOMD's `Scenario`.
//!
//! Positions are in metres in the world frame of the log, headings in radians normalized
//! to [-pi, pi), velocities in m/s. One [`ObjectState`] per track and time step.

use serde::{Deserialize, Serialize};

/// A logged driving scene: agents' tracks over time, the map, and which agents to predict.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scenario {
    /// Unique id of the scenario (WOMD `scenario_id`).
    pub id: String,
    /// Time of every step in seconds, `[n_steps]`.
    pub timestamps: Vec<f64>,
    /// The step that is "now": steps `0..=current_time_index` are history.
    pub current_time_index: usize,
    /// Every agent's track; all have `n_steps` states.
    pub tracks: Vec<Track>,
    /// Static map: lanes, lines, edges, stop signs, polygons.
    pub map_features: Vec<MapFeature>,
    /// Traffic-signal states, one entry per step (may be empty).
    pub dynamic_map_states: Vec<DynamicMapState>,
    /// Index into `tracks` of the self-driving car, if known.
    pub sdc_track_index: Option<usize>,
    /// The tracks WOMD asks to predict.
    pub tracks_to_predict: Vec<RequiredPrediction>,
    /// Track ids of the interacting agents (WOMD interactive split: two ids).
    pub objects_of_interest: Vec<i32>,
}

impl Scenario {
    /// Number of time steps.
    pub fn n_steps(&self) -> usize {
        self.timestamps.len()
    }

    /// Index into `tracks` of the track with this id.
    pub fn track_index_of(&self, id: i32) -> Option<usize> {
        self.tracks.iter().position(|t| t.id == id)
    }

    /// True when any step carries a traffic-signal state.
    pub fn has_traffic_lights(&self) -> bool {
        self.dynamic_map_states.iter().any(|d| !d.lane_states.is_empty())
    }
}

/// Kind of road user.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ObjectType {
    /// Not set in the source.
    #[default]
    Unset,
    /// Cars, trucks, buses.
    Vehicle,
    /// People on foot.
    Pedestrian,
    /// Bicycles (and, in some sources, motorcycles).
    Cyclist,
    /// Anything else (cones, barriers, animals).
    Other,
}

impl ObjectType {
    /// The WOMD enum code (`TYPE_UNSET` = 0 ... `TYPE_OTHER` = 4).
    pub fn code(self) -> i32 {
        match self {
            ObjectType::Unset => 0,
            ObjectType::Vehicle => 1,
            ObjectType::Pedestrian => 2,
            ObjectType::Cyclist => 3,
            ObjectType::Other => 4,
        }
    }

    /// The type for a WOMD enum code, `None` if the code is not defined.
    pub fn from_code(code: i32) -> Option<Self> {
        Some(match code {
            0 => ObjectType::Unset,
            1 => ObjectType::Vehicle,
            2 => ObjectType::Pedestrian,
            3 => ObjectType::Cyclist,
            4 => ObjectType::Other,
            _ => return None,
        })
    }
}

/// One agent over the whole scenario.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// The agent's id, unique within the scenario.
    pub id: i32,
    /// Its kind.
    pub object_type: ObjectType,
    /// One state per step, `[n_steps]`.
    pub states: Vec<ObjectState>,
}

/// An agent's box and motion at one step. Invalid states carry no information.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObjectState {
    /// Box centre x (m).
    pub x: f64,
    /// Box centre y (m).
    pub y: f64,
    /// Box centre z (m).
    pub z: f64,
    /// Box length along the heading (m).
    pub length: f32,
    /// Box width (m).
    pub width: f32,
    /// Box height (m).
    pub height: f32,
    /// Heading in radians, in [-pi, pi).
    pub heading: f32,
    /// Velocity x (m/s).
    pub vx: f32,
    /// Velocity y (m/s).
    pub vy: f32,
    /// Whether the agent was observed at this step.
    pub valid: bool,
}

impl ObjectState {
    /// Speed in m/s.
    pub fn speed(&self) -> f32 {
        self.vx.hypot(self.vy)
    }
}

/// A WOMD prediction request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RequiredPrediction {
    /// Index into `tracks`.
    pub track_index: usize,
    /// WOMD difficulty level (0 none, 1 level 1, 2 level 2).
    pub difficulty: i32,
}

/// A point of the map (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point3 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

/// One map element.
#[derive(Debug, Clone, PartialEq)]
pub struct MapFeature {
    /// The feature's id, unique within the scenario.
    pub id: i64,
    /// What it is.
    pub kind: MapFeatureKind,
}

/// The kinds of map element WOMD defines.
#[derive(Debug, Clone, PartialEq)]
pub enum MapFeatureKind {
    /// A lane centreline with its topology.
    Lane(Lane),
    /// A painted line.
    RoadLine(RoadLine),
    /// A road boundary.
    RoadEdge(RoadEdge),
    /// A stop sign.
    StopSign(StopSign),
    /// A crosswalk polygon.
    Crosswalk(Vec<Point3>),
    /// A speed-bump polygon.
    SpeedBump(Vec<Point3>),
    /// A driveway polygon.
    Driveway(Vec<Point3>),
    /// A feature with no kind set (kept so that nothing is lost).
    Unset,
}

impl MapFeatureKind {
    /// The snake_case name used in summaries (`lane`, `road_line`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            MapFeatureKind::Lane(_) => "lane",
            MapFeatureKind::RoadLine(_) => "road_line",
            MapFeatureKind::RoadEdge(_) => "road_edge",
            MapFeatureKind::StopSign(_) => "stop_sign",
            MapFeatureKind::Crosswalk(_) => "crosswalk",
            MapFeatureKind::SpeedBump(_) => "speed_bump",
            MapFeatureKind::Driveway(_) => "driveway",
            MapFeatureKind::Unset => "unset",
        }
    }

    /// The feature's points: a polyline, a polygon (not closed), or the stop sign's position.
    pub fn points(&self) -> &[Point3] {
        match self {
            MapFeatureKind::Lane(l) => &l.polyline,
            MapFeatureKind::RoadLine(l) => &l.polyline,
            MapFeatureKind::RoadEdge(e) => &e.polyline,
            MapFeatureKind::StopSign(s) => std::slice::from_ref(&s.position),
            MapFeatureKind::Crosswalk(p) | MapFeatureKind::SpeedBump(p) | MapFeatureKind::Driveway(p) => p,
            MapFeatureKind::Unset => &[],
        }
    }

    /// True for polygons (crosswalk, speed bump, driveway), whose last point joins the first.
    pub fn is_polygon(&self) -> bool {
        matches!(self, MapFeatureKind::Crosswalk(_) | MapFeatureKind::SpeedBump(_) | MapFeatureKind::Driveway(_))
    }
}

/// A lane centreline.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Lane {
    /// Speed limit in miles per hour (0 when unknown).
    pub speed_limit_mph: f64,
    /// WOMD lane type code: 0 undefined, 1 freeway, 2 surface street, 3 bike lane.
    pub lane_type: i32,
    /// Whether the lane is an interpolated connection through an intersection.
    pub interpolating: bool,
    /// Centreline points.
    pub polyline: Vec<Point3>,
    /// Ids of lanes that flow into this one.
    pub entry_lanes: Vec<i64>,
    /// Ids of lanes this one flows into.
    pub exit_lanes: Vec<i64>,
    /// Lanes one may change into on the left.
    pub left_neighbors: Vec<LaneNeighbor>,
    /// Lanes one may change into on the right.
    pub right_neighbors: Vec<LaneNeighbor>,
    /// Boundary features along the left side.
    pub left_boundaries: Vec<BoundarySegment>,
    /// Boundary features along the right side.
    pub right_boundaries: Vec<BoundarySegment>,
}

/// A stretch of a lane next to a boundary feature.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BoundarySegment {
    /// First lane point index of the stretch.
    pub lane_start_index: i32,
    /// Last lane point index of the stretch.
    pub lane_end_index: i32,
    /// Id of the boundary feature.
    pub boundary_feature_id: i64,
    /// WOMD road-line type code of the boundary.
    pub boundary_type: i32,
}

/// A neighbouring lane over a stretch of this lane.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct LaneNeighbor {
    /// Id of the neighbouring lane.
    pub feature_id: i64,
    /// First point index in this lane.
    pub self_start_index: i32,
    /// Last point index in this lane.
    pub self_end_index: i32,
    /// First point index in the neighbour.
    pub neighbor_start_index: i32,
    /// Last point index in the neighbour.
    pub neighbor_end_index: i32,
    /// Boundaries between the two lanes.
    pub boundaries: Vec<BoundarySegment>,
}

/// A painted line. `line_type` is WOMD's code (0 unknown, 1 broken single white, ...,
/// 8 passing double yellow).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RoadLine {
    /// WOMD road-line type code.
    pub line_type: i32,
    /// Points.
    pub polyline: Vec<Point3>,
}

/// A road edge. `edge_type` is WOMD's code (0 unknown, 1 boundary, 2 median).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RoadEdge {
    /// WOMD road-edge type code.
    pub edge_type: i32,
    /// Points.
    pub polyline: Vec<Point3>,
}

/// A stop sign and the lanes it controls.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StopSign {
    /// Ids of the controlled lanes.
    pub lanes: Vec<i64>,
    /// Where the sign stands.
    pub position: Point3,
}

/// Traffic-signal states at one step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DynamicMapState {
    /// One state per controlled lane.
    pub lane_states: Vec<SignalLaneState>,
}

/// One lane's signal at one step. `state` is WOMD's code (0 unknown, 1 arrow stop, ...,
/// 4 stop, 5 caution, 6 go, 7 flashing stop, 8 flashing caution).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SignalLaneState {
    /// Id of the controlled lane.
    pub lane: i64,
    /// WOMD signal state code.
    pub state: i32,
    /// Where the lane's stop line is.
    pub stop_point: Point3,
}

/// Normalizes an angle to [-pi, pi).
pub fn normalize_angle(angle: f32) -> f32 {
    use std::f32::consts::PI;
    if (-PI..PI).contains(&angle) || !angle.is_finite() {
        return angle;
    }
    let a = f64::from(angle);
    let tau = std::f64::consts::TAU;
    let wrapped = (a - tau * ((a + std::f64::consts::PI) / tau).floor()) as f32;
    // Rounding to f32 can land a hair outside; both edges fold to -pi.
    if (-PI..PI).contains(&wrapped) {
        wrapped
    } else {
        -PI
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::PI;

    #[test]
    fn angles_wrap_into_half_open_range() {
        for (input, expected) in
            [(0.0, 0.0), (PI, -PI), (-PI, -PI), (3.0 * PI, -PI), (7.0, 7.0 - 2.0 * PI), (-4.0, -4.0 + 2.0 * PI)]
        {
            let got = normalize_angle(input);
            assert!((got - expected).abs() < 1e-5, "{input} -> {got}, expected {expected}");
            assert!((-PI..PI).contains(&got), "{input} -> {got}");
        }
    }
}
