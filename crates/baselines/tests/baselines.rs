//! `cv` and `cv-braking` on the hand-built scene of `common`, against trajectories
//! computed in closed form here, and the errors every baseline shares.

mod common;

use common::*;
use nashformer_baselines::{predict, BaselineKind, Error, BRAKING_MODES, N_FUTURE_STEPS};
use nashformer_scene::ObjectType;

/// Seconds from now of future step index `k` (future step `k + 1`).
fn t(k: usize) -> f64 {
    (k + 1) as f64 * 0.1
}

#[test]
fn cv_is_position_plus_velocity_times_time() {
    // A: x = -40 + 10 t, y = -20; B: x = 20, y = -50 + 8 t (the logged velocities are
    // (10, 0) and (0, 8) up to f32 rounding of cos(pi/2) * 8 ~ 3.5e-7 m/s).
    let modes = predict(BaselineKind::Cv, &default_scene(), None).unwrap();
    assert_eq!(modes.len(), 1);
    assert_eq!(modes[0].confidence, 1.0);
    for k in 0..N_FUTURE_STEPS {
        assert_near(modes[0].trajectories[0][k], [-40.0 + 10.0 * t(k), -20.0], 1e-9, "A");
        assert_near(modes[0].trajectories[1][k], [20.0, -50.0 + 8.0 * t(k)], 1e-5, "B");
    }
}

#[test]
fn cv_differences_the_history_when_the_velocity_is_missing() {
    // A's logged velocity zeroed at the current step: the velocity is
    // (x[10] - x[9]) / 0.1 = (-40 - (-41)) / 0.1 = 10 m/s east.
    let mut scenario = default_scene();
    let now = &mut scenario.tracks[0].states[10];
    (now.vx, now.vy) = (0.0, 0.0);
    let modes = predict(BaselineKind::Cv, &scenario, None).unwrap();
    assert_near(modes[0].trajectories[0][N_FUTURE_STEPS - 1], [-40.0 + 80.0, -20.0], 1e-9, "A at 8 s");
    // With the previous state invalid too, the difference spans steps 8 and 10 over
    // 0.2 s: the same 10 m/s.
    scenario.tracks[0].states[9].valid = false;
    let modes = predict(BaselineKind::Cv, &scenario, None).unwrap();
    assert_near(modes[0].trajectories[0][19], [-40.0 + 20.0, -20.0], 1e-9, "A at 2 s");
}

#[test]
fn cv_braking_modes_follow_the_closed_form_distances() {
    // Braking at 1.5 m/s^2 from 10 m/s: s(t) = 10 t - 0.75 t^2 until the stop at
    // t = 10 / 1.5 = 6.667 s, then s = 100 / 3 = 33.333 m. At 3 m/s^2 from 8 m/s:
    // s(t) = 8 t - 1.5 t^2 until t = 2.667 s, then 64 / 6 = 10.667 m.
    let modes = predict(BaselineKind::CvBraking, &default_scene(), None).unwrap();
    assert_eq!(modes.len(), 6);
    let total: f64 = modes.iter().map(|m| m.confidence).sum();
    assert!((total - 1.0).abs() < 1e-12, "confidences sum to {total}");
    let a_mild = |t: f64| if t < 20.0 / 3.0 { 10.0 * t - 0.75 * t * t } else { 100.0 / 3.0 };
    let b_hard = |t: f64| if t < 8.0 / 3.0 { 8.0 * t - 1.5 * t * t } else { 64.0 / 6.0 };
    // BRAKING_MODES[2] is (1.5, 0): A brakes mildly, B keeps 8 m/s.
    assert_eq!(BRAKING_MODES[2].0, [1, 0]);
    // BRAKING_MODES[3] is (0, 3): A keeps 10 m/s, B brakes hard.
    assert_eq!(BRAKING_MODES[3].0, [0, 2]);
    for k in [0, 19, 39, 65, 66, 79] {
        let a = modes[2].trajectories[0][k];
        assert_near(a, [-40.0 + a_mild(t(k)), -20.0], 1e-9, &format!("A braking, step {k}"));
        assert_near(modes[2].trajectories[1][k], [20.0, -50.0 + 8.0 * t(k)], 1e-5, "B keeping");
        assert_near(modes[3].trajectories[0][k], [-40.0 + 10.0 * t(k), -20.0], 1e-9, "A keeping");
        assert_near(modes[3].trajectories[1][k], [20.0, -50.0 + b_hard(t(k))], 1e-5, "B braking hard");
    }
    // Mode 0 keeps both: cv's trajectories.
    let cv = predict(BaselineKind::Cv, &default_scene(), None).unwrap();
    for agent in 0..2 {
        for (got, expected) in modes[0].trajectories[agent].iter().zip(&cv[0].trajectories[agent]) {
            assert_near(*got, *expected, 1e-9, "keep / keep against cv");
        }
    }
}

#[test]
fn a_standing_agent_stays_put_in_every_mode() {
    // Speed 0 and no movement in the history: every profile covers 0 m.
    let parked = track(7, ObjectType::Vehicle, |_| (A_NOW[0], A_NOW[1], 0.0, 0.0));
    let scenario = scene("parked", parked, track(9, ObjectType::Vehicle, b_motion(false)));
    for kind in BaselineKind::ALL {
        for mode in predict(kind, &scenario, None).unwrap() {
            for &p in &mode.trajectories[0] {
                assert_near(p, A_NOW, 1e-9, &format!("{kind}: A"));
            }
        }
    }
}

#[test]
fn two_hz_points_are_future_steps_5_to_80() {
    // Point j of the 16 is future step 5 (j + 1), at 0.5 (j + 1) s: A's x = -40 + 5 (j + 1).
    let modes = predict(BaselineKind::Cv, &default_scene(), None).unwrap();
    let points = modes[0].at_prediction_steps();
    assert_eq!(points[0].len(), 16);
    for (j, p) in points[0].iter().enumerate() {
        assert_near(*p, [-40.0 + 5.0 * (j + 1) as f64, -20.0], 1e-9, "2 Hz point");
    }
}

#[test]
fn no_target_pair_is_an_error_naming_the_scenario() {
    let mut scenario = default_scene();
    scenario.id = "lonely_scene_42".into();
    scenario.objects_of_interest = vec![7];
    for kind in BaselineKind::ALL {
        let err = predict(kind, &scenario, None).unwrap_err();
        assert!(matches!(err, Error::NoTargetPair { .. }), "{kind}: {err}");
        assert!(err.to_string().contains("lonely_scene_42"), "{kind}: {err}");
    }
}

#[test]
fn a_non_finite_position_is_an_error() {
    let mut scenario = default_scene();
    scenario.tracks[1].states[10].y = f64::NAN;
    let err = predict(BaselineKind::Cv, &scenario, None).unwrap_err();
    assert!(matches!(err, Error::BadState { track_id: 9, step: 10, .. }), "{err}");
}

#[test]
fn kinds_parse_from_their_names() {
    for kind in BaselineKind::ALL {
        assert_eq!(kind.name().parse::<BaselineKind>().unwrap(), kind);
    }
    let err = "kalman".parse::<BaselineKind>().unwrap_err();
    assert!(err.to_string().contains("cv-braking"), "{err}");
}
