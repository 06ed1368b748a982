//! Tokenization: hand-computed values on the synthetic crossing, invariance to moving the
//! whole scene, and padding / masks in batches.

use nashformer_scene::testdata::{shared_file, synthetic_crossing};
use nashformer_scene::token::{agent_channel as ac, map_channel as mc, MapSegments, FUTURE_CHANNELS};
use nashformer_scene::{
    collate, normalize_angle, read_scenarios, tokenize, MapRanking, Padding, Scenario, SceneTokens, TokenizerConfig,
};

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

/// The scene rotated by `theta` about the origin, then moved by `(dx, dy, dz)`.
fn moved(scenario: &Scenario, theta: f64, dx: f64, dy: f64, dz: f64) -> Scenario {
    let (s, c) = theta.sin_cos();
    let point = |x: f64, y: f64| (c * x - s * y + dx, s * x + c * y + dy);
    let mut out = scenario.clone();
    for track in &mut out.tracks {
        for st in &mut track.states {
            (st.x, st.y) = point(st.x, st.y);
            st.z += dz;
            let (vx, vy) = (f64::from(st.vx), f64::from(st.vy));
            st.vx = (c * vx - s * vy) as f32;
            st.vy = (s * vx + c * vy) as f32;
            st.heading = normalize_angle((f64::from(st.heading) + theta) as f32);
        }
    }
    let encoded = nashformer_scene::encode_scenario(&out);
    let mut wire = <nashformer_scene::proto::Scenario as prost::Message>::decode(&encoded[..]).unwrap();
    let mut move_point = |p: &mut nashformer_scene::proto::MapPoint| {
        let (x, y) = point(p.x.unwrap(), p.y.unwrap());
        (p.x, p.y, p.z) = (Some(x), Some(y), Some(p.z.unwrap() + dz));
    };
    use nashformer_scene::proto::FeatureData as F;
    for f in &mut wire.map_features {
        match f.feature_data.as_mut() {
            Some(F::Lane(l)) => l.polyline.iter_mut().for_each(&mut move_point),
            Some(F::RoadLine(l)) => l.polyline.iter_mut().for_each(&mut move_point),
            Some(F::RoadEdge(l)) => l.polyline.iter_mut().for_each(&mut move_point),
            Some(F::StopSign(st)) => st.position.iter_mut().for_each(&mut move_point),
            Some(F::Crosswalk(p) | F::SpeedBump(p) | F::Driveway(p)) => p.polygon.iter_mut().for_each(&mut move_point),
            None => {}
        }
    }
    let at = nashformer_scene::RecordLocation { path: "<moved>".into(), record_index: 0, byte_offset: 0 };
    nashformer_scene::scenario_from_proto(wire, &at).unwrap()
}

fn assert_same_tokens(a: &SceneTokens, b: &SceneTokens, tol: f32) {
    assert_eq!(a.target_track_indices, b.target_track_indices);
    for (va, vb) in a.views.iter().zip(&b.views) {
        assert_eq!(va.agent_track_indices, vb.agent_track_indices, "{}", a.scenario_id);
        assert_eq!(va.agents_valid, vb.agents_valid);
        assert_eq!(va.map_feature_indices, vb.map_feature_indices, "{}", a.scenario_id);
        assert_eq!(va.map_valid, vb.map_valid);
        assert_eq!(va.future_valid, vb.future_valid);
        for (name, xs, ys) in
            [("agents", &va.agents, &vb.agents), ("map", &va.map, &vb.map), ("future", &va.future, &vb.future)]
        {
            assert_eq!(xs.len(), ys.len());
            for (i, (x, y)) in xs.iter().zip(ys.iter()).enumerate() {
                assert!(close(*x, *y, tol), "{} {name}[{i}]: {x} vs {y}", a.scenario_id);
            }
        }
    }
}

#[test]
fn hand_computed_values_on_the_crossing() {
    let scene = synthetic_crossing(0);
    let cfg = TokenizerConfig::default();
    let tokens = tokenize(&scene, &cfg).unwrap();
    assert_eq!(tokens.target_track_indices, [0, 1]);
    let c = cfg.agent_channels();
    let h = cfg.n_history;
    let after = ac::TIME_ONE_HOT + h;
    let (v0, v1) = (&tokens.views[0], &tokens.views[1]);
    // Distances at step 10 from (-32, -1.75): track 2 at (-44, -1.75) is 12 m away, the
    // parked car at (-20, -6) 12.7 m, the pedestrian at (5.8, 8) 39 m.
    assert_eq!(v0.agent_track_indices, vec![0, 1, 2, 4, 3]);
    let step = |slot: usize, k: usize| &v0.agents[(slot * h + k) * c..][..c];
    // Track 1 (slot 1) at (1.75, -36) in a frame at (-32, -1.75) heading 0.
    let other_now = step(1, 10);
    assert!(close(other_now[ac::X], 33.75, 1e-4) && close(other_now[ac::Y], -34.25, 1e-4), "{other_now:?}");
    assert!(close(other_now[after + ac::after_time::SIN_HEADING], 1.0, 1e-6));
    assert!(close(other_now[after + ac::after_time::VY], 9.0, 1e-5));
    assert_eq!(other_now[ac::IS_TARGET], 1.0);
    assert_eq!(other_now[ac::IS_SDC], 0.0);
    assert_eq!(other_now[ac::TYPE_ONE_HOT], 1.0);
    // Slot 0 is the target itself: the origin at the current step, 0.8 m back one step earlier.
    assert!(close(step(0, 10)[ac::X], 0.0, 1e-5));
    assert!(close(step(0, 9)[ac::X], -0.8, 1e-5));
    assert!(close(step(0, 9)[after + ac::after_time::TIME_S], -0.1, 1e-6));
    assert_eq!(step(0, 9)[ac::TIME_ONE_HOT + 9], 1.0);
    assert_eq!(step(0, 9)[after + ac::after_time::AX], 0.0, "constant speed, no acceleration");
    // Track 2 (slot 2, the SDC) is observed from step 3 on.
    assert_eq!(&v0.agents_valid[2 * h..3 * h], &[false, false, false, true, true, true, true, true, true, true, true]);
    assert_eq!(step(2, 5)[ac::IS_SDC], 1.0);
    assert!(step(2, 2).iter().all(|&v| v == 0.0), "unobserved steps are zero");
    // The pedestrian's type one-hot.
    assert_eq!(step(4, 10)[ac::TYPE_ONE_HOT + 1], 1.0);

    // View 1: frame at (1.75, -36) heading pi/2. Track 0 at (-32, -1.75): local (34.25, 33.75),
    // velocity (8, 0) -> (0, -8), relative heading -pi/2.
    let row = &v1.agents[(h + 10) * c..][..c];
    assert!(close(row[ac::X], 34.25, 1e-4) && close(row[ac::Y], 33.75, 1e-4), "{row:?}");
    assert!(close(row[after + ac::after_time::VX], 0.0, 1e-5) && close(row[after + ac::after_time::VY], -8.0, 1e-5));
    assert!(close(row[after + ac::after_time::SIN_HEADING], -1.0, 1e-6));

    // Futures: step 11 of the target is 0.8 m ahead; the other target's is in this frame too.
    assert!(close(v0.future[0], 0.8, 1e-5) && close(v0.future[1], 0.0, 1e-5));
    let other_first = &v0.future[cfg.n_future * FUTURE_CHANNELS..][..FUTURE_CHANNELS];
    assert!(close(other_first[0], 33.75, 1e-4) && close(other_first[1], -34.25 + 0.9, 1e-4), "{other_first:?}");
    assert!(v0.future_valid.iter().all(|&v| v));
}

#[test]
fn map_segments_follow_the_break_and_chunk_rules() {
    let scene = synthetic_crossing(0);
    let cfg = TokenizerConfig::default();
    // Lanes: 241 points each -> 12 x 20 + 1 = 13 segments, 4 lanes -> 52. Road line: 105
    // points -> 6. Road edges: 114 points -> 6 each. Crosswalk: perimeter 20 m at 0.5 m
    // plus the closing point -> 41 points -> 3. Stop sign -> 1. Total 74.
    assert_eq!(MapSegments::build(&scene, &cfg).len(), 74);
    // Cutting a lane in two with a 2 m gap breaks it there: 120 + 119 points -> 6 + 6.
    let mut gapped = scene.clone();
    if let nashformer_scene::MapFeatureKind::Lane(lane) = &mut gapped.map_features[0].kind {
        for p in &mut lane.polyline[120..] {
            p.x += 2.0;
        }
        lane.polyline.remove(120);
        lane.polyline.truncate(239);
    }
    assert_eq!(MapSegments::build(&gapped, &cfg).len(), 74 - 13 + 12);

    let tokens = tokenize(&scene, &TokenizerConfig { max_map_segments: 10, ..cfg }).unwrap();
    let v0 = &tokens.views[0];
    assert_eq!(v0.n_segments, 10);
    // The point 30 m ahead of (-32, -1.75) is (-2, -1.75). Lane 103 runs south along
    // x = -1.75 from y = 60; its last full segment's centroid is (-1.75, -4.75), 3.01 m
    // away, nearer than lane 100's (-5.25, -1.75) at 3.25 m.
    assert_eq!(v0.map_feature_indices[0], 3);
    let p = cfg.points_per_segment;
    let first = &v0.map[..mc::MAP_CHANNELS];
    assert_eq!(first[mc::TYPE_ID], 3.0, "surface-street lane");
    assert!(close(first[mc::X], -1.75 + 32.0, 1e-5) && close(first[mc::Y], 0.0 + 1.75, 1e-5), "{first:?}");
    assert!(close(first[mc::TY], -1.0, 1e-6) && close(first[mc::NX], 1.0, 1e-6));
    assert!(v0.map_valid[..p].iter().all(|&v| v));
}

/// The synthetic crossing's lanes have a 25 mph limit: 25 x 0.44704 = 11.176 m/s on every
/// lane point; road lines, edges, the crosswalk and the stop sign have none (0). A lane
/// whose limit is unknown (WOMD's 0), negative or not finite reads 0 too.
#[test]
fn lane_points_carry_their_speed_limit() {
    let mut scene = synthetic_crossing(0);
    let cfg = TokenizerConfig { max_map_segments: 100, ..Default::default() };
    let limits_by_type = |scene: &Scenario| -> Vec<(f32, f32)> {
        let view = &tokenize(scene, &cfg).unwrap().views[0];
        view.map
            .chunks_exact(mc::MAP_CHANNELS)
            .zip(&view.map_valid)
            .filter(|(_, &valid)| valid)
            .map(|(row, _)| (row[mc::TYPE_ID], row[mc::SPEED_LIMIT]))
            .collect()
    };
    let rows = limits_by_type(&scene);
    assert!(rows.iter().any(|&(t, _)| t > 4.0), "other map types are in view");
    for &(type_id, limit) in &rows {
        let want = if (1.0..=4.0).contains(&type_id) { 11.176 } else { 0.0 };
        assert!(close(limit, want, 1e-4), "type {type_id}: {limit} m/s, want {want}");
    }
    for bad in [0.0, -5.0, f64::NAN, f64::INFINITY, 1e300] {
        for feature in &mut scene.map_features {
            if let nashformer_scene::MapFeatureKind::Lane(lane) = &mut feature.kind {
                lane.speed_limit_mph = bad;
            }
        }
        assert!(limits_by_type(&scene).iter().all(|&(_, limit)| limit == 0.0), "limit {bad} mph reads 0");
    }
}

#[test]
fn padding_and_masks_in_batches() {
    let cfg = TokenizerConfig { max_agents: 8, max_map_segments: 100, ..Default::default() };
    let full = tokenize(&synthetic_crossing(0), &cfg).unwrap();
    let mut small_scene = synthetic_crossing(1);
    small_scene.tracks.truncate(3);
    small_scene.map_features.truncate(1);
    let small = tokenize(&small_scene, &cfg).unwrap();
    assert_eq!((full.views[0].n_agents, full.views[0].n_segments), (5, 74));
    assert_eq!((small.views[0].n_agents, small.views[0].n_segments), (3, 13));

    let batch = collate(&[full.clone(), small.clone()], &cfg, Padding::BatchMax).unwrap();
    assert_eq!((batch.batch_size, batch.n_agents, batch.n_segments), (2, 5, 74));
    let (a, s, h, ca) = (batch.n_agents, batch.n_segments, batch.n_history, batch.agent_channels);
    // Scene 1 view 0 holds 3 agents of 5 slots and 13 segments of 74.
    assert_eq!(&batch.agents_present[2 * a..3 * a], &[1, 1, 1, 0, 0]);
    assert_eq!(batch.map_present[2 * s..3 * s].iter().filter(|&&m| m == 1).count(), 13);
    assert!(batch.agents[(2 * a + 3) * h * ca..3 * a * h * ca].iter().all(|&v| v == 0.0), "padding is zero");
    assert!(batch.agents_valid[(2 * a + 3) * h..3 * a * h].iter().all(|&v| v == 0));
    // Real data is copied unchanged.
    assert_eq!(&batch.agents[2 * a * h * ca..][..small.views[0].agents.len()], &small.views[0].agents[..]);

    let fixed = collate(&[small], &cfg, Padding::ConfigMax).unwrap();
    assert_eq!((fixed.n_agents, fixed.n_segments), (8, 100));
    assert_eq!(fixed.agents.len(), 2 * 8 * h * ca);
    assert_eq!(fixed.map.len(), 2 * 100 * cfg.points_per_segment * mc::MAP_CHANNELS);
    assert_eq!(&fixed.agents_present[..8], &[1, 1, 1, 0, 0, 0, 0, 0]);
}

#[test]
fn tokens_do_not_change_when_the_scene_moves() {
    let cfg = TokenizerConfig::default();
    let mut scenes = vec![synthetic_crossing(0), synthetic_crossing(3)];
    if let Some(path) = shared_file("tokens_invariance", "womd/motion_data_one_scenario.tfrecord") {
        scenes.extend(read_scenarios(&path).unwrap());
    }
    if let Some(path) = shared_file("tokens_invariance", "womd/real_extra.tfrecord") {
        scenes.extend(read_scenarios(&path).unwrap().into_iter().step_by(6));
    }
    let mut n = 0;
    for scene in &scenes {
        let Ok(base) = tokenize(scene, &cfg) else {
            continue;
        };
        for (theta, dx, dy, dz) in [(0.7, 1234.5, -987.25, 3.0), (-2.9, -50.0, 20.0, -1.0)] {
            let tokens = tokenize(&moved(scene, theta, dx, dy, dz), &cfg).unwrap();
            assert_same_tokens(&base, &tokens, 2e-3);
        }
        n += 1;
    }
    assert!(n >= 2);
}

#[test]
fn every_real_scenario_tokenizes_to_finite_values() {
    let cfg = TokenizerConfig::default();
    let mut n_ok = 0;
    for file in nashformer_scene::testdata::REAL_SCENARIO_FILES {
        let Some(path) = shared_file("tokenize_all", file) else { return };
        for scene in read_scenarios(&path).unwrap() {
            match tokenize(&scene, &cfg) {
                Ok(tokens) => {
                    for v in &tokens.views {
                        assert!(v.agents.iter().chain(&v.map).chain(&v.future).all(|x| x.is_finite()), "{}", scene.id);
                        assert!(v.n_agents >= 2 && v.n_agents <= cfg.max_agents);
                        assert!(v.n_segments > 0 && v.n_segments <= cfg.max_map_segments, "{}", scene.id);
                    }
                    n_ok += 1;
                }
                Err(nashformer_scene::Error::NoTargetPair { .. }) => {}
                Err(e) => panic!("{}: {e}", scene.id),
            }
        }
    }
    // Every real scenario here has at least two tracks to predict valid at the current step.
    assert!(n_ok >= 70, "{n_ok}");
}

/// Each segment's centroid in the view's frame, in the view's order (the mean of its
/// valid points' x, y).
fn centroids(view: &nashformer_scene::TargetView, p: usize) -> Vec<[f32; 2]> {
    (0..view.n_segments)
        .map(|s| {
            let rows: Vec<&[f32]> = (0..p)
                .filter(|&j| view.map_valid[s * p + j])
                .map(|j| &view.map[(s * p + j) * mc::MAP_CHANNELS..][..mc::MAP_CHANNELS])
                .collect();
            let n = rows.len() as f32;
            [rows.iter().map(|r| r[mc::X]).sum::<f32>() / n, rows.iter().map(|r| r[mc::Y]).sum::<f32>() / n]
        })
        .collect()
}

/// Whether `got` (a view's centroids) are the `got.len()` of `all` nearest by `distance`,
/// nearest first: their distances equal the smallest ones of `all`, in order (segments at
/// the same distance may come in either order).
fn nearest_first(got: &[[f32; 2]], all: &[[f32; 2]], distance: impl Fn([f32; 2]) -> f32) -> bool {
    let mut expected: Vec<f32> = all.iter().map(|&c| distance(c)).collect();
    expected.sort_by(f32::total_cmp);
    got.iter().zip(&expected).all(|(&c, &d)| close(distance(c), d, 1e-3))
}

#[test]
fn map_ranking_by_the_ray_ahead_and_the_current_speed() {
    // Independent of the tokenizer's ranking: every segment of the full map (no limit),
    // its centroid recomputed here from its points in the view's frame (the target at the
    // origin heading +x), sorted by the distance the setting names.
    let scene = synthetic_crossing(0);
    let cfg = TokenizerConfig::default();
    let p = cfg.points_per_segment;
    let all = centroids(&tokenize(&scene, &cfg).unwrap().views[0], p);
    let speed =
        scene.tracks[tokenize(&scene, &cfg).unwrap().target_track_indices[0]].states[scene.current_time_index].speed();
    assert!(speed > 1.0, "the crossing's target moves ({speed} m/s)");
    let n = 12;
    // A ray 20 m + 8 s of speed long: distance to the segment from the origin to (L, 0).
    let ray = TokenizerConfig {
        max_map_segments: n,
        map_ranking: MapRanking::Ray,
        map_center_ahead: 20.0,
        map_center_seconds: 8.0,
        ..cfg
    };
    let length = 20.0 + 8.0 * speed;
    let to_ray = |c: [f32; 2]| (c[0] - c[0].clamp(0.0, length)).hypot(c[1]);
    let by_ray = centroids(&tokenize(&scene, &ray).unwrap().views[0], p);
    assert_eq!(by_ray.len(), n);
    assert!(nearest_first(&by_ray, &all, to_ray), "{by_ray:?}");
    // The point 30 m + 2 s of speed ahead.
    let point = TokenizerConfig { max_map_segments: n, map_center_seconds: 2.0, ..cfg };
    let ahead = 30.0 + 2.0 * speed;
    let to_point = |c: [f32; 2]| (c[0] - ahead).hypot(c[1]);
    let by_point = centroids(&tokenize(&scene, &point).unwrap().views[0], p);
    assert!(nearest_first(&by_point, &all, to_point), "{by_point:?}");
    // The two choices differ here, so the test tells them apart.
    assert!(!nearest_first(&by_point, &all, to_ray) && !nearest_first(&by_ray, &all, to_point));
    let bad = TokenizerConfig { map_center_seconds: -1.0, ..cfg };
    assert!(tokenize(&scene, &bad).unwrap_err().to_string().contains("map_center_seconds"));
}

#[test]
fn the_future_in_view() {
    let scene = synthetic_crossing(0);
    let cfg = TokenizerConfig::default();
    let tokens = tokenize(&scene, &cfg).unwrap();
    // The crossing's targets drive along lane centres, all of which are in the full view.
    assert_eq!(tokens.views[0].future_in_view(2.0), Some(true));
    // Without lane points in view, the future is not in view; without a future, no answer.
    let mut no_map = tokens.views[0].clone();
    no_map.map_valid.iter_mut().for_each(|v| *v = false);
    assert_eq!(no_map.future_in_view(2.0), Some(false));
    let mut no_future = tokens.views[0].clone();
    no_future.future_valid.iter_mut().for_each(|v| *v = false);
    assert_eq!(no_future.future_in_view(2.0), None);
    // The last point moved 40 m to the right (outside the crossing's map) is out of view
    // at 2 m, and in view once the radius reaches that far.
    let mut off = tokens.views[0].clone();
    let last = cfg.n_future - 1;
    off.future[last * FUTURE_CHANNELS + 1] -= 40.0;
    assert_eq!(off.future_in_view(2.0), Some(false));
    assert_eq!(off.future_in_view(200.0), Some(true));
}
