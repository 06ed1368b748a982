//! The `nashformer` binary as a user runs it: `inspect` and `plot`.

use std::path::{Path, PathBuf};
use std::process::Command;

use nashformer_scene::testdata::shared_file;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
}

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/fixtures/synthetic_crossing.tfrecord")
}

const KEYS: [&str; 12] = [
    "file",
    "scenario_id",
    "n_steps",
    "current_time_index",
    "n_tracks",
    "track_types",
    "n_map_features",
    "map_feature_kinds",
    "sdc_track_index",
    "tracks_to_predict",
    "objects_of_interest",
    "has_traffic_lights",
];

fn inspect_json(path: &Path) -> Vec<serde_json::Value> {
    let out = bin().arg("inspect").arg("--json").arg(path).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn inspect_json_has_exactly_the_documented_keys() {
    let lines = inspect_json(&fixture());
    assert_eq!(lines.len(), 3);
    for line in &lines {
        let obj = line.as_object().unwrap();
        let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut want = KEYS.to_vec();
        want.sort_unstable();
        assert_eq!(keys, want);
        let types: Vec<&str> = obj["track_types"].as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(types.len(), 5);
        for k in ["vehicle", "pedestrian", "cyclist", "other", "unset"] {
            assert!(types.contains(&k));
        }
        for k in ["lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway"] {
            assert!(obj["map_feature_kinds"].get(k).is_some(), "{k}");
        }
    }
    // synthetic_crossing: 5 tracks (4 vehicles, 1 pedestrian), 9 map features, pair ids 1 and 2.
    let first = &lines[0];
    assert_eq!(first["scenario_id"], "synthetic_crossing_0");
    assert_eq!(first["n_tracks"], 5);
    assert_eq!(first["track_types"]["vehicle"], 4);
    assert_eq!(first["track_types"]["pedestrian"], 1);
    assert_eq!(first["n_map_features"], 9);
    assert_eq!(first["map_feature_kinds"]["lane"], 4);
    assert_eq!(first["sdc_track_index"], 2);
    assert_eq!(first["tracks_to_predict"], serde_json::json!([0, 1]));
    assert_eq!(first["objects_of_interest"], serde_json::json!([1, 2]));
    assert_eq!(first["has_traffic_lights"], false);
}

#[test]
fn inspect_json_on_the_official_womd_file() {
    let Some(path) = shared_file("cli inspect", "womd/motion_data_one_scenario.tfrecord") else { return };
    let lines = inspect_json(&path);
    assert_eq!(lines.len(), 1);
    let s = &lines[0];
    assert_eq!(s["scenario_id"], "637f20cafde22ff8");
    assert_eq!((s["n_tracks"].as_u64(), s["track_types"]["vehicle"].as_u64()), (Some(83), Some(70)));
    assert_eq!(s["n_map_features"], 301);
    assert_eq!(s["tracks_to_predict"], serde_json::json!([72, 43, 42]));
    assert_eq!(s["has_traffic_lights"], true);
}

#[test]
fn inspect_fails_clearly_on_a_corrupt_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(fixture()).unwrap();
    let second = 16 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    bytes[second + 12 + 10] ^= 0x20;
    let path = dir.path().join("bad.tfrecord");
    std::fs::write(&path, &bytes).unwrap();
    let out = bin().arg("inspect").arg("--json").arg(&path).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("record 1 at byte offset {second}")), "{stderr}");
    assert!(stderr.contains("payload CRC mismatch"), "{stderr}");
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 1, "the good first record is still reported");

    let out = bin().arg("inspect").arg("--skip-corrupt").arg("--json").arg(&path).output().unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("skipped 1 corrupt record"));
}

#[test]
fn plot_draws_a_picture_of_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("scene.png");
    let out = bin()
        .args(["plot", fixture().to_str().unwrap(), "--scenario", "synthetic_crossing_1", "--out"])
        .arg(&out_path)
        .args(["--width", "800"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let decoder = png::Decoder::new(std::fs::File::open(&out_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut pixels).unwrap();
    // 800 px of map, and the legend's own column when a font is found.
    assert!(info.width == 800 || info.width == 800 + 306, "width {}", info.width);
    let rgb = &pixels[..info.buffer_size()];
    let count = |pred: &dyn Fn(&[u8]) -> bool| rgb.chunks_exact(3).filter(|p| pred(p)).count();
    // Both targets' colours (red 214,39,40 and blue 31,119,180) are drawn, and dark road edges.
    let red = count(&|p| p[0] > 180 && p[1] < 80 && p[2] < 80);
    let blue = count(&|p| p[0] < 70 && p[1] > 90 && p[1] < 150 && p[2] > 150);
    let dark = count(&|p| p[0] < 90 && p[1] < 90 && p[2] < 90);
    assert!(red > 50 && blue > 50 && dark > 200, "red {red}, blue {blue}, dark {dark}");

    let out = bin()
        .args(["plot", fixture().to_str().unwrap(), "--scenario", "nope", "--out"])
        .arg(&out_path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no scenario with id \"nope\" among its 3"));
}

#[test]
fn inspect_and_plot_take_directories_and_say_what_is_what() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    std::fs::copy(fixture(), data.join("a.tfrecord")).unwrap();
    std::fs::copy(fixture(), data.join("validation.tfrecord-00000-of-00001")).unwrap();
    let lines = inspect_json(&data);
    assert_eq!(lines.len(), 6, "both files of the directory");
    let files: Vec<&str> = lines.iter().map(|l| l["file"].as_str().unwrap()).collect();
    assert!(files[0].ends_with("a.tfrecord") && files[5].ends_with("validation.tfrecord-00000-of-00001"), "{files:?}");
    let out = bin().arg("inspect").arg(&data).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("predict (track indices) [0, 1]") && text.contains("interest (track ids) [1, 2]"), "{text}");
    let png = dir.path().join("s.png");
    let out = bin().arg("plot").arg(&data).args(["--scenario", "synthetic_crossing_2", "--out"]).arg(&png).output();
    let out = out.unwrap();
    assert!(out.status.success() && png.is_file(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn generate_then_inspect() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(["generate", "--scenes", "7", "--seed", "4", "--shard-size", "4", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let shards: Vec<PathBuf> = (0..2).map(|k| dir.path().join(format!("sim-{k:05}-of-00002.tfrecord"))).collect();
    let mut n = 0;
    for shard in &shards {
        for s in inspect_json(shard) {
            assert_eq!(s["n_steps"], 91);
            assert_eq!(s["current_time_index"], 10);
            assert_eq!(s["objects_of_interest"].as_array().unwrap().len(), 2);
            assert_eq!(s["tracks_to_predict"].as_array().unwrap().len(), 2);
            assert!(s["map_feature_kinds"]["lane"].as_u64().unwrap() >= 4);
            n += 1;
        }
    }
    assert_eq!(n, 7);
    let labels = std::fs::read_to_string(dir.path().join("labels.jsonl")).unwrap();
    assert_eq!(labels.lines().count(), 7);
    let bad =
        bin().args(["generate", "--scenes", "3", "--layouts", "roundabout", "--out"]).arg(dir.path()).output().unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown layout \"roundabout\""));
}

/// Values a newcomer gets wrong are refused up front, each naming the flag.
#[test]
fn bad_flags_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let stderr = |args: &[&str]| {
        let out = bin().args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let eval = |sampling: &[&str]| {
        let mut args = vec!["eval", "--checkpoint", "no-such-run", "--data", "no-such-data", "--sampling"];
        args.extend_from_slice(sampling);
        stderr(&args)
    };
    // Sampling specs are checked before the run is looked at.
    assert!(eval(&["foo"]).contains("nes[:THRESHOLD_M]"));
    assert!(eval(&["fps:0"]).contains("TOP_K"));
    assert!(eval(&["nms:-1"]).contains("positive"));
    assert!(eval(&["nms", "nms:2.5"]).contains("given twice"));
    let png = dir.path().join("scene.jpg");
    let msg = stderr(&[
        "plot",
        fixture().to_str().unwrap(),
        "--scenario",
        "synthetic_crossing_1",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(msg.contains(".png") && !png.exists(), "{msg}");
    let empty = dir.path().join("empty.json");
    std::fs::write(&empty, r#"{"scenarios": []}"#).unwrap();
    assert!(stderr(&["metrics", "--input", empty.to_str().unwrap()]).contains("nothing to score"));
    let data = dir.path().join("data");
    let out = bin().args(["generate", "--scenes", "3", "--out"]).arg(&data).output().unwrap();
    assert!(out.status.success());
    // A second split into the same folder is refused unless asked to overwrite it.
    assert!(stderr(&["generate", "--scenes", "3", "--out", data.to_str().unwrap()]).contains("--overwrite"));
    let out = bin().args(["generate", "--scenes", "3", "--overwrite", "--out"]).arg(&data).output().unwrap();
    assert!(out.status.success());
    let points = dir.path().join("points.json");
    let msg =
        stderr(&["intention-points", "--data", data.to_str().unwrap(), "--k", "50", "--out", points.to_str().unwrap()]);
    assert!(msg.contains("--k 50") && !points.exists(), "{msg}");
    let util = dir.path().join("util");
    let msg = stderr(&[
        "train-utility",
        "--learning-rate",
        "nan",
        "--data",
        data.to_str().unwrap(),
        "--out",
        util.to_str().unwrap(),
    ]);
    assert!(msg.contains("--learning-rate"), "{msg}");
}
