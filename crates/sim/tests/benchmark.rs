//! The built-in benchmark: structure, physical plausibility, the outcome distribution,
//! determinism.

use std::collections::BTreeMap;

use nashformer_metrics::womd::{boxes_overlap, OrientedBox};
use nashformer_scene::{read_scenarios, MapFeatureKind, ObjectType, Scenario};
use nashformer_sim::{generate, generate_scene, generate_scene_with_draw, GenerateOptions, LayoutKind, SimConfig};

fn scenes(n: u64, seed: u64) -> Vec<nashformer_sim::GeneratedScene> {
    (0..n).map(|i| generate_scene(&SimConfig::default(), seed, i).unwrap()).collect()
}

#[test]
fn files_read_back_with_the_expected_structure() {
    let dir = tempfile::tempdir().unwrap();
    let opts = GenerateOptions {
        out: dir.path().to_path_buf(),
        n_scenes: 30,
        seed: 3,
        shard_size: 12,
        config: SimConfig::default(),
        overwrite: false,
    };
    let summary = generate(&opts, &mut |_, _| {}).unwrap();
    assert_eq!(summary.shard_paths.len(), 3);
    let mut read: Vec<Scenario> = Vec::new();
    for p in &summary.shard_paths {
        read.extend(read_scenarios(p).unwrap());
    }
    assert_eq!(read.len(), 30);
    let labels: Vec<serde_json::Value> = std::fs::read_to_string(&summary.labels_path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(labels.len(), 30);
    // Each line reads back into the typed labels unchanged (the evaluation reads them so;
    // exact floats need serde_json's float_roundtrip, which the workspace enables).
    let again = scenes(30, 3);
    for (line, scene) in std::fs::read_to_string(&summary.labels_path).unwrap().lines().zip(&again) {
        let typed: nashformer_sim::SceneLabels = serde_json::from_str(line).unwrap();
        assert_eq!(typed, scene.labels);
    }
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["n_scenes"], 30);
    assert_eq!(manifest["layouts"]["merge"], 10);
    for (s, l) in read.iter().zip(&labels) {
        assert_eq!(s.id, l["scenario_id"]);
        assert_eq!((s.n_steps(), s.current_time_index), (91, 10));
        assert_eq!(s.objects_of_interest.len(), 2);
        let ids: Vec<i32> = l["target_ids"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap() as i32).collect();
        assert_eq!(s.objects_of_interest, ids);
        let ttp: Vec<i32> = s.tracks_to_predict.iter().map(|r| s.tracks[r.track_index].id).collect();
        assert_eq!(ttp, ids);
        assert_eq!(nashformer_scene::target_pair(s).unwrap().map(|i| s.tracks[i].id), [ids[0], ids[1]]);
        let lanes = s.map_features.iter().filter(|f| matches!(f.kind, MapFeatureKind::Lane(_))).count();
        let edges = s.map_features.iter().filter(|f| matches!(f.kind, MapFeatureKind::RoadEdge(_))).count();
        assert!(lanes >= 4 && edges >= 3, "{}: {lanes} lanes, {edges} edges", s.id);
        let stop_signs = s.map_features.iter().filter(|f| matches!(f.kind, MapFeatureKind::StopSign(_))).count();
        assert_eq!(stop_signs > 0, l["layout"] == "t_junction", "{}", s.id);
        // Lane topology refers to lanes that exist.
        let lane_ids: Vec<i64> =
            s.map_features.iter().filter(|f| matches!(f.kind, MapFeatureKind::Lane(_))).map(|f| f.id).collect();
        for f in &s.map_features {
            if let MapFeatureKind::Lane(lane) = &f.kind {
                assert!(lane.entry_lanes.iter().chain(&lane.exit_lanes).all(|id| lane_ids.contains(id)));
                assert!(lane.speed_limit_mph > 15.0);
            }
        }
        let outcomes = l["outcomes"].as_array().unwrap();
        let total: f64 = outcomes.iter().map(|o| o["probability"].as_f64().unwrap()).sum();
        assert!((total - 1.0).abs() < 1e-9);
        assert!(outcomes.iter().any(|o| o["name"] == l["outcome"]));
        for o in outcomes {
            assert!(o["first"].is_null() || ids.contains(&(o["first"].as_i64().unwrap() as i32)));
        }
        for key in ["yield", "follow", "min_ttc_s", "routes"] {
            assert!(l["labels"].get(key).is_some(), "{key}");
        }
    }
}

/// Lane centrelines as point lists, for the distance-to-lane check.
fn lane_points(s: &Scenario) -> Vec<[f64; 2]> {
    s.map_features
        .iter()
        .filter_map(|f| match &f.kind {
            MapFeatureKind::Lane(l) => Some(l.polyline.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>()),
            _ => None,
        })
        .flatten()
        .collect()
}

#[test]
fn motion_is_physically_plausible_and_collision_free() {
    let mut checked = 0;
    for scene in scenes(1500, 11) {
        let s = &scene.scenario;
        let max_limit = s
            .map_features
            .iter()
            .filter_map(|f| match &f.kind {
                MapFeatureKind::Lane(l) => Some(l.speed_limit_mph * 0.44704),
                _ => None,
            })
            .fold(0.0, f64::max);
        let lanes = lane_points(s);
        for track in s.tracks.iter().filter(|t| t.object_type == ObjectType::Vehicle) {
            let moving = track.states.iter().any(|st| st.speed() > 0.5);
            for (t, st) in track.states.iter().enumerate() {
                if !st.valid {
                    continue;
                }
                assert!(
                    f64::from(st.speed()) <= max_limit * 1.15 + 0.5,
                    "{}: speed {} over limit {max_limit}",
                    s.id,
                    st.speed()
                );
                if t > 0 && track.states[t - 1].valid {
                    let prev = track.states[t - 1];
                    let accel = (st.speed() - prev.speed()) / 0.1;
                    assert!(accel.abs() <= 6.5, "{} track {} step {t}: accel {accel}", s.id, track.id);
                    let yaw = nashformer_scene::normalize_angle(st.heading - prev.heading) / 0.1;
                    if moving {
                        assert!(yaw.abs() <= 1.2, "{} track {} step {t}: yaw rate {yaw}", s.id, track.id);
                    }
                }
                if moving {
                    let d = lanes.iter().map(|p| (p[0] - st.x).hypot(p[1] - st.y)).fold(f64::INFINITY, f64::min);
                    assert!(d < 0.75, "{} track {} step {t}: {d:.2} m from every lane centre", s.id, track.id);
                }
            }
        }
        let vehicles: Vec<_> = s.tracks.iter().filter(|t| t.object_type == ObjectType::Vehicle).collect();
        for t in 0..91 {
            let boxes: Vec<OrientedBox> = vehicles
                .iter()
                .filter(|v| v.states[t].valid)
                .map(|v| {
                    let st = v.states[t];
                    OrientedBox {
                        x: st.x as f32,
                        y: st.y as f32,
                        length: st.length,
                        width: st.width,
                        heading: st.heading,
                    }
                })
                .collect();
            for i in 0..boxes.len() {
                for j in i + 1..boxes.len() {
                    assert!(
                        !boxes_overlap(&boxes[i], &boxes[j]),
                        "{}: vehicles {} and {} collide at step {t}",
                        s.id,
                        vehicles[i].id,
                        vehicles[j].id
                    );
                }
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 1500);
}

/// The chi-square critical value for `df` degrees of freedom at level 0.001 (Wilson-Hilferty).
fn chi2_critical_001(df: usize) -> f64 {
    let k = df as f64;
    let z = 3.090_232; // the standard normal's 0.999 quantile
    k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3)
}

#[test]
fn outcome_frequencies_match_the_recorded_probabilities() {
    let cfg = SimConfig::default();
    // Scenes whose most likely outcome is below 0.8, one per layout.
    for layout in 0..3u64 {
        let index = (0..200).map(|k| layout + 3 * k).find(|&i| {
            let s = generate_scene(&cfg, 21, i).unwrap();
            s.labels.outcomes.iter().map(|o| o.probability).fold(0.0, f64::max) < 0.8
        });
        let index = index.expect("a scene with an uncertain outcome");
        let base = generate_scene_with_draw(&cfg, 21, index, 0).unwrap();
        let probabilities: BTreeMap<String, f64> =
            base.labels.outcomes.iter().map(|o| (o.name.clone(), o.probability)).collect();
        let n = 3000;
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for draw in 0..n {
            let scene = generate_scene_with_draw(&cfg, 21, index, draw).unwrap();
            // The initial condition (the map and the targets' histories) is the same for every draw.
            assert!(scene.scenario.map_features == base.scenario.map_features);
            for id in base.labels.target_ids {
                // Equal up to rounding: each route's path is resampled on its own.
                let track = |s: &Scenario| s.tracks.iter().find(|t| t.id == id).unwrap().states[..11].to_vec();
                for (a, b) in track(&scene.scenario).iter().zip(&track(&base.scenario)) {
                    assert!((a.x - b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6 && a.vx == b.vx && a.vy == b.vy);
                }
            }
            *counts.entry(scene.labels.outcome).or_default() += 1;
        }
        // Pool outcomes expected fewer than 5 times into one bin.
        let (mut chi2, mut bins, mut rest_expected, mut rest_observed) = (0.0, 0, 0.0, 0.0);
        for (name, &p) in &probabilities {
            let expected = p * n as f64;
            let observed = *counts.get(name).unwrap_or(&0) as f64;
            if expected < 5.0 {
                rest_expected += expected;
                rest_observed += observed;
            } else {
                chi2 += (observed - expected).powi(2) / expected;
                bins += 1;
            }
        }
        if rest_expected > 0.0 {
            chi2 += (rest_observed - rest_expected).powi(2) / rest_expected.max(1e-9);
            bins += 1;
        }
        assert!(bins >= 2);
        let critical = chi2_critical_001(bins - 1);
        assert!(chi2 < critical, "layout {layout} scene {index}: chi2 {chi2:.1} >= {critical:.1} over {bins} bins");
    }
}

#[test]
fn every_layout_has_both_orders_and_a_spread_of_probabilities() {
    let mut by_layout: BTreeMap<LayoutKind, (usize, usize, usize, usize)> = BTreeMap::new();
    for scene in scenes(900, 5) {
        let l = &scene.labels;
        let drawn = l.outcomes.iter().find(|o| o.name == l.outcome).unwrap();
        let entry = by_layout.entry(l.layout).or_default();
        if drawn.first == Some(l.target_ids[0]) {
            entry.0 += 1;
        }
        if drawn.first == Some(l.target_ids[1]) {
            entry.1 += 1;
        }
        let mut by_first: BTreeMap<Option<i32>, f64> = BTreeMap::new();
        for o in &l.outcomes {
            *by_first.entry(o.first).or_default() += o.probability;
        }
        let top = by_first.values().copied().fold(0.0, f64::max);
        if top < 0.7 {
            entry.2 += 1;
        }
        if top > 0.9 {
            entry.3 += 1;
        }
    }
    for (layout, (a_first, b_first, uncertain, clear)) in by_layout {
        assert!(a_first >= 20 && b_first >= 20, "{layout:?}: A first {a_first}, B first {b_first}");
        assert!(uncertain >= 15 && clear >= 15, "{layout:?}: {uncertain} scenes below 0.7, {clear} above 0.9");
    }
}

#[test]
fn same_seed_same_bytes_different_seed_different_scenes() {
    let write = |seed: u64| {
        let dir = tempfile::tempdir().unwrap();
        let opts = GenerateOptions {
            out: dir.path().to_path_buf(),
            n_scenes: 24,
            seed,
            shard_size: 10,
            config: SimConfig::default(),
            overwrite: false,
        };
        generate(&opts, &mut |_, _| {}).unwrap();
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.file_name().unwrap().to_string_lossy().to_string(), std::fs::read(&p).unwrap()))
            .collect();
        files.sort();
        files
    };
    let (a, b, c) = (write(9), write(9), write(10));
    assert_eq!(a.len(), 5, "3 shards, labels, manifest");
    assert!(a == b, "same seed, same bytes");
    let shard = |files: &[(String, Vec<u8>)]| files.iter().find(|(n, _)| n.starts_with("sim-00000")).unwrap().1.clone();
    assert!(shard(&a) != shard(&c), "different seeds, different scenes");
}

#[test]
fn a_rerun_into_the_same_directory_leaves_only_its_own_shards() {
    let dir = tempfile::tempdir().unwrap();
    let run = |n_scenes: u64| {
        let opts = GenerateOptions {
            out: dir.path().to_path_buf(),
            n_scenes,
            seed: 4,
            shard_size: 10,
            config: SimConfig::default(),
            overwrite: true,
        };
        generate(&opts, &mut |_, _| {}).unwrap()
    };
    let first = run(24);
    assert_eq!((first.shard_paths.len(), first.removed.len()), (3, 0));
    let mine = dir.path().join("notes.txt");
    std::fs::write(&mine, "not a shard").unwrap();
    let second = run(12);
    // 2 shards of 2 replace 3 shards of 3: the old three are removed, the user's file stays.
    assert_eq!((second.shard_paths.len(), second.removed.len()), (2, 3));
    let mut names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(
        names,
        ["labels.jsonl", "manifest.json", "notes.txt", "sim-00000-of-00002.tfrecord", "sim-00001-of-00002.tfrecord"]
    );
    let scenes: usize = second.shard_paths.iter().map(|p| nashformer_scene::read_scenarios(p).unwrap().len()).sum();
    assert_eq!(scenes, 12);
    // Without overwrite, a directory that holds files is refused and left as it was.
    let opts = GenerateOptions {
        out: dir.path().to_path_buf(),
        n_scenes: 5,
        seed: 4,
        shard_size: 10,
        config: SimConfig::default(),
        overwrite: false,
    };
    let err = generate(&opts, &mut |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("not empty") && err.contains("--overwrite"), "{err}");
    assert!(dir.path().join("sim-00001-of-00002.tfrecord").is_file());
}
