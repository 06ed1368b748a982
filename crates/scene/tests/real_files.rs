//! Reading the real WOMD / nuScenes Scenario files of `../shared/data` (skipped with a
//! message when the data is absent, a failure under CI).
//!
//! Expected counts come from `shared/data/README.md`, which was produced by an independent
//! pure-Python reader with Waymo's own `scenario_pb2`; the tests parse its tables.

use std::collections::HashMap;

use nashformer_scene::testdata::{shared_data_dir, shared_file, REAL_SCENARIO_FILES};
use nashformer_scene::{proto, read_scenarios, ReadOptions, ScenarioReader, ScenarioSummary};
use prost::Message;

/// Per-scenario counts parsed from the README's provenance tables.
#[derive(Debug)]
struct Expected {
    n_tracks: usize,
    by_type: Vec<usize>,
    n_map_features: usize,
    kinds: HashMap<String, usize>,
    n_ttp: usize,
}

fn readme_expectations() -> Option<HashMap<String, Expected>> {
    let readme = std::fs::read_to_string(shared_data_dir()?.join("README.md")).ok()?;
    let mut out = HashMap::new();
    for line in readme.lines().filter(|l| l.starts_with("| ")) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let Some(id) = cells.get(2).and_then(|c| c.strip_prefix('`')).and_then(|c| c.strip_suffix('`')) else {
            continue;
        };
        let tracks = cells.iter().find(|c| {
            c.split_once(" (")
                .is_some_and(|(n, rest)| n.parse::<usize>().is_ok() && rest.ends_with(')') && rest.contains('/'))
        });
        let map = cells.iter().find(|c| c.split_once(": ").is_some_and(|(n, _)| n.parse::<usize>().is_ok()));
        let ttp = cells.iter().find(|c| c.ends_with("(chosen)") || c.ends_with("(source)"));
        let (Some(tracks), Some(map), Some(ttp)) = (tracks, map, ttp) else {
            continue;
        };
        let (n, types) = tracks.split_once(" (").unwrap();
        let (n_map, kinds) = map.split_once(": ").unwrap();
        out.insert(
            id.to_string(),
            Expected {
                n_tracks: n.parse().unwrap(),
                by_type: types.trim_end_matches(')').split('/').map(|v| v.parse().unwrap()).collect(),
                n_map_features: n_map.parse().unwrap(),
                kinds: kinds
                    .split(", ")
                    .map(|kv| {
                        let (k, v) = kv.split_once(' ').unwrap();
                        (k.to_string(), v.parse().unwrap())
                    })
                    .collect(),
                n_ttp: ttp.split_once(' ').unwrap().0.parse().unwrap(),
            },
        );
    }
    Some(out)
}

#[test]
fn official_scenario_counts_match_the_readme() {
    let Some(path) = shared_file("official_scenario_counts", "womd/motion_data_one_scenario.tfrecord") else {
        return;
    };
    let scenarios = read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    let s = ScenarioSummary::of(&scenarios[0]);
    assert_eq!(s.scenario_id, "637f20cafde22ff8");
    assert_eq!((s.n_tracks, s.track_types.vehicle, s.track_types.pedestrian, s.track_types.cyclist), (83, 70, 10, 3));
    assert_eq!(s.n_map_features, 301);
    assert_eq!(s.tracks_to_predict, vec![72, 43, 42]);
    assert_eq!((s.n_steps, s.current_time_index), (91, 10));
    assert!(s.has_traffic_lights);

    let Some(path) = shared_file("official_scenario_counts", "womd/womd_scenario_input.tfrecord") else {
        return;
    };
    let scenarios = read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    assert_eq!(scenarios[0].id, "ee519cf571686d19");
    assert_eq!(scenarios[0].tracks.len(), 257);
}

#[test]
fn converted_files_match_the_readme_tables() {
    let Some(real) = shared_file("converted_counts", "womd/real_extra.tfrecord") else {
        return;
    };
    let Some(nusc) = shared_file("converted_counts", "nuscenes/nuscenes_mini.tfrecord") else {
        return;
    };
    let expected = readme_expectations().expect("README tables parse");
    assert_eq!(expected.len(), 43 + 30, "rows parsed from the README");
    let mut checked = 0;
    for (path, n_scenarios, n_tracks) in [(real, 43, 2906), (nusc, 30, 2086)] {
        let scenarios = read_scenarios(&path).unwrap();
        assert_eq!(scenarios.len(), n_scenarios, "{}", path.display());
        assert_eq!(scenarios.iter().map(|s| s.tracks.len()).sum::<usize>(), n_tracks);
        for scenario in &scenarios {
            let s = ScenarioSummary::of(scenario);
            let e = &expected[&s.scenario_id];
            let t = s.track_types;
            let by_type = [t.vehicle, t.pedestrian, t.cyclist, t.other];
            assert_eq!(s.n_tracks, e.n_tracks, "{}", s.scenario_id);
            assert_eq!(&by_type[..e.by_type.len()], &e.by_type[..], "{}", s.scenario_id);
            assert_eq!(s.n_map_features, e.n_map_features, "{}", s.scenario_id);
            let kinds = serde_json::to_value(s.map_feature_kinds).unwrap();
            for (kind, count) in kinds.as_object().unwrap() {
                let want = e.kinds.get(kind).copied().unwrap_or(0);
                assert_eq!(count.as_u64().unwrap() as usize, want, "{} {kind}", s.scenario_id);
            }
            assert_eq!(s.tracks_to_predict.len(), e.n_ttp, "{}", s.scenario_id);
            assert_eq!((s.n_steps, s.current_time_index), (91, 10));
            for track in &scenario.tracks {
                assert!(track
                    .states
                    .iter()
                    .all(|st| (-std::f32::consts::PI..std::f32::consts::PI).contains(&st.heading)));
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 73);
}

/// Decode -> encode -> decode gives back the same message on every real record, and the
/// model (Scenario -> encode -> decode) is a fixed point.
///
/// Byte equality holds too for files written in field-number order (all but one). The
/// exception, `womd_scenario_input.tfrecord`, writes ObjectState fields in reverse order
/// and carries an empty field 3 that scenario.proto does not define; re-encoding it
/// reorders the fields and drops those 2 bytes, which the test checks exactly.
#[test]
fn round_trip_is_lossless_on_every_real_scenario() {
    let mut n = 0;
    for file in REAL_SCENARIO_FILES {
        let Some(path) = shared_file("round_trip", file) else {
            return;
        };
        let mut reader = ScenarioReader::open(&path, ReadOptions::default()).unwrap();
        while let Some(record) = reader.next_payload() {
            let (at, payload) = record.unwrap();
            let wire = proto::Scenario::decode(payload).unwrap();
            let bytes = wire.encode_to_vec();
            assert!(proto::Scenario::decode(&bytes[..]).unwrap() == wire, "{at}: wire round trip differs");
            if file == "womd/womd_scenario_input.tfrecord" {
                assert_eq!(bytes.len() + 2, payload.len(), "{at}: only the empty field 3 may be dropped");
            } else {
                assert!(bytes == payload, "{at}: wire re-encoding differs from the file's bytes");
            }
            let model = nashformer_scene::decode_scenario(payload, &at).unwrap();
            let again = nashformer_scene::decode_scenario(&nashformer_scene::encode_scenario(&model), &at).unwrap();
            assert!(again == model, "{at}: model round trip differs");
            n += 1;
        }
    }
    assert_eq!(n, 1 + 1 + 43 + 30);
}

#[test]
fn tf_example_file_reads_as_a_scenario() {
    // Expected values: `scripts/tf_example_reference.py` on the official file, which parses
    // the record with protobuf classes compiled from TensorFlow's Example schema (no code of
    // this project) and reads WOMD's documented feature layout directly (2026-12-18).
    let Some(path) = shared_file("tf_example", "womd/motion_data_one_example.tfrecord") else {
        return;
    };
    let mut scenarios = read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    let s = scenarios.remove(0);
    assert_eq!(s.id, "a3bb37c25ce56418");
    assert_eq!((s.tracks.len(), s.n_steps(), s.current_time_index), (128, 91, 10));
    let count = |t: nashformer_scene::ObjectType| s.tracks.iter().filter(|x| x.object_type == t).count();
    use nashformer_scene::ObjectType as T;
    assert_eq!([count(T::Vehicle), count(T::Pedestrian), count(T::Cyclist)], [119, 8, 1]);
    assert_eq!(s.tracks[s.sdc_track_index.unwrap()].id, 336);
    let ttp: Vec<i32> = s.tracks_to_predict.iter().map(|r| s.tracks[r.track_index].id).collect();
    assert_eq!(ttp, [7, 9, 14, 41, 45, 52, 84, 333]);
    assert_eq!(s.objects_of_interest, [7, 333]);
    let first = &s.tracks[0];
    assert_eq!(first.id, 7);
    assert_eq!(first.states.iter().filter(|x| x.valid).count(), 91);
    let now = first.states[10];
    assert_eq!((now.x, now.y), (-348.281_799_316_406_25, -401.156_005_859_375));
    assert_eq!((now.heading, now.vx, now.length), (-1.950_777_2, -3.302_002, 4.502_319_3));
    assert_eq!(first.states[90].x, -310.107_360_839_843_75);
    assert_eq!((s.timestamps[0], s.timestamps[10], s.timestamps[90]), (0.0, 0.999_21, 8.974_72));
    // 20,000 valid roadgraph samples in 254 features: lane centres (types 2 and 3: 123 + 8),
    // road lines (6, 7, 11, 12: 18 + 48 + 11 + 1), road edges (15, 16: 39 + 6).
    let kinds = ScenarioSummary::of(&s).map_feature_kinds;
    assert_eq!((kinds.lane, kinds.road_line, kinds.road_edge), (131, 78, 45));
    assert_eq!(s.map_features.iter().map(|f| f.kind.points().len()).sum::<usize>(), 20_000);
    let lanes_of_type = |t: i32| {
        s.map_features
            .iter()
            .filter(|f| matches!(&f.kind, nashformer_scene::MapFeatureKind::Lane(l) if l.lane_type == t))
            .count()
    };
    assert_eq!((lanes_of_type(2), lanes_of_type(3)), (123, 8));
    let lights: Vec<(i64, i32)> = s.dynamic_map_states[10].lane_states.iter().map(|l| (l.lane, l.state)).collect();
    assert_eq!(
        lights,
        [(231, 0), (236, 6), (237, 6), (346, 3), (347, 3), (348, 3), (351, 6), (352, 6), (353, 0), (354, 0), (355, 0)]
    );
    assert_eq!(s.dynamic_map_states.iter().map(|d| d.lane_states.len()).sum::<usize>(), 1223);
}
