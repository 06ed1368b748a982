//! `nashformer demo --quick` end to end on a small split, as a user runs it: every row
//! and column of the report with finite numbers, the baselines beside the models, the
//! pictures, reuse on a rerun, and a clear error when the directory holds a different study.

use std::path::Path;
use std::process::{Command, Output};

fn demo(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nashformer"))
        .args(["demo", "--quick", "--train-scenes", "40", "--val-scenes", "6", "--test-scenes", "10"])
        .args(["--steps", "6", "--utility-steps", "4", "--out"])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap()
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path).map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 1000).unwrap_or(false)
}

#[test]
fn quick_demo_writes_every_row_column_and_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let out = demo(&dir, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report_md = dir.join("report.md");
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), report_md.display().to_string());
    assert!(stderr.contains("[9/9]"), "progress through every stage: {stderr}");
    // The predictors share their first 5 steps (`runs/trunk`); the last one, the plan's
    // share of 6 steps, each takes from there, the game-aware one with the coverage loss.
    let run_file = |run: &str, file: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("runs").join(run).join(file)).unwrap()).unwrap()
    };
    let step = |run: &str| run_file(run, "checkpoint/state.json")["step"].as_u64();
    assert_eq!([step("trunk"), step("base"), step("game")], [Some(5), Some(6), Some(6)]);
    let gamma = |run: &str| run_file(run, "config.json")["game"]["gamma"].as_f64();
    assert_eq!([gamma("trunk"), gamma("base"), gamma("game")], [Some(0.0), Some(0.0), Some(10.0)]);

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let columns: Vec<&str> = report["columns"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    for c in [
        "KL",
        "minADE",
        "minFDE",
        "miss rate",
        "mAP",
        "N_modes",
        "H_Util",
        "H_Yield",
        "H_Follow",
        "H_TTC",
        "recall",
        "weighted recall",
    ] {
        assert!(columns.contains(&c), "column {c} in {columns:?}");
    }
    let rows = report["rows"].as_array().unwrap();
    let methods = ["FPS top 24", "FPS top 12", "NMS 2.5", "NMS 10", "NES 10"];
    assert_eq!(rows.len(), 10);
    for gt_loss in [false, true] {
        for m in methods {
            let row = rows
                .iter()
                .find(|r| r["gt_loss"] == gt_loss && r["method"] == m)
                .unwrap_or_else(|| panic!("row {gt_loss} {m}"));
            let values = row["values"].as_array().unwrap();
            assert_eq!(values.len(), columns.len());
            for (c, v) in columns.iter().zip(values) {
                let v = v.as_f64().unwrap_or_else(|| panic!("{gt_loss} {m}: {c} is {v}"));
                assert!(v.is_finite(), "{gt_loss} {m}: {c} = {v}");
            }
        }
    }
    assert!(!report["claims"].as_array().unwrap().is_empty());

    // The baselines, scored on the same test scenes as the models.
    let baselines = report["baselines"].as_array().unwrap();
    let kinds: Vec<&str> = baselines.iter().map(|b| b["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["cv", "cv-braking", "lane-templates"]);
    let n_test = report["evaluations"]["base"]["n_scenes"].as_u64().unwrap();
    for b in baselines {
        assert_eq!(b["n_scenes"].as_u64(), Some(n_test), "{b}");
        assert!(b["min_ade"].as_f64().is_some_and(f64::is_finite), "{}: {}", b["kind"], b["min_ade"]);
    }
    assert!(report["baseline_fit"]["n_fit_scenes"].as_u64().unwrap() > 0);
    assert!(report["baseline_margins"][0]["ratio"].as_f64().is_some_and(f64::is_finite));
    // The benchmark's ceiling on the same scenes: its most probable outcomes, exactly.
    let ceiling = &report["ceiling"];
    assert_eq!(ceiling["n_scenes"].as_u64(), Some(n_test), "{ceiling}");
    assert!(ceiling["miss_rate"].as_f64().is_some_and(|m| m <= 0.1), "{ceiling}");
    assert!(ceiling["weighted_recall"].as_f64().is_some_and(|r| r >= 0.9), "{ceiling}");

    let md = std::fs::read_to_string(&report_md).unwrap();
    assert!(md.contains("## Baselines"), "{md}");
    for row in ["| cv |", "| cv-braking |", "| lane-templates |", "| base (NMS 2.5) |", "| game-aware (NMS 2.5) |"] {
        assert!(md.contains(row), "report.md's baselines table has {row}");
    }
    assert!(md.contains("base predictor (NMS 2.5 m) minADE = "), "{md}");
    assert!(md.contains("| the benchmark's ceiling: its 6 most probable outcomes, exactly |"), "{md}");
    assert!(md.contains("| baselines |"), "the Stages table times the baselines");
    // The equilibria against the true outcomes, each model's K samples beside them (32 each).
    for model in ["base", "game"] {
        assert!(md.contains(&format!("| {model}: its K samples, each its own | 32.00 |")), "{md}");
    }
    for c in &columns {
        assert!(md.contains(&format!(" {c} |")), "report.md has column {c}");
    }
    let pictures = report["pictures"].as_array().unwrap();
    assert!(pictures.len() >= 3, "scenes, coverage curves, training curves: {pictures:?}");
    for p in pictures {
        let rel = p["path"].as_str().unwrap();
        assert!(is_png(&dir.join(rel)), "{rel} is a PNG");
        assert!(md.contains(rel), "report.md shows {rel}");
    }
    for name in ["coverage_vs_samples.png", "training_curves.png"] {
        assert!(is_png(&dir.join("pictures").join(name)), "{name}");
    }

    // A rerun reuses the data, the utility model and both trained predictors.
    let again = demo(&dir, &[]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert_eq!(stderr.matches("reused from an earlier run").count(), 5, "{stderr}");

    // Another plan in the same directory is refused, naming the directory.
    let other = demo(&dir, &["--seed", "9"]);
    assert!(!other.status.success());
    let stderr = String::from_utf8_lossy(&other.stderr);
    assert!(stderr.contains("different plan") && stderr.contains("study"), "{stderr}");
}

#[test]
fn seeds_give_every_cell_a_spread_and_every_claim_a_verdict() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let out = demo(&dir, &["--seeds", "2"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("[12/12]"), "three more training stages: {stderr}");
    for run in ["base", "game", "trunk-seed2", "base-seed2", "game-seed2"] {
        assert!(dir.join("runs").join(run).join("config.json").is_file(), "runs/{run}");
    }
    let seed_of = |run: &str| -> u64 {
        let text = std::fs::read_to_string(dir.join("runs").join(run).join("config.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()["seed"].as_u64().unwrap()
    };
    assert_eq!((seed_of("base"), seed_of("base-seed2"), seed_of("game-seed2")), (0, 1, 1));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let columns = report["columns"].as_array().unwrap();
    let ade = columns.iter().position(|c| c == "minADE").unwrap();
    for row in report["rows"].as_array().unwrap() {
        let sd = row["spread"][ade].as_f64().unwrap_or_else(|| panic!("a minADE spread in {row}"));
        assert!(sd.is_finite() && sd >= 0.0, "{row}");
    }
    for claim in report["claims"].as_array().unwrap() {
        let verdict = claim["verdict"].as_str().unwrap();
        assert!(["supported", "contradicted", "tie", "not_measured"].contains(&verdict), "{claim}");
        assert_eq!(claim["supported"].as_bool(), Some(verdict == "supported"), "{claim}");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains(" ± "), "cells show mean ± standard deviation");
    assert!(md.contains("over the 2 seeds"), "the claims say the spread is part of the margin");
    // The equilibria's table too: per scene, precision, recall and weighted recall.
    let equilibria = md.split("### The equilibria against the true outcomes").nth(1).expect("the equilibria's table");
    let base = equilibria.lines().find(|l| l.starts_with("| base |")).expect("the base predictor's row");
    assert!(base.matches(" ± ").count() >= 5, "{base}");
}
