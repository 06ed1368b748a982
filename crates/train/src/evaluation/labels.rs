//! The built-in benchmark's sidecar labels (`labels.jsonl`) and ground-truth outcome
//! recall of chosen joint samples.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nashformer_metrics::coverage::{outcome_recall, OutcomeRecall, DEFAULT_MIN_OUTCOME_PROBABILITY};
use nashformer_scene::Scenario;
use nashformer_sim::{outcome_classes, realised_classes, SceneLabels};

use crate::evaluation::predictions::JointPath;

/// Sidecar labels by scenario id.
#[derive(Debug, Default)]
pub struct BenchmarkLabels {
    by_id: HashMap<String, SceneLabels>,
}

impl BenchmarkLabels {
    /// Reads `labels.jsonl` of every directory among `inputs` that has one (files given
    /// directly look for it beside them). Directories without labels add nothing.
    pub fn find(inputs: &[PathBuf]) -> anyhow::Result<Self> {
        let mut labels = Self::default();
        let mut seen: Vec<PathBuf> = Vec::new();
        for input in inputs {
            let dir =
                if input.is_dir() { input.clone() } else { input.parent().map(Path::to_path_buf).unwrap_or_default() };
            let path = dir.join("labels.jsonl");
            if seen.contains(&path) || !path.is_file() {
                continue;
            }
            labels.read(&path)?;
            seen.push(path);
        }
        Ok(labels)
    }

    /// Adds every line of a `labels.jsonl` file.
    pub fn read(&mut self, path: &Path) -> anyhow::Result<()> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        for (line_no, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let scene: SceneLabels = serde_json::from_str(line)
                .with_context(|| format!("{} line {}: not a scene's labels", path.display(), line_no + 1))?;
            self.by_id.insert(scene.scenario_id.clone(), scene);
        }
        Ok(())
    }

    /// Number of scenes with labels.
    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    /// Whether no scene has labels.
    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    /// The labels of a scenario, if known.
    pub fn get(&self, scenario_id: &str) -> Option<&SceneLabels> {
        self.by_id.get(scenario_id)
    }
}

/// Outcome recall of chosen joint samples (world frame, every future step, `dt` s apart):
/// a ground-truth outcome is covered when some chosen sample realises it. `None` when no
/// outcome is likely enough to count.
pub fn scene_recall(
    labels: &SceneLabels,
    scenario: &Scenario,
    chosen: &[&JointPath],
    dt: f32,
) -> Option<OutcomeRecall> {
    let classes = outcome_classes(labels);
    let feasible: Vec<(u32, f32)> = classes.iter().enumerate().map(|(i, (_, p))| (i as u32, *p as f32)).collect();
    let flat = |path: &[[f32; 2]]| -> Vec<f32> { path.iter().flatten().copied().collect() };
    let mut realised: Vec<Option<u32>> = Vec::new();
    for sample in chosen {
        let (a, b) = (flat(&sample[0]), flat(&sample[1]));
        for class in realised_classes(labels, scenario, [&a, &b], dt) {
            realised.push(classes.iter().position(|(c, _)| *c == class).map(|i| i as u32));
        }
    }
    outcome_recall(&feasible, &realised, DEFAULT_MIN_OUTCOME_PROBABILITY)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nashformer_sim::{generate_scene, SimConfig};

    /// Each target's logged future (the steps after the current one) as one joint sample.
    fn logged_future(scenario: &Scenario, target_ids: [i32; 2], shift: f32) -> JointPath {
        let now = scenario.current_time_index;
        target_ids.map(|id| {
            let track = scenario.tracks.iter().find(|t| t.id == id).unwrap();
            track.states[now + 1..].iter().map(|s| [s.x as f32 + shift, s.y as f32]).collect()
        })
    }

    #[test]
    fn the_logged_future_recalls_its_outcome_and_a_far_sample_none() {
        let mut covered = 0;
        for i in 0..20 {
            let scene = generate_scene(&SimConfig::default(), 11, i).unwrap();
            let truth = logged_future(&scene.scenario, scene.labels.target_ids, 0.0);
            let r = scene_recall(&scene.labels, &scene.scenario, &[&truth], 0.1).unwrap();
            assert!(r.n_outcomes >= 1 && (0.0..=1.0).contains(&r.recall));
            covered += usize::from(r.recall > 0.0);
            let far = logged_future(&scene.scenario, scene.labels.target_ids, 60.0);
            let none = scene_recall(&scene.labels, &scene.scenario, &[&far], 0.1).unwrap();
            assert_eq!((none.recall, none.weighted_recall), (0.0, 0.0));
        }
        // The realised-class classifier recovers the drawn class from the true future in
        // about 94 % of scenes (crates/sim tests); rare drawn outcomes (< 0.05) are not counted.
        assert!(covered >= 15, "the logged future covered an outcome in {covered} of 20 scenes");
    }

    #[test]
    fn labels_are_found_beside_the_data_and_bad_lines_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let scene = generate_scene(&SimConfig::default(), 3, 0).unwrap();
        let line = serde_json::to_string(&scene.labels).unwrap();
        std::fs::write(dir.path().join("labels.jsonl"), format!("{line}\n")).unwrap();
        let found = BenchmarkLabels::find(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(found.len(), 1);
        assert_eq!(found.get(&scene.labels.scenario_id), Some(&scene.labels));
        std::fs::write(dir.path().join("labels.jsonl"), format!("{line}\n{{\"scenario_id\": 3}}\n")).unwrap();
        let err = BenchmarkLabels::find(&[dir.path().to_path_buf()]).unwrap_err();
        assert!(format!("{err:#}").contains("labels.jsonl line 2"), "{err:#}");
    }
}
