//! A predictions file scored against the ground truth of its scenario files (what
//! `nashformer metrics --predictions FILE --scenarios PATH...` runs).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use nashformer_metrics::womd::{
    JointPrediction, MetricsAccumulator, MetricsReport, MotionMetricsConfig, ScenarioPredictions,
};
use nashformer_scene::{ReadOptions, ScenarioReader};

use super::record::read_predictions;
use crate::data::tfrecord_files;
use crate::evaluation::predictions::ground_truth;

/// What was scored.
#[derive(Debug, Clone)]
pub struct ScoredPredictions {
    /// The WOMD joint metrics.
    pub report: MetricsReport,
    /// Scenarios scored.
    pub n_scored: usize,
    /// Scenarios of the scenario files without a prediction (not scored).
    pub n_unpredicted: usize,
}

/// Scores the predictions of `predictions` (every line's chosen modes at the 16 challenge
/// steps, with their confidences) against the scenarios of `scenarios` under `config`.
/// Memory holds the predictions at 16 steps and one scenario at a time. A prediction
/// whose scenario is not in the files is an error naming it; scenarios without a
/// prediction are counted.
pub fn score_predictions(
    predictions: &Path,
    scenarios: &[PathBuf],
    config: MotionMetricsConfig,
) -> anyhow::Result<ScoredPredictions> {
    let mut predicted: HashMap<String, (usize, JointPrediction)> = HashMap::new();
    for (line, record) in read_predictions(predictions)?.enumerate() {
        let record = record?;
        if predicted.insert(record.scenario_id.clone(), (line + 1, record.joint_prediction())).is_some() {
            bail!("{}: scenario {} is predicted twice", predictions.display(), record.scenario_id);
        }
    }
    if predicted.is_empty() {
        bail!("{}: holds no prediction, so there is nothing to score", predictions.display());
    }
    let mut acc = MetricsAccumulator::new(config)?;
    let (mut n_scored, mut n_unpredicted) = (0, 0);
    for file in tfrecord_files(scenarios)? {
        for scenario in ScenarioReader::open(&file, ReadOptions::default())? {
            let scenario = scenario?;
            let Some((line, prediction)) = predicted.remove(&scenario.id) else {
                n_unpredicted += 1;
                continue;
            };
            let input = ScenarioPredictions {
                scenario_id: scenario.id.clone(),
                objects: ground_truth(&scenario),
                predictions: vec![prediction],
            };
            acc.add(&input).with_context(|| {
                format!("{}: line {line} against scenario {} of {}", predictions.display(), scenario.id, file.display())
            })?;
            n_scored += 1;
        }
    }
    if !predicted.is_empty() {
        let mut left: Vec<(usize, String)> = predicted.into_iter().map(|(id, (line, _))| (line, id)).collect();
        left.sort();
        let shown: Vec<String> = left.iter().take(5).map(|(line, id)| format!("{id} (line {line})")).collect();
        bail!(
            "{}: {} prediction(s) name scenarios that are not in the scenario files, e.g. {}",
            predictions.display(),
            left.len(),
            shown.join(", ")
        );
    }
    Ok(ScoredPredictions { report: acc.report(), n_scored, n_unpredicted })
}
