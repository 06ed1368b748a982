//! `nashformer train` as a user runs it: a tiny model overfits a few scenes, a stopped and
//! resumed run ends with the same weights as an uninterrupted one, bad configs are named.

use std::path::{Path, PathBuf};
use std::process::Command;

use nashformer_model::ModelConfig;
use serde_json::json;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
}

fn generate(dir: &Path, scenes: u32, seed: u32) {
    let out = bin()
        .args(["generate", "--scenes", &scenes.to_string(), "--seed", &seed.to_string(), "--out"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

fn config(dir: &Path, steps: usize, batch_size: usize, lr: f64) -> std::path::PathBuf {
    let mut model = serde_json::to_value(ModelConfig::preset("tiny").unwrap()).unwrap();
    model["tokenizer"]["max_map_segments"] = json!(32);
    let cfg = json!({
        "model": model,
        "optim": { "learning_rate": lr, "warmup_steps": 10, "steps": steps, "batch_size": batch_size, "log_every": 5,
                   "validate_every": 0, "checkpoint_every": 1000, "average_fraction": 0.2 },
        "seed": 3,
    });
    let path = dir.join("train.json");
    std::fs::write(&path, cfg.to_string()).unwrap();
    path
}

fn losses(run: &Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter_map(|v| v["loss"].as_f64())
        .collect()
}

fn train(args: &[&str], cfg: &Path, data: &Path, out: &Path) -> std::process::Output {
    bin()
        .arg("train")
        .arg("--config")
        .arg(cfg)
        .arg("--data")
        .arg(data)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_tiny_model_overfits_a_few_scenes() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(&data, 4, 1);
    let cfg = config(dir.path(), 120, 4, 3e-3);
    let run = dir.path().join("run");
    let out = train(&[], &cfg, &data, &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let l = losses(&run);
    let (first, last) = (l[0], *l.last().unwrap());
    // The loss starts in the hundreds (a random model's Gaussians sit far from the truth)
    // and must fall by at least 20x on four memorised scenes.
    assert!(last < first / 20.0, "loss {first} -> {last}");
}

/// A run of 24 steps on 12 generated scenes, and the same run stopped at step 10.
struct Runs {
    data: PathBuf,
    cfg: PathBuf,
    whole: PathBuf,
    stopped: PathBuf,
}

fn whole_and_stopped(dir: &Path) -> Runs {
    let data = dir.join("data");
    generate(&data, 12, 2);
    let cfg = config(dir, 24, 4, 1e-3);
    let whole = dir.join("whole");
    assert!(train(&[], &cfg, &data, &whole).status.success());
    let stopped = dir.join("stopped");
    let first = train(&["--max-steps", "10"], &cfg, &data, &stopped);
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    Runs { data, cfg, whole, stopped }
}

#[test]
fn a_resumed_run_ends_with_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let Runs { data, cfg, whole, stopped: parts } = whole_and_stopped(dir.path());
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(parts.join("checkpoint/state.json")).unwrap()).unwrap();
    assert_eq!(state["step"], 10);
    // A fresh start into the used folder is refused and leaves the run as it was.
    let again = train(&[], &cfg, &data, &parts);
    let msg = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && msg.contains("checkpoint at step 10") && msg.contains("--resume"), "{msg}");
    assert!(std::fs::read_to_string(parts.join("checkpoint/state.json")).unwrap().contains("10"));
    let second = bin().arg("train").arg("--data").arg(&data).arg("--out").arg(&parts).arg("--resume").output().unwrap();
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    let a = std::fs::read(whole.join("checkpoint/weights.safetensors")).unwrap();
    let b = std::fs::read(parts.join("checkpoint/weights.safetensors")).unwrap();
    assert!(a == b, "weights differ after resuming");
    let average = |run: &Path| std::fs::read(run.join("checkpoint/average.safetensors")).unwrap();
    assert!(average(&whole) == average(&parts), "the weight average differs after resuming");
    // A run stopped before its first checkpoint (only its config.json written) resumes
    // from step 0 with that config, and says so.
    let early = dir.path().join("early");
    std::fs::create_dir_all(&early).unwrap();
    std::fs::copy(whole.join("config.json"), early.join("config.json")).unwrap();
    let out = bin().arg("train").arg("--data").arg(&data).arg("--out").arg(&early).arg("--resume").output().unwrap();
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && msg.contains("no checkpoint yet"), "{msg}");
    let c = std::fs::read(early.join("checkpoint/weights.safetensors")).unwrap();
    assert!(a == c, "a run started again from its config.json ends where the uninterrupted one did");
    // --overwrite starts the finished run again from step 0.
    let again = train(&["--overwrite", "--max-steps", "3"], &cfg, &data, &early);
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    assert!(std::fs::read_to_string(early.join("checkpoint/state.json")).unwrap().contains('3'));
}

#[test]
fn a_streamed_run_resumes_in_the_same_order() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    // 24 scenes in 5 shards of at most 5, streamed through a buffer of 6 scenes.
    let out =
        bin().args(["generate", "--scenes", "24", "--seed", "4", "--shard-size", "5", "--out"]).arg(&data).output();
    assert!(out.unwrap().status.success());
    let cfg = config(dir.path(), 14, 4, 1e-3);
    let whole = dir.path().join("whole");
    let out = train(&["--shuffle-buffer", "6"], &cfg, &data, &whole);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && msg.contains("streaming 24 scenes of 5 file(s)"), "{msg}");
    assert!(msg.contains("through a shuffle buffer of 6 scenes"), "{msg}");
    assert!(msg.contains("the steps waited") && msg.contains("for the stream"), "{msg}");
    // Stopped inside the second pass over the files (step 7 of 4 scenes: 28 draws).
    let parts = dir.path().join("parts");
    assert!(train(&["--shuffle-buffer", "6", "--max-steps", "7"], &cfg, &data, &parts).status.success());
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(parts.join("checkpoint/state.json")).unwrap()).unwrap();
    assert_eq!(state["data"]["buffer"].as_array().map(Vec::len), Some(5), "{state}");
    assert_eq!(state["data"]["pass"], 1, "{state}");
    let second = bin().arg("train").arg("--data").arg(&data).arg("--out").arg(&parts).arg("--resume").output().unwrap();
    assert!(second.status.success(), "{}", String::from_utf8_lossy(&second.stderr));
    // The same losses at the steps both logged (the stopped run also logged step 7).
    let (l, mut p) = (losses(&whole), losses(&parts));
    p.remove(1);
    assert_eq!(l, p);
    let a = std::fs::read(whole.join("checkpoint/weights.safetensors")).unwrap();
    let b = std::fs::read(parts.join("checkpoint/weights.safetensors")).unwrap();
    assert!(a == b, "weights differ after resuming a streamed run");
}

#[test]
fn bad_configs_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(&data, 2, 3);
    let cfg = config(dir.path(), 5, 2, 1e-3);
    let mut value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cfg).unwrap()).unwrap();
    value["optim"]["learning_rat"] = json!(0.1);
    std::fs::write(&cfg, value.to_string()).unwrap();
    let out = train(&[], &cfg, &data, &dir.path().join("run"));
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("unknown field `learning_rat`"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    value["optim"].as_object_mut().unwrap().remove("learning_rat");
    value["optim"]["batch_size"] = json!(0);
    std::fs::write(&cfg, value.to_string()).unwrap();
    let out = train(&[], &cfg, &data, &dir.path().join("run"));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("optim.batch_size = 0"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = bin()
        .args(["train", "--resume", "--data"])
        .arg(&data)
        .arg("--out")
        .arg(dir.path().join("nothing"))
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no checkpoint"));
    let cfg = config(dir.path(), 5, 2, 1e-3);
    let with_device = |device: &str| {
        let out = train(&["--device", device], &cfg, &data, &dir.path().join("run"));
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    for bad in ["gpu", "cuda:x", "cuda1"] {
        let err = with_device(bad);
        assert!(err.contains(&format!("--device {bad}: use cpu, cuda or cuda:N")), "{err}");
    }
    // A build without the `cuda` feature says how to get one.
    #[cfg(not(feature = "cuda"))]
    {
        let err = with_device("cuda:0");
        assert!(err.contains("--device cuda:0: this build has no CUDA") && err.contains("--features cuda"), "{err}");
    }
}

/// The gamma comparison's sizes. At 200 steps the held-out KL's ratio (gamma 10 against
/// gamma 0) was 1.05, 1.03 and 0.64 for the training seeds 3, 4, 5 (release build with
/// gemm's AVX-512 kernels; 0.75 for seed 3 with the composed AdamW, 0.36 once before with
/// the AVX2 kernels): float32 rounding decided it. At 300 steps 0.69, 0.63, 0.41; at 400
/// **0.52, 0.60, 0.32** (seed 3: KL 3.85 against 2.01, about 28 equilibria per scene;
/// 0.38 with the composed AdamW), below the bound of 0.7 on every seed and build tried.
const COVERAGE_TRAIN_SCENES: u32 = 128;
const COVERAGE_STEPS: usize = 400;
/// The step of a run's newest checkpoint.
fn step_of(run: &Path) -> u64 {
    let text = std::fs::read_to_string(run.join("checkpoint/state.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&text).unwrap()["step"].as_u64().unwrap()
}

#[test]
fn a_branched_run_continues_the_run_it_branched_from() {
    let dir = tempfile::tempdir().unwrap();
    let Runs { data, whole, stopped: trunk, .. } = whole_and_stopped(dir.path());
    let branch = |out: &Path, extra: &[&str]| {
        bin()
            .arg("train")
            .arg("--branch-from")
            .arg(&trunk)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    // Branched with nothing changed, the run ends bitwise where the uninterrupted one did,
    // its log holds the trunk's lines and its own, and the trunk is left at step 10.
    let copy = dir.path().join("copy");
    let out = branch(&copy, &[]);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && msg.contains("at step 10"), "{msg}");
    let a = std::fs::read(whole.join("checkpoint/weights.safetensors")).unwrap();
    let b = std::fs::read(copy.join("checkpoint/weights.safetensors")).unwrap();
    assert!(a == b, "weights differ after branching");
    let average = |run: &Path| std::fs::read(run.join("checkpoint/average.safetensors")).unwrap();
    assert!(average(&whole) == average(&copy), "the weight average differs after branching");
    assert_eq!(losses(&copy), losses(&whole));
    assert_eq!(step_of(&trunk), 10);
    // More steps are allowed; a different seed (another data order) is not, nor a branch
    // into a directory that holds a run.
    let longer = dir.path().join("longer");
    let out = branch(&longer, &["--steps", "30"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(step_of(&longer), 30);
    let out = branch(&dir.path().join("seeded"), &["--seed", "9"]);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && msg.contains("seed differs"), "{msg}");
    let out = branch(&copy, &[]);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && msg.contains("already holds a run"), "{msg}");
}

const COVERAGE_BANDWIDTH: f32 = 1.0;
const COVERAGE_MAX_RATIO: f64 = 0.7;

/// The last validation of a run's `metrics.jsonl`.
fn last_validation(run: &Path) -> serde_json::Value {
    nashformer_train::predictor::last_validation(run).unwrap().expect("a validation line")
}

/// The final validation's coverage KL and equilibria per scene of a run.
fn final_validation(run: &Path) -> (f64, f64) {
    let v = last_validation(run);
    (v["coverage_kl"].as_f64().unwrap(), v["equilibria"].as_f64().unwrap())
}

#[test]
fn the_coverage_loss_lowers_the_held_out_kl() {
    let dir = tempfile::tempdir().unwrap();
    let (train_dir, val_dir) = (dir.path().join("train"), dir.path().join("val"));
    generate(&train_dir, COVERAGE_TRAIN_SCENES, 31);
    generate(&val_dir, 24, 32);
    let utility = dir.path().join("utility");
    let out = bin()
        .args(["train-utility", "--steps", "60", "--batch-size", "1024", "--data"])
        .arg(&train_dir)
        .arg("--out")
        .arg(&utility)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut kl = Vec::new();
    for gamma in [0.0, 10.0] {
        let path = config(dir.path(), COVERAGE_STEPS, 8, 2e-3);
        let mut cfg: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        // A small bandwidth gives several equilibria per scene early in training.
        cfg["game"] = json!({ "utility": utility.join("utility"), "gamma": gamma, "bandwidth": COVERAGE_BANDWIDTH });
        std::fs::write(&path, cfg.to_string()).unwrap();
        let run = dir.path().join(format!("gamma{gamma}"));
        let out = train(&["--val", val_dir.to_str().unwrap()], &path, &train_dir, &run);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        kl.push(final_validation(&run));
    }
    let ((kl_base, modes_base), (kl_game, modes_game)) = (kl[0], kl[1]);
    eprintln!(
        "held-out KL: gamma 0 {kl_base:.3} ({modes_base:.2} equilibria), gamma 10 {kl_game:.3} ({modes_game:.2})"
    );
    // The comparison means something only when the held-out scenes have several equilibria.
    assert!(modes_base > 1.5 && modes_game > 1.5, "equilibria per scene {modes_base} / {modes_game}");
    assert!(
        kl_game < COVERAGE_MAX_RATIO * kl_base,
        "held-out KL(q || q*): gamma 10 {kl_game} against gamma 0 {kl_base}"
    );
}

/// The `--device cuda` path, compiled only into a `--features cuda` build: on a machine
/// without a usable GPU it must stop with the driver's reason (and the test says it
/// skipped the rest); with one, the GPU must follow the CPU. Ten steps of the same run
/// on both must log losses within 1 % of each other (cuBLAS and gemm sum in different
/// orders, and AdamW carries the difference on), and evaluating the CPU's checkpoint on
/// the GPU must give its minADE and minFDE within 1e-3 relative (one forward pass).
#[cfg(feature = "cuda")]
#[test]
fn the_gpu_follows_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(&data, 8, 5);
    let cfg = config(dir.path(), 10, 4, 1e-3);
    let gpu = train(&["--device", "cuda"], &cfg, &data, &dir.path().join("gpu"));
    if !gpu.status.success() {
        let err = String::from_utf8_lossy(&gpu.stderr);
        assert!(err.contains("--device cuda: CUDA device 0 could not start"), "{err}");
        eprintln!("SKIPPED the GPU comparison: no usable GPU here ({})", err.trim());
        return;
    }
    let cpu_run = dir.path().join("cpu");
    assert!(train(&["--device", "cpu"], &cfg, &data, &cpu_run).status.success());
    let (on_gpu, on_cpu) = (losses(&dir.path().join("gpu")), losses(&cpu_run));
    assert_eq!(on_gpu.len(), on_cpu.len());
    for (g, c) in on_gpu.iter().zip(&on_cpu) {
        assert!((g - c).abs() <= 1e-2 * c.abs(), "losses: GPU {on_gpu:?}, CPU {on_cpu:?}");
    }
    let eval = |device: &str| -> serde_json::Value {
        let out = bin()
            .args(["eval", "--sampling", "fps:12", "--device", device, "--checkpoint"])
            .arg(&cpu_run)
            .arg("--data")
            .arg(&data)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cpu_run.join("eval.json")).unwrap()).unwrap();
        report["results"]["FPS top 12"]["womd"].clone()
    };
    let (c, g) = (eval("cpu"), eval("cuda"));
    for key in ["min_ade", "min_fde"] {
        let (c, g) = (c[key].as_f64().unwrap(), g[key].as_f64().unwrap());
        assert!((g - c).abs() <= 1e-3 * c.abs(), "{key}: GPU {g}, CPU {c}");
    }
}

/// The predictor's regression guard: a run that the default recipe (the `tiny` preset's
/// model, losses, learning rate and weight average; only the sizes and schedule set here,
/// 32 map segments instead of 48 to save time) must pass, and the floor of its mode
/// spread. With candle-nn's layer norm (no gradient into the encoder), the positive mode
/// chosen per layer by the nearest prediction and fixed anchors, the same run failed:
/// validation minADE 4.39 m at the old learning rate 1e-3 and 3.48 m at 3e-3, against
/// cv-braking's 3.19 m; the recipe of 2026-12-18 reached 2.62 m (release build), that of
/// 2026-12-24 2.74 m without the weight average and 2.52 m with it, 2.24 m with the
/// preset's second decoder layer before the final one (the same day).
const GUARD_TRAIN_SCENES: u32 = 600;
const GUARD_VAL_SCENES: u32 = 60;
const GUARD_STEPS: usize = 900;
/// Entropy (nats) of which mode is the most probable across the validation scenes; 0
/// when one mode always wins, ln 16 = 2.77 at most for the `tiny` preset's 16 queries.
const GUARD_ENTROPY_FLOOR: f64 = 1.0;

/// The mean minADE of a `metrics` report over its rows.
fn report_min_ade(report: &serde_json::Value) -> f64 {
    report["mean"]["min_ade"].as_f64().expect("a mean minADE")
}

#[test]
fn the_default_recipe_beats_the_braking_baseline_without_collapsing() {
    let dir = tempfile::tempdir().unwrap();
    let (train_dir, val_dir) = (dir.path().join("train"), dir.path().join("val"));
    generate(&train_dir, GUARD_TRAIN_SCENES, 61);
    generate(&val_dir, GUARD_VAL_SCENES, 62);
    let predictions = dir.path().join("braking.json");
    let out = bin()
        .args(["baseline", "--kind", "cv-braking", "--data"])
        .arg(&val_dir)
        .arg("--out")
        .arg(&predictions)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = bin().args(["metrics", "--input"]).arg(&predictions).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let baseline = report_min_ade(&serde_json::from_slice(&out.stdout).unwrap());

    let mut model = serde_json::to_value(ModelConfig::preset("tiny").unwrap()).unwrap();
    model["tokenizer"]["max_map_segments"] = json!(32);
    let cfg = json!({
        "model": model,
        "optim": { "learning_rate": 3e-3, "steps": GUARD_STEPS, "warmup_steps": 50,
                   "decay_steps": [GUARD_STEPS * 2 / 3, GUARD_STEPS * 5 / 6], "log_every": 10,
                   "average_fraction": nashformer_train::config::TINY_AVERAGE_FRACTION,
                   "validate_every": 0, "checkpoint_every": GUARD_STEPS },
        "seed": 7,
    });
    let path = dir.path().join("guard.json");
    std::fs::write(&path, cfg.to_string()).unwrap();
    let run = dir.path().join("run");
    let out = train(&["--val", val_dir.to_str().unwrap()], &path, &train_dir, &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let last = last_validation(&run);
    let model = last["min_ade"].as_f64().unwrap();
    let entropy = last["top_mode_entropy"].as_f64().unwrap();
    eprintln!("validation minADE {model:.3} m against cv-braking {baseline:.3} m; top-mode entropy {entropy:.3} nats");
    assert!(model < baseline, "the model's validation minADE {model} is not below cv-braking's {baseline}");
    assert!(entropy > GUARD_ENTROPY_FLOOR, "the modes collapsed: top-mode entropy {entropy} <= {GUARD_ENTROPY_FLOOR}");
}

/// The header of a safetensors file: each tensor's dtype and shape, and the metadata.
fn safetensors_header(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[8..8 + n]).unwrap()
}

#[test]
fn export_batch_writes_inputs_outputs_losses_and_every_gradient() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(&data, 6, 4);
    let cfg = config(dir.path(), 3, 2, 1e-3);
    let run = dir.path().join("run");
    let out = train(&[], &cfg, &data, &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let file = dir.path().join("batch.safetensors");
    let export = |scenes: &str| {
        bin()
            .args(["export-batch", "--scenes", scenes, "--checkpoint"])
            .arg(&run)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&file)
            .output()
            .unwrap()
    };
    let out = export("4");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let header = safetensors_header(&file);
    let meta = &header["__metadata__"];
    assert_eq!(meta["format"], "nashformer-export-batch/1");
    assert_eq!(meta["step"], "3");
    let saved: serde_json::Value = serde_json::from_str(meta["config"].as_str().unwrap()).unwrap();
    let (k, layers) =
        (saved["model"]["n_queries"].as_u64().unwrap(), saved["model"]["decoder_layers"].as_u64().unwrap());
    let scenes: Vec<String> = serde_json::from_str(meta["scenes"].as_str().unwrap()).unwrap();
    assert_eq!(scenes.len(), 4);
    let shape = |name: &str| -> Vec<u64> {
        header[name]["shape"]
            .as_array()
            .unwrap_or_else(|| panic!("no {name}"))
            .iter()
            .map(|d| d.as_u64().unwrap())
            .collect()
    };
    assert_eq!(shape("input.agents")[0], 8);
    assert_eq!(shape("target.future"), vec![4, 2, 80, 4]);
    for i in 0..=layers {
        assert_eq!(shape(&format!("output.layer.{i}.trajectories")), vec![4, 2, k, 80, 7]);
        assert_eq!(shape(&format!("output.layer.{i}.logits")), vec![4, k]);
    }
    assert_eq!(shape("loss.total"), vec![1]);
    assert_eq!(header["loss.positive"]["dtype"], "I64");
    // A gradient for every weight of the checkpoint, of its shape.
    let weights = safetensors_header(&run.join("checkpoint/weights.safetensors"));
    let names: Vec<&String> = weights.as_object().unwrap().keys().filter(|k| *k != "__metadata__").collect();
    assert!(names.len() > 50, "{}", names.len());
    for name in names {
        assert_eq!(header[format!("grad.{name}")]["shape"], weights[name]["shape"], "{name}");
    }
    // Too many scenes, or none, are refused with the count.
    let out = export("100");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("only 6 scenes"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!export("0").status.success());
}

/// `--print-config` writes the resolved config with the flags applied, every key out, and
/// what it prints is a config that `--config` reads back to the same text.
#[test]
fn print_config_is_a_template_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let print = |args: &[&str]| {
        let out = bin().args(["train", "--print-config"]).args(args).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let text = print(&["--preset", "small", "--steps", "7", "--batch-size", "4", "--seed", "9"]);
    let cfg: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(cfg["optim"]["steps"], 7);
    assert_eq!(cfg["optim"]["batch_size"], 4);
    assert_eq!(cfg["optim"]["micro_batch"], 2);
    assert_eq!(cfg["seed"], 9);
    assert_eq!(cfg["model"]["hidden"], 128);
    assert!(cfg["model"]["decoder"]["map_along_path"].is_u64(), "{text}");
    let path = dir.path().join("template.json");
    std::fs::write(&path, &text).unwrap();
    assert_eq!(print(&["--config", path.to_str().unwrap()]), text);
    // A bad value is named before anything is printed.
    let out = bin().args(["train", "--print-config", "--steps", "0"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("optim.steps = 0"));
}

#[test]
fn a_run_stopped_by_max_steps_says_how_to_continue() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    generate(&data, 4, 6);
    let cfg = config(dir.path(), 5, 2, 1e-3);
    let run = dir.path().join("run");
    let out = train(&["--max-steps", "2"], &cfg, &data, &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("stopped at step 2 of 5 (--max-steps); continue with --resume"), "{stderr}");
    let out = train(&["--resume"], &cfg, &data, &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("stopped at step"));
}
