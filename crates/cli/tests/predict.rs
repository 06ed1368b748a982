//! `nashformer predict` as a user runs it: the predictions file scores exactly what `eval`
//! scores, `metrics --predictions` equals `metrics --input` on the same predictions, the
//! challenge submission reads back field by field, and what the server would reject is
//! refused before anything is written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nashformer_scene::{read_scenarios, target_pair, write_scenarios};
use nashformer_train::predict::record::PredictionRecord;
use nashformer_train::predict::submission::{parameter_string, read_submission};
use serde_json::{json, Value};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
}

fn ok(out: Output) -> Output {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn failed(out: Output) -> String {
    assert!(!out.status.success(), "expected a failure: {}", String::from_utf8_lossy(&out.stdout));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Generated scenes and a tiny run trained briefly on them (the test needs a model, not a
/// good one).
struct Trained {
    _dir: tempfile::TempDir,
    root: PathBuf,
    data: PathBuf,
    run: PathBuf,
}

fn trained(scenes: u32) -> Trained {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().to_path_buf();
    let data = root.join("data");
    ok(bin().args(["generate", "--scenes", &scenes.to_string(), "--seed", "21", "--out"]).arg(&data).output().unwrap());
    let run = root.join("run");
    ok(bin()
        .args(["train", "--preset", "tiny", "--steps", "8", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    Trained { _dir: dir, root, data, run }
}

fn records(path: &Path) -> Vec<PredictionRecord> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn metrics(args: &[&std::ffi::OsStr]) -> Value {
    serde_json::from_slice(&ok(bin().arg("metrics").args(args).output().unwrap()).stdout).unwrap()
}

/// The metrics input built here from the records and the scenario files, independently of
/// the predictions path: the ground truth as `[x, y, length, width, heading, vx, vy, valid]`
/// rows, each mode's 16 points taken at future indices 4, 9, ..., 79 (track steps 15..=90).
fn metrics_input(records: &[PredictionRecord], data: &Path) -> Value {
    let mut scenarios = Vec::new();
    for file in std::fs::read_dir(data).unwrap().map(|e| e.unwrap().path()) {
        if file.extension().is_some_and(|e| e == "tfrecord") {
            scenarios.extend(read_scenarios(&file).unwrap());
        }
    }
    let by_id: std::collections::HashMap<&str, &PredictionRecord> =
        records.iter().map(|r| (r.scenario_id.as_str(), r)).collect();
    let entries: Vec<Value> = scenarios
        .iter()
        .filter_map(|s| by_id.get(s.id.as_str()).map(|r| (s, r)))
        .map(|(s, r)| {
            let objects: Vec<Value> = s
                .tracks
                .iter()
                .map(|t| {
                    let kind = format!("{:?}", t.object_type).to_lowercase();
                    let states: Vec<Value> = t
                        .states
                        .iter()
                        .map(|x| json!([x.x, x.y, x.length, x.width, x.heading, x.vx, x.vy, x.valid]))
                        .collect();
                    json!({ "object_id": t.id, "object_type": kind, "states": states })
                })
                .collect();
            let joint: Vec<Value> = r
                .modes
                .iter()
                .map(|m| {
                    let at_2hz = |a: usize| (0..16).map(|s| m.trajectories[a][5 * s + 4]).collect::<Vec<_>>();
                    json!({ "confidence": m.confidence, "trajectories": [at_2hz(0), at_2hz(1)] })
                })
                .collect();
            json!({ "scenario_id": s.id, "objects": objects,
                    "predictions": [{ "object_ids": r.object_ids, "joint": joint }] })
        })
        .collect();
    json!({ "scenarios": entries })
}

#[test]
fn predictions_score_what_eval_scores_and_read_back_from_a_submission() {
    let t = trained(24);
    let predictions = t.root.join("predictions.jsonl");
    ok(bin()
        .args(["predict", "--checkpoint"])
        .arg(&t.run)
        .arg("--data")
        .arg(&t.data)
        .arg("--out")
        .arg(&predictions)
        .output()
        .unwrap());
    let recs = records(&predictions);
    assert_eq!(recs.len(), 24);
    let scenarios = read_scenarios(t.data.join("sim-00000-of-00001.tfrecord")).unwrap();
    for r in &recs {
        let s = scenarios.iter().find(|s| s.id == r.scenario_id).expect("every record names a scenario of the input");
        let pair = target_pair(s).unwrap();
        assert_eq!(r.object_ids, pair.map(|i| i64::from(s.tracks[i].id)), "{}: the pair's track ids", s.id);
        assert_eq!(r.modes.len(), 6);
        let weights: f32 = r.modes.iter().map(|m| m.weight).sum();
        assert!((weights - 1.0).abs() < 1e-5, "{}: weights sum to {weights}", s.id);
        for m in &r.modes {
            assert!(
                m.confidence > 0.0 && m.confidence <= m.weight + 1e-6,
                "{}: {} against {}",
                s.id,
                m.confidence,
                m.weight
            );
            assert!(m.trajectories.iter().all(|p| p.len() == 80));
        }
        // The predictions start near each target's current position (a trained model's
        // first step is within metres of it, never in the agent frame's origin).
        for (a, &track) in pair.iter().enumerate() {
            let now = s.tracks[track].states[s.current_time_index];
            let first = r.modes[0].trajectories[a][0];
            let d = (f64::from(first[0]) - now.x).hypot(f64::from(first[1]) - now.y);
            assert!(d < 30.0, "{}: target {a} starts {d} m from its current position", s.id);
        }
    }

    // `eval` with the same sampling: every metric but mAP equal (mAP pools confidences
    // across scenes: eval's are renormalised over the six, the file's are the model's).
    let eval_out = t.root.join("eval.json");
    ok(bin()
        .args(["eval", "--sampling", "nms:2.5", "--checkpoint"])
        .arg(&t.run)
        .arg("--data")
        .arg(&t.data)
        .arg("--out")
        .arg(&eval_out)
        .output()
        .unwrap());
    let eval: Value = serde_json::from_str(&std::fs::read_to_string(&eval_out).unwrap()).unwrap();
    let from_file =
        metrics(&["--predictions".as_ref(), predictions.as_os_str(), "--scenarios".as_ref(), t.data.as_os_str()]);
    for key in ["min_ade", "min_fde", "miss_rate", "overlap_rate"] {
        let (a, b) = (eval["results"]["NMS 2.5"]["womd"][key].as_f64(), from_file["mean"][key].as_f64());
        assert!(a.is_some() && (a.unwrap() - b.unwrap()).abs() < 1e-5, "{key}: eval {a:?}, predictions {b:?}");
    }

    // The same predictions as a metrics input built here: the same report, to the bit.
    let input = t.root.join("input.json");
    std::fs::write(&input, metrics_input(&recs, &t.data).to_string()).unwrap();
    assert_eq!(metrics(&["--input".as_ref(), input.as_os_str()]), from_file);

    // The submission: three shards of at most 10 scenarios, the metadata in each, every
    // scenario's modes at track steps 15, 20, ..., 90 with the file's confidences.
    let sub = t.root.join("submission");
    let out = ok(bin()
        .args(["predict", "--format", "submission", "--scenarios-per-shard", "10", "--checkpoint"])
        .arg(&t.run)
        .arg("--data")
        .arg(&t.data)
        .arg("--out")
        .arg(&sub)
        .args(["--account-name", "me@example.com", "--method-name", "nf-test", "--authors", "A B,C D"])
        .args(["--affiliation", "Lab", "--method-link", "https://example.com", "--uses-camera-data"])
        .output()
        .unwrap());
    assert!(String::from_utf8_lossy(&out.stdout).trim().ends_with("submission.tar.gz"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let n_params: usize = stderr
        .split(" parameters)")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("a parameter count in {stderr}"));
    let shards = read_submission(&sub.join("submission.tar.gz")).unwrap();
    let names: Vec<&str> = shards.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "submission.binproto-00000-of-00003",
            "submission.binproto-00001-of-00003",
            "submission.binproto-00002-of-00003"
        ]
    );
    let mut seen = 0;
    for (name, shard) in &shards {
        assert!(sub.join(name).is_file(), "{name} beside the archive");
        assert_eq!(shard.submission_type, Some(2), "INTERACTION_PREDICTION");
        assert_eq!(shard.account_name.as_deref(), Some("me@example.com"));
        assert_eq!(shard.unique_method_name.as_deref(), Some("nf-test"));
        assert_eq!(shard.authors, ["A B", "C D"]);
        assert_eq!(shard.affiliation.as_deref(), Some("Lab"));
        assert_eq!(shard.method_link.as_deref(), Some("https://example.com"));
        assert_eq!(shard.description, None);
        assert_eq!((shard.uses_lidar_data, shard.uses_camera_data), (Some(false), Some(true)));
        assert_eq!(shard.uses_public_model_pretraining, Some(false));
        assert_eq!(shard.num_model_parameters.as_deref(), Some(parameter_string(n_params).as_str()));
        for p in &shard.scenario_predictions {
            let r = recs.iter().find(|r| Some(&r.scenario_id) == p.scenario_id.as_ref()).unwrap();
            assert!(p.single_predictions.is_none());
            let joint = &p.joint_prediction.as_ref().unwrap().joint_trajectories;
            assert_eq!(joint.len(), r.modes.len());
            for (j, m) in joint.iter().zip(&r.modes) {
                assert_eq!(j.confidence, Some(m.confidence));
                assert_eq!(j.trajectories.len(), 2);
                for (a, o) in j.trajectories.iter().enumerate() {
                    assert_eq!(i64::from(o.object_id.unwrap()), r.object_ids[a]);
                    let traj = o.trajectory.as_ref().unwrap();
                    let want: Vec<[f32; 2]> = [15, 20, 25, 30, 35, 40, 45, 50, 55, 60, 65, 70, 75, 80, 85, 90]
                        .iter()
                        .map(|step| m.trajectories[a][step - 11])
                        .collect();
                    let got: Vec<[f32; 2]> = traj.center_x.iter().zip(&traj.center_y).map(|(&x, &y)| [x, y]).collect();
                    assert_eq!(got, want);
                }
            }
            seen += 1;
        }
    }
    assert_eq!(seen, 24);
    // A folder that holds a submission is refused without --overwrite.
    let again = failed(
        bin()
            .args(["predict", "--format", "submission", "--account-name", "me@example.com", "--method-name", "m"])
            .arg("--checkpoint")
            .arg(&t.run)
            .arg("--data")
            .arg(&t.data)
            .arg("--out")
            .arg(&sub)
            .output()
            .unwrap(),
    );
    assert!(again.contains("--overwrite"), "{again}");
}

#[test]
fn what_the_server_rejects_is_refused_before_writing() {
    let t = trained(6);
    // A scenario without an interactive target pair beside the predictable ones.
    let mut lone = read_scenarios(t.data.join("sim-00000-of-00001.tfrecord")).unwrap().remove(0);
    lone.id = "lonely_scene".into();
    lone.objects_of_interest.clear();
    lone.tracks_to_predict.truncate(1);
    let extra = t.root.join("extra");
    std::fs::create_dir_all(&extra).unwrap();
    write_scenarios(extra.join("lonely.tfrecord"), [&lone]).unwrap();
    let submit = |out: &Path, more: &[&str]| {
        bin()
            .args(["predict", "--format", "submission", "--account-name", "me@example.com", "--method-name", "m"])
            .args(more)
            .arg("--checkpoint")
            .arg(&t.run)
            .arg("--data")
            .arg(&t.data)
            .arg(&extra)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let refused = t.root.join("refused");
    let err = failed(submit(&refused, &[]));
    assert!(err.contains("lonely_scene") && err.contains("Not enough scenario predictions"), "{err}");
    assert!(!refused.join("submission.tar.gz").exists(), "nothing is written");
    let allowed = t.root.join("allowed");
    ok(submit(&allowed, &["--allow-missing"]));
    let shards = read_submission(&allowed.join("submission.tar.gz")).unwrap();
    assert_eq!(shards.iter().map(|(_, s)| s.scenario_predictions.len()).sum::<usize>(), 6);
    // The metadata the server requires.
    let err = failed(
        bin()
            .args(["predict", "--format", "submission", "--method-name", "m", "--checkpoint"])
            .arg(&t.run)
            .arg("--data")
            .arg(&t.data)
            .arg("--out")
            .arg(t.root.join("x"))
            .output()
            .unwrap(),
    );
    assert!(err.contains("--account-name"), "{err}");
    let err = failed(
        bin()
            .args(["predict", "--format", "submission", "--account-name", "not-an-email", "--method-name", "m"])
            .arg("--checkpoint")
            .arg(&t.run)
            .arg("--data")
            .arg(&t.data)
            .arg("--out")
            .arg(t.root.join("y"))
            .output()
            .unwrap(),
    );
    assert!(err.contains("email"), "{err}");

    // `metrics --predictions`: a prediction of a scenario the files do not hold is named,
    // and so is a broken line.
    let predictions = t.root.join("p.jsonl");
    ok(bin()
        .args(["predict", "--checkpoint"])
        .arg(&t.run)
        .arg("--data")
        .arg(&t.data)
        .arg(&extra)
        .arg("--out")
        .arg(&predictions)
        .output()
        .unwrap());
    let note = metrics(&[
        "--predictions".as_ref(),
        predictions.as_os_str(),
        "--scenarios".as_ref(),
        t.data.as_os_str(),
        extra.as_os_str(),
    ]);
    assert!(note["mean"]["min_ade"].as_f64().is_some());
    let err = failed(
        bin().arg("metrics").arg("--predictions").arg(&predictions).arg("--scenarios").arg(&extra).output().unwrap(),
    );
    assert!(err.contains("not in the scenario files") && err.contains("line 1"), "{err}");
    let text = std::fs::read_to_string(&predictions).unwrap();
    let broken = t.root.join("broken.jsonl");
    std::fs::write(&broken, text.replacen("\"modes\"", "\"mode\"", 2)).unwrap();
    let err = failed(
        bin().arg("metrics").arg("--predictions").arg(&broken).arg("--scenarios").arg(&t.data).output().unwrap(),
    );
    assert!(err.contains("line 1") && err.contains("mode"), "{err}");
}

#[test]
fn womd_shard_names_and_patterns_are_found() {
    let t = trained(4);
    let shards = t.root.join("shards");
    std::fs::create_dir_all(&shards).unwrap();
    let scenarios = read_scenarios(t.data.join("sim-00000-of-00001.tfrecord")).unwrap();
    write_scenarios(shards.join("validation_interactive.tfrecord-00000-of-00002"), &scenarios[..2]).unwrap();
    write_scenarios(shards.join("validation_interactive.tfrecord-00001-of-00002"), &scenarios[2..]).unwrap();
    std::fs::write(shards.join("notes.txt"), "not a record file").unwrap();
    for data in [shards.clone(), shards.join("validation_interactive.tfrecord-*")] {
        let out = t.root.join("p.jsonl");
        ok(bin()
            .args(["predict", "--checkpoint"])
            .arg(&t.run)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap());
        assert_eq!(records(&out).len(), 4, "{}", data.display());
    }
    let err = failed(
        bin()
            .args(["predict", "--checkpoint"])
            .arg(&t.run)
            .arg("--data")
            .arg(shards.join("training.tfrecord-*"))
            .arg("--out")
            .arg(t.root.join("q.jsonl"))
            .output()
            .unwrap(),
    );
    assert!(err.contains("no file matches"), "{err}");
}

#[test]
fn real_scenes_make_a_submission() {
    let Some(real) =
        nashformer_scene::testdata::shared_file("real_scenes_make_a_submission", "womd/real_extra.tfrecord")
    else {
        return;
    };
    let t = trained(4);
    let sub = t.root.join("real");
    let submit = |more: &[&str]| {
        bin()
            .args(["predict", "--format", "submission", "--account-name", "me@example.com", "--method-name", "m"])
            .args(more)
            .arg("--checkpoint")
            .arg(&t.run)
            .arg("--data")
            .arg(&real)
            .arg("--out")
            .arg(&sub)
            .output()
            .unwrap()
    };
    // Two of its 43 scenes have one track to predict: no pair, so no interactive prediction.
    let err = failed(submit(&[]));
    assert!(err.contains("2 of 43") && err.contains("8d3d061e518531d0_w50"), "{err}");
    ok(submit(&["--allow-missing"]));
    let shards = read_submission(&sub.join("submission.tar.gz")).unwrap();
    let predicted: Vec<_> = shards.iter().flat_map(|(_, s)| &s.scenario_predictions).collect();
    assert_eq!(predicted.len(), 41);
    for p in predicted {
        let joint = &p.joint_prediction.as_ref().unwrap().joint_trajectories;
        assert_eq!(joint.len(), 6);
        assert!(joint.iter().all(|j| j.trajectories.len() == 2
            && j.trajectories.iter().all(|o| o.trajectory.as_ref().unwrap().center_x.len() == 16)));
    }
    // WOMD's tf.Example format, read natively: its pair of interest (ids 7 and 333).
    let Some(example) = nashformer_scene::testdata::shared_file(
        "real_scenes_make_a_submission",
        "womd/motion_data_one_example.tfrecord",
    ) else {
        return;
    };
    let out = t.root.join("example");
    ok(bin()
        .args(["predict", "--format", "submission", "--account-name", "me@example.com", "--method-name", "m"])
        .arg("--checkpoint")
        .arg(&t.run)
        .arg("--data")
        .arg(&example)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap());
    let shards = read_submission(&out.join("submission.tar.gz")).unwrap();
    let p = &shards[0].1.scenario_predictions;
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].scenario_id.as_deref(), Some("a3bb37c25ce56418"));
    let mut ids: Vec<i32> = p[0].joint_prediction.as_ref().unwrap().joint_trajectories[0]
        .trajectories
        .iter()
        .map(|o| o.object_id.unwrap())
        .collect();
    ids.sort();
    assert_eq!(ids, [7, 333]);
}

#[test]
fn train_and_eval_step_over_corrupt_records_when_asked() {
    let t = trained(4);
    // A copy of the shard with record 1's payload damaged (its CRC no longer matches).
    let mut bytes = std::fs::read(t.data.join("sim-00000-of-00001.tfrecord")).unwrap();
    let second = 16 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    bytes[second + 12 + 10] ^= 0x20;
    let bad = t.root.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("bad.tfrecord"), &bytes).unwrap();
    let eval = |more: &[&str]| {
        let out = t.root.join("eval_bad.json");
        bin()
            .arg("eval")
            .args(more)
            .arg("--checkpoint")
            .arg(&t.run)
            .arg("--data")
            .arg(&bad)
            .arg("--out")
            .arg(out)
            .output()
    };
    let err = failed(eval(&[]).unwrap());
    assert!(err.contains(&format!("record 1 at byte offset {second}")), "{err}");
    let out = ok(eval(&["--skip-corrupt"]).unwrap());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("on 3 scenes") && stderr.contains("1 corrupt records skipped"), "{stderr}");
    let run = t.root.join("run_bad");
    let out = ok(bin()
        .args(["train", "--preset", "tiny", "--steps", "2", "--skip-corrupt", "--data"])
        .arg(&bad)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("training on 3 scenes") && stderr.contains("1 corrupt records skipped"), "{stderr}");
}
