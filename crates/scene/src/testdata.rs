//! Locating the real scenario files that tests and benches read (`../shared/data`).
//!
//! The directory is `$NASHFORMER_SHARED_DATA` when set, else the first `shared/data`
//! found beside an ancestor of the crate. A user's clone usually has none: tests then
//! skip with a message, except under CI (`CI=true`), where missing data is a failure.

use std::path::PathBuf;

/// The environment variable that overrides where the shared data lives.
pub const SHARED_DATA_ENV: &str = "NASHFORMER_SHARED_DATA";

/// The shared data directory, if one exists.
pub fn shared_data_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os(SHARED_DATA_ENV) {
        let dir = PathBuf::from(dir);
        return dir.is_dir().then_some(dir);
    }
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    here.ancestors().map(|a| a.join("shared").join("data")).find(|d| d.join("README.md").is_file())
}

/// Whether this runs under CI: `CI` set to `true`, `1` or `yes` in any case (CI services
/// write `true`, some `1` or `TRUE`).
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| matches!(v.trim().to_ascii_lowercase().as_str(), "true" | "1" | "yes"))
}

/// A file under the shared data directory, for a test named `who`.
///
/// Returns `None` (after saying the test is skipped, and why) when the data is missing;
/// panics instead when `CI=true`, because CI must test against the real files.
pub fn shared_file(who: &str, relative: &str) -> Option<PathBuf> {
    let found = shared_data_dir().map(|d| d.join(relative)).filter(|p| p.is_file());
    if found.is_none() {
        let why = format!(
            "{who}: shared data file {relative} not found (set {SHARED_DATA_ENV} or place the data in ../shared/data)"
        );
        if under_ci() {
            panic!("{why}; under CI missing data is a failure");
        }
        say_skipped(&why);
    }
    found
}

/// Says `SKIPPED why` on stderr where it is seen: straight to the stream, because the
/// test harness captures `eprintln!` of passing tests.
pub fn say_skipped(why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {why}");
}

/// The four real Scenario files named in `shared/data/README.md`, relative to the data dir.
pub const REAL_SCENARIO_FILES: [&str; 4] = [
    "womd/motion_data_one_scenario.tfrecord",
    "womd/womd_scenario_input.tfrecord",
    "womd/real_extra.tfrecord",
    "nuscenes/nuscenes_mini.tfrecord",
];

use crate::scenario::*;

/// `scenario` moved rigidly: every position, velocity, heading, map point and signal stop
/// point rotated by `theta` (radians) about the origin, then shifted by `(dx, dy)`.
pub fn moved(scenario: &Scenario, theta: f64, dx: f64, dy: f64) -> Scenario {
    let (sn, cs) = theta.sin_cos();
    let mut out = scenario.clone();
    for t in &mut out.tracks {
        for st in &mut t.states {
            (st.x, st.y) = (cs * st.x - sn * st.y + dx, sn * st.x + cs * st.y + dy);
            let (vx, vy) = (f64::from(st.vx), f64::from(st.vy));
            (st.vx, st.vy) = ((cs * vx - sn * vy) as f32, (sn * vx + cs * vy) as f32);
            st.heading = normalize_angle((f64::from(st.heading) + theta) as f32);
        }
    }
    let mv = |p: &mut Point3| (p.x, p.y) = (cs * p.x - sn * p.y + dx, sn * p.x + cs * p.y + dy);
    for f in &mut out.map_features {
        match &mut f.kind {
            MapFeatureKind::Lane(l) => l.polyline.iter_mut().for_each(mv),
            MapFeatureKind::RoadLine(l) => l.polyline.iter_mut().for_each(mv),
            MapFeatureKind::RoadEdge(e) => e.polyline.iter_mut().for_each(mv),
            MapFeatureKind::StopSign(s) => mv(&mut s.position),
            MapFeatureKind::Crosswalk(p) | MapFeatureKind::SpeedBump(p) | MapFeatureKind::Driveway(p) => {
                p.iter_mut().for_each(mv)
            }
            MapFeatureKind::Unset => {}
        }
    }
    for d in &mut out.dynamic_map_states {
        d.lane_states.iter_mut().for_each(|s| mv(&mut s.stop_point));
    }
    out
}

/// A small deterministic scene for tests, examples and fixtures: two vehicles approach a
/// four-way crossing on perpendicular lanes (the interactive pair, ids 1 and 2), a third
/// vehicle follows the first, a pedestrian waits by a crosswalk, a parked car sits by the
/// kerb. 91 steps at 10 Hz, current step 10. `variant` shifts the speeds a little so that
/// several distinct scenes can be made.
pub fn synthetic_crossing(variant: u32) -> Scenario {
    let n_steps = 91;
    let dt = 0.1;
    let timestamps: Vec<f64> = (0..n_steps).map(|t| t as f64 * dt).collect();
    let bump = f64::from(variant % 7) * 0.3;
    let straight = |id: i32, object_type, start: (f64, f64), heading: f64, speed: f64, valid_from: usize| {
        let (s, c) = heading.sin_cos();
        let states = (0..n_steps)
            .map(|t| {
                let d = speed * t as f64 * dt;
                ObjectState {
                    x: start.0 + c * d,
                    y: start.1 + s * d,
                    z: 0.5,
                    length: if object_type == ObjectType::Pedestrian { 0.6 } else { 4.6 },
                    width: if object_type == ObjectType::Pedestrian { 0.6 } else { 1.9 },
                    height: 1.6,
                    heading: normalize_angle(heading as f32),
                    vx: (speed * c) as f32,
                    vy: (speed * s) as f32,
                    valid: t >= valid_from,
                }
            })
            .collect();
        Track { id, object_type, states }
    };
    let tracks = vec![
        straight(1, ObjectType::Vehicle, (-40.0, -1.75), 0.0, 8.0 + bump, 0),
        straight(2, ObjectType::Vehicle, (1.75, -45.0), std::f64::consts::FRAC_PI_2, 9.0 - bump, 0),
        straight(3, ObjectType::Vehicle, (-52.0, -1.75), 0.0, 8.0 + bump, 3),
        straight(4, ObjectType::Pedestrian, (6.0, 8.0), std::f64::consts::PI, 0.2, 0),
        straight(5, ObjectType::Vehicle, (-20.0, -6.0), 0.0, 0.0, 0),
    ];
    let line = |from: (f64, f64), to: (f64, f64), spacing: f64| -> Vec<Point3> {
        let length = ((to.0 - from.0).powi(2) + (to.1 - from.1).powi(2)).sqrt();
        let n = (length / spacing).round() as usize;
        (0..=n)
            .map(|i| {
                let f = i as f64 / n as f64;
                Point3 { x: from.0 + f * (to.0 - from.0), y: from.1 + f * (to.1 - from.1), z: 0.0 }
            })
            .collect()
    };
    let lane = |id: i64, from, to, exits: Vec<i64>| MapFeature {
        id,
        kind: MapFeatureKind::Lane(Lane {
            speed_limit_mph: 25.0,
            lane_type: 2,
            polyline: line(from, to, 0.5),
            exit_lanes: exits,
            ..Default::default()
        }),
    };
    let map_features = vec![
        lane(100, (-60.0, -1.75), (60.0, -1.75), vec![]),
        lane(101, (60.0, 1.75), (-60.0, 1.75), vec![]),
        lane(102, (1.75, -60.0), (1.75, 60.0), vec![]),
        lane(103, (-1.75, 60.0), (-1.75, -60.0), vec![]),
        MapFeature {
            id: 200,
            kind: MapFeatureKind::RoadLine(RoadLine { line_type: 7, polyline: line((-60.0, 0.0), (-8.0, 0.0), 0.5) }),
        },
        MapFeature {
            id: 300,
            kind: MapFeatureKind::RoadEdge(RoadEdge { edge_type: 1, polyline: line((-60.0, -3.7), (-3.7, -3.7), 0.5) }),
        },
        MapFeature {
            id: 301,
            kind: MapFeatureKind::RoadEdge(RoadEdge { edge_type: 1, polyline: line((3.7, -60.0), (3.7, -3.7), 0.5) }),
        },
        MapFeature {
            id: 400,
            kind: MapFeatureKind::Crosswalk(vec![
                Point3 { x: 4.0, y: -3.5, z: 0.0 },
                Point3 { x: 7.0, y: -3.5, z: 0.0 },
                Point3 { x: 7.0, y: 3.5, z: 0.0 },
                Point3 { x: 4.0, y: 3.5, z: 0.0 },
            ]),
        },
        MapFeature {
            id: 500,
            kind: MapFeatureKind::StopSign(StopSign { lanes: vec![102], position: Point3 { x: 4.0, y: -5.0, z: 0.0 } }),
        },
    ];
    Scenario {
        id: format!("synthetic_crossing_{variant}"),
        timestamps,
        current_time_index: 10,
        tracks,
        map_features,
        dynamic_map_states: vec![DynamicMapState::default(); n_steps],
        sdc_track_index: Some(2),
        tracks_to_predict: vec![
            RequiredPrediction { track_index: 0, difficulty: 1 },
            RequiredPrediction { track_index: 1, difficulty: 1 },
        ],
        objects_of_interest: vec![1, 2],
    }
}
