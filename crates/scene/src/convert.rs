//! Conversion between the wire structs ([`crate::proto`]) and the model ([`crate::scenario`]),
//! with the validation that keeps garbage out: every rule names the field it checks.

use crate::error::{Error, RecordLocation, Result};
use crate::proto;
use crate::scenario::*;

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
            return Err(self.invalid(
                field,
                format!("{value} is not a valid index into {len} {what}"),
            ));
        }
        Ok(value as usize)
    }

    fn point(&self, field: impl FnOnce() -> String, p: &proto::MapPoint) -> Result<Point3> {
        let point = Point3 {
            x: p.x.unwrap_or(0.0),
            y: p.y.unwrap_or(0.0),
            z: p.z.unwrap_or(0.0),
        };
        if !(point.x.is_finite() && point.y.is_finite() && point.z.is_finite()) {
            return Err(self.invalid(
                field(),
                format!(
                    "non-finite map point ({}, {}, {})",
                    point.x, point.y, point.z
                ),
            ));
        }
        Ok(point)
    }

    fn points(&self, field: &str, points: &[proto::MapPoint]) -> Result<Vec<Point3>> {
        points
            .iter()
            .enumerate()
            .map(|(i, p)| self.point(|| format!("{field}[{i}]"), p))
            .collect()
    }
}

/// Converts a decoded wire scenario into the model, checking its invariants.
///
/// `at` names the record in errors. Headings are normalized to [-pi, pi).
pub fn scenario_from_proto(wire: proto::Scenario, at: &RecordLocation) -> Result<Scenario> {
    let id = wire.scenario_id.clone().unwrap_or_default();
    let check = Checker {
        at,
        scenario_id: &id,
    };
    let n_steps = wire.timestamps_seconds.len();
    if n_steps == 0 {
        return Err(check.invalid(
            "timestamps_seconds",
            "is empty; a scenario needs at least one step",
        ));
    }
    if let Some(bad) = wire.timestamps_seconds.iter().position(|t| !t.is_finite()) {
        return Err(check.invalid(format!("timestamps_seconds[{bad}]"), "is not finite"));
    }
    let current = wire.current_time_index.unwrap_or(0);
    let current_time_index = check.index("current_time_index", current, n_steps, "steps")?;
    let tracks = wire
        .tracks
        .iter()
        .enumerate()
        .map(|(i, t)| track_from_proto(&check, i, t, n_steps))
        .collect::<Result<Vec<_>>>()?;
    let sdc_track_index = match wire.sdc_track_index {
        None => None,
        Some(-1) => None,
        Some(v) => Some(check.index("sdc_track_index", v, tracks.len(), "tracks")?),
    };
    let tracks_to_predict = wire
        .tracks_to_predict
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let field = format!("tracks_to_predict[{i}].track_index");
            let track_index =
                check.index(field, r.track_index.unwrap_or(0), tracks.len(), "tracks")?;
            Ok(RequiredPrediction {
                track_index,
                difficulty: r.difficulty.unwrap_or(0),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let map_features = wire
        .map_features
        .iter()
        .enumerate()
        .map(|(i, f)| feature_from_proto(&check, i, f))
        .collect::<Result<Vec<_>>>()?;
    let dynamic_map_states = wire
        .dynamic_map_states
        .iter()
        .enumerate()
        .map(|(t, d)| {
            let lane_states = d
                .lane_states
                .iter()
                .enumerate()
                .map(|(j, s)| {
                    let field = || format!("dynamic_map_states[{t}].lane_states[{j}].stop_point");
                    Ok(SignalLaneState {
                        lane: s.lane.unwrap_or(0),
                        state: s.state.unwrap_or(0),
                        stop_point: check.point(field, &s.stop_point.unwrap_or_default())?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(DynamicMapState { lane_states })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Scenario {
        id,
        timestamps: wire.timestamps_seconds,
        current_time_index,
        tracks,
        map_features,
        dynamic_map_states,
        sdc_track_index,
        tracks_to_predict,
        objects_of_interest: wire.objects_of_interest,
    })
}

fn track_from_proto(
    check: &Checker,
    index: usize,
    wire: &proto::Track,
    n_steps: usize,
) -> Result<Track> {
    if wire.states.len() != n_steps {
        return Err(check.invalid(
            format!("tracks[{index}].states"),
            format!(
                "has {} states but the scenario has {n_steps} timestamps",
                wire.states.len()
            ),
        ));
    }
    let code = wire.object_type.unwrap_or(0);
    let object_type = ObjectType::from_code(code).ok_or_else(|| {
        check.invalid(
            format!("tracks[{index}].object_type"),
            format!("unknown object type code {code}"),
        )
    })?;
    let mut states = Vec::with_capacity(n_steps);
    for (t, s) in wire.states.iter().enumerate() {
        let state = ObjectState {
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
        };
        if state.valid {
            let finite = state.x.is_finite()
                && state.y.is_finite()
                && state.z.is_finite()
                && [
                    state.length,
                    state.width,
                    state.height,
                    state.heading,
                    state.vx,
                    state.vy,
                ]
                .iter()
                .all(|v| v.is_finite());
            if !finite {
                return Err(check.invalid(
                    format!("tracks[{index}].states[{t}]"),
                    format!("valid state with a non-finite value: {state:?}"),
                ));
            }
        }
        states.push(ObjectState {
            heading: normalize_angle(state.heading),
            ..state
        });
    }
    Ok(Track {
        id: wire.id.unwrap_or(0),
        object_type,
        states,
    })
}

fn feature_from_proto(
    check: &Checker,
    index: usize,
    wire: &proto::MapFeature,
) -> Result<MapFeature> {
    use proto::FeatureData as F;
    let field = format!("map_features[{index}]");
    let kind = match &wire.feature_data {
        None => MapFeatureKind::Unset,
        Some(F::Lane(l)) => MapFeatureKind::Lane(Lane {
            speed_limit_mph: l.speed_limit_mph.unwrap_or(0.0),
            lane_type: l.r#type.unwrap_or(0),
            interpolating: l.interpolating.unwrap_or(false),
            polyline: check.points(&format!("{field}.lane.polyline"), &l.polyline)?,
            entry_lanes: l.entry_lanes.clone(),
            exit_lanes: l.exit_lanes.clone(),
            left_neighbors: l.left_neighbors.iter().map(neighbor_from_proto).collect(),
            right_neighbors: l.right_neighbors.iter().map(neighbor_from_proto).collect(),
            left_boundaries: l.left_boundaries.iter().map(boundary_from_proto).collect(),
            right_boundaries: l.right_boundaries.iter().map(boundary_from_proto).collect(),
        }),
        Some(F::RoadLine(l)) => MapFeatureKind::RoadLine(RoadLine {
            line_type: l.r#type.unwrap_or(0),
            polyline: check.points(&format!("{field}.road_line.polyline"), &l.polyline)?,
        }),
        Some(F::RoadEdge(e)) => MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: e.r#type.unwrap_or(0),
            polyline: check.points(&format!("{field}.road_edge.polyline"), &e.polyline)?,
        }),
        Some(F::StopSign(s)) => MapFeatureKind::StopSign(StopSign {
            lanes: s.lane.clone(),
            position: check.point(
                || format!("{field}.stop_sign.position"),
                &s.position.unwrap_or_default(),
            )?,
        }),
        Some(F::Crosswalk(p)) => MapFeatureKind::Crosswalk(
            check.points(&format!("{field}.crosswalk.polygon"), &p.polygon)?,
        ),
        Some(F::SpeedBump(p)) => MapFeatureKind::SpeedBump(
            check.points(&format!("{field}.speed_bump.polygon"), &p.polygon)?,
        ),
        Some(F::Driveway(p)) => MapFeatureKind::Driveway(
            check.points(&format!("{field}.driveway.polygon"), &p.polygon)?,
        ),
    };
    Ok(MapFeature {
        id: wire.id.unwrap_or(0),
        kind,
    })
}

fn boundary_from_proto(b: &proto::BoundarySegment) -> BoundarySegment {
    BoundarySegment {
        lane_start_index: b.lane_start_index.unwrap_or(0),
        lane_end_index: b.lane_end_index.unwrap_or(0),
        boundary_feature_id: b.boundary_feature_id.unwrap_or(0),
        boundary_type: b.boundary_type.unwrap_or(0),
    }
}

fn neighbor_from_proto(n: &proto::LaneNeighbor) -> LaneNeighbor {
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
    proto::MapPoint {
        x: Some(p.x),
        y: Some(p.y),
        z: Some(p.z),
    }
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
        MapFeatureKind::RoadLine(l) => Some(F::RoadLine(proto::RoadLine {
            r#type: Some(l.line_type),
            polyline: points_to_proto(&l.polyline),
        })),
        MapFeatureKind::RoadEdge(e) => Some(F::RoadEdge(proto::RoadEdge {
            r#type: Some(e.edge_type),
            polyline: points_to_proto(&e.polyline),
        })),
        MapFeatureKind::StopSign(s) => Some(F::StopSign(proto::StopSign {
            lane: s.lanes.clone(),
            position: Some(point_to_proto(&s.position)),
        })),
        MapFeatureKind::Crosswalk(p) => Some(F::Crosswalk(proto::Polygon {
            polygon: points_to_proto(p),
        })),
        MapFeatureKind::SpeedBump(p) => Some(F::SpeedBump(proto::Polygon {
            polygon: points_to_proto(p),
        })),
        MapFeatureKind::Driveway(p) => Some(F::Driveway(proto::Polygon {
            polygon: points_to_proto(p),
        })),
    };
    proto::MapFeature {
        id: Some(f.id),
        feature_data,
    }
}
