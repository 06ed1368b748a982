//! A generated scene written as a WOMD tf.Example and read back: what the format carries
//! comes back (at its float32 precision), what it cannot carry is said.

use nashformer_scene::tf_example::{decode_tf_example, encode_tf_example};
use nashformer_scene::{MapFeatureKind, RecordLocation, Scenario};
use nashformer_sim::{generate_scene, SimConfig};

fn f32_of(v: f64) -> f64 {
    f64::from(v as f32)
}

/// Map features as (id, kind name, points at float32), for the kinds tf.Example carries.
fn carried_map(s: &Scenario) -> Vec<(i64, &'static str, Vec<[f64; 3]>)> {
    s.map_features
        .iter()
        .filter(|f| !matches!(f.kind, MapFeatureKind::Driveway(_) | MapFeatureKind::Unset))
        .map(|f| {
            (f.id, f.kind.name(), f.kind.points().iter().map(|p| [f32_of(p.x), f32_of(p.y), f32_of(p.z)]).collect())
        })
        .collect()
}

#[test]
fn a_generated_scene_survives_a_tf_example_round_trip() {
    let at = RecordLocation { path: "<memory>".into(), record_index: 0, byte_offset: 0 };
    for index in 0..6 {
        let scene = generate_scene(&SimConfig::default(), 5, index).unwrap().scenario;
        let (bytes, dropped) = encode_tf_example(&scene);
        let back = decode_tf_example(&bytes, &at).unwrap();
        assert_eq!(back.id, scene.id);
        assert_eq!((back.n_steps(), back.current_time_index), (scene.n_steps(), scene.current_time_index));
        for (a, b) in back.timestamps.iter().zip(&scene.timestamps) {
            assert!((a - b).abs() < 1e-6, "timestamps {a} against {b}");
        }
        assert_eq!(back.tracks.len(), scene.tracks.len(), "the padding slots (id -1) are dropped");
        for (a, b) in back.tracks.iter().zip(&scene.tracks) {
            assert_eq!((a.id, a.object_type), (b.id, b.object_type));
            for (t, (x, y)) in a.states.iter().zip(&b.states).enumerate() {
                assert_eq!(x.valid, y.valid, "track {} step {t}", b.id);
                if y.valid {
                    assert_eq!((x.x, x.y, x.z), (f32_of(y.x), f32_of(y.y), f32_of(y.z)), "track {} step {t}", b.id);
                    assert_eq!((x.length, x.width, x.height), (y.length, y.width, y.height));
                    assert_eq!((x.heading, x.vx, x.vy), (y.heading, y.vx, y.vy));
                }
            }
        }
        assert_eq!(back.sdc_track_index, scene.sdc_track_index);
        // The format has a flag per agent slot, so both lists come back in track order.
        let sorted = |mut v: Vec<i64>| {
            v.sort();
            v
        };
        let ttp = |s: &Scenario| sorted(s.tracks_to_predict.iter().map(|r| r.track_index as i64).collect());
        assert_eq!(ttp(&back), ttp(&scene));
        let ooi = |s: &Scenario| sorted(s.objects_of_interest.iter().map(|&id| i64::from(id)).collect());
        assert_eq!(ooi(&back), ooi(&scene));
        assert_eq!(carried_map(&back), carried_map(&scene));
        let lanes = |s: &Scenario| -> Vec<i32> {
            s.map_features
                .iter()
                .filter_map(|f| if let MapFeatureKind::Lane(l) = &f.kind { Some(l.lane_type) } else { None })
                .collect()
        };
        assert_eq!(lanes(&back), lanes(&scene));
        assert_eq!(back.dynamic_map_states.len(), scene.dynamic_map_states.len());
        for (a, b) in back.dynamic_map_states.iter().zip(&scene.dynamic_map_states) {
            let key = |d: &nashformer_scene::DynamicMapState| {
                let mut v: Vec<(i64, i32)> = d.lane_states.iter().map(|s| (s.lane, s.state)).collect();
                v.sort();
                v
            };
            assert_eq!(key(a), key(b));
        }
        let connected =
            scene.map_features.iter().any(|f| matches!(&f.kind, MapFeatureKind::Lane(l) if !l.exit_lanes.is_empty()));
        assert_eq!(dropped.iter().any(|d| d.contains("connectivity")), connected, "{dropped:?}");
    }
}
