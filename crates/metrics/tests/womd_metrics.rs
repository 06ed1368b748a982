//! Hand-computable cases for every WOMD metric. Expected values are worked out in the
//! comments from the definitions (challenge config: prediction step s is track step
//! 15 + 5 s; measurement steps 5, 9, 15 with thresholds 1.0/2.0, 1.8/3.6, 3.0/6.0 m).

use nashformer_metrics::womd::*;

const N_STATES: usize = 91;

/// A track moving in a straight line at `speed` along `heading`, at `origin` at step 10.
fn straight_track(id: i64, object_type: ObjectType, origin: [f32; 2], heading: f32, speed: f32) -> ObjectTrack {
    let (s, c) = heading.sin_cos();
    let states = (0..N_STATES)
        .map(|t| {
            let d = speed * (t as f32 - 10.0) * 0.1;
            TrackState {
                x: origin[0] + c * d,
                y: origin[1] + s * d,
                length: 4.5,
                width: 2.0,
                heading,
                vx: speed * c,
                vy: speed * s,
                valid: true,
            }
        })
        .collect();
    ObjectTrack { object_id: id, object_type, states }
}

/// The ground truth at the 16 prediction steps, shifted by `offset` (in world x, y).
fn future_of(track: &ObjectTrack, offset: [f32; 2]) -> Vec<[f32; 2]> {
    (0..16).map(|s| track.states[15 + 5 * s]).map(|st| [st.x + offset[0], st.y + offset[1]]).collect()
}

fn mode(confidence: f32, trajectories: Vec<Vec<[f32; 2]>>) -> JointMode {
    JointMode { confidence, trajectories }
}

fn scenario(objects: Vec<ObjectTrack>, ids: [i64; 2], modes: Vec<JointMode>) -> ScenarioPredictions {
    ScenarioPredictions {
        scenario_id: "hand".into(),
        objects,
        predictions: vec![JointPrediction { object_ids: ids.to_vec(), modes }],
    }
}

fn row(report: &MetricsReport, object_type: ObjectType, step: usize) -> MetricValues {
    report.breakdown.iter().find(|b| b.object_type == object_type && b.measurement_step == step).unwrap().values
}

/// Two fast vehicles (12 m/s, speed scale 1) far apart, moving along +x.
fn fast_pair() -> (ObjectTrack, ObjectTrack) {
    (
        straight_track(1, ObjectType::Vehicle, [0.0, 0.0], 0.0, 12.0),
        straight_track(2, ObjectType::Vehicle, [0.0, 50.0], 0.0, 12.0),
    )
}

#[test]
fn perfect_prediction() {
    let (a, b) = fast_pair();
    let modes = vec![mode(0.9, vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0; 2])])];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, b], [1, 2], modes)]).unwrap();
    for step in [5, 9, 15] {
        let v = row(&report, ObjectType::Vehicle, step);
        assert_eq!((v.min_ade, v.min_fde, v.miss_rate, v.overlap_rate), (Some(0.0), Some(0.0), Some(0.0), Some(0.0)));
        assert_eq!((v.map, v.soft_map), (Some(1.0), Some(1.0)));
    }
    // No pedestrian or cyclist groups: null rows, and the mean covers the vehicle rows.
    assert_eq!(row(&report, ObjectType::Pedestrian, 5).min_ade, None);
    assert_eq!(report.mean.map, Some(1.0));
}

#[test]
fn lateral_and_longitudinal_thresholds() {
    // At 12 m/s the scale is 1: step 15 allows 3.0 m lateral (y here), 6.0 m longitudinal (x).
    let (a, b) = fast_pair();
    let at_15 = |offset: [f32; 2]| {
        let modes = vec![mode(1.0, vec![future_of(&a, offset), future_of(&b, [0.0; 2])])];
        let report =
            score(MotionMetricsConfig::default(), &[scenario(vec![a.clone(), b.clone()], [1, 2], modes)]).unwrap();
        row(&report, ObjectType::Vehicle, 15).miss_rate.unwrap()
    };
    assert_eq!(at_15([0.0, 2.99]), 0.0);
    assert_eq!(at_15([0.0, -3.01]), 1.0);
    assert_eq!(at_15([5.99, 0.0]), 0.0);
    assert_eq!(at_15([-6.01, 0.0]), 1.0);
    // minADE and minFDE: agent a is off by 2.99 m at every step, b by 0: mean over agents 1.495.
    let modes = vec![mode(1.0, vec![future_of(&a, [0.0, 2.99]), future_of(&b, [0.0; 2])])];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, b], [1, 2], modes)]).unwrap();
    let v = row(&report, ObjectType::Vehicle, 5);
    assert!((v.min_ade.unwrap() - 1.495).abs() < 1e-4 && (v.min_fde.unwrap() - 1.495).abs() < 1e-4);
}

#[test]
fn thresholds_follow_the_heading_of_the_ground_truth() {
    // Moving along +y: lateral error is along x. 2.99 m in x matches at step 15, 2.99 m
    // in y too (longitudinal, < 6), 6.01 m in y does not.
    let a = straight_track(1, ObjectType::Vehicle, [10.0, 0.0], std::f32::consts::FRAC_PI_2, 12.0);
    let b = straight_track(2, ObjectType::Vehicle, [80.0, 0.0], std::f32::consts::FRAC_PI_2, 12.0);
    for (offset, miss) in [([2.99, 0.0], 0.0), ([3.01, 0.0], 1.0), ([0.0, 5.99], 0.0), ([0.0, 6.01], 1.0)] {
        let modes = vec![mode(1.0, vec![future_of(&a, offset), future_of(&b, [0.0; 2])])];
        let report =
            score(MotionMetricsConfig::default(), &[scenario(vec![a.clone(), b.clone()], [1, 2], modes)]).unwrap();
        assert_eq!(row(&report, ObjectType::Vehicle, 15).miss_rate.unwrap(), miss, "{offset:?}");
    }
}

#[test]
fn speed_scaling_at_both_bounds_and_between() {
    // Scale 0.5 below 1.4 m/s, 1.0 above 11 m/s, and at 6.2 m/s 0.5 + 0.5 (6.2 - 1.4) / 9.6 = 0.75.
    let cfg = MotionMetricsConfig::default();
    assert_eq!(cfg.speed_scale(1.0), 0.5);
    assert_eq!(cfg.speed_scale(20.0), 1.0);
    assert!((cfg.speed_scale(6.2) - 0.75).abs() < 1e-6);
    for (speed, limit) in [(1.0, 1.5), (6.2, 2.25), (20.0, 3.0)] {
        let a = straight_track(1, ObjectType::Vehicle, [0.0, 0.0], 0.0, speed);
        let b = straight_track(2, ObjectType::Vehicle, [0.0, 60.0], 0.0, speed);
        for (lateral, miss) in [(limit - 0.01, 0.0), (limit + 0.01, 1.0)] {
            let modes = vec![mode(1.0, vec![future_of(&a, [0.0, lateral]), future_of(&b, [0.0; 2])])];
            let report = score(cfg.clone(), &[scenario(vec![a.clone(), b.clone()], [1, 2], modes)]).unwrap();
            assert_eq!(
                row(&report, ObjectType::Vehicle, 15).miss_rate.unwrap(),
                miss,
                "speed {speed} lateral {lateral}"
            );
        }
    }
}

#[test]
fn a_joint_match_needs_every_agent() {
    let (a, b) = fast_pair();
    let modes = vec![mode(1.0, vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0, 3.5])])];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, b], [1, 2], modes)]).unwrap();
    assert_eq!(row(&report, ObjectType::Vehicle, 15).miss_rate, Some(1.0));
}

#[test]
fn confidences_order_the_precision_recall_curve() {
    let (a, b) = fast_pair();
    let good = || vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0; 2])];
    let bad = || vec![future_of(&a, [0.0, 10.0]), future_of(&b, [0.0; 2])];
    let one = |modes: Vec<JointMode>| {
        let report =
            score(MotionMetricsConfig::default(), &[scenario(vec![a.clone(), b.clone()], [1, 2], modes)]).unwrap();
        row(&report, ObjectType::Vehicle, 15)
    };
    // The confident mode misses (FP at 0.7), the other matches (TP at 0.3): precisions 0
    // then 1/2 at recall 1 -> AP 1/2; minFDE still 0 and no miss.
    let v = one(vec![mode(0.7, bad()), mode(0.3, good())]);
    assert_eq!((v.map, v.soft_map, v.miss_rate, v.min_fde), (Some(0.5), Some(0.5), Some(0.0), Some(0.0)));
    // Swapped confidences: TP first -> AP 1.
    assert_eq!(one(vec![mode(0.3, bad()), mode(0.7, good())]).map, Some(1.0));
    // Equal confidences: the false positive sorts first -> AP 1/2.
    assert_eq!(one(vec![mode(0.5, good()), mode(0.5, bad())]).map, Some(0.5));
}

#[test]
fn soft_map_ignores_later_matches() {
    // Group 1: two matching modes (0.9 TP, 0.8 a second match); group 2: one match (0.5).
    // mAP samples 0.9 TP, 0.8 FP, 0.5 TP over 2 groups: precisions 1, 1/2, 2/3 at recalls
    // 1/2, 1/2, 1 -> AP 1/2 + 2/3 * 1/2 = 5/6. Soft mAP drops the 0.8 -> AP 1.
    let (a, b) = fast_pair();
    let good = || vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0; 2])];
    let near = || vec![future_of(&a, [0.0, 0.5]), future_of(&b, [0.0; 2])];
    let s1 = scenario(vec![a.clone(), b.clone()], [1, 2], vec![mode(0.9, good()), mode(0.8, near())]);
    let s2 = scenario(vec![a.clone(), b.clone()], [1, 2], vec![mode(0.5, good())]);
    let report = score(MotionMetricsConfig::default(), &[s1, s2]).unwrap();
    let v = row(&report, ObjectType::Vehicle, 15);
    assert!((v.map.unwrap() - 5.0 / 6.0).abs() < 1e-6, "{v:?}");
    assert_eq!(v.soft_map, Some(1.0));
}

#[test]
fn invalid_ground_truth_steps() {
    // Agent a's ground truth is missing at track steps 15..=35 (prediction steps 0..=4)
    // and at 40 (step 5): its ADE at step 9 averages steps 6..=9 only; at step 5 there is
    // no FDE, miss or mAP for the group, but ADE is still undetermined (no valid step).
    let (mut a, b) = fast_pair();
    for t in 11..=40 {
        a.states[t].valid = false;
    }
    let offsets: Vec<[f32; 2]> = (0..16).map(|s| [0.0, s as f32]).collect();
    let traj_a: Vec<[f32; 2]> =
        future_of(&a, [0.0; 2]).iter().zip(&offsets).map(|(p, o)| [p[0], p[1] + o[1]]).collect();
    let modes = vec![mode(1.0, vec![traj_a, future_of(&b, [0.0; 2])])];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, b], [1, 2], modes)]).unwrap();
    let v5 = row(&report, ObjectType::Vehicle, 5);
    assert_eq!((v5.min_ade, v5.min_fde, v5.miss_rate, v5.map), (None, None, None, None));
    // Step 9: a's errors at steps 6..=9 are 6, 7, 8, 9 -> 7.5; b's 0 -> joint 3.75.
    let v9 = row(&report, ObjectType::Vehicle, 9);
    assert!((v9.min_ade.unwrap() - 3.75).abs() < 1e-4, "{v9:?}");
    assert!((v9.min_fde.unwrap() - 4.5).abs() < 1e-4);
}

#[test]
fn breakdown_takes_the_rarer_type() {
    let a = straight_track(1, ObjectType::Vehicle, [0.0, 0.0], 0.0, 12.0);
    let p = straight_track(2, ObjectType::Pedestrian, [0.0, 30.0], 0.0, 1.2);
    let modes = vec![mode(1.0, vec![future_of(&a, [0.0; 2]), future_of(&p, [0.0; 2])])];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, p], [1, 2], modes)]).unwrap();
    assert_eq!(row(&report, ObjectType::Vehicle, 15).min_ade, None);
    assert_eq!(row(&report, ObjectType::Pedestrian, 15).min_ade, Some(0.0));
    assert_eq!(ObjectType::rarest([ObjectType::Pedestrian, ObjectType::Cyclist]), ObjectType::Cyclist);
}

#[test]
fn overlap_uses_the_most_confident_mode() {
    // A parked car (4.5 m long) is centred 45 m ahead of agent a, which is at
    // x = 6 (s + 1) at prediction step s: at step 5 a's front (38.25) is short of the
    // car's rear (42.75), at step 6 (front 44.25) they overlap. The confident mode drives
    // through it, a less confident one swerves: overlap at steps 9 and 15, not at 5.
    let (a, b) = fast_pair();
    let parked = straight_track(3, ObjectType::Vehicle, [45.0, 0.0], 0.0, 0.0);
    let swerve = future_of(&a, [0.0, 5.0]);
    let through = future_of(&a, [0.0; 2]);
    let modes = vec![
        mode(0.3, vec![swerve.clone(), future_of(&b, [0.0; 2])]),
        mode(0.7, vec![through, future_of(&b, [0.0; 2])]),
    ];
    let s = scenario(vec![a.clone(), b.clone(), parked.clone()], [1, 2], modes);
    let report = score(MotionMetricsConfig::default(), &[s]).unwrap();
    assert_eq!(row(&report, ObjectType::Vehicle, 5).overlap_rate, Some(0.0));
    assert_eq!(row(&report, ObjectType::Vehicle, 9).overlap_rate, Some(1.0));
    assert_eq!(row(&report, ObjectType::Vehicle, 15).overlap_rate, Some(1.0));
    // With the swerve most confident, nothing overlaps.
    let modes = vec![
        mode(0.7, vec![swerve, future_of(&b, [0.0; 2])]),
        mode(0.3, vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0; 2])]),
    ];
    let report = score(MotionMetricsConfig::default(), &[scenario(vec![a, b, parked], [1, 2], modes)]).unwrap();
    assert_eq!(row(&report, ObjectType::Vehicle, 15).overlap_rate, Some(0.0));
}

#[test]
fn bad_inputs_name_the_scenario_and_field() {
    let (a, b) = fast_pair();
    let good = || vec![future_of(&a, [0.0; 2]), future_of(&b, [0.0; 2])];
    let check = |s: ScenarioPredictions, needle: &str| {
        let err = score(MotionMetricsConfig::default(), &[s]).unwrap_err().to_string();
        assert!(err.contains("scenario \"hand\"") && err.contains(needle), "{err}");
    };
    check(
        scenario(vec![a.clone(), b.clone()], [1, 9], vec![mode(1.0, good())]),
        "predictions[0].object_ids[1]: no object has id 9",
    );
    check(scenario(vec![a.clone(), b.clone()], [1, 1], vec![mode(1.0, good())]), "object 1 is listed twice");
    let mut short = good();
    short[1].pop();
    check(
        scenario(vec![a.clone(), b.clone()], [1, 2], vec![mode(1.0, short)]),
        "trajectories[1]: has 15 points, expected 16",
    );
    let mut cut = a.clone();
    cut.states.truncate(80);
    check(
        scenario(vec![cut, b.clone()], [1, 2], vec![mode(1.0, good())]),
        "objects[0].states: has 80 rows, expected 91",
    );
    check(scenario(vec![a.clone(), b.clone()], [1, 2], vec![mode(f32::NAN, good())]), "joint[0].confidence");
}
