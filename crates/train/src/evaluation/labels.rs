//! The built-in benchmark's sidecar labels (`labels.jsonl`) and ground-truth outcome
//! recall of chosen joint samples.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use nashformer_game::Mode;
use nashformer_metrics::coverage::{
    equilibrium_outcomes, outcome_recall, EquilibriumOutcomes, OutcomeRecall, DEFAULT_MIN_OUTCOME_PROBABILITY,
};
use nashformer_scene::Scenario;
use nashformer_sim::{OutcomeMatcher, SceneLabels};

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

/// A scene's outcome classes numbered (the ids the recall metrics read) with their
/// probabilities, and which of them a joint path realises.
struct Outcomes {
    matcher: OutcomeMatcher,
}

impl Outcomes {
    fn new(labels: &SceneLabels, scenario: &Scenario) -> Self {
        Self { matcher: OutcomeMatcher::new(labels, scenario) }
    }

    /// Each class's id and probability.
    fn feasible(&self) -> Vec<(u32, f32)> {
        self.matcher.classes().iter().enumerate().map(|(i, (_, p))| (i as u32, *p as f32)).collect()
    }

    /// The ids of the classes the joint path (each target's flat `[T, 2]` points) realises.
    fn realised(&self, paths: [&[f32]; 2], dt: f32) -> Vec<u32> {
        let classes = self.matcher.classes();
        self.matcher
            .realised(paths, dt)
            .into_iter()
            .filter_map(|class| classes.iter().position(|(c, _)| *c == class).map(|i| i as u32))
            .collect()
    }

    /// [`Outcomes::realised`] of a joint sample at every future step.
    fn realised_sample(&self, sample: &JointPath, dt: f32) -> Vec<u32> {
        let flat = |path: &[[f32; 2]]| -> Vec<f32> { path.iter().flatten().copied().collect() };
        self.realised([&flat(&sample[0]), &flat(&sample[1])], dt)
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
    let outcomes = Outcomes::new(labels, scenario);
    let realised: Vec<Option<u32>> =
        chosen.iter().flat_map(|sample| outcomes.realised_sample(sample, dt)).map(Some).collect();
    outcome_recall(&outcomes.feasible(), &realised, DEFAULT_MIN_OUTCOME_PROBABILITY)
}

/// How a scene's equilibria (Mean Shift modes of joint samples with `n_steps` points per
/// target, world frame, `dt` s apart) map to its ground-truth outcomes: each equilibrium's
/// trajectory labelled with the outcome classes it realises (routes, who passes first).
/// `None` without equilibria or without an outcome likely enough to count.
pub fn scene_equilibria(
    labels: &SceneLabels,
    scenario: &Scenario,
    modes: &[Mode],
    n_steps: usize,
    dt: f32,
) -> Option<EquilibriumOutcomes> {
    let outcomes = Outcomes::new(labels, scenario);
    let realised: Vec<Vec<u32>> = modes
        .iter()
        .map(|m| {
            let (a, b) = m.trajectory.split_at(n_steps * 2);
            outcomes.realised([a, b], dt)
        })
        .collect();
    equilibrium_outcomes(&outcomes.feasible(), &realised, DEFAULT_MIN_OUTCOME_PROBABILITY)
}

/// How a scene's K samples (each target's points at every future step, world frame, `dt`
/// s apart) map to its ground-truth outcomes, each sample taken as its own equilibrium:
/// precision is the share of samples that realise some outcome, recall the share of
/// outcomes some sample realises (what any equilibria made of these samples can reach,
/// up to modes that average samples into an outcome none of them realises).
pub fn scene_samples(
    labels: &SceneLabels,
    scenario: &Scenario,
    paths: &[JointPath],
    dt: f32,
) -> Option<EquilibriumOutcomes> {
    let outcomes = Outcomes::new(labels, scenario);
    let realised: Vec<Vec<u32>> = paths.iter().map(|p| outcomes.realised_sample(p, dt)).collect();
    equilibrium_outcomes(&outcomes.feasible(), &realised, DEFAULT_MIN_OUTCOME_PROBABILITY)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nashformer_game::MeanShift;
    use nashformer_sim::{generate_scene, generate_scene_with_draw, outcome_classes, realised_classes, SimConfig};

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
        // 599 of 600 scenes (crates/sim tests); rare drawn outcomes (< 0.05) are not counted.
        assert!(covered >= 15, "the logged future covered an outcome in {covered} of 20 scenes");
    }

    /// The flat `[2, T, 2]` values of joint samples.
    fn flat(samples: &[JointPath]) -> Vec<f32> {
        samples.iter().flat_map(|p| p.iter().flat_map(|a| a.iter().flatten().copied())).collect()
    }

    /// A benchmark scene with exactly two counted outcome classes, a logged future realising
    /// each (from two draws of the same scene: same map and history), and how far apart
    /// the two futures' joint endpoints are.
    fn two_outcome_scene() -> (Scenario, SceneLabels, [JointPath; 2], f32) {
        let cfg = SimConfig::default();
        for index in 0..60 {
            let base = generate_scene_with_draw(&cfg, 5, index, 0).unwrap();
            let classes = outcome_classes(&base.labels);
            let counted: Vec<usize> = (0..classes.len()).filter(|&i| classes[i].1 >= 0.05).collect();
            if counted.len() != 2 {
                continue;
            }
            let mut futures: Vec<Option<JointPath>> = vec![None; classes.len()];
            for draw in 0..40 {
                let s = generate_scene_with_draw(&cfg, 5, index, draw).unwrap();
                let truth = logged_future(&s.scenario, s.labels.target_ids, 0.0);
                let f = flat(std::slice::from_ref(&truth));
                let realised = realised_classes(&base.labels, &base.scenario, [&f[..160], &f[160..]], 0.1);
                if let [class] = realised.as_slice() {
                    if let Some(i) = classes.iter().position(|(c, _)| c == class) {
                        futures[i].get_or_insert(truth);
                    }
                }
            }
            if let (Some(a), Some(b)) = (futures[counted[0]].clone(), futures[counted[1]].clone()) {
                let end = |p: &JointPath| [p[0][79][0], p[0][79][1], p[1][79][0], p[1][79][1]];
                let apart = nashformer_game::distance(&end(&a), &end(&b), 2);
                if apart > 3.0 {
                    return (base.scenario, base.labels, [a, b], apart);
                }
            }
        }
        panic!("no two-outcome scene among the first 60 of seed 5");
    }

    /// `n` copies of `path` shifted sideways by up to `spread` m.
    fn around(path: &JointPath, n: usize, spread: f32) -> Vec<JointPath> {
        (0..n)
            .map(|i| {
                let dx = spread * (2.0 * i as f32 / (n - 1) as f32 - 1.0);
                [0, 1].map(|a| path[a].iter().map(|p| [p[0] + dx, p[1]]).collect())
            })
            .collect()
    }

    #[test]
    fn equilibria_are_matched_to_the_outcomes_they_realise() {
        let (scenario, labels, [a, b], apart) = two_outcome_scene();
        // A window narrower than the outcomes' separation and wider than each cluster.
        let mean_shift = MeanShift::params(apart / 3.0).check().unwrap();
        let fit = |samples: &[JointPath]| {
            let scores = vec![0.0; samples.len()];
            let result = mean_shift.fit(&flat(samples), &scores, 2, 80).unwrap();
            scene_equilibria(&labels, &scenario, &result.modes, 80, 0.1).unwrap()
        };
        let spread = (apart / 12.0).min(0.5);
        // Two clean outcomes, samples spread around each: one equilibrium each, both realised.
        let both: Vec<JointPath> = around(&a, 5, spread).into_iter().chain(around(&b, 5, spread)).collect();
        let m = fit(&both);
        assert_eq!((m.n_equilibria, m.n_outcomes), (2, 2), "{m:?}");
        assert_eq!((m.precision, m.recall, m.weighted_recall, m.duplicates), (1.0, 1.0, 1.0, Some(1.0)));
        // One outcome with spread samples: one equilibrium, half the outcomes.
        let one = fit(&around(&a, 7, spread));
        assert_eq!((one.n_equilibria, one.precision, one.recall, one.duplicates), (1, 1.0, 0.5, Some(1.0)));
        // A spurious sample 60 m off the road is an equilibrium of its own that realises nothing.
        let mut spurious = around(&a, 7, spread);
        spurious.push(logged_shift(&a, 60.0));
        let s = fit(&spurious);
        assert_eq!((s.n_equilibria, s.precision, s.recall), (2, 0.5, 0.5), "{s:?}");
    }

    /// `path` shifted `dx` m along x.
    fn logged_shift(path: &JointPath, dx: f32) -> JointPath {
        [0, 1].map(|a| path[a].iter().map(|p| [p[0] + dx, p[1]]).collect())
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
