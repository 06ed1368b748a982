//! `nashformer metrics --input FILE.json` as a user runs it.

use std::process::Command;

use serde_json::{json, Value};

/// An object moving along +x at `speed` from `(x0, y0)` at step 10: 91 state rows.
fn states(x0: f64, y0: f64, speed: f64) -> Value {
    let rows: Vec<Value> =
        (0..91).map(|t| json!([x0 + speed * (t as f64 - 10.0) * 0.1, y0, 4.5, 2.0, 0.0, speed, 0.0, 1])).collect();
    Value::Array(rows)
}

/// The object's positions at prediction steps (track steps 15, 20, ..., 90), shifted by `dy`.
fn future(x0: f64, y0: f64, speed: f64, dy: f64) -> Value {
    let points: Vec<Value> = (0..16).map(|s| json!([x0 + speed * (5.0 + 5.0 * s as f64) * 0.1, y0 + dy])).collect();
    Value::Array(points)
}

fn input(ids: [i64; 2], dy: f64) -> Value {
    json!({
        "scenarios": [{
            "scenario_id": "s1",
            "objects": [
                { "object_id": 1, "object_type": "vehicle", "states": states(0.0, 0.0, 12.0) },
                { "object_id": 2, "object_type": "cyclist", "states": states(0.0, 40.0, 12.0) }
            ],
            "predictions": [{
                "object_ids": ids,
                "joint": [
                    { "confidence": 0.8, "trajectories": [future(0.0, 0.0, 12.0, dy), future(0.0, 40.0, 12.0, 0.0)] },
                    { "confidence": 0.2, "trajectories": [future(0.0, 0.0, 12.0, 20.0), future(0.0, 40.0, 12.0, 0.0)] }
                ]
            }]
        }]
    })
}

fn run(value: &Value) -> std::process::Output {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("in.json");
    std::fs::write(&path, value.to_string()).unwrap();
    Command::new(env!("CARGO_BIN_EXE_nashformer")).args(["metrics", "--input"]).arg(&path).output().unwrap()
}

#[test]
fn metrics_json_in_json_out() {
    // The confident mode is 1 m off laterally for object 1 at every step: minADE = minFDE
    // = (1 + 0) / 2 = 0.5, a match at every horizon (1 m <= 1.0 m at 12 m/s), AP 1.
    let out = run(&input([1, 2], 1.0));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = report["breakdown"].as_array().unwrap();
    assert_eq!(rows.len(), 9);
    let keys =
        ["object_type", "measurement_step", "min_ade", "min_fde", "miss_rate", "overlap_rate", "map", "soft_map"];
    for r in rows {
        let mut got: Vec<&str> = r.as_object().unwrap().keys().map(String::as_str).collect();
        got.sort_unstable();
        let mut want = keys.to_vec();
        want.sort_unstable();
        assert_eq!(got, want);
    }
    // The pair is a vehicle and a cyclist: it is scored as cyclist.
    let cyclist_15 = rows.iter().find(|r| r["object_type"] == "cyclist" && r["measurement_step"] == 15).unwrap();
    assert!((cyclist_15["min_ade"].as_f64().unwrap() - 0.5).abs() < 1e-5);
    assert_eq!(cyclist_15["miss_rate"], 0.0);
    assert_eq!(cyclist_15["map"], 1.0);
    let vehicle_15 = rows.iter().find(|r| r["object_type"] == "vehicle" && r["measurement_step"] == 15).unwrap();
    assert!(vehicle_15["min_ade"].is_null());
    assert_eq!(report["mean"]["map"], 1.0);
}

#[test]
fn bad_input_names_the_scenario_and_field() {
    let out = run(&input([1, 7], 0.0));
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("scenario \"s1\": predictions[0].object_ids[1]: no object has id 7"), "{stderr}");

    let mut short = input([1, 2], 0.0);
    short["scenarios"][0]["objects"][0]["states"][3] = json!([0.0, 0.0, 4.5]);
    let stderr = String::from_utf8_lossy(&run(&short).stderr).to_string();
    assert!(stderr.contains("objects[0].states[3]: has 3 values, expected 8"), "{stderr}");

    let mut unknown = input([1, 2], 0.0);
    unknown["config"] = json!({ "max_predictoins": 6 });
    let stderr = String::from_utf8_lossy(&run(&unknown).stderr).to_string();
    assert!(stderr.contains("unknown field `max_predictoins`"), "{stderr}");

    // A missing field is named with its scenario, not only a byte position.
    let mut missing = input([1, 2], 0.0);
    missing["scenarios"][0]["objects"][1].as_object_mut().unwrap().remove("states");
    let stderr = String::from_utf8_lossy(&run(&missing).stderr).to_string();
    assert!(stderr.contains("scenarios[0] (scenario \"s1\")") && stderr.contains("states"), "{stderr}");
    let mut top = input([1, 2], 0.0);
    top["scenarioz"] = json!([]);
    let stderr = String::from_utf8_lossy(&run(&top).stderr).to_string();
    assert!(stderr.contains("scenarioz"), "{stderr}");
}
