//! The study's baselines stage and its report section: `cv`, `cv-braking` and
//! `lane-templates` (templates fitted on the training split's logged futures, no labels)
//! scored on the test scenes the models are scored on, and their rows beside both models'
//! under NMS (2.5 m); below them the benchmark's ceiling (`evaluation::ceiling`: its most
//! probable outcomes, exactly), which no predictor is expected to reach.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use nashformer_baselines::{fit_templates, LaneTemplateParams};
use serde::Serialize;

use super::report::{fmt, value, Row};
use super::{StudyResults, MODELS};
use nashformer_sim::SimConfig;
use nashformer_train::data::Dataset;
use nashformer_train::evaluation::baselines::{load_scenarios, score_all, table, BaselineScore};
use nashformer_train::evaluation::ceiling::{score_ceiling, CeilingScore};

/// The sampling method the models' rows beside the baselines use.
pub const COMPARED_SAMPLER: &str = "NMS 2.5";

/// Where the fitted templates are written, relative to the study directory.
pub const TEMPLATES_FILE: &str = "baselines/lane_templates.json";

/// The baselines' scores on the test split.
#[derive(Debug, Clone, Serialize)]
pub struct StudyBaselines {
    /// Per baseline, in `BaselineKind::ALL` order (cv, cv-braking, lane-templates).
    pub scores: Vec<BaselineScore>,
    /// Training scenes the lane templates were fitted on.
    pub n_fit_scenes: usize,
    /// Training scenes the fit skipped (no target pair, or no logged future of both).
    pub n_fit_skipped: usize,
    /// The benchmark's ceiling on the same test scenes, 6 modes a scene.
    pub ceiling: CeilingScore,
}

/// How a model's minADE compares with the best baseline's.
#[derive(Debug, Clone, Serialize)]
pub struct Margin {
    /// The model (`MODELS`).
    pub model: String,
    /// Its sampling method.
    pub sampler: String,
    /// Its minADE (m).
    pub min_ade: Option<f64>,
    /// The baseline with the lowest minADE.
    pub best_baseline: Option<String>,
    /// That baseline's minADE (m).
    pub best_min_ade: Option<f64>,
    /// `min_ade / best_min_ade`: below 1, the model is the more accurate.
    pub ratio: Option<f64>,
}

/// Fits the lane templates on the scenarios of `train_dir` (writing them to
/// `templates_path`) and scores every baseline on the scenes of `test`, and the ceiling on
/// the same scenes (`test_split`: the seed and scene count it was generated with).
pub fn run(
    train_dir: &Path,
    test: &Dataset,
    test_split: (u64, u64),
    templates_path: &Path,
) -> anyhow::Result<StudyBaselines> {
    let train = load_scenarios(&[train_dir.to_path_buf()])?;
    let templates = fit_templates(&train, &LaneTemplateParams::default())
        .with_context(|| format!("fitting the lane templates on {}", train_dir.display()))?;
    drop(train);
    if let Some(parent) = templates_path.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    templates.save(templates_path)?;
    let scores = score_all(&test.scenarios, &templates)?;
    if let Some(s) = scores.iter().find(|s| s.n_scenes != test.len()) {
        bail!(
            "baseline {} scored {} test scenes, the models {}: they must be the same scenes",
            s.kind,
            s.n_scenes,
            test.len()
        );
    }
    eprint!("{}", table(&scores));
    let ceiling = score_ceiling(&SimConfig::default(), test_split.0, test_split.1, 6)?;
    if ceiling.n_scenes != test.len() {
        bail!(
            "the ceiling scored {} test scenes, the models {}: they must be the same scenes",
            ceiling.n_scenes,
            test.len()
        );
    }
    eprintln!(
        "the benchmark's ceiling (its 6 most probable outcomes): minADE {} miss rate {}",
        fmt(ceiling.min_ade.map(f64::from)),
        fmt(ceiling.miss_rate.map(f64::from))
    );
    Ok(StudyBaselines {
        scores,
        n_fit_scenes: templates.n_fit_scenes,
        n_fit_skipped: templates.n_skipped_scenes,
        ceiling,
    })
}

/// Model `m`'s minADE, minFDE, miss rate and mAP under [`COMPARED_SAMPLER`]: its table
/// row's values (with several seeds, their means).
fn compared(rows: &[Row], m: usize) -> [Option<f64>; 4] {
    ["minADE", "minFDE", "miss rate", "mAP"].map(|column| value(rows, m == 1, COMPARED_SAMPLER, column))
}

/// Each model's minADE under [`COMPARED_SAMPLER`] (the mean over seeds) against the best
/// baseline's.
pub fn margins(results: &StudyResults, rows: &[Row]) -> Vec<Margin> {
    let best = results
        .baselines
        .scores
        .iter()
        .filter_map(|s| s.min_ade.map(|v| (f64::from(v), s.kind.name())))
        .min_by(|a, b| a.0.total_cmp(&b.0));
    MODELS
        .iter()
        .enumerate()
        .map(|(m, model)| {
            let min_ade = compared(rows, m)[0];
            Margin {
                model: model.to_string(),
                sampler: COMPARED_SAMPLER.into(),
                min_ade,
                best_baseline: best.map(|b| b.1.to_string()),
                best_min_ade: best.map(|b| b.0),
                ratio: min_ade.zip(best).map(|(m, b)| m / b.0),
            }
        })
        .collect()
}

/// The report's "Baselines" section.
pub fn section(results: &StudyResults, rows: &[Row]) -> String {
    let b = &results.baselines;
    let test = &results.test;
    let mut md = String::from("## Baselines\n\n");
    let _ = writeln!(
        md,
        "The non-learned predictors of `nashformer-baselines` on the same {} test scenes as the models ({} without a \
         target pair skipped by all); `lane-templates` fitted on {} scenes of the training split ({} skipped), from \
         their logged futures, no labels (`{TEMPLATES_FILE}`). The models' rows use NMS (2.5 m).\n",
        test.len(),
        test.skipped,
        b.n_fit_scenes,
        b.n_fit_skipped
    );
    md += "| predictor | minADE | minFDE | miss rate | mAP |\n|---|---:|---:|---:|---:|\n";
    let f = |v: Option<f32>| fmt(v.map(f64::from));
    for s in &b.scores {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            s.kind.name(),
            f(s.min_ade),
            f(s.min_fde),
            f(s.miss_rate),
            f(s.map)
        );
    }
    let seeds = match results.plan.seeds {
        1 => String::new(),
        n => format!(", mean of {n} seeds"),
    };
    for (m, model) in MODELS.iter().enumerate() {
        let [ade, fde, miss, map] = compared(rows, m).map(fmt);
        let name = if *model == "game" { "game-aware" } else { model };
        let _ = writeln!(md, "| {name} ({COMPARED_SAMPLER}{seeds}) | {ade} | {fde} | {miss} | {map} |");
    }
    let c = &b.ceiling;
    let _ = writeln!(
        md,
        "| the benchmark's ceiling: its {} most probable outcomes, exactly | {} | {} | {} | {} |",
        c.n_modes,
        f(c.min_ade),
        f(c.min_fde),
        f(c.miss_rate),
        f(c.map)
    );
    let margins = margins(results, rows);
    let ratio = |m: &Margin| m.ratio.map_or("-".to_string(), |r| format!("{r:.2}"));
    if let [base, game] = margins.as_slice() {
        let _ = writeln!(
            md,
            "\nbase predictor (NMS 2.5 m) minADE = {} x the best baseline's ({}); game-aware: {} x.\n",
            ratio(base),
            base.best_baseline.as_deref().unwrap_or("-"),
            ratio(game)
        );
    }
    let _ = writeln!(
        md,
        "The ceiling is not a predictor: it reads the generator's hidden state (each driver's desired speed, the \
         game's outcomes), which a predictor must infer from 1.1 s of history, so it bounds the models from above \
         (its weighted outcome recall {}; docs/results.md).\n",
        fmt(c.weighted_recall)
    );
    md
}
