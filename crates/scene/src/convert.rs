//! Conversion between the wire structs ([`crate::proto`]) and the model ([`crate::scenario`]),
//! with the validation that keeps garbage out: every rule names the field it checks.
//!
//! Both decoders (prost's, via [`scenario_from_proto`], and the fast one in
//! [`crate::fast_decode`]) produce a [`RawScenario`] and share [`RawScenario::finish`], so
//! they accept and reject exactly the same records with the same messages.

use crate::error::{Error, RecordLocation, Result};
use crate::proto;
use crate::scenario::*;

/// A decoded scenario whose enum codes and indices are still the raw wire values.
#[derive(Debug, Default)]
pub(crate) struct RawScenario {
    /// Everything but the fields below (and with headings not yet normalized).
    pub scenario: Scenario,
    pub current_time_index: i32,
    pub sdc_track_index: Option<i32>,
    /// `(track_index, difficulty)` as on the wire.
    pub tracks_to_predict: Vec<(i32, i32)>,
    /// One raw object type code per track.
    pub object_types: Vec<i32>,
}

struct Checker<'a> {
    at: &'a RecordLocation,
    scenario_id: &'a str,
}

impl Checker<'_> {
    fn invalid(&self, field: impl Into<String>, reason: impl Into<String>) -> Error {
        Error::Invalid {
            at: self.at.clone(),
            scenario_id: self.scenario_id.to_string(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    fn index(&self, field: impl Into<String>, value: i32, len: usize, what: &str) -> Result<usize> {
        if value < 0 || value as usize >= len {
            return Err(self.invalid(field, format!("{value} is not a valid index into {len} {what}")));
        }
        Ok(value as usize)
    }

    /// Checks that every point is finite; `field(i)` names point `i`.
    fn points(&self, field: impl Fn(usize) -> String, points: &[Point3]) -> Result<()> {
        match points.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
            None => Ok(()),
            Some(i) => {
                let p = points[i];
                Err(self.invalid(field(i), format!("non-finite map point ({}, {}, {})", p.x, p.y, p.z)))
            }
        }
    }
}

impl RawScenario {
    /// Checks every rule of the format, resolves indices and enum codes, and normalizes
    /// headings to [-pi, pi). `at` names the record in errors.
    pub fn finish(self, at: &RecordLocation) -> Result<Scenario> {
        let RawScenario { mut scenario, current_time_index, sdc_track_index, tracks_to_predict, object_types } = self;
        let check = Checker { at, scenario_id: &scenario.id };
        let n_steps = scenario.timestamps.len();
        if n_steps == 0 {
            return Err(check.invalid("timestamps_seconds", "is empty; a scenario needs at least one step"));
        }
        if let Some(bad) = scenario.timestamps.iter().position(|t| !t.is_finite()) {
            return Err(check.invalid(format!("timestamps_seconds[{bad}]"), "is not finite"));
        }
        let current = check.index("current_time_index", current_time_index, n_steps, "steps")?;
        for (index, (track, &code)) in scenario.tracks.iter_mut().zip(&object_types).enumerate() {
            if track.states.len() != n_steps {
                return Err(check.invalid(
                    format!("tracks[{index}].states"),
                    format!("has {} states but the scenario has {n_steps} timestamps", track.states.len()),
                ));
            }
            track.object_type = ObjectType::from_code(code).ok_or_else(|| {
                check.invalid(format!("tracks[{index}].object_type"), format!("unknown object type code {code}"))
            })?;
            for (t, state) in track.states.iter_mut().enumerate() {
                if state.valid && !state_is_finite(state) {
                    return Err(check.invalid(
                        format!("tracks[{index}].states[{t}]"),
                        format!("valid state with a non-finite value: {state:?}"),
                    ));
                }
                state.heading = normalize_angle(state.heading);
            }
        }
        let n_tracks = scenario.tracks.len();
        let sdc = match sdc_track_index {
            None | Some(-1) => None,
            Some(v) => Some(check.index("sdc_track_index", v, n_tracks, "tracks")?),
        };
        let mut requests = Vec::with_capacity(tracks_to_predict.len());
        for (i, &(track_index, difficulty)) in tracks_to_predict.iter().enumerate() {
            let field = format!("tracks_to_predict[{i}].track_index");
            requests.push(RequiredPrediction {
                track_index: check.index(field, track_index, n_tracks, "tracks")?,
                difficulty,
            });
        }
        for (i, f) in scenario.map_features.iter().enumerate() {
            let indexed = |part: &'static str| move |j: usize| format!("map_features[{i}].{part}[{j}]");
            match &f.kind {
                MapFeatureKind::Lane(l) => check.points(indexed("lane.polyline"), &l.polyline)?,
                MapFeatureKind::RoadLine(l) => check.points(indexed("road_line.polyline"), &l.polyline)?,
                MapFeatureKind::RoadEdge(e) => check.points(indexed("road_edge.polyline"), &e.polyline)?,
                MapFeatureKind::StopSign(s) => check
                    .points(|_| format!("map_features[{i}].stop_sign.position"), std::slice::from_ref(&s.position))?,
                MapFeatureKind::Crosswalk(p) => check.points(indexed("crosswalk.polygon"), p)?,
                MapFeatureKind::SpeedBump(p) => check.points(indexed("speed_bump.polygon"), p)?,
                MapFeatureKind::Driveway(p) => check.points(indexed("driveway.polygon"), p)?,
                MapFeatureKind::Unset => {}
            }
        }
        for (t, d) in scenario.dynamic_map_states.iter().enumerate() {
            for (j, s) in d.lane_states.iter().enumerate() {
                let field = |_| format!("dynamic_map_states[{t}].lane_states[{j}].stop_point");
                check.points(field, std::slice::from_ref(&s.stop_point))?;
            }
        }
        scenario.current_time_index = current;
        scenario.sdc_track_index = sdc;
        scenario.tracks_to_predict = requests;
        Ok(scenario)
    }
}

fn state_is_finite(s: &ObjectState) -> bool {
    s.x.is_finite()
        && s.y.is_finite()
        && s.z.is_finite()
        && [s.length, s.width, s.height, s.heading, s.vx, s.vy].iter().all(|v| v.is_finite())
}

/// Converts a decoded wire scenario into the model, checking its invariants.
///
/// `at` names the record in errors. Headings are normalized to [-pi, pi).
pub fn scenario_from_proto(wire: proto::Scenario, at: &RecordLocation) -> Result<Scenario> {
    raw_from_proto(wire).finish(at)
}

fn raw_from_proto(wire: proto::Scenario) -> RawScenario {
    let object_types = wire.tracks.iter().map(|t| t.object_type.unwrap_or(0)).collect();
    let tracks = wire
        .tracks
        .into_iter()
        .map(|t| Track {
            id: t.id.unwrap_or(0),
            object_type: ObjectType::Unset,
            states: t
                .states
                .iter()
                .map(|s| ObjectState {
                    x: s.center_x.unwrap_or(0.0),
                    y: s.center_y.unwrap_or(0.0),
                    z: s.center_z.unwrap_or(0.0),
                    length: s.length.unwrap_or(0.0),
                    width: s.width.unwrap_or(0.0),
                    height: s.height.unwrap_or(0.0),
                    heading: s.heading.unwrap_or(0.0),
                    vx: s.velocity_x.unwrap_or(0.0),
                    vy: s.velocity_y.unwrap_or(0.0),
                    valid: s.valid.unwrap_or(false),
                })
                .collect(),
        })
        .collect();
    let dynamic_map_states = wire
        .dynamic_map_states
        .iter()
        .map(|d| DynamicMapState {
            lane_states: d
                .lane_states
                .iter()
                .map(|s| SignalLaneState {
                    lane: s.lane.unwrap_or(0),
                    state: s.state.unwrap_or(0),
                    stop_point: point_from_proto(&s.stop_point.unwrap_or_default()),
                })
                .collect(),
        })
        .collect();
    RawScenario {
        scenario: Scenario {
            id: wire.scenario_id.unwrap_or_default(),
            timestamps: wire.timestamps_seconds,
            current_time_index: 0,
            tracks,
            map_features: wire.map_features.iter().map(feature_from_proto).collect(),
            dynamic_map_states,
            sdc_track_index: None,
            tracks_to_predict: Vec::new(),
            objects_of_interest: wire.objects_of_interest,
        },
        current_time_index: wire.current_time_index.unwrap_or(0),
        sdc_track_index: wire.sdc_track_index,
        tracks_to_predict: wire
            .tracks_to_predict
            .iter()
            .map(|r| (r.track_index.unwrap_or(0), r.difficulty.unwrap_or(0)))
            .collect(),
        object_types,
    }
}

fn point_from_proto(p: &proto::MapPoint) -> Point3 {
    Point3 { x: p.x.unwrap_or(0.0), y: p.y.unwrap_or(0.0), z: p.z.unwrap_or(0.0) }
}

fn points_from_proto(points: &[proto::MapPoint]) -> Vec<Point3> {
    points.iter().map(point_from_proto).collect()
}

fn feature_from_proto(wire: &proto::MapFeature) -> MapFeature {
    use proto::FeatureData as F;
    let kind = match &wire.feature_data {
        None => MapFeatureKind::Unset,
        Some(F::Lane(l)) => MapFeatureKind::Lane(Lane {
            speed_limit_mph: l.speed_limit_mph.unwrap_or(0.0),
            lane_type: l.r#type.unwrap_or(0),
            interpolating: l.interpolating.unwrap_or(false),
            polyline: points_from_proto(&l.polyline),
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_neighbors: l.left_neighbors.iter().map(neighbor_from_proto).collect(),
            right_neighbors: l.right_neighbors.iter().map(neighbor_from_proto).collect(),
            left_boundaries: l.left_boundaries.iter().map(boundary_from_proto).collect(),
            right_boundaries: l.right_boundaries.iter().map(boundary_from_proto).collect(),
        }),
        Some(F::RoadLine(l)) => MapFeatureKind::RoadLine(RoadLine {
            line_type: l.r#type.unwrap_or(0),
            polyline: points_from_proto(&l.polyline),
        }),
        Some(F::RoadEdge(e)) => MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: e.r#type.unwrap_or(0),
            polyline: points_from_proto(&e.polyline),
        }),
        Some(F::StopSign(s)) => MapFeatureKind::StopSign(StopSign {
            lanes: s.lane.clone(),
            position: point_from_proto(&s.position.unwrap_or_default()),
        }),
        Some(F::Crosswalk(p)) => MapFeatureKind::Crosswalk(points_from_proto(&p.polygon)),
        Some(F::SpeedBump(p)) => MapFeatureKind::SpeedBump(points_from_proto(&p.polygon)),
        Some(F::Driveway(p)) => MapFeatureKind::Driveway(points_from_proto(&p.polygon)),
    };
    MapFeature { id: wire.id.unwrap_or(0), kind }
}

pub(crate) fn boundary_from_proto(b: &proto::BoundarySegment) -> BoundarySegment {
    BoundarySegment {
        lane_start_index: b.lane_start_index.unwrap_or(0),
        lane_end_index: b.lane_end_index.unwrap_or(0),
        boundary_feature_id: b.boundary_feature_id.unwrap_or(0),
        boundary_type: b.boundary_type.unwrap_or(0),
    }
}

pub(crate) fn neighbor_from_proto(n: &proto::LaneNeighbor) -> LaneNeighbor {
    LaneNeighbor {
        feature_id: n.feature_id.unwrap_or(0),
        self_start_index: n.self_start_index.unwrap_or(0),
        self_end_index: n.self_end_index.unwrap_or(0),
        neighbor_start_index: n.neighbor_start_index.unwrap_or(0),
        neighbor_end_index: n.neighbor_end_index.unwrap_or(0),
        boundaries: n.boundaries.iter().map(boundary_from_proto).collect(),
    }
}
/// Converts the model back into wire structs; every field is written (present).
pub fn scenario_to_proto(s: &Scenario) -> proto::Scenario {
    proto::Scenario {
        scenario_id: Some(s.id.clone()),
        timestamps_seconds: s.timestamps.clone(),
        current_time_index: Some(s.current_time_index as i32),
        tracks: s.tracks.iter().map(track_to_proto).collect(),
        dynamic_map_states: s
            .dynamic_map_states
            .iter()
            .map(|d| proto::DynamicMapState {
                lane_states: d
                    .lane_states
                    .iter()
                    .map(|l| proto::TrafficSignalLaneState {
                        lane: Some(l.lane),
                        state: Some(l.state),
                        stop_point: Some(point_to_proto(&l.stop_point)),
                    })
                    .collect(),
            })
            .collect(),
        map_features: s.map_features.iter().map(feature_to_proto).collect(),
        sdc_track_index: Some(s.sdc_track_index.map_or(-1, |i| i as i32)),
        objects_of_interest: s.objects_of_interest.clone(),
        tracks_to_predict: s
            .tracks_to_predict
            .iter()
            .map(|r| proto::RequiredPrediction {
                track_index: Some(r.track_index as i32),
                difficulty: Some(r.difficulty),
            })
            .collect(),
    }
}

fn track_to_proto(t: &Track) -> proto::Track {
    proto::Track {
        id: Some(t.id),
        object_type: Some(t.object_type.code()),
        states: t
            .states
            .iter()
            .map(|s| proto::ObjectState {
                center_x: Some(s.x),
                center_y: Some(s.y),
                center_z: Some(s.z),
                length: Some(s.length),
                width: Some(s.width),
                height: Some(s.height),
                heading: Some(s.heading),
                velocity_x: Some(s.vx),
                velocity_y: Some(s.vy),
                valid: Some(s.valid),
            })
            .collect(),
    }
}

fn point_to_proto(p: &Point3) -> proto::MapPoint {
    proto::MapPoint { x: Some(p.x), y: Some(p.y), z: Some(p.z) }
}

fn points_to_proto(points: &[Point3]) -> Vec<proto::MapPoint> {
    points.iter().map(point_to_proto).collect()
}

fn boundary_to_proto(b: &BoundarySegment) -> proto::BoundarySegment {
    proto::BoundarySegment {
        lane_start_index: Some(b.lane_start_index),
        lane_end_index: Some(b.lane_end_index),
        boundary_feature_id: Some(b.boundary_feature_id),
        boundary_type: Some(b.boundary_type),
    }
}

fn neighbor_to_proto(n: &LaneNeighbor) -> proto::LaneNeighbor {
    proto::LaneNeighbor {
        feature_id: Some(n.feature_id),
        self_start_index: Some(n.self_start_index),
        self_end_index: Some(n.self_end_index),
        neighbor_start_index: Some(n.neighbor_start_index),
        neighbor_end_index: Some(n.neighbor_end_index),
        boundaries: n.boundaries.iter().map(boundary_to_proto).collect(),
    }
}

fn feature_to_proto(f: &MapFeature) -> proto::MapFeature {
    use proto::FeatureData as F;
    let feature_data = match &f.kind {
        MapFeatureKind::Unset => None,
        MapFeatureKind::Lane(l) => Some(F::Lane(proto::LaneCenter {
            speed_limit_mph: Some(l.speed_limit_mph),
            r#type: Some(l.lane_type),
            interpolating: Some(l.interpolating),
            polyline: points_to_proto(&l.polyline),
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_neighbors: l.left_neighbors.iter().map(neighbor_to_proto).collect(),
            right_neighbors: l.right_neighbors.iter().map(neighbor_to_proto).collect(),
            left_boundaries: l.left_boundaries.iter().map(boundary_to_proto).collect(),
            right_boundaries: l.right_boundaries.iter().map(boundary_to_proto).collect(),
        })),
        MapFeatureKind::RoadLine(l) => {
            Some(F::RoadLine(proto::RoadLine { r#type: Some(l.line_type), polyline: points_to_proto(&l.polyline) }))
        }
        MapFeatureKind::RoadEdge(e) => {
            Some(F::RoadEdge(proto::RoadEdge { r#type: Some(e.edge_type), polyline: points_to_proto(&e.polyline) }))
        }
        MapFeatureKind::StopSign(s) => {
            Some(F::StopSign(proto::StopSign { lane: s.lanes.clone(), position: Some(point_to_proto(&s.position)) }))
        }
        MapFeatureKind::Crosswalk(p) => Some(F::Crosswalk(proto::Polygon { polygon: points_to_proto(p) })),
        MapFeatureKind::SpeedBump(p) => Some(F::SpeedBump(proto::Polygon { polygon: points_to_proto(p) })),
        MapFeatureKind::Driveway(p) => Some(F::Driveway(proto::Polygon { polygon: points_to_proto(p) })),
    };
    proto::MapFeature { id: Some(f.id), feature_data }
}
