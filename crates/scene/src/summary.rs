//! A one-line summary of a scenario, as `nashformer inspect --json` prints it.

use serde::Serialize;

use crate::scenario::{MapFeatureKind, ObjectType, Scenario};

/// Counts of tracks per object type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct TrackTypeCounts {
    /// Vehicles.
    pub vehicle: usize,
    /// Pedestrians.
    pub pedestrian: usize,
    /// Cyclists.
    pub cyclist: usize,
    /// Other objects.
    pub other: usize,
    /// Type not set.
    pub unset: usize,
}

/// Counts of map features per kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct MapFeatureCounts {
    /// Lane centrelines.
    pub lane: usize,
    /// Painted lines.
    pub road_line: usize,
    /// Road edges.
    pub road_edge: usize,
    /// Stop signs.
    pub stop_sign: usize,
    /// Crosswalks.
    pub crosswalk: usize,
    /// Speed bumps.
    pub speed_bump: usize,
    /// Driveways.
    pub driveway: usize,
}

/// What `inspect` reports about one scenario; serializes to exactly the documented keys.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ScenarioSummary {
    /// The scenario's id.
    pub scenario_id: String,
    /// Number of time steps.
    pub n_steps: usize,
    /// The current step.
    pub current_time_index: usize,
    /// Number of tracks.
    pub n_tracks: usize,
    /// Tracks per type.
    pub track_types: TrackTypeCounts,
    /// Number of map features (all kinds, including features with no kind set).
    pub n_map_features: usize,
    /// Map features per kind.
    pub map_feature_kinds: MapFeatureCounts,
    /// Index of the self-driving car's track, `null` when unknown.
    pub sdc_track_index: Option<usize>,
    /// Track indices WOMD asks to predict.
    pub tracks_to_predict: Vec<usize>,
    /// Track ids of the interacting agents.
    pub objects_of_interest: Vec<i32>,
    /// Whether any step has traffic-signal states.
    pub has_traffic_lights: bool,
}

impl ScenarioSummary {
    /// Summarizes a scenario.
    pub fn of(scenario: &Scenario) -> Self {
        let mut track_types = TrackTypeCounts::default();
        for t in &scenario.tracks {
            match t.object_type {
                ObjectType::Vehicle => track_types.vehicle += 1,
                ObjectType::Pedestrian => track_types.pedestrian += 1,
                ObjectType::Cyclist => track_types.cyclist += 1,
                ObjectType::Other => track_types.other += 1,
                ObjectType::Unset => track_types.unset += 1,
            }
        }
        let mut kinds = MapFeatureCounts::default();
        for f in &scenario.map_features {
            match f.kind {
                MapFeatureKind::Lane(_) => kinds.lane += 1,
                MapFeatureKind::RoadLine(_) => kinds.road_line += 1,
                MapFeatureKind::RoadEdge(_) => kinds.road_edge += 1,
                MapFeatureKind::StopSign(_) => kinds.stop_sign += 1,
                MapFeatureKind::Crosswalk(_) => kinds.crosswalk += 1,
                MapFeatureKind::SpeedBump(_) => kinds.speed_bump += 1,
                MapFeatureKind::Driveway(_) => kinds.driveway += 1,
                MapFeatureKind::Unset => {}
            }
        }
        ScenarioSummary {
            scenario_id: scenario.id.clone(),
            n_steps: scenario.n_steps(),
            current_time_index: scenario.current_time_index,
            n_tracks: scenario.tracks.len(),
            track_types,
            n_map_features: scenario.map_features.len(),
            map_feature_kinds: kinds,
            sdc_track_index: scenario.sdc_track_index,
            tracks_to_predict: scenario.tracks_to_predict.iter().map(|r| r.track_index).collect(),
            objects_of_interest: scenario.objects_of_interest.clone(),
            has_traffic_lights: scenario.has_traffic_lights(),
        }
    }
}
