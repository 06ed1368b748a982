//! `lane-templates` on the hand-built scene of `common`: routes through the lane graph,
//! positions by arc length along known polylines, the fit, and the templates file.

mod common;

use common::*;
use nashformer_baselines::{
    agent_routes, fit_templates, lane_templates, predict, AgentTemplate, BaselineKind, Error, JointTemplate,
    LaneTemplateParams, ProfileKind, RouteClass, Templates, BRAKING_MODES, N_FUTURE_STEPS,
};
use nashformer_scene::ObjectType;
use ProfileKind::{Keep, Slow, Stop};
use RouteClass::{Left, Straight};

fn t(k: usize) -> f64 {
    (k + 1) as f64 * 0.1
}

fn agent(route: RouteClass, profile: ProfileKind) -> AgentTemplate {
    AgentTemplate { route, profile }
}

/// Templates of the given joint types and confidences.
fn templates(types: &[([AgentTemplate; 2], f64)]) -> Templates {
    Templates {
        templates: types.iter().map(|&(agents, confidence)| JointTemplate { agents, confidence }).collect(),
        ..Default::default()
    }
}

#[test]
fn routes_follow_exit_lanes_straightest_first() {
    // B on lane 2 needs 8 s x 8 m/s + 20 m = 84 m: 40 m of lane 2 are left, so both of its
    // exits are followed: 5 (straight on, heading change 0) and 3 then 4 (the left turn;
    // 84 m from B is 84 - 40 - 15.7 = 28.3 m along lane 4, heading west: +pi/2).
    let scenario = default_scene();
    let routes = agent_routes(&scenario, 1, &LaneTemplateParams::default()).unwrap();
    let lanes: Vec<&[i64]> = routes.iter().map(|r| r.lanes.as_slice()).collect();
    assert_eq!(lanes, vec![&[2, 5][..], &[2, 3, 4][..]]);
    assert!(routes[0].heading_change.abs() < 1e-9);
    assert!((routes[1].heading_change - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    let params = LaneTemplateParams::default();
    let classes: Vec<RouteClass> = routes.iter().map(|r| RouteClass::of(r.heading_change, &params)).collect();
    assert_eq!(classes, vec![Straight, Left]);
    assert!((routes[1].start_arc - 50.0).abs() < 1e-9 && routes[1].lateral.abs() < 1e-9);
    // A: lane 1 has 140 m ahead of it and no exits; lane 4 is 20 m away and opposite.
    let routes = agent_routes(&scenario, 0, &LaneTemplateParams::default()).unwrap();
    assert_eq!(routes.len(), 1);
    assert_eq!(routes[0].lanes, vec![1]);
}

#[test]
fn keep_along_the_left_turn_is_at_its_arc_length() {
    // B keeps 8 m/s on its left route (lanes 2, 3, 4): arc length from now s = 8 t. For s <= 40
    // it is on lane 2 at (20, -50 + s); for 40 < s < 40 + L (L the turn's polyline length,
    // TURN_SEGMENTS chords of 2 R sin(theta / 2)) on the turn, within the chords' sag
    // R (1 - cos(theta / 2)) = 0.38 mm of the circle of radius 10 about (10, -10); past it
    // on lane 4 at (10 - (s - 40 - L), 0).
    let set = templates(&[([agent(Straight, Keep), agent(Left, Keep)], 0.5)]);
    let modes = lane_templates(&default_scene(), &set).unwrap();
    let b = &modes[0].trajectories[1];
    assert_eq!(b.len(), N_FUTURE_STEPS);
    let turn = turn_polyline_length();
    let theta = std::f64::consts::FRAC_PI_2 / TURN_SEGMENTS as f64;
    let sag = TURN_RADIUS * (1.0 - (theta / 2.0).cos());
    for (k, &p) in b.iter().enumerate() {
        let s = B_SPEED * t(k);
        if s <= 40.0 {
            assert_near(p, [20.0, -50.0 + s], 1e-9, &format!("lane 2, step {k}"));
        } else if s < 40.0 + turn {
            let radius = (p[0] - 10.0).hypot(p[1] + 10.0);
            assert!((radius - TURN_RADIUS).abs() <= sag + 1e-9, "step {k}: radius {radius}");
        } else {
            assert_near(p, [10.0 - (s - 40.0 - turn), 0.0], 1e-9, &format!("lane 4, step {k}"));
        }
    }
    // A keeps 10 m/s along lane 1: (-40 + 10 t, -20).
    assert_near(modes[0].trajectories[0][79], [40.0, -20.0], 1e-9, "A at 8 s");
}

#[test]
fn slow_and_stop_profiles_along_the_lane() {
    // stop: 3 m/s^2 from 10 m/s stops after 10 / 3 s and 100 / 6 = 16.667 m.
    // slow: 1.5 m/s^2 from 10 to 5 m/s takes 3.333 s and 10 * 3.333 - 0.75 * 3.333^2 = 25 m,
    // then 5 m/s: s(8) = 25 + 5 * 4.667 = 48.333 m; s(2) = 20 - 0.75 * 4 = 17 m.
    let set = templates(&[
        ([agent(Straight, Stop), agent(Straight, Keep)], 0.5),
        ([agent(Straight, Slow), agent(Straight, Keep)], 0.5),
    ]);
    let modes = lane_templates(&default_scene(), &set).unwrap();
    let (stop, slow) = (&modes[0].trajectories[0], &modes[1].trajectories[0]);
    assert_near(stop[79], [-40.0 + 100.0 / 6.0, -20.0], 1e-9, "stop at 8 s");
    assert_near(stop[39], [-40.0 + 100.0 / 6.0, -20.0], 1e-9, "stop at 4 s");
    assert_near(slow[19], [-40.0 + 17.0, -20.0], 1e-9, "slow at 2 s");
    assert_near(slow[79], [-40.0 + 25.0 + 5.0 * (8.0 - 10.0 / 3.0), -20.0], 1e-9, "slow at 8 s");
    // B keeps 8 m/s straight on lanes 2 and 5: (20, -50 + 8 t).
    assert_near(modes[0].trajectories[1][79], [20.0, 14.0], 1e-9, "B at 8 s");
}

#[test]
fn an_offset_from_the_lane_is_kept() {
    // A drives 0.5 m left of lane 1 (y = -19.5): every template keeps y = -19.5.
    let a = track(7, ObjectType::Vehicle, |t| (A_NOW[0] + A_SPEED * t, -19.5, 0.0, A_SPEED));
    let scenario = scene("offset", a, track(9, ObjectType::Vehicle, b_motion(false)));
    for mode in predict(BaselineKind::LaneTemplates, &scenario, None).unwrap() {
        assert!(mode.trajectories[0].iter().all(|p| (p[1] + 19.5).abs() < 1e-9));
    }
}

#[test]
fn far_from_every_lane_or_on_foot_is_a_straight_line() {
    // A 300 m north of the map, and a pedestrian on lane 2: one route each, the straight
    // line along the motion; keep along it is cv's x0 + v t.
    let far = track(7, ObjectType::Vehicle, |t| (A_NOW[0] + A_SPEED * t, 300.0, 0.0, A_SPEED));
    let walker = track(9, ObjectType::Pedestrian, |t| (B_NOW[0], B_NOW[1] + 1.5 * t, std::f64::consts::FRAC_PI_2, 1.5));
    let scenario = scene("off_map", far, walker);
    for index in [0, 1] {
        let routes = agent_routes(&scenario, index, &LaneTemplateParams::default()).unwrap();
        assert_eq!(routes.len(), 1);
        assert!(routes[0].lanes.is_empty());
    }
    let modes = predict(BaselineKind::LaneTemplates, &scenario, None).unwrap();
    for k in 0..N_FUTURE_STEPS {
        assert_near(modes[0].trajectories[0][k], [-40.0 + 10.0 * t(k), 300.0], 1e-9, "A");
        assert_near(modes[0].trajectories[1][k], [20.0, -50.0 + 1.5 * t(k)], 1e-5, "pedestrian");
    }
}

#[test]
fn fit_counts_the_nearest_joint_types() {
    // Three scenes where A stops (3 m/s^2) and B turns left at 8 m/s, one where both keep
    // straight on, one without a target pair. Nearest: (A straight stop, B left keep)
    // three times, (straight keep, straight keep) once; confidences 3/4 and 1/4; one skipped.
    let a_stop = |t: f64| {
        let s = if t <= 0.0 { A_SPEED * t } else { 10.0 * t.min(10.0 / 3.0) - 1.5 * t.min(10.0 / 3.0).powi(2) };
        (A_NOW[0] + s, A_NOW[1], 0.0, A_SPEED)
    };
    let mut scenes: Vec<_> = (0..3)
        .map(|i| {
            scene(
                &format!("yield_{i}"),
                track(7, ObjectType::Vehicle, a_stop),
                track(9, ObjectType::Vehicle, b_motion(true)),
            )
        })
        .collect();
    scenes.push(default_scene());
    let mut lonely = default_scene();
    lonely.objects_of_interest.clear();
    scenes.push(lonely);
    let fitted = fit_templates(&scenes, &LaneTemplateParams::default()).unwrap();
    assert_eq!((fitted.n_fit_scenes, fitted.n_skipped_scenes), (4, 1));
    let expected = vec![
        JointTemplate { agents: [agent(Straight, Stop), agent(Left, Keep)], confidence: 0.75 },
        JointTemplate { agents: [agent(Straight, Keep), agent(Straight, Keep)], confidence: 0.25 },
    ];
    assert_eq!(fitted.templates, expected);
}

#[test]
fn fit_without_usable_scenes_is_an_error() {
    let mut lonely = default_scene();
    lonely.objects_of_interest.clear();
    let err = fit_templates(&[lonely], &LaneTemplateParams::default()).unwrap_err();
    assert!(matches!(err, Error::NothingToFit { n_scenarios: 1, n_no_pair: 1, n_no_future: 0 }), "{err}");
}

#[test]
fn templates_round_trip_through_json_and_bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("templates.json");
    let set = templates(&[
        ([agent(Straight, Stop), agent(Left, Keep)], 0.75),
        ([agent(Straight, Keep), agent(Straight, Keep)], 0.25),
    ]);
    set.save(&path).unwrap();
    assert_eq!(Templates::load(&path).unwrap(), set);
    // A repeated joint template is rejected with its field.
    let mut bad = set.clone();
    bad.templates[1].agents = bad.templates[0].agents;
    bad.save(&path).unwrap();
    let err = Templates::load(&path).unwrap_err();
    assert!(err.to_string().contains("templates[1].agents"), "{err}");
    std::fs::write(&path, "{\"templates\": 3}").unwrap();
    let err = Templates::load(&path).unwrap_err();
    assert!(matches!(err, Error::Json { .. }) && err.to_string().contains("templates.json"), "{err}");
}

#[test]
fn missing_classes_are_skipped_and_fill_modes_rank_below() {
    // A has no left route, so the first template is skipped; the second is taken with
    // 0.4. Five fill modes follow: cv-braking's first five pairs along the straightest
    // routes, confidences times 0.4 (the sixth pair is not reached). B's left and straight
    // routes part after 40 m (5 s), so the first fill mode repeats nothing.
    let set = templates(&[
        ([agent(Left, Keep), agent(Straight, Keep)], 0.5),
        ([agent(Straight, Keep), agent(Left, Keep)], 0.4),
    ]);
    let modes = lane_templates(&default_scene(), &set).unwrap();
    let confidences: Vec<f64> = modes.iter().map(|m| m.confidence).collect();
    let expected: Vec<f64> = std::iter::once(0.4).chain(BRAKING_MODES[..5].iter().map(|(_, c)| c * 0.4)).collect();
    assert_eq!(confidences, expected);
    // Mode 0 has B on the turn (on lane 4 at 8 s); fill mode 1 has B straight on (20, 14).
    assert!(modes[0].trajectories[1][79][1].abs() < 1e-9);
    assert_near(modes[1].trajectories[1][79], [20.0, 14.0], 1e-9, "fill: B straight on");
}

#[test]
fn unfitted_templates_are_the_braking_pairs_along_the_straightest_routes() {
    // No templates: the six cv-braking pairs with their confidences. Pair 3 (A keeps, B
    // stops): B stops from 8 m/s at 3 m/s^2 after 64 / 6 = 10.667 m along lane 2.
    let set = Templates::default();
    set.check().unwrap();
    assert!(set.templates.is_empty());
    let modes = predict(BaselineKind::LaneTemplates, &default_scene(), None).unwrap();
    let confidences: Vec<f64> = modes.iter().map(|m| m.confidence).collect();
    assert_eq!(confidences, BRAKING_MODES.iter().map(|(_, c)| *c).collect::<Vec<_>>());
    assert_eq!(BRAKING_MODES[3].0, [0, 2]);
    assert_near(modes[3].trajectories[1][79], [20.0, -50.0 + 64.0 / 6.0], 1e-9, "B stopped");
    assert_near(modes[3].trajectories[0][79], [40.0, -20.0], 1e-9, "A kept 10 m/s");
}

#[test]
fn a_track_index_past_the_tracks_is_an_error() {
    let err = agent_routes(&default_scene(), 5, &LaneTemplateParams::default()).unwrap_err();
    assert!(matches!(err, Error::NoSuchTrack { track_index: 5, n_tracks: 2, .. }), "{err}");
    assert!(err.to_string().contains("hand_built"), "{err}");
}
