//! The predictions file: one JSON object per line, one line per scenario (docs/evaluation.md,
//! "Predictions").

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use nashformer_metrics::womd::{JointMode, JointPrediction};
use serde::{Deserialize, Serialize};

/// Future steps per trajectory: track steps 11..=90 at 10 Hz.
pub const FUTURE_STEPS: usize = 80;

/// Indices into a trajectory's [`FUTURE_STEPS`] points of the challenge's 16 points at 2 Hz
/// (track steps 15, 20, ..., 90).
pub fn challenge_steps() -> impl Iterator<Item = usize> {
    (0..FUTURE_STEPS / 5).map(|s| 5 * s + 4)
}

/// One chosen joint mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictedMode {
    /// The model's probability of this joint sample among all K (softmax of its logit): what
    /// `metrics` and a submission read, comparable across scenes.
    pub confidence: f32,
    /// The sampler's weight: `confidence` renormalised over the chosen modes (what `eval`
    /// scores).
    pub weight: f32,
    /// Index of the sample among the K.
    pub sample: usize,
    /// Each target's world-frame (x, y) at track steps 11..=90: `[2][80][2]`.
    pub trajectories: [Vec<[f32; 2]>; 2],
}

/// All K joint samples of a scene (`predict --samples`): what `analyze` and `plot` read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictedSamples {
    /// The model's logits, `[K]`.
    pub logits: Vec<f32>,
    /// Their softmax, `[K]`.
    pub probabilities: Vec<f32>,
    /// Each sample's cumulative advantage under the utility model, `[K]` (with one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scores: Option<Vec<f32>>,
    /// Each sample's equilibrium label (Mean Shift's mode index), `[K]` (with a utility model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<Vec<usize>>,
    /// The samples in the world frame at track steps 11..=90: `[K][2][80][2]`.
    pub trajectories: Vec<[Vec<[f32; 2]>; 2]>,
}

/// One scenario's line of a predictions file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionRecord {
    /// The scenario's id.
    pub scenario_id: String,
    /// The file it was read from, as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_file: Option<PathBuf>,
    /// The target pair's track ids (not indices), in the model's order.
    pub object_ids: [i64; 2],
    /// The sampling method that chose the modes (e.g. `NMS 2.5`).
    pub sampling: String,
    /// The chosen joint modes, in the order chosen (at most 6).
    pub modes: Vec<PredictedMode>,
    /// All K samples (only with `--samples`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<PredictedSamples>,
}

impl PredictionRecord {
    /// Checks shapes and values; `at` names the record in errors.
    pub fn check(&self, at: &str) -> anyhow::Result<()> {
        let path = |p: &[Vec<[f32; 2]>; 2], what: &str| -> anyhow::Result<()> {
            for (a, points) in p.iter().enumerate() {
                if points.len() != FUTURE_STEPS {
                    bail!("{at}: {what}: target {a} has {} points, not {FUTURE_STEPS}", points.len());
                }
                if points.iter().flatten().any(|v| !v.is_finite()) {
                    bail!("{at}: {what}: target {a} has a non-finite coordinate");
                }
            }
            Ok(())
        };
        if self.modes.is_empty() {
            bail!("{at}: no modes");
        }
        for (i, m) in self.modes.iter().enumerate() {
            if !(m.confidence.is_finite() && m.confidence >= 0.0 && m.weight.is_finite() && m.weight >= 0.0) {
                bail!("{at}: modes[{i}]: confidence and weight must be finite and >= 0");
            }
            path(&m.trajectories, &format!("modes[{i}]"))?;
        }
        if let Some(s) = &self.samples {
            let k = s.trajectories.len();
            if s.logits.len() != k || s.probabilities.len() != k {
                bail!(
                    "{at}: samples: {k} trajectories, {} logits, {} probabilities",
                    s.logits.len(),
                    s.probabilities.len()
                );
            }
            if s.scores.as_ref().is_some_and(|v| v.len() != k) || s.labels.as_ref().is_some_and(|v| v.len() != k) {
                bail!("{at}: samples: scores and labels must have one entry per sample ({k})");
            }
            for (i, t) in s.trajectories.iter().enumerate() {
                path(t, &format!("samples.trajectories[{i}]"))?;
            }
        }
        Ok(())
    }

    /// The joint prediction the WOMD metrics score: the modes at the 16 challenge steps, with
    /// their confidences.
    pub fn joint_prediction(&self) -> JointPrediction {
        let at_2hz = |p: &Vec<[f32; 2]>| challenge_steps().map(|t| p[t]).collect::<Vec<_>>();
        JointPrediction {
            object_ids: self.object_ids.to_vec(),
            modes: self
                .modes
                .iter()
                .map(|m| JointMode {
                    confidence: m.confidence,
                    trajectories: m.trajectories.iter().map(at_2hz).collect(),
                })
                .collect(),
        }
    }
}

/// Writes a predictions file atomically: lines go to a temporary file beside `path`, which
/// replaces `path` only in [`PredictionWriter::finish`] (a failed run leaves no partial file).
pub struct PredictionWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<std::io::BufWriter<std::fs::File>>,
    n_records: usize,
}

impl PredictionWriter {
    /// Starts writing to `path`.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let name = path.file_name().with_context(|| format!("{}: not a file name", path.display()))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp-{}", std::process::id()));
        let tmp = path.with_file_name(tmp_name);
        let file = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        Ok(Self { path: path.to_path_buf(), tmp, out: Some(std::io::BufWriter::new(file)), n_records: 0 })
    }

    /// Appends one line.
    pub fn write(&mut self, record: &PredictionRecord) -> anyhow::Result<()> {
        let out = self.out.as_mut().expect("a writer is used until finish");
        serde_json::to_writer(&mut *out, record)?;
        out.write_all(b"\n").with_context(|| format!("writing {}", self.tmp.display()))?;
        self.n_records += 1;
        Ok(())
    }

    /// Lines written so far.
    pub fn n_records(&self) -> usize {
        self.n_records
    }

    /// Flushes, syncs and moves the file into place.
    pub fn finish(mut self) -> anyhow::Result<PathBuf> {
        let out = self.out.take().expect("finish is called once");
        let file =
            out.into_inner().map_err(|e| e.into_error()).with_context(|| format!("writing {}", self.tmp.display()))?;
        file.sync_all().with_context(|| format!("syncing {}", self.tmp.display()))?;
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("moving {} to {}", self.tmp.display(), self.path.display()))?;
        Ok(self.path.clone())
    }
}

impl Drop for PredictionWriter {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Streams the records of a predictions file, each checked; errors name the file and line.
pub fn read_predictions(path: &Path) -> anyhow::Result<impl Iterator<Item = anyhow::Result<PredictionRecord>>> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let name = path.display().to_string();
    let lines = std::io::BufReader::new(file).lines().enumerate();
    Ok(lines.filter_map(move |(i, line)| {
        let at = format!("{name}: line {}", i + 1);
        let line = match line {
            Ok(l) => l,
            Err(e) => return Some(Err(anyhow::Error::from(e).context(at))),
        };
        if line.trim().is_empty() {
            return None;
        }
        let record = serde_json::from_str::<PredictionRecord>(&line)
            .with_context(|| format!("{at}: not a prediction record (docs/evaluation.md, \"Predictions\")"))
            .and_then(|r| {
                r.check(&format!("{at} (scenario {})", r.scenario_id))?;
                Ok(r)
            });
        Some(record)
    }))
}
