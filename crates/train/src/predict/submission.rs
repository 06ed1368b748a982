//! A Waymo Open Motion interaction challenge submission: `MotionChallengeSubmission`
//! shards (binary protobuf) with the metadata in each, packed as one `.tar.gz`, checked
//! against what the server rejects before anything is written.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use nashformer_scene::proto::{
    ChallengeScenarioPredictions, JointPrediction, MotionChallengeSubmission, ObjectTrajectory, ScoredJointTrajectory,
    Trajectory, INTERACTION_PREDICTION,
};
use prost::Message;

use super::record::{challenge_steps, PredictionRecord};

/// Joint predictions the server scores per scenario (later ones are discarded there).
pub const MAX_JOINT_PREDICTIONS: usize = 6;

/// Points per trajectory: track steps 15, 20, ..., 90.
pub const CHALLENGE_POINTS: usize = 16;

/// The file names: `submission.binproto-00000-of-00003`, ..., and the archive.
const SHARD_PREFIX: &str = "submission.binproto";
/// The archive the server takes.
pub const ARCHIVE_NAME: &str = "submission.tar.gz";

/// Who submits what: the submission's metadata, written into every shard.
#[derive(Debug, Clone, Default)]
pub struct SubmissionMetadata {
    /// The email registered at waymo.com/open (`account_name`, required).
    pub account_name: String,
    /// A short unique method name (`unique_method_name`, required).
    pub method_name: String,
    /// `authors`.
    pub authors: Vec<String>,
    /// `affiliation`.
    pub affiliation: Option<String>,
    /// `description`.
    pub description: Option<String>,
    /// `method_link`.
    pub method_link: Option<String>,
    /// `uses_lidar_data` (required by the server; false unless said).
    pub uses_lidar_data: bool,
    /// `uses_camera_data` (required; false unless said).
    pub uses_camera_data: bool,
    /// `uses_public_model_pretraining` (required; false unless said).
    pub uses_public_model_pretraining: bool,
    /// `public_model_names`.
    pub public_model_names: Vec<String>,
    /// `num_model_parameters` (required): see [`parameter_string`].
    pub num_model_parameters: String,
}

impl SubmissionMetadata {
    /// Checks what the server requires of the metadata.
    pub fn check(&self) -> anyhow::Result<()> {
        if !self.account_name.contains('@') || self.account_name.trim() != self.account_name {
            bail!(
                "--account-name {:?}: the submission needs the full email registered at waymo.com/open",
                self.account_name
            );
        }
        if self.method_name.trim().is_empty() {
            bail!("--method-name: the submission needs a short, unique method name");
        }
        let n = &self.num_model_parameters;
        let digits = n.trim_end_matches(|c: char| c.is_ascii_uppercase());
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.len() == n.len() {
            bail!("num_model_parameters {n:?}: must be a whole number with a suffix such as K or M (\"200K\")");
        }
        Ok(())
    }

    /// The submission message with this metadata and `scenarios`.
    fn message(&self, scenarios: Vec<ChallengeScenarioPredictions>) -> MotionChallengeSubmission {
        let some = |s: &Option<String>| s.clone().filter(|s| !s.is_empty());
        MotionChallengeSubmission {
            scenario_predictions: scenarios,
            submission_type: Some(INTERACTION_PREDICTION),
            account_name: Some(self.account_name.clone()),
            unique_method_name: Some(self.method_name.clone()),
            authors: self.authors.clone(),
            affiliation: some(&self.affiliation),
            description: some(&self.description),
            method_link: some(&self.method_link),
            uses_lidar_data: Some(self.uses_lidar_data),
            uses_camera_data: Some(self.uses_camera_data),
            uses_public_model_pretraining: Some(self.uses_public_model_pretraining),
            num_model_parameters: Some(self.num_model_parameters.clone()),
            public_model_names: self.public_model_names.clone(),
        }
    }
}

/// A parameter count as the server wants it: a whole number and a multiplier suffix, with
/// at least two significant digits where the count allows (12,345 -> "12K", 1,234,567 ->
/// "1235K", 56,700,000 -> "57M").
pub fn parameter_string(n: usize) -> String {
    let n = n as f64;
    for (scale, suffix) in [(1e12, "T"), (1e9, "B"), (1e6, "M")] {
        if n / scale >= 10.0 {
            return format!("{}{suffix}", (n / scale).round());
        }
    }
    format!("{}K", (n / 1e3).round().max(1.0))
}

/// The scenarios of a submission as they are predicted, checked one by one.
#[derive(Default)]
pub struct SubmissionBuilder {
    scenarios: Vec<ChallengeScenarioPredictions>,
    ids: HashSet<String>,
    unpredicted: Vec<String>,
}

impl SubmissionBuilder {
    /// Adds one scenario's prediction; `at` names it in errors.
    pub fn add(&mut self, record: &PredictionRecord, at: &str) -> anyhow::Result<()> {
        if !self.ids.insert(record.scenario_id.clone()) {
            bail!("{at}: scenario {} is predicted twice", record.scenario_id);
        }
        self.scenarios.push(scenario_predictions(record, at)?);
        Ok(())
    }

    /// Records an input scenario that has no prediction (a submission must have them all).
    pub fn unpredicted(&mut self, id: &str) {
        self.unpredicted.push(id.to_string());
    }

    /// Scenarios added.
    pub fn len(&self) -> usize {
        self.scenarios.len()
    }

    /// Whether none was added.
    pub fn is_empty(&self) -> bool {
        self.scenarios.is_empty()
    }

    /// Writes the shards (`per_shard` scenarios each, the metadata in each) and the
    /// archive into `dir`, each file atomically; returns the shards' and the archive's paths.
    /// Refused, with nothing written, when a scenario has no prediction, unless
    /// `allow_missing`.
    pub fn write(
        self,
        metadata: &SubmissionMetadata,
        dir: &Path,
        per_shard: usize,
        allow_missing: bool,
    ) -> anyhow::Result<SubmissionFiles> {
        metadata.check()?;
        if !self.unpredicted.is_empty() && !allow_missing {
            let shown: Vec<&str> = self.unpredicted.iter().take(5).map(String::as_str).collect();
            bail!(
                "{} of {} input scenarios have no prediction (no interactive target pair), e.g. {}: the server \
                 rejects a submission without them (\"Not enough scenario predictions\"); --allow-missing \
                 writes it without them",
                self.unpredicted.len(),
                self.unpredicted.len() + self.scenarios.len(),
                shown.join(", ")
            );
        }
        if self.scenarios.is_empty() {
            bail!("no scenario to submit");
        }
        if per_shard == 0 {
            bail!("--scenarios-per-shard must be at least 1");
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let n_shards = self.scenarios.len().div_ceil(per_shard);
        let mut files = Vec::with_capacity(n_shards);
        let mut shards = Vec::with_capacity(n_shards);
        let mut scenarios = self.scenarios.into_iter();
        for i in 0..n_shards {
            let chunk: Vec<_> = scenarios.by_ref().take(per_shard).collect();
            let bytes = metadata.message(chunk).encode_to_vec();
            let name = format!("{SHARD_PREFIX}-{i:05}-of-{n_shards:05}");
            let path = dir.join(&name);
            nashformer_scene::write_atomically(&path, |mut f| std::io::Write::write_all(&mut f, &bytes))?;
            shards.push(path);
            files.push((name, bytes));
        }
        let archive = dir.join(ARCHIVE_NAME);
        let mtime = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let packed = super::tar::write_tar_gz(Vec::new(), &files, mtime)?;
        nashformer_scene::write_atomically(&archive, |mut f| {
            std::io::Write::write_all(&mut f, &packed)?;
            f.sync_all()
        })?;
        Ok(SubmissionFiles { shards, archive })
    }
}

/// What [`SubmissionBuilder::write`] wrote.
#[derive(Debug, Clone)]
pub struct SubmissionFiles {
    /// The binary shards, in order.
    pub shards: Vec<PathBuf>,
    /// The `.tar.gz` holding them (what the server takes).
    pub archive: PathBuf,
}

/// One scenario's `ChallengeScenarioPredictions`: its chosen joint modes at the 16 challenge
/// steps, confidences as given (the model's probabilities, comparable across scenes).
fn scenario_predictions(record: &PredictionRecord, at: &str) -> anyhow::Result<ChallengeScenarioPredictions> {
    if record.modes.len() > MAX_JOINT_PREDICTIONS {
        bail!("{at}: {} joint modes; the server scores at most {MAX_JOINT_PREDICTIONS}", record.modes.len());
    }
    let id =
        |v: i64| i32::try_from(v).map_err(|_| anyhow::anyhow!("{at}: object id {v} does not fit the proto's int32"));
    let ids = [id(record.object_ids[0])?, id(record.object_ids[1])?];
    if ids[0] == ids[1] {
        bail!("{at}: both objects have id {}: a joint prediction needs two objects", ids[0]);
    }
    let joint_trajectories = record
        .modes
        .iter()
        .enumerate()
        .map(|(m, mode)| {
            let trajectories = mode
                .trajectories
                .iter()
                .zip(ids)
                .map(|(points, id)| {
                    let at_2hz: Vec<[f32; 2]> = challenge_steps().filter_map(|t| points.get(t).copied()).collect();
                    if at_2hz.len() != CHALLENGE_POINTS || at_2hz.iter().flatten().any(|v| !v.is_finite()) {
                        bail!("{at}: mode {m}, object {id}: needs {CHALLENGE_POINTS} finite points at steps 15..=90");
                    }
                    Ok(ObjectTrajectory {
                        object_id: Some(id),
                        trajectory: Some(Trajectory {
                            center_x: at_2hz.iter().map(|p| p[0]).collect(),
                            center_y: at_2hz.iter().map(|p| p[1]).collect(),
                        }),
                    })
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            Ok(ScoredJointTrajectory { trajectories, confidence: Some(mode.confidence) })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(ChallengeScenarioPredictions {
        scenario_id: Some(record.scenario_id.clone()),
        single_predictions: None,
        joint_prediction: Some(JointPrediction { joint_trajectories }),
    })
}

/// Reads a submission archive back: each shard's name and decoded message, in order.
pub fn read_submission(archive: &Path) -> anyhow::Result<Vec<(String, MotionChallengeSubmission)>> {
    let file = std::fs::File::open(archive).with_context(|| format!("opening {}", archive.display()))?;
    let files =
        super::tar::read_tar_gz(std::io::BufReader::new(file)).with_context(|| archive.display().to_string())?;
    files
        .into_iter()
        .map(|(name, bytes)| {
            let message = MotionChallengeSubmission::decode(bytes.as_slice())
                .with_context(|| format!("{}: {name}: not a MotionChallengeSubmission", archive.display()))?;
            Ok((name, message))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::record::PredictedMode;
    use super::*;

    /// A record with `n_modes` straight-line modes of `n_points` points.
    fn record(id: &str, n_modes: usize, n_points: usize) -> PredictionRecord {
        let path = |a: f32| (0..n_points).map(|t| [t as f32, a]).collect::<Vec<_>>();
        PredictionRecord {
            scenario_id: id.into(),
            scenario_file: None,
            object_ids: [5, 9],
            sampling: "NMS 2.5".into(),
            modes: (0..n_modes)
                .map(|m| PredictedMode {
                    confidence: 0.1,
                    weight: 0.2,
                    sample: m,
                    trajectories: [path(0.0), path(1.0)],
                })
                .collect(),
            samples: None,
        }
    }

    fn metadata() -> SubmissionMetadata {
        SubmissionMetadata {
            account_name: "me@example.com".into(),
            method_name: "m".into(),
            num_model_parameters: "12K".into(),
            ..Default::default()
        }
    }

    #[test]
    fn a_scenario_gets_its_sixteen_points_at_steps_15_to_90() {
        let mut b = SubmissionBuilder::default();
        b.add(&record("s", 6, 80), "s").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let files = b.write(&metadata(), dir.path(), 10, false).unwrap();
        let shards = read_submission(&files.archive).unwrap();
        assert_eq!(shards.len(), 1);
        let p = &shards[0].1.scenario_predictions[0];
        let joint = &p.joint_prediction.as_ref().unwrap().joint_trajectories;
        assert_eq!(joint.len(), 6);
        let t = joint[0].trajectories[1].trajectory.as_ref().unwrap();
        // Point t of the 80 is track step 11 + t: steps 15, 20, ..., 90 are points 4, 9, ..., 79.
        assert_eq!(t.center_x, (0..16).map(|s| (5 * s + 4) as f32).collect::<Vec<_>>());
        assert_eq!(t.center_y, vec![1.0; 16]);
        assert_eq!(joint[0].trajectories[1].object_id, Some(9));
    }

    #[test]
    fn what_the_server_rejects_is_named() {
        let mut b = SubmissionBuilder::default();
        let err = b.add(&record("seven", 7, 80), "at seven").unwrap_err();
        assert!(err.to_string().contains("at most 6"), "{err}");
        let err = b.add(&record("short", 6, 79), "at short").unwrap_err();
        assert!(err.to_string().contains("16 finite points"), "{err}");
        let mut wide = record("wide", 6, 80);
        wide.object_ids[1] = i64::from(i32::MAX) + 1;
        assert!(b.add(&wide, "at wide").unwrap_err().to_string().contains("int32"));
        let mut same = record("same", 6, 80);
        same.object_ids = [3, 3];
        assert!(b.add(&same, "at same").unwrap_err().to_string().contains("two objects"));
        b.add(&record("ok", 6, 80), "ok").unwrap();
        assert!(b.add(&record("ok", 6, 80), "again").unwrap_err().to_string().contains("twice"));
        b.unpredicted("lost");
        let dir = tempfile::tempdir().unwrap();
        let err = b.write(&metadata(), dir.path(), 10, false).unwrap_err();
        assert!(err.to_string().contains("lost"), "{err}");
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "nothing written");
    }

    #[test]
    fn parameter_counts_read_as_the_server_wants() {
        assert_eq!(parameter_string(512), "1K");
        assert_eq!(parameter_string(12_345), "12K");
        assert_eq!(parameter_string(1_234_567), "1235K");
        assert_eq!(parameter_string(56_700_000), "57M");
        assert_eq!(parameter_string(12_300_000_000), "12B");
    }

    #[test]
    fn metadata_without_an_email_or_name_is_refused() {
        let ok = SubmissionMetadata {
            account_name: "me@example.com".into(),
            method_name: "m".into(),
            num_model_parameters: "12K".into(),
            ..Default::default()
        };
        ok.check().unwrap();
        assert!(SubmissionMetadata { account_name: "me".into(), ..ok.clone() }.check().is_err());
        assert!(SubmissionMetadata { method_name: " ".into(), ..ok.clone() }.check().is_err());
        assert!(SubmissionMetadata { num_model_parameters: "1.2M".into(), ..ok.clone() }.check().is_err());
        assert!(SubmissionMetadata { num_model_parameters: "12".into(), ..ok }.check().is_err());
    }
}
