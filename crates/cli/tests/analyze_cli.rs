//! `nashformer analyze --input FILE.json` as a user runs it.

use std::process::Command;

use serde_json::{json, Value};

fn run(input: &Value) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("in.json");
    std::fs::write(&path, input.to_string()).unwrap();
    Command::new(env!("CARGO_BIN_EXE_nashformer")).args(["analyze", "--input"]).arg(&path).output().unwrap()
}

#[test]
fn modes_labels_histograms_and_nes() {
    // Two candidates end near (1, 0), one at (30, 0) with the best score: two modes.
    let input = json!({ "bandwidth": 5, "scenes": [{ "id": "s1",
        "trajectories": [[[[0, 0], [1, 0]]], [[[0, 0], [1.5, 0]]], [[[0, 0], [30, 0]]]],
        "scores": [0, 0, 2], "weights": [0.5, 0.3, 0.2] }] });
    let out = run(&input);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &v["scenes"][0];
    assert_eq!(s["labels"], json!([1, 1, 0]));
    assert_eq!(s["modes"].as_array().unwrap().len(), 2);
    assert_eq!(s["modes"][0]["members"], json!([2]));
    // The equal-score pair meets at their mean, (1.25, 0).
    assert!((s["modes"][1]["trajectory"][0][1][0].as_f64().unwrap() - 1.25).abs() < 1e-4);
    // q* = softmax(2, 0) = (0.8808, 0.1192); q = (0.2, 0.8).
    assert!((s["target_histogram"][0].as_f64().unwrap() - 0.880_797).abs() < 1e-5);
    assert!((s["predicted_histogram"][1].as_f64().unwrap() - 0.8).abs() < 1e-6);
    // NES takes the heaviest of each label first: 0 (label 1), then 2 (label 0).
    assert_eq!(s["nes"], json!([0, 2, 1]));
}

#[test]
fn bad_input_names_the_scene_and_field() {
    let check = |input: Value, needle: &str| {
        let out = run(&input);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{stderr}");
    };
    check(
        json!({ "scenes": [{ "id": "r", "trajectories": [[[[0, 0]]], [[[0, 0], [1, 1]]]], "scores": [0, 0] }] }),
        "scene \"r\": trajectories[1][0]: has 2 steps, expected 1",
    );
    check(json!({ "scenes": [{ "id": "k", "trajectories": [], "scores": [] }] }), "K = 0");
    check(
        json!({ "scenes": [{ "id": "n", "trajectories": [[[[0, 0]]]], "scores": ["x"] }] }),
        "scene \"n\": scores[0]: must be a finite 32-bit number",
    );
    check(json!({ "bandwidth": -1, "scenes": [] }), "bandwidth = -1");
    check(json!({ "scenes": [{ "id": "u", "trajectories": [[[[0, 0]]]] }] }), "scene \"u\": scores: missing");
}
