//! Predictions out (what `nashformer predict` runs): a trained run's chosen joint modes for
//! every scenario of the input, streamed scene by scene, as a predictions file (JSON lines,
//! [`record`]) or a Waymo challenge submission ([`submission`]).

pub mod record;
pub mod score;
pub mod submission;
pub mod tar;

use std::path::PathBuf;

use anyhow::{bail, Context};
use candle_core::Device;
use nashformer_game::KernelWeights;
use nashformer_model::{ModelConfig, ModelInput, NashFormer};
use nashformer_sampling::{JointSamples, Sampler};
use nashformer_scene::{collate, Padding, ReadOptions, Scenario, SceneTokens};

use crate::config::DEFAULT_BANDWIDTH;
use crate::data::{tfrecord_files, SceneStream, StreamedScene};
use crate::evaluation::predictions::{prediction_steps, probabilities, snap_to_lanes, world_paths, N_PREDICTIONS};
use crate::game::{flatten, GameModule};
use crate::progress::Progress;
use record::{PredictedMode, PredictedSamples, PredictionRecord, PredictionWriter};
use submission::{parameter_string, SubmissionBuilder, SubmissionFiles, SubmissionMetadata};

/// What `predict` writes.
#[derive(Debug, Clone)]
pub enum PredictFormat {
    /// A predictions file (JSON lines) at `out`.
    Json,
    /// A challenge submission in the folder `out`; `num_model_parameters` is filled in from
    /// the checkpoint when empty.
    Submission {
        /// The submission's metadata.
        metadata: Box<SubmissionMetadata>,
        /// Scenarios per binary shard.
        scenarios_per_shard: usize,
        /// Write it even though some input scenarios have no interactive target pair (the
        /// server rejects it if they are in the split it scores).
        allow_missing: bool,
    },
}

/// What to predict and where to write it.
#[derive(Debug, Clone)]
pub struct PredictJob {
    /// A run directory written by training (its newest checkpoint).
    pub checkpoint: PathBuf,
    /// Scenario files, directories or patterns.
    pub data: Vec<PathBuf>,
    /// The file (JSON) or folder (submission) to write.
    pub out: PathBuf,
    /// Replace what `out` holds (a submission folder with files is refused without it).
    pub overwrite: bool,
    /// The format.
    pub format: PredictFormat,
    /// The sampling method choosing [`N_PREDICTIONS`] of the K samples.
    pub sampler: Sampler,
    /// Also write all K samples with their logits (JSON only).
    pub samples: bool,
    /// Scenes per forward pass.
    pub batch_size: usize,
    /// Where the tensors live.
    pub device: Device,
    /// A utility model (equilibrium labels for NES, and the samples' scores and labels);
    /// by default the run's, if any.
    pub utility: Option<PathBuf>,
    /// Mean Shift bandwidth (m).
    pub bandwidth: f32,
    /// Mean Shift's window weights; by default the run's.
    pub kernel: Option<KernelWeights>,
    /// The least probability mass an equilibrium must hold; by default the run's.
    pub min_mass: Option<f32>,
    /// Step over corrupt records, counting them.
    pub skip_corrupt: bool,
    /// Redraw the samples along their nearest lane routes before selection (and in the
    /// written modes and samples).
    pub lane_snap: Option<nashformer_baselines::SnapParams>,
}

impl PredictJob {
    /// NMS 2.5 m into a predictions file, batches of 16 on the CPU, the run's utility model
    /// (if any) only where NES needs it.
    pub fn new(checkpoint: PathBuf, data: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            checkpoint,
            data,
            out,
            overwrite: false,
            format: PredictFormat::Json,
            sampler: Sampler::Nms { threshold: 2.5 },
            samples: false,
            batch_size: 16,
            device: Device::Cpu,
            utility: None,
            bandwidth: DEFAULT_BANDWIDTH,
            kernel: None,
            min_mass: None,
            skip_corrupt: false,
            lane_snap: None,
        }
    }
}

/// What a prediction run did.
#[derive(Debug, Clone)]
pub struct PredictSummary {
    /// The checkpoint's step.
    pub step: usize,
    /// Scenarios predicted.
    pub n_predicted: usize,
    /// Scenarios without an interactive target pair (not predicted), at most 5 ids kept.
    pub n_no_target_pair: usize,
    /// The first ids of those.
    pub no_target_pair: Vec<String>,
    /// Corrupt records stepped over (`skip_corrupt`).
    pub skipped_corrupt: u64,
    /// The model's parameters.
    pub n_parameters: usize,
    /// The predictions file, or the submission's archive.
    pub out: PathBuf,
    /// The submission's shards (empty for JSON).
    pub shards: Vec<PathBuf>,
}

/// Where the records go.
enum Sink {
    Json(PredictionWriter),
    Submission(SubmissionBuilder),
}

/// The model and what chooses among its samples.
struct Predictor<'a> {
    model: &'a NashFormer,
    cfg: &'a ModelConfig,
    sampler: Sampler,
    game: Option<&'a GameModule>,
    samples: bool,
    device: &'a Device,
    lane_snap: Option<&'a nashformer_baselines::SnapParams>,
}

/// A scene waiting for its batch.
struct Pending {
    scenario: Scenario,
    tokens: SceneTokens,
    file: usize,
}

/// Predicts every scenario of `job.data` and writes them.
pub fn predict(job: &PredictJob) -> anyhow::Result<PredictSummary> {
    if job.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let submission = matches!(job.format, PredictFormat::Submission { .. });
    if submission && job.samples {
        bail!("--samples writes a predictions file; a submission holds only the chosen modes");
    }
    if let PredictFormat::Submission { metadata, .. } = &job.format {
        // The parameter count comes later; everything else can fail now.
        let probe = SubmissionMetadata { num_model_parameters: "1K".into(), ..(**metadata).clone() };
        probe.check()?;
        check_submission_folder(&job.out, job.overwrite)?;
    }
    let files = tfrecord_files(&job.data)?;
    let (model, cfg, step, n_parameters) = crate::predictor::load_trained_sized(&job.checkpoint, &job.device)?;
    let needs_labels = matches!(job.sampler, Sampler::Nes { .. });
    // A utility model is loaded where one is named, or (the run's) where NES needs it or
    // samples are written with their scores and labels.
    let trained = if needs_labels || job.samples { cfg.game.as_ref() } else { None };
    let game = crate::evaluation::run::load_game(
        job.utility.clone(),
        job.bandwidth,
        crate::evaluation::run::GameOptions { kernel: job.kernel, min_mass: job.min_mass, ..Default::default() },
        needs_labels,
        trained,
    )?;
    let predictor = Predictor {
        model: &model,
        cfg: &cfg.model,
        sampler: job.sampler,
        game: game.as_ref(),
        samples: job.samples,
        device: &job.device,
        lane_snap: job.lane_snap.as_ref(),
    };
    let mut sink = match &job.format {
        PredictFormat::Json => Sink::Json(PredictionWriter::create(&job.out)?),
        PredictFormat::Submission { .. } => Sink::Submission(SubmissionBuilder::default()),
    };
    let options = ReadOptions { skip_corrupt: job.skip_corrupt, ..ReadOptions::default() };
    let mut stream = SceneStream::new(&files, &cfg.model.tokenizer, options);
    let mut pending: Vec<Pending> = Vec::with_capacity(job.batch_size);
    let (mut n_predicted, mut n_no_pair, mut no_pair) = (0usize, 0usize, Vec::new());
    let mut progress = Progress::stderr();
    eprintln!("predicting with step {step} of {} ({})", job.checkpoint.display(), job.sampler.label());
    for item in stream.by_ref() {
        match item? {
            StreamedScene::Scene { scenario, tokens, file } => {
                pending.push(Pending { scenario: *scenario, tokens: *tokens, file });
            }
            StreamedScene::NoTargetPair { id, file } => {
                n_no_pair += 1;
                if no_pair.len() < 5 {
                    no_pair.push(format!("{id} ({})", files[file].display()));
                }
                if let Sink::Submission(b) = &mut sink {
                    b.unpredicted(&id);
                }
            }
        }
        if pending.len() == job.batch_size {
            n_predicted += predictor.flush(&mut pending, &files, &mut sink)?;
            progress.update(&format!("  {n_predicted} scenes"));
        }
    }
    n_predicted += predictor.flush(&mut pending, &files, &mut sink)?;
    progress.finish();
    if n_predicted == 0 {
        bail!("no scenario with an interactive target pair in {} file(s): nothing to predict", files.len());
    }
    let (out, shards) = match (sink, &job.format) {
        (Sink::Json(writer), _) => (writer.finish()?, Vec::new()),
        (Sink::Submission(builder), PredictFormat::Submission { metadata, scenarios_per_shard, allow_missing }) => {
            let mut metadata = (**metadata).clone();
            if metadata.num_model_parameters.is_empty() {
                metadata.num_model_parameters = parameter_string(n_parameters);
            }
            let SubmissionFiles { shards, archive } =
                builder.write(&metadata, &job.out, *scenarios_per_shard, *allow_missing)?;
            (archive, shards)
        }
        (Sink::Submission(_), PredictFormat::Json) => unreachable!("the sink follows the format"),
    };
    Ok(PredictSummary {
        step,
        n_predicted,
        n_no_target_pair: n_no_pair,
        no_target_pair: no_pair,
        skipped_corrupt: stream.skipped_corrupt(),
        n_parameters,
        out,
        shards,
    })
}

/// A submission folder must be new or empty, or `overwrite` given (then its old submission
/// files are removed, so that no stale shard stays beside the new ones).
fn check_submission_folder(dir: &std::path::Path, overwrite: bool) -> anyhow::Result<()> {
    if dir.is_file() {
        bail!("--out {}: is a file; a submission is written into a folder", dir.display());
    }
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    let entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    if entries.is_empty() {
        return Ok(());
    }
    if !overwrite {
        bail!(
            "--out {}: the folder holds {} file(s); give --overwrite to replace its submission",
            dir.display(),
            entries.len()
        );
    }
    for path in entries {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("submission.") && path.is_file() {
            std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    Ok(())
}

impl Predictor<'_> {
    /// Predicts the pending scenes as one batch and sends their records to `sink`; returns
    /// how many.
    fn flush(&self, pending: &mut Vec<Pending>, files: &[PathBuf], sink: &mut Sink) -> anyhow::Result<usize> {
        if pending.is_empty() {
            return Ok(0);
        }
        let tokens: Vec<SceneTokens> = pending.iter().map(|p| p.tokens.clone()).collect();
        let batch = collate(&tokens, &self.cfg.tokenizer, Padding::BatchMax)?;
        let input = ModelInput::from_batch(&batch, self.cfg, self.device)?;
        let out = self.model.forward_parallel(&input)?;
        let pred = out.prediction();
        let full = world_paths(&batch, &pred.trajectories)?;
        let probabilities = probabilities(&pred.logits)?;
        let logits = pred.logits.to_dtype(candle_core::DType::F32)?.to_vec2::<f32>()?;
        for (((p, mut paths), probs), logits) in pending.iter().zip(full).zip(probabilities).zip(logits) {
            let pair = p.tokens.target_track_indices;
            if let Some(params) = self.lane_snap {
                snap_to_lanes(&p.scenario, pair, &mut paths, params)?;
            }
            // The 2 Hz points the sampler and the metrics read, as `eval` takes them.
            let modes = prediction_steps(&paths);
            let record = self.record(&p.scenario, pair, (&modes, &probs), paths, logits, &files[p.file])?;
            let at = format!("{}: scenario {}", files[p.file].display(), p.scenario.id);
            match sink {
                Sink::Json(w) => w.write(&record)?,
                Sink::Submission(b) => b.add(&record, &at)?,
            }
        }
        let n = pending.len();
        pending.clear();
        Ok(n)
    }

    /// One scene's record: the sampler's choice among its K samples (`modes` at the 2 Hz
    /// steps with their probabilities, as `eval` selects; `paths` at every step).
    fn record(
        &self,
        scenario: &Scenario,
        pair: [usize; 2],
        (modes, probs): (&[crate::evaluation::predictions::JointPath], &[f32]),
        paths: Vec<crate::evaluation::predictions::JointPath>,
        logits: Vec<f32>,
        file: &std::path::Path,
    ) -> anyhow::Result<PredictionRecord> {
        let context = || format!("{}: scenario {}", file.display(), scenario.id);
        let flat = flatten(modes);
        let samples = JointSamples::new(&flat, probs, 2, modes[0][0].len()).with_context(context)?;
        let scored =
            self.game.map(|g| g.scored_equilibria(scenario, pair, &paths, probs)).transpose().with_context(context)?;
        let labels = scored.as_ref().map(|(_, fit)| fit.labels.as_slice());
        let chosen = self.sampler.select(&samples, labels, N_PREDICTIONS).with_context(context)?;
        let modes = chosen
            .indices
            .iter()
            .zip(&chosen.weights)
            .map(|(&k, &weight)| PredictedMode {
                confidence: probs[k],
                weight,
                sample: k,
                trajectories: paths[k].clone(),
            })
            .collect();
        let samples = self.samples.then(|| {
            let (scores, labels) = scored.map_or((None, None), |(s, fit)| (Some(s), Some(fit.labels)));
            PredictedSamples { logits, probabilities: probs.to_vec(), scores, labels, trajectories: paths }
        });
        Ok(PredictionRecord {
            scenario_id: scenario.id.clone(),
            scenario_file: Some(file.to_path_buf()),
            object_ids: pair.map(|i| i64::from(scenario.tracks[i].id)),
            sampling: self.sampler.label(),
            modes,
            samples,
        })
    }
}
