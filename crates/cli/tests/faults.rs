//! Faults at the command line: scenes with no valid target pair and a scene with one agent
//! and no map (skipped with a count by the model and the baselines alike, inspected, drawn), a diverging run (the non-finite
//! loss stops it naming the step and the last good checkpoint is kept and loads), a full
//! disk while checkpointing (a clear error, the last good checkpoint kept), NaN and
//! infinite values in prediction JSON.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nashformer_model::ModelConfig;
use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::{write_scenarios, Scenario};
use serde_json::json;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Three good scenes in `dir/data.tfrecord`.
fn three_crossings(dir: &Path) -> PathBuf {
    let data = dir.join("data.tfrecord");
    write_scenarios(&data, &(0..3).map(synthetic_crossing).collect::<Vec<_>>()).unwrap();
    data
}

/// Two good scenes, one whose targets are not valid at the current step, one with a
/// single agent and no map.
fn odd_scenes(dir: &Path) -> PathBuf {
    let mut no_pair = synthetic_crossing(1);
    no_pair.id = "no_valid_pair".into();
    let now = no_pair.current_time_index;
    for t in &mut no_pair.tracks {
        t.states[now].valid = false;
    }
    let mut lonely = synthetic_crossing(2);
    lonely.id = "one_agent_no_map".into();
    lonely.tracks.truncate(1);
    lonely.map_features.clear();
    lonely.dynamic_map_states.clear();
    lonely.tracks_to_predict.clear();
    lonely.objects_of_interest.clear();
    lonely.sdc_track_index = Some(0);
    let scenes: Vec<Scenario> = vec![synthetic_crossing(0), no_pair, lonely, synthetic_crossing(2)];
    let path = dir.join("odd.tfrecord");
    write_scenarios(&path, &scenes).unwrap();
    path
}

/// A tiny training config (`steps`, learning rate, clipping, checkpoint every step).
fn config(dir: &Path, steps: usize, lr: f64, grad_clip: f64) -> PathBuf {
    let mut model = serde_json::to_value(ModelConfig::preset("tiny").unwrap()).unwrap();
    model["tokenizer"]["max_map_segments"] = json!(32);
    let cfg = json!({
        "model": model,
        "optim": { "learning_rate": lr, "warmup_steps": 1, "steps": steps, "batch_size": 2, "log_every": 1,
                   "validate_every": 0, "checkpoint_every": 1, "grad_clip": grad_clip },
        "seed": 5,
    });
    let path = dir.join(format!("cfg_{steps}_{lr}.json"));
    std::fs::write(&path, cfg.to_string()).unwrap();
    path
}

fn train(cfg: &Path, data: &Path, out: &Path) -> Output {
    bin().arg("train").arg("--config").arg(cfg).arg("--data").arg(data).arg("--out").arg(out).output().unwrap()
}

fn checkpoint_step(run: &Path) -> u64 {
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint/state.json")).unwrap()).unwrap();
    state["step"].as_u64().unwrap()
}

#[test]
fn scenes_without_a_pair_or_a_map_are_counted_and_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let data = odd_scenes(dir.path());
    let out = bin().arg("inspect").arg("--json").arg(&data).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 4);

    let run = dir.path().join("run");
    let out = train(&config(dir.path(), 2, 1e-3, 1.0), &data, &run);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("training on 2 scenes (2 without a target pair skipped)"), "{}", stderr(&out));

    let out = bin().args(["eval", "--checkpoint"]).arg(&run).arg("--data").arg(&data).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval.json")).unwrap()).unwrap();
    assert_eq!(report["n_scenes"], 2);
    // The baselines are scored on exactly those scenes (the pair-less ones are out of both).
    let baselines = report["baselines"].as_array().unwrap();
    assert_eq!(baselines.len(), 3);
    for b in baselines {
        assert_eq!(b["n_scenes"], 2, "{b}");
        assert_eq!(b["n_skipped"], 0, "{b}");
        assert!(b["min_ade"].as_f64().is_some_and(f64::is_finite), "{b}");
    }
    assert_eq!(report["baseline_templates"]["source"], "default");

    // The lone agent is drawn (centred on it); asking for a missing id names the count.
    let png = dir.path().join("lonely.png");
    let out =
        bin().arg("plot").arg(&data).args(["--scenario", "one_agent_no_map", "--out"]).arg(&png).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    let out = bin().arg("plot").arg(&data).args(["--scenario", "nope", "--out"]).arg(&png).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("among its 4 scenario(s)"), "{}", stderr(&out));

    // A file of nothing but pair-less scenes cannot train, and says why.
    let only = dir.path().join("only_odd.tfrecord");
    let mut lonely = synthetic_crossing(0);
    lonely.tracks.truncate(1);
    lonely.objects_of_interest.clear();
    lonely.tracks_to_predict.clear();
    lonely.sdc_track_index = Some(0);
    write_scenarios(&only, [&lonely]).unwrap();
    let out = train(&config(dir.path(), 2, 1e-3, 1.0), &only, &dir.path().join("run2"));
    assert!(!out.status.success());
    assert!(stderr(&out).contains("target pair"), "{}", stderr(&out));
}

#[test]
fn a_diverging_run_stops_at_the_non_finite_step_and_keeps_its_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let data = three_crossings(dir.path());
    // A learning rate of 1e30 without clipping overflows the weights within a few steps.
    let run = dir.path().join("run");
    let out = train(&config(dir.path(), 50, 1e30, 0.0), &data, &run);
    let msg = stderr(&out);
    assert!(!out.status.success(), "{msg}");
    let step: u64 = msg
        .split("non-finite loss")
        .nth(1)
        .and_then(|rest| rest.split("at step ").nth(1))
        .and_then(|rest| rest.split(';').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("the error names the step: {msg}"));
    assert!(step >= 2, "{msg}");
    // The last good checkpoint is the step before, complete, and it loads.
    assert_eq!(checkpoint_step(&run), step - 1);
    assert!(msg.contains("checkpoint"), "{msg}");
    let out = bin().args(["eval", "--checkpoint"]).arg(&run).arg("--data").arg(&data).output().unwrap();
    assert!(out.status.success(), "the kept checkpoint loads and predicts: {}", stderr(&out));
}

#[test]
fn a_full_disk_while_checkpointing_keeps_the_last_good_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let data = three_crossings(dir.path());
    // How big one checkpoint is, then a file system with room for one and a half.
    let probe = dir.path().join("probe");
    assert!(train(&config(dir.path(), 1, 1e-3, 1.0), &data, &probe).status.success());
    let size: u64 =
        std::fs::read_dir(probe.join("checkpoint")).unwrap().map(|e| e.unwrap().metadata().unwrap().len()).sum();
    let mount = dir.path().join("small_disk");
    std::fs::create_dir(&mount).unwrap();
    let kib = (size * 3 / 2) / 1024 + 64;
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
        .arg(&mount)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        let why = "a_full_disk_while_checkpointing: cannot mount a small tmpfs here (needs root / CAP_SYS_ADMIN)";
        // CI runs as root and must run it.
        assert!(!nashformer_scene::testdata::under_ci(), "{why}; under CI this test must run");
        nashformer_scene::testdata::say_skipped(why);
        return;
    }
    let run = mount.join("run");
    let out = train(&config(dir.path(), 5, 1e-3, 1.0), &data, &run);
    let msg = stderr(&out);
    let step = std::fs::read_to_string(run.join("checkpoint/state.json")).ok();
    let files: Vec<String> = std::fs::read_dir(&run)
        .map(|d| d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default();
    let _ = Command::new("umount").arg(&mount).status();
    assert!(!out.status.success(), "{msg}");
    assert!(msg.contains("No space left on device"), "{msg}");
    assert!(msg.contains(&run.display().to_string()), "the error names the run: {msg}");
    // Step 1's checkpoint is there, complete; no half-written temporary is left behind.
    let state: serde_json::Value = serde_json::from_str(&step.expect("a checkpoint survives")).unwrap();
    assert_eq!(state["step"], 1);
    assert!(!files.iter().any(|f| f.contains("tmp")), "{files:?}");
}

/// A file its reader may not open is named in the error. As root (CI), mode 000 does not
/// stop the reader, so the command runs as user `nobody` (`setpriv`); otherwise as this
/// user on a mode-000 file.
#[test]
fn an_unreadable_file_is_named_whoever_runs_it() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let file = three_crossings(dir.path());
    std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o000)).unwrap();
    let root = std::fs::read(&file).is_ok();
    let out = if root {
        // `nobody` must reach the file: its folder open to everyone.
        std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755)).unwrap();
        let ran = Command::new("setpriv")
            .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
            .arg(env!("CARGO_BIN_EXE_nashformer"))
            .arg("inspect")
            .arg(&file)
            .output();
        match ran {
            Ok(out) => out,
            Err(e) => {
                let why = format!("an_unreadable_file_is_named_whoever_runs_it: setpriv cannot run here ({e})");
                assert!(!nashformer_scene::testdata::under_ci(), "{why}; under CI this test must run");
                nashformer_scene::testdata::say_skipped(&why);
                return;
            }
        }
    } else {
        bin().arg("inspect").arg(&file).output().unwrap()
    };
    let msg = stderr(&out);
    assert!(!out.status.success(), "{msg}");
    assert!(msg.contains(&file.display().to_string()) && msg.contains("ermission denied"), "{msg}");
}

#[test]
fn non_finite_predictions_are_named() {
    let dir = tempfile::tempdir().unwrap();
    // JSON has no NaN: predictors that write it produce invalid JSON, named as such.
    let path = dir.path().join("nan.json");
    std::fs::write(&path, r#"{"scenes": [{"id": "a", "trajectories": [[[[0.0, NaN]]]], "scores": [0]}]}"#).unwrap();
    let out = bin().arg("analyze").arg("--input").arg(&path).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("nan.json: not JSON"), "{}", stderr(&out));
    // Numbers too large for 32 bits are infinite to the model: named by field.
    std::fs::write(&path, r#"{"scenes": [{"id": "a", "trajectories": [[[[0.0, 1e39]]]], "scores": [0]}]}"#).unwrap();
    let out = bin().arg("analyze").arg("--input").arg(&path).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("trajectories[0][0][0]"), "{}", stderr(&out));
    let metrics = json!({ "scenarios": [{ "scenario_id": "s", "objects": [
        { "object_id": 1, "object_type": "vehicle", "states": [[1e39, 0, 4, 2, 0, 0, 0, 1]] } ],
        "predictions": [] }] });
    std::fs::write(&path, metrics.to_string()).unwrap();
    let out = bin().arg("metrics").arg("--input").arg(&path).output().unwrap();
    assert!(!out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    assert!(stderr(&out).contains("objects[0]"), "{}", stderr(&out));
}
