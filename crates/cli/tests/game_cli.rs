//! `train-utility` (and its resumption), then `analyze --utility`: trajectories scored by the learnt utility.

use std::path::Path;
use std::process::Command;

use serde_json::{json, Value};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
}

fn ok(out: std::process::Output) -> std::process::Output {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

#[test]
fn utility_scores_realistic_futures_above_jumps() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(bin().args(["generate", "--scenes", "40", "--seed", "8", "--out"]).arg(&data).output().unwrap());
    let util = dir.path().join("util");
    ok(bin()
        .args(["train-utility", "--steps", "120", "--batch-size", "1024", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&util)
        .output()
        .unwrap());
    let losses: Vec<f64> = std::fs::read_to_string(util.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).unwrap()["irl_loss"].as_f64())
        .collect();
    assert!(losses.last().unwrap() < &(losses[0] - 0.5), "IRL loss {losses:?}");

    // Candidates for scene 0: the true future, and the true future jumped 3 m sideways.
    let shard = data.join("sim-00000-of-00001.tfrecord");
    let scenario = nashformer_scene::read_scenarios(&shard).unwrap().remove(0);
    let pair = nashformer_scene::target_pair(&scenario).unwrap();
    let future = |i: usize, lateral: f64| -> Vec<[f64; 2]> {
        scenario.tracks[i].states[11..]
            .iter()
            .map(|s| {
                let h = f64::from(s.heading);
                [s.x - lateral * h.sin(), s.y + lateral * h.cos()]
            })
            .collect()
    };
    let truth = json!([future(pair[0], 0.0), future(pair[1], 0.0)]);
    let jumped = json!([future(pair[0], 3.0), future(pair[1], 0.0)]);
    let input = json!({ "scenes": [{ "id": "s0", "trajectories": [truth, jumped],
        "scenario_file": shard.to_str().unwrap(), "scenario_id": scenario.id }] });
    let path = dir.path().join("in.json");
    std::fs::write(&path, input.to_string()).unwrap();
    let out = ok(bin().args(["analyze", "--utility"]).arg(&util).arg("--input").arg(&path).output().unwrap());
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let modes = v["scenes"][0]["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 1, "3 m apart: one mode at a 10 m bandwidth");
    // The true future is the best member: its score is the mode's, and the jump scores lower.
    let labels = &v["scenes"][0]["labels"];
    assert_eq!(labels, &json!([0, 0]));
    let scores = v["scenes"][0]["scores"].as_array().unwrap();
    let (truth_score, jump_score) = (scores[0].as_f64().unwrap(), scores[1].as_f64().unwrap());
    assert!(truth_score > jump_score + 5.0, "true future {truth_score}, jumped {jump_score}");
    // The scene names a generated scenario with labels beside it: its one equilibrium (the
    // logged future) is matched against the scene's true outcomes.
    let matched = &v["scenes"][0]["equilibrium_outcomes"];
    assert_eq!(matched["n_equilibria"], 1, "{matched}");
    assert!(matched["n_outcomes"].as_u64().unwrap() >= 1, "{matched}");
    let input_scores =
        json!({ "scenes": [{ "id": "s0", "trajectories": input["scenes"][0]["trajectories"], "scores": [0.0, 0.0] }] });
    std::fs::write(&path, input_scores.to_string()).unwrap();
    ok(bin().args(["analyze", "--input"]).arg(&path).output().unwrap());
}

#[test]
fn training_with_the_coverage_loss_runs_and_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(bin().args(["generate", "--scenes", "16", "--seed", "9", "--out"]).arg(&data).output().unwrap());
    let util = dir.path().join("util");
    // A smaller utility model than the default (the coverage loss trains with any).
    ok(bin()
        .args(["train-utility", "--steps", "40", "--batch-size", "512", "--hidden", "16", "--grid", "11", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&util)
        .output()
        .unwrap());
    let ucfg: Value =
        serde_json::from_str(&std::fs::read_to_string(util.join("utility").join("config.json")).unwrap()).unwrap();
    assert_eq!((ucfg["hidden"].as_u64(), ucfg["grid"].as_u64()), (Some(16), Some(11)), "{ucfg}");
    let bad = bin()
        .args(["train-utility", "--steps", "2", "--grid", "1", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("grid"), "{err}");
    let run = dir.path().join("run");
    ok(bin()
        .args(["train", "--preset", "tiny", "--max-steps", "6", "--gamma", "10", "--utility"])
        .arg(&util)
        .arg("--data")
        .arg(&data)
        .arg("--val")
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    let lines: Vec<Value> = std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.iter().any(|l| l["coverage"].as_f64().is_some_and(|c| c.is_finite() && c >= -1e-6)), "{lines:?}");
    let val = lines.iter().find(|l| l.get("validation").is_some()).unwrap();
    assert!(val["validation"]["coverage_kl"].as_f64().is_some());
    assert!(val["validation"]["equilibria"].as_f64().unwrap() >= 1.0);
    let cfg: Value = serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["game"]["gamma"], 10.0);
    assert_eq!(cfg["game"]["min_mass"], 0.05, "the default pruning: {cfg}");
    assert_eq!(cfg["game"]["score_every"], 1, "every step scored by default: {cfg}");
    // eval with NES takes the run's utility model for the equilibrium labels; the
    // baselines' rows follow, lane templates fitted on the given scenes.
    let out = ok(bin()
        .args(["eval", "--sampling", "nms", "nes", "fps:12", "--checkpoint"])
        .arg(&run)
        .arg("--data")
        .arg(&data)
        .arg("--baseline-fit")
        .arg(&data)
        .output()
        .unwrap());
    let table = String::from_utf8_lossy(&out.stdout);
    for row in ["NES 10", "cv-braking", "lane-templates"] {
        assert!(table.lines().any(|l| l.starts_with(row)), "{row} in {table}");
    }
    let report: Value = serde_json::from_str(&std::fs::read_to_string(run.join("eval.json")).unwrap()).unwrap();
    for method in ["NMS 2.5", "NES 10", "FPS top 12"] {
        assert!(report["results"][method]["womd"]["min_ade"].as_f64().is_some(), "{method}: {report}");
    }
    // The data's labels.jsonl lies beside it: the equilibria are matched to the true outcomes.
    let matched = &report["equilibrium_outcomes"];
    assert_eq!(matched["n_scenes"], report["n_scenes"], "{matched}");
    assert!(matched["n_equilibria"].as_f64().is_some_and(|n| n >= 1.0), "{matched}");
    let baselines = report["baselines"].as_array().unwrap();
    assert_eq!(baselines.len(), 3);
    for b in baselines {
        assert_eq!(b["n_scenes"], report["n_scenes"], "{b}");
        assert!(b["min_ade"].as_f64().is_some_and(f64::is_finite), "{b}");
    }
    let n_fit = report["baseline_templates"]["n_fit_scenes"].as_u64().unwrap();
    assert!((1..=16).contains(&n_fit), "fitted on {n_fit} of the 16 scenes");
    // `--kernel flat` weighs every sample alike: the WOMD metrics of NMS do not change, the
    // equilibria are found again; an unknown kernel is refused, naming the choices.
    let flat_out = run.join("eval_flat.json");
    ok(bin()
        .args(["eval", "--sampling", "nms", "nes", "--kernel", "flat", "--checkpoint"])
        .arg(&run)
        .arg("--data")
        .arg(&data)
        .arg("--out")
        .arg(&flat_out)
        .output()
        .unwrap());
    let flat: Value = serde_json::from_str(&std::fs::read_to_string(&flat_out).unwrap()).unwrap();
    assert_eq!(flat["results"]["NMS 2.5"]["womd"], report["results"]["NMS 2.5"]["womd"]);
    assert!(flat["equilibrium_outcomes"]["n_equilibria"].as_f64().is_some_and(|n| n >= 1.0), "{flat}");
    let bad = bin().args(["eval", "--kernel", "gaussian", "--checkpoint"]).arg(&run).arg("--data").arg(&data).output();
    let bad = bad.unwrap();
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("gaussian") && stderr.contains("standardized"), "{stderr}");
    // `--min-mass 0` keeps every mode Mean Shift finds: at least as many equilibria as the
    // run's 0.05 on the same samples, the same NMS choice. `--lane-snap` redraws the
    // samples first and says how many of their paths it redrew.
    let eval_to = |name: &str, flags: &[&str]| -> Value {
        let out = run.join(name);
        ok(bin()
            .args(["eval", "--sampling", "nms", "nes"])
            .args(flags)
            .arg("--checkpoint")
            .arg(&run)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap());
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
    };
    let every = eval_to("eval_every.json", &["--min-mass", "0"]);
    let count = |r: &Value| r["equilibrium_outcomes"]["n_equilibria"].as_f64().unwrap();
    assert!(count(&every) >= count(&report), "{} against {}", count(&every), count(&report));
    assert_eq!(every["results"]["NMS 2.5"]["womd"], report["results"]["NMS 2.5"]["womd"]);
    // Scored from every 5th step: the same samples and NMS choice, equilibria found again.
    let sparse = eval_to("eval_sparse.json", &["--score-every", "5"]);
    assert_eq!(sparse["results"]["NMS 2.5"]["womd"], report["results"]["NMS 2.5"]["womd"]);
    assert!(count(&sparse) >= 1.0, "{sparse}");
    let snapped = eval_to("eval_snapped.json", &["--lane-snap"]);
    assert!(snapped["lane_snapped"].as_f64().is_some_and(|s| (0.0..=1.0).contains(&s)), "{snapped}");
    assert!(report["lane_snapped"].is_null(), "no snapping unless asked: {report}");
    for (flag, value, named) in
        [("--min-mass", "2", "min_mass"), ("--lane-snap", "0", "max_deviation"), ("--score-every", "0", "score_every")]
    {
        let bad =
            bin().args(["eval", flag, value, "--checkpoint"]).arg(&run).arg("--data").arg(&data).output().unwrap();
        assert!(!bad.status.success(), "{flag} {value}");
        let stderr = String::from_utf8_lossy(&bad.stderr);
        assert!(stderr.contains(named), "{flag} {value}: {stderr}");
    }
}

#[test]
fn a_resumed_utility_run_ends_with_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let out = bin().args(["generate", "--scenes", "12", "--seed", "8", "--out"]).arg(&data).output().unwrap();
    assert!(out.status.success());
    let run = |out_dir: &Path, extra: &[&str]| {
        let out = bin()
            .args(["train-utility", "--steps", "30", "--batch-size", "256", "--checkpoint-every", "7", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(out_dir)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    let whole = dir.path().join("whole");
    run(&whole, &[]);
    let parts = dir.path().join("parts");
    run(&parts, &["--max-steps", "12"]);
    assert!(!parts.join("utility").exists(), "no model is installed before the run completes");
    run(&parts, &["--resume", "--max-steps", "19"]);
    run(&parts, &["--resume"]);
    let a = std::fs::read(whole.join("utility/weights.safetensors")).unwrap();
    let b = std::fs::read(parts.join("utility/weights.safetensors")).unwrap();
    assert!(a == b, "weights differ after resuming");
    // The log holds each logged step once: the first, every 20th, and the last step of
    // each invocation (12 and 19 were where the --max-steps runs stopped).
    let steps: Vec<u64> = std::fs::read_to_string(parts.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["step"].as_u64())
        .collect();
    assert_eq!(steps, vec![1, 12, 19, 20, 30]);
}
