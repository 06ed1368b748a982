//! A hand-built scene: two target vehicles, a straight lane and a lane that branches into
//! a straight continuation and a left turn.
//!
//! - Lane 1: y = -20 from x = -100 to x = 100, eastward, no exits.
//! - Lane 2: x = 20 from y = -100 to y = -10, northward; exits to lanes 5 and 3.
//! - Lane 5: x = 20 from y = -10 to y = 90 (straight on).
//! - Lane 3: a left turn, the quarter circle of radius 10 about (10, -10) from (20, -10)
//!   (heading north) to (10, 0) (heading west), as `TURN_SEGMENTS` chords; exits to lane 4.
//! - Lane 4: y = 0 from x = 10 to x = -100, westward.
//!
//! Track 7 (agent A) drives lane 1 at 10 m/s and is at (-40, -20) at the current step;
//! track 9 (agent B) drives lane 2 at 8 m/s and is at (20, -50). 91 steps at 10 Hz,
//! current step 10.

#![allow(dead_code)]

use std::f64::consts::FRAC_PI_2;

use nashformer_scene::{Lane, MapFeature, MapFeatureKind, ObjectState, ObjectType, Point3, Scenario, Track};

/// Chords of the left-turn lane.
pub const TURN_SEGMENTS: usize = 90;
/// Radius of the left turn (m).
pub const TURN_RADIUS: f64 = 10.0;
/// A's speed (m/s) and position now.
pub const A_SPEED: f64 = 10.0;
pub const A_NOW: [f64; 2] = [-40.0, -20.0];
/// B's speed (m/s) and position now.
pub const B_SPEED: f64 = 8.0;
pub const B_NOW: [f64; 2] = [20.0, -50.0];

/// The polyline length of the left turn: `TURN_SEGMENTS` chords of `2 R sin(theta / 2)`
/// with `theta = (pi / 2) / TURN_SEGMENTS`.
pub fn turn_polyline_length() -> f64 {
    TURN_SEGMENTS as f64 * 2.0 * TURN_RADIUS * (FRAC_PI_2 / TURN_SEGMENTS as f64 / 2.0).sin()
}

fn lane(id: i64, points: Vec<[f64; 2]>, exits: Vec<i64>) -> MapFeature {
    let polyline = points.into_iter().map(|[x, y]| Point3 { x, y, z: 0.0 }).collect();
    MapFeature { id, kind: MapFeatureKind::Lane(Lane { polyline, exit_lanes: exits, ..Default::default() }) }
}

fn straight(from: [f64; 2], to: [f64; 2], n: usize) -> Vec<[f64; 2]> {
    (0..=n)
        .map(|i| {
            let f = i as f64 / n as f64;
            [from[0] + f * (to[0] - from[0]), from[1] + f * (to[1] - from[1])]
        })
        .collect()
}

/// The map of the module docs.
pub fn map() -> Vec<MapFeature> {
    let turn = (0..=TURN_SEGMENTS)
        .map(|i| {
            let angle = FRAC_PI_2 * i as f64 / TURN_SEGMENTS as f64;
            [10.0 + TURN_RADIUS * angle.cos(), -10.0 + TURN_RADIUS * angle.sin()]
        })
        .collect();
    vec![
        lane(1, straight([-100.0, -20.0], [100.0, -20.0], 200), vec![]),
        lane(2, straight([20.0, -100.0], [20.0, -10.0], 90), vec![5, 3]),
        lane(5, straight([20.0, -10.0], [20.0, 90.0], 100), vec![]),
        lane(3, turn, vec![4]),
        lane(4, straight([10.0, 0.0], [-100.0, 0.0], 110), vec![]),
    ]
}

/// A track from a function of time since the current step giving (x, y, heading, speed).
pub fn track(id: i32, object_type: ObjectType, motion: impl Fn(f64) -> (f64, f64, f64, f64)) -> Track {
    let states = (0..91)
        .map(|step| {
            let (x, y, heading, speed) = motion((step as f64 - 10.0) * 0.1);
            ObjectState {
                x,
                y,
                length: 4.5,
                width: 1.9,
                heading: heading as f32,
                vx: (speed * heading.cos()) as f32,
                vy: (speed * heading.sin()) as f32,
                valid: true,
                ..Default::default()
            }
        })
        .collect();
    Track { id, object_type, states }
}

/// A at constant speed along lane 1 (history and future).
pub fn a_constant(t: f64) -> (f64, f64, f64, f64) {
    (A_NOW[0] + A_SPEED * t, A_NOW[1], 0.0, A_SPEED)
}

/// B's exact (continuous, not polyline) motion at 8 m/s, straight on or turning left.
pub fn b_motion(turn_left: bool) -> impl Fn(f64) -> (f64, f64, f64, f64) {
    move |t| {
        let s = B_SPEED * t;
        let to_junction = 40.0;
        if s <= to_junction || !turn_left {
            return (B_NOW[0], B_NOW[1] + s, FRAC_PI_2, B_SPEED);
        }
        let arc = s - to_junction;
        let quarter = FRAC_PI_2 * TURN_RADIUS;
        if arc <= quarter {
            let angle = arc / TURN_RADIUS;
            return (10.0 + TURN_RADIUS * angle.cos(), -10.0 + TURN_RADIUS * angle.sin(), FRAC_PI_2 + angle, B_SPEED);
        }
        (10.0 - (arc - quarter), 0.0, std::f64::consts::PI, B_SPEED)
    }
}

/// The scene with the given tracks for A (id 7) and B (id 9), the pair in that order.
pub fn scene(id: &str, a: Track, b: Track) -> Scenario {
    Scenario {
        id: id.into(),
        timestamps: (0..91).map(|t| t as f64 * 0.1).collect(),
        current_time_index: 10,
        tracks: vec![a, b],
        map_features: map(),
        objects_of_interest: vec![7, 9],
        ..Default::default()
    }
}

/// A at constant speed, B straight on.
pub fn default_scene() -> Scenario {
    scene("hand_built", track(7, ObjectType::Vehicle, a_constant), track(9, ObjectType::Vehicle, b_motion(false)))
}

/// Asserts two points agree within `tolerance` metres.
pub fn assert_near(got: [f64; 2], expected: [f64; 2], tolerance: f64, what: &str) {
    let d = (got[0] - expected[0]).hypot(got[1] - expected[1]);
    assert!(d <= tolerance, "{what}: got {got:?}, expected {expected:?} (off by {d} m)");
}
