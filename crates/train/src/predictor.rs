//! Training the joint predictor: data, deterministic initialisation, the optimisation
//! loop, logging, validation and checkpoints.

use std::path::{Path, PathBuf};

use anyhow::Context;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_losses::{total_loss, Targets};
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig};
use nashformer_model::{intention_points, NashFormer};
use nashformer_scene::ReadOptions;

use crate::checkpoint;
use crate::config::TrainConfig;
use crate::data::{corrupt_note, tfrecord_files, Dataset};
use crate::evaluation::predictions;
use crate::game::{GameMeans, GameModule};
use crate::init::deterministic_init;
use crate::learner::{fit, log_line, Learner, RunDir, Schedule, StepLoss};
use crate::optimizer::AdamW;
use crate::stream::{ShuffleStream, StreamState};

/// What `train` was asked to do, resolved.
pub struct TrainRun {
    /// The configuration (from the checkpoint when resuming).
    pub cfg: TrainConfig,
    /// Training files, or directories of `*.tfrecord` files.
    pub train_files: Vec<PathBuf>,
    /// Validation files or directories (none: no validation).
    pub val_files: Vec<PathBuf>,
    /// Run directory.
    pub out: PathBuf,
    /// Continue from the run directory's checkpoint.
    pub resume: bool,
    /// Start again in the run directory, removing the run there.
    pub overwrite: bool,
    /// Stop once this many optimiser steps are done (the schedule still spans `optim.steps`).
    pub max_steps: Option<usize>,
    /// Where the tensors live.
    pub device: Device,
    /// Step over corrupt records of the training and validation files, counting them.
    pub skip_corrupt: bool,
}

/// Mean WOMD headline metrics of the 6 most probable modes on a dataset (each the mean
/// of the 3, 5 and 8 s rows); `ade_8s_top6` and `ade_8s_all_modes`, per scene the lowest
/// joint ADE over the whole future (the mean of the two targets' ADE at every observed
/// step, in metres) among the 6 most probable modes and among all K modes (what a perfect
/// choice of 6 could reach at best); how spread the modes are (`top_mode_entropy`:
/// entropy of which mode is the most probable, over the scenes, ln K at most, 0 when one
/// mode always wins; `mode_entropy`: mean entropy of a scene's mode probabilities); and
/// the mean coverage KL when a utility model is given.
pub fn validate(
    model: &NashFormer,
    data: &Dataset,
    batch_size: usize,
    device: &Device,
    coverage: Option<&GameModule>,
) -> anyhow::Result<serde_json::Value> {
    let mut acc = MetricsAccumulator::new(MotionMetricsConfig::default())?;
    let mut means = GameMeans::default();
    let cfg = model.config();
    let mut top_counts = vec![0usize; cfg.n_queries];
    let mut entropy_sum = 0.0f64;
    let (mut ade_top, mut ade_all) = (0.0f64, 0.0f64);
    for start in (0..data.len()).step_by(batch_size) {
        let indices: Vec<usize> = (start..(start + batch_size).min(data.len())).collect();
        let (input, targets, batch) = data.batch(&indices, cfg, device)?;
        let out = model.forward_parallel(&input)?;
        let ades = mode_ades(&out.prediction().trajectories, &targets)?;
        if let Some(cov) = coverage {
            means.add(cov, &out, &batch, &data.scenes(&indices))?;
        }
        let pred = out.prediction();
        let modes = predictions::world_modes(&batch, &pred.trajectories, &pred.logits)?;
        for (j, (all, probs)) in modes.into_iter().enumerate() {
            let top = predictions::top_modes(&probs, predictions::N_PREDICTIONS);
            top_counts[top[0]] += 1;
            let best = |modes: &mut dyn Iterator<Item = usize>| {
                modes.map(|m| f64::from(ades[j][m])).fold(f64::INFINITY, f64::min)
            };
            ade_top += best(&mut top.iter().copied());
            ade_all += best(&mut (0..probs.len()));
            entropy_sum += entropy(probs.iter().map(|&p| f64::from(p)));
            let total: f32 = top.iter().map(|&m| probs[m]).sum();
            let chosen: Vec<_> = top.iter().map(|&m| all[m].clone()).collect();
            let weights: Vec<f32> = top.iter().map(|&m| probs[m] / total.max(1e-12)).collect();
            let i = indices[j];
            predictions::add_scene(
                &mut acc,
                &data.scenarios[i],
                data.tokens[i].target_track_indices,
                &chosen,
                &weights,
            )?;
        }
    }
    let mut metrics = predictions::headline(&acc.report());
    let n_scenes: usize = top_counts.iter().sum();
    if n_scenes > 0 {
        let shares = top_counts.iter().map(|&c| c as f64 / n_scenes as f64);
        metrics["top_mode_entropy"] = serde_json::json!(entropy(shares));
        metrics["mode_entropy"] = serde_json::json!(entropy_sum / n_scenes as f64);
        metrics["ade_8s_top6"] = serde_json::json!(ade_top / n_scenes as f64);
        metrics["ade_8s_all_modes"] = serde_json::json!(ade_all / n_scenes as f64);
    }
    if let (Some(kl), Some(equilibria)) = (means.kl(), means.equilibria()) {
        metrics["coverage_kl"] = serde_json::json!(kl);
        metrics["equilibria"] = serde_json::json!(equilibria);
    }
    Ok(metrics)
}

/// The last validation a run logged in its `metrics.jsonl` (the metrics of [`validate`]),
/// `None` when it logged none.
pub fn last_validation(run: &Path) -> anyhow::Result<Option<serde_json::Value>> {
    let path = run.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate().rev() {
        let value: serde_json::Value =
            serde_json::from_str(line).with_context(|| format!("{}: line {}: not JSON", path.display(), i + 1))?;
        if let Some(v) = value.get("validation") {
            return Ok(Some(v.clone()));
        }
    }
    Ok(None)
}

/// Each scene's joint ADE of every mode, `[B][K]` metres: `trajectories [B, 2, K, F, 7]`
/// (each view's own agent in its frame) against `targets.future [B, 2, F, 4]` at its valid
/// steps, the mean of the two agents.
fn mode_ades(trajectories: &Tensor, targets: &Targets) -> candle_core::Result<Vec<Vec<f32>>> {
    let pos = trajectories.narrow(4, 0, 2)?;
    let gt = targets.future.narrow(3, 0, 2)?.unsqueeze(2)?;
    let valid = targets.valid.unsqueeze(2)?;
    let dist = pos.broadcast_sub(&gt)?.sqr()?.sum(4)?.sqrt()?.broadcast_mul(&valid)?;
    let count = valid.sum(3)?.clamp(1.0, f64::INFINITY)?;
    dist.sum(3)?.broadcast_div(&count)?.mean(1)?.to_vec2::<f32>()
}

/// Shannon entropy (nats) of a distribution.
fn entropy(p: impl Iterator<Item = f64>) -> f64 {
    p.filter(|&x| x > 0.0).map(|x| -x * x.ln()).sum()
}

/// A trained predictor from a run directory's newest checkpoint, its config and its step.
pub fn load_trained(run: &Path, device: &Device) -> anyhow::Result<(NashFormer, TrainConfig, usize)> {
    let (model, cfg, step, _) = load_trained_sized(run, device)?;
    Ok((model, cfg, step))
}

/// [`load_trained`], with the number of the model's parameters (scalars) last.
pub fn load_trained_sized(run: &Path, device: &Device) -> anyhow::Result<(NashFormer, TrainConfig, usize, usize)> {
    let found =
        checkpoint::latest(run).with_context(|| format!("{}: no checkpoint in this run directory", run.display()))?;
    let cfg = checkpoint::load_config(&found)?;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, device))?;
    // A run that averages its weights is scored with the average (its trained weights
    // are for resuming), so only one of the two is read.
    let state = if checkpoint::load_average(&found, &mut map)? {
        checkpoint::load_state(&found)?
    } else {
        checkpoint::load(&found, &mut map, None, device)?
    };
    let n_parameters = map.all_vars().iter().map(|v| v.elem_count()).sum();
    Ok((model, cfg, state.step, n_parameters))
}

impl TrainRun {
    /// A fresh run of `cfg` on `train_files` into `out`: no validation, on the CPU.
    pub fn new(cfg: TrainConfig, train_files: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            cfg,
            train_files,
            val_files: Vec::new(),
            out,
            resume: false,
            overwrite: false,
            max_steps: None,
            device: Device::Cpu,
            skip_corrupt: false,
        }
    }
}

/// Trains (or resumes) the predictor of `job`; returns the run directory, which holds
/// `config.json`, `metrics.jsonl` and `checkpoint/`.
pub fn train_predictor(mut job: TrainRun) -> anyhow::Result<PathBuf> {
    let run = RunDir::open(&job.out, job.resume, job.overwrite)?;
    if let Some(saved) = run.saved_config()? {
        job.cfg = saved;
    }
    job.cfg.check()?;
    let options = ReadOptions { skip_corrupt: job.skip_corrupt, ..ReadOptions::default() };
    let train_files = tfrecord_files(&job.train_files)?;
    let val = match tfrecord_files(&job.val_files)? {
        files if files.is_empty() => None,
        files => Some(Dataset::load_with(&files, &job.cfg.model, options)?),
    };
    let val_note = val.as_ref().map_or(String::new(), |v| format!(", validating on {}", v.len()));
    let buffer = job.cfg.optim.shuffle_buffer;
    let in_memory = if buffer == 0 {
        let bytes: u64 = train_files.iter().filter_map(|f| std::fs::metadata(f).ok()).map(|m| m.len()).sum();
        if bytes > LARGE_TRAINING_SET {
            eprintln!(
                "note: {:.1} GB of training files are held in memory; `--shuffle-buffer 1024` streams them instead",
                bytes as f64 / 1e9
            );
        }
        let train = Dataset::load_with(&train_files, &job.cfg.model, options)?;
        let corrupt = train.skipped_corrupt + val.as_ref().map_or(0, |v| v.skipped_corrupt);
        eprintln!(
            "training on {} scenes ({} without a target pair skipped{}){val_note}",
            train.len(),
            train.skipped,
            corrupt_note(corrupt)
        );
        let pairs = train.endpoint_pairs(job.cfg.model.intention_unit);
        fill_intention_points(&mut job.cfg, &pairs, Some(&train));
        Some(train)
    } else {
        let note = format!("through a shuffle buffer of {buffer} scenes{val_note}");
        if job.cfg.model.intention_points.is_empty() {
            // One pass for the intention points (the endpoints only are kept).
            let pass = crate::stream::endpoint_pass(&train_files, &job.cfg.model, options)?;
            eprintln!(
                "streaming {} scenes of {} file(s) ({} without a target pair skipped{}) {note}",
                pass.n_scenes,
                train_files.len(),
                pass.skipped,
                corrupt_note(pass.skipped_corrupt)
            );
            fill_intention_points(&mut job.cfg, &pass.pairs, None);
        } else {
            eprintln!("streaming {} file(s) {note}", train_files.len());
        }
        None
    };
    let cfg = job.cfg;
    std::fs::write(job.out.join("config.json"), serde_json::to_string_pretty(&cfg)?)?;
    let device = job.device;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    deterministic_init(&map, cfg.seed)?;
    let mut optimizer = AdamW::new(&map, cfg.optim.weight_decay)?.with_average(cfg.optim.average_fraction);
    let game = cfg.game.as_ref().map(GameModule::load).transpose()?;
    let restored = run.restore(&mut map, &mut optimizer, &device)?;
    let train = match &in_memory {
        Some(data) => TrainScenes::Memory(data),
        None => {
            TrainScenes::Stream { stream: Box::new(open_stream(train_files, &cfg, options, &restored)?), current: None }
        }
    };
    let n_rows = in_memory.as_ref().map_or(cfg.optim.batch_size, Dataset::len);
    let schedule = Schedule {
        steps_done: restored.step,
        last_step: job.max_steps.map_or(cfg.optim.steps, |m| m.min(cfg.optim.steps)),
        n_rows,
        batch_size: cfg.optim.batch_size,
        seed: cfg.seed,
        checkpoint_every: cfg.optim.checkpoint_every,
    };
    let batch_size = cfg.optim.batch_size.min(n_rows);
    let mut learner =
        Predictor { model: &model, cfg: &cfg, train, val: val.as_ref(), game: game.as_ref(), device, batch_size };
    fit(&mut learner, &run, &map, &mut optimizer, &schedule)?;
    if let TrainScenes::Stream { stream, .. } = &learner.train {
        eprintln!(
            "the steps waited {:.2} s in all for the stream (its first fill of {} scenes included)",
            stream.waited().as_secs_f64(),
            cfg.optim.shuffle_buffer
        );
    }
    if schedule.last_step < cfg.optim.steps {
        eprintln!(
            "stopped at step {} of {} (--max-steps); continue with --resume",
            schedule.last_step, cfg.optim.steps
        );
    }
    Ok(job.out)
}

/// Training files larger than this in all (bytes) get a note that they could be streamed.
const LARGE_TRAINING_SET: u64 = 2_000_000_000;

/// The training stream, new or continued from the checkpoint's state.
fn open_stream(
    files: Vec<PathBuf>,
    cfg: &TrainConfig,
    options: ReadOptions,
    restored: &checkpoint::RunState,
) -> anyhow::Result<ShuffleStream> {
    let (tokenizer, buffer) = (cfg.model.tokenizer, cfg.optim.shuffle_buffer);
    match &restored.data {
        Some(state) => {
            let state: StreamState =
                serde_json::from_value(state.clone()).context("the checkpoint's stream state is not readable")?;
            ShuffleStream::resume(files, tokenizer, options, buffer, cfg.seed, &state)
        }
        None if restored.step > 0 => {
            eprintln!("the checkpoint holds no stream state: the stream starts again from its beginning");
            ShuffleStream::new(files, tokenizer, options, buffer, cfg.seed)
        }
        None => ShuffleStream::new(files, tokenizer, options, buffer, cfg.seed),
    }
}

/// Computes the joint intention points from the training set's endpoint pairs `pairs`
/// when the config has none; with the scenes in memory (`train`), says how near they are.
fn fill_intention_points(cfg: &mut TrainConfig, pairs: &[[f32; 4]], train: Option<&Dataset>) {
    if cfg.model.intention_points.is_empty() {
        let unit = cfg.model.intention_unit;
        cfg.model.intention_points = intention_points(pairs, cfg.model.n_queries, cfg.seed);
        let distance = train
            .and_then(|t| t.mean_anchor_distance(&cfg.model.intention_points, unit))
            .map_or(String::new(), |d| format!(": the nearest is {d:.2} m from a scene's endpoints on average"));
        eprintln!(
            "computed {} joint intention points ({}) from {} endpoint pairs{distance}",
            cfg.model.n_queries,
            unit.name(),
            pairs.len()
        );
    }
}

/// The training scenes as the predictor reads them.
enum TrainScenes<'a> {
    /// All in memory; a batch's rows index them.
    Memory(&'a Dataset),
    /// Streamed: each step's scenes are drawn into `current` (rows `0..batch_size`).
    Stream {
        /// The stream.
        stream: Box<ShuffleStream>,
        /// The scenes of the step being run.
        current: Option<Dataset>,
    },
}

impl TrainScenes<'_> {
    /// The scenes the rows of the step being run index.
    fn scenes(&self) -> anyhow::Result<&Dataset> {
        match self {
            TrainScenes::Memory(data) => Ok(data),
            TrainScenes::Stream { current: Some(data), .. } => Ok(data),
            TrainScenes::Stream { current: None, .. } => anyhow::bail!("no batch was drawn from the stream"),
        }
    }
}

/// The predictor as [`fit`] trains it: the paper's losses, the coverage loss with a
/// utility model (gamma > 0), validation every `validate_every` steps and at the end.
struct Predictor<'a> {
    model: &'a NashFormer,
    cfg: &'a TrainConfig,
    train: TrainScenes<'a>,
    val: Option<&'a Dataset>,
    game: Option<&'a GameModule>,
    device: Device,
    batch_size: usize,
}

impl Learner for Predictor<'_> {
    type Config = TrainConfig;
    const LOSS: &'static str = "loss";
    const ROWS: &'static str = "scenes";

    fn config(&self) -> &TrainConfig {
        self.cfg
    }

    fn loss(&self, _step: usize, rows: &[usize]) -> anyhow::Result<StepLoss> {
        let train = self.train.scenes()?;
        let (input, targets, batch) = train.batch(rows, &self.cfg.model, &self.device)?;
        let out = self.model.forward(&input)?;
        let mut loss = total_loss(&out, &targets, &self.cfg.loss)?;
        let mut coverage = None;
        if let Some(game) = self.game.filter(|g| g.cfg.gamma > 0.0) {
            let l_cov = game.loss(&out, &batch, &train.scenes(rows))?;
            coverage = Some(l_cov.to_scalar::<f32>()?);
            loss.total = (loss.total + (l_cov * game.cfg.gamma)?)?;
        }
        let terms = serde_json::json!({
            "nll": loss.nll, "classification": loss.classification, "velocity": loss.velocity,
            "dense": loss.dense, "coverage": coverage,
        });
        let serde_json::Value::Object(terms) = terms else { unreachable!("a JSON object") };
        Ok(StepLoss { total: loss.total, terms })
    }

    fn micro_batch(&self) -> usize {
        self.cfg.optim.micro_batch
    }

    fn draw_batch(&mut self) -> anyhow::Result<Option<Vec<usize>>> {
        let TrainScenes::Stream { stream, current } = &mut self.train else { return Ok(None) };
        let drawn = stream.draw(self.batch_size)?;
        let rows = (0..drawn.len()).collect();
        *current = Some(drawn);
        Ok(Some(rows))
    }

    fn data_state(&self) -> anyhow::Result<Option<serde_json::Value>> {
        match &self.train {
            TrainScenes::Memory(_) => Ok(None),
            TrainScenes::Stream { stream, .. } => Ok(Some(serde_json::to_value(stream.state())?)),
        }
    }

    fn learning_rate(&self, step: usize) -> f64 {
        self.cfg.optim.learning_rate_at(step)
    }

    fn grad_clip(&self) -> f64 {
        self.cfg.optim.grad_clip
    }

    fn logs(&self, step: usize, last_step: usize) -> bool {
        step % self.cfg.optim.log_every == 0 || step == last_step
    }

    fn evaluates(&self, step: usize, last_step: usize) -> bool {
        let every = self.cfg.optim.validate_every;
        self.val.is_some() && ((every > 0 && step % every == 0) || step == last_step)
    }

    fn after_step(&mut self, step: usize, last_step: usize, log: &Path) -> anyhow::Result<()> {
        if let Some(val) = self.val.filter(|_| self.evaluates(step, last_step)) {
            let metrics = validate(self.model, val, self.batch_size, &self.device, self.game)?;
            log_line(log, &serde_json::json!({ "step": step, "validation": metrics }))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use candle_core::backprop::GradStore;
    use candle_core::Var;
    use nashformer_sim::{generate, GenerateOptions, SimConfig};

    use super::*;
    use crate::learner::batch_gradients;

    /// The predictor's loss is a mean over scenes: its gradient over micro-batches of one
    /// or three scenes equals the whole batch's (within 1e-4 of each variable's largest
    /// entry, or of a thousandth of the largest entry of all for variables whose gradient
    /// is at rounding level; only the order of the sums differs).
    #[test]
    fn the_predictors_micro_batches_give_the_batch_gradient() {
        let dir = tempfile::tempdir().unwrap();
        let opts = GenerateOptions {
            out: dir.path().to_path_buf(),
            n_scenes: 6,
            seed: 5,
            shard_size: 500,
            config: SimConfig::default(),
            overwrite: false,
        };
        generate(&opts, &mut |_, _| {}).unwrap();
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        cfg.model.n_queries = 8;
        let train = Dataset::load(&tfrecord_files(&[dir.path().to_path_buf()]).unwrap(), &cfg.model).unwrap();
        let pairs = train.endpoint_pairs(cfg.model.intention_unit);
        fill_intention_points(&mut cfg, &pairs, Some(&train));
        let map = VarMap::new();
        let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        deterministic_init(&map, 3).unwrap();
        let rows: Vec<usize> = (0..train.len()).rev().collect();
        let gradients = |per: usize| {
            let mut cfg = cfg.clone();
            cfg.optim.micro_batch = per;
            let learner = Predictor {
                model: &model,
                cfg: &cfg,
                train: TrainScenes::Memory(&train),
                val: None,
                game: None,
                device: Device::Cpu,
                batch_size: rows.len(),
            };
            batch_gradients(&learner, 1, &rows).unwrap()
        };
        let whole = gradients(rows.len());
        let vars = map.all_vars();
        let grad = |g: &GradStore, var: &Var| -> Vec<f32> {
            g.get(var).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap()
        };
        let overall = vars.iter().flat_map(|v| grad(&whole.grads, v)).fold(0.0f32, |m, x| m.max(x.abs()));
        for per in [1, 3] {
            let parts = gradients(per);
            assert!((parts.value - whole.value).abs() <= 1e-4 * whole.value.abs(), "{} {}", parts.value, whole.value);
            for var in &vars {
                let (a, b) = (grad(&whole.grads, var), grad(&parts.grads, var));
                let scale = a.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-3 * overall);
                let worst = a.iter().zip(&b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
                assert!(worst <= 1e-4 * scale, "micro-batch {per}: gradient off by {worst} of {scale}");
            }
        }
    }
}
