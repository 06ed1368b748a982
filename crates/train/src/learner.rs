//! The one training loop: [`fit`] runs a [`Learner`] (the predictor, the utility model)
//! over seeded epochs of its rows, with AdamW, logging to `metrics.jsonl`, progress, a
//! stop at the first non-finite loss and atomic checkpoints; [`RunDir`] resumes a run
//! from its newest checkpoint, dropping the log lines written after it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::checkpoint::{self, RunState};
use crate::data::epoch_order;
use crate::optimizer::AdamW;
use crate::progress::Progress;

/// The longest training time between two checkpoints, whatever `checkpoint_every` says,
/// so that a killed run loses at most this much.
pub const CHECKPOINT_INTERVAL: Duration = Duration::from_secs(300);

/// One step's loss: the scalar to minimise and the terms logged beside it.
pub struct StepLoss {
    /// The total loss, a scalar tensor with a gradient graph.
    pub total: Tensor,
    /// Logged terms (name, value), e.g. the loss's parts.
    pub terms: serde_json::Map<String, serde_json::Value>,
}

/// A model that [`fit`] trains. Its loss must be a mean over the rows it is given, so
/// that a batch's gradient is the row-weighted mean of its micro-batches'.
pub trait Learner: Sync {
    /// The run's settings, saved with every checkpoint.
    type Config: Serialize;
    /// What the log calls the total loss (`loss`, `irl_loss`).
    const LOSS: &'static str;
    /// What a row of the training set is (`scenes`, `pairs`), for the log's rate.
    const ROWS: &'static str;

    /// The settings saved with checkpoints.
    fn config(&self) -> &Self::Config;
    /// The loss of step `step` (1-based) on the training rows `rows` (a micro-batch).
    fn loss(&self, step: usize, rows: &[usize]) -> anyhow::Result<StepLoss>;
    /// Rows per micro-batch: a step's batch is cut into micro-batches of this many rows,
    /// whose losses and gradients are computed in parallel (rayon) and summed in order,
    /// so that the result does not depend on the number of threads. By default, the
    /// whole batch at once.
    fn micro_batch(&self) -> usize {
        usize::MAX
    }
    /// The learning rate of step `step`.
    fn learning_rate(&self, step: usize) -> f64;
    /// The global gradient-norm clip (0: none).
    fn grad_clip(&self) -> f64;
    /// Whether step `step` of a run stopping at `last_step` writes a log line.
    fn logs(&self, step: usize, last_step: usize) -> bool;
    /// The rows of the next step's batch, for a learner that draws its own (from a
    /// stream); `None` (the default): [`fit`] takes them from the seeded epoch order.
    fn draw_batch(&mut self) -> anyhow::Result<Option<Vec<usize>>> {
        Ok(None)
    }
    /// What a checkpoint must hold for a resumed run to draw the same batches after it
    /// (a stream's state); `None` (the default) when the epoch order is all it needs.
    fn data_state(&self) -> anyhow::Result<Option<serde_json::Value>> {
        Ok(None)
    }
    /// Whether [`Learner::after_step`] evaluates the model at step `step` (it then runs
    /// with the optimiser's weight average in place, where one is kept). By default, never.
    fn evaluates(&self, _step: usize, _last_step: usize) -> bool {
        false
    }
    /// Work after step `step`'s update, before its checkpoint (validation), logging to `log`.
    fn after_step(&mut self, _step: usize, _last_step: usize, _log: &Path) -> anyhow::Result<()> {
        Ok(())
    }
}

/// How far [`fit`] runs and how it draws its batches.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    /// Steps already done (from the checkpoint resumed; 0 for a fresh run).
    pub steps_done: usize,
    /// The last step to run in this invocation.
    pub last_step: usize,
    /// Rows in the training set.
    pub n_rows: usize,
    /// Rows per step (at most `n_rows` are used).
    pub batch_size: usize,
    /// Seed of the epochs' order.
    pub seed: u64,
    /// Checkpoint every this many steps (and at `last_step`).
    pub checkpoint_every: usize,
}

/// What [`fit`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSummary {
    /// The loss of the first step run in this invocation (NaN when none ran).
    pub first_loss: f32,
    /// The loss of the last step.
    pub last_loss: f32,
}

/// A run directory being trained in, and the checkpoint it resumes from.
pub struct RunDir {
    /// The directory.
    pub path: PathBuf,
    resume_from: Option<PathBuf>,
    /// The directory whose `config.json` holds the settings to continue with: the
    /// checkpoint, or (a run stopped before its first checkpoint) the run directory.
    saved_config: Option<PathBuf>,
}

impl RunDir {
    /// Creates `path` if needed. A fresh run (`resume` false) refuses a directory that
    /// holds a checkpoint, so that a finished or interrupted run is never overwritten,
    /// unless `overwrite` asks to remove it.
    /// With `resume`, finds the newest complete checkpoint; a run stopped before its first
    /// checkpoint starts again from step 0 with its saved `config.json`, and says so; a
    /// directory with neither is an error.
    pub fn open(path: &Path, resume: bool, overwrite: bool) -> anyhow::Result<Self> {
        if resume && overwrite {
            bail!("--resume and --overwrite: choose one");
        }
        if overwrite {
            checkpoint::remove(path).context("--overwrite")?;
        }
        let found = checkpoint::latest(path);
        if !resume {
            if let Some(found) = &found {
                let step = checkpoint::load_state(found).map_or("?".to_string(), |s| s.step.to_string());
                bail!(
                    "{} holds a run (checkpoint at step {step}); continue it with --resume, start it again with --overwrite, or choose another --out",
                    path.display()
                );
            }
        }
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        let (resume_from, saved_config) = match (resume, found) {
            (false, _) => (None, None),
            (true, Some(found)) => (Some(found.clone()), Some(found)),
            (true, None) if path.join("config.json").is_file() => {
                eprintln!(
                    "--resume: {} has no checkpoint yet (stopped before the first); starting from step 0 with its config.json",
                    path.display()
                );
                (None, Some(path.to_path_buf()))
            }
            (true, None) => bail!("--resume: {} has no checkpoint", path.display()),
        };
        Ok(Self { path: path.to_path_buf(), resume_from, saved_config })
    }

    /// The settings saved by the run being resumed (`None` for a fresh run).
    pub fn saved_config<T: DeserializeOwned>(&self) -> anyhow::Result<Option<T>> {
        self.saved_config.as_deref().map(checkpoint::load_any_config).transpose()
    }

    /// The run's log, `metrics.jsonl`.
    pub fn log(&self) -> PathBuf {
        self.path.join("metrics.jsonl")
    }

    /// Loads the weights and optimizer state of the checkpoint being resumed and drops the
    /// log lines written after it, or (from step 0) removes an old log. Returns the steps done.
    pub fn restore(&self, map: &mut VarMap, optimizer: &mut AdamW, device: &Device) -> anyhow::Result<RunState> {
        let Some(found) = &self.resume_from else {
            let _ = std::fs::remove_file(self.log());
            return Ok(RunState { step: 0, data: None });
        };
        let state = checkpoint::load(found, map, Some(optimizer), device)?;
        checkpoint::truncate_log(&self.log(), state.step)?;
        eprintln!("resumed from {} at step {}", found.display(), state.step);
        Ok(state)
    }
}

/// Appends one JSON line to a run's `metrics.jsonl`.
pub fn log_line(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{value}").with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Trains `learner` from `schedule.steps_done + 1` to `schedule.last_step`: each epoch a
/// seeded permutation of the rows (the same batches after a resume), one AdamW step per
/// batch, log lines where the learner asks, checkpoints every `checkpoint_every` steps, at
/// the last and at least every [`CHECKPOINT_INTERVAL`]. Stops with an error at a
/// non-finite loss, before its update or checkpoint.
pub fn fit<L: Learner>(
    learner: &mut L,
    run: &RunDir,
    map: &VarMap,
    optimizer: &mut AdamW,
    schedule: &Schedule,
) -> anyhow::Result<FitSummary> {
    let bs = schedule.batch_size.min(schedule.n_rows).max(1);
    let per_epoch = (schedule.n_rows / bs).max(1);
    let log = run.log();
    let started = Instant::now();
    let mut last_checkpoint = started;
    let mut progress = Progress::stderr();
    let mut order = (usize::MAX, Vec::new());
    let mut summary = FitSummary { first_loss: f32::NAN, last_loss: f32::NAN };
    for step in schedule.steps_done + 1..=schedule.last_step {
        let rows = match learner.draw_batch()? {
            Some(rows) => rows,
            None => {
                let epoch = (step - 1) / per_epoch;
                if order.0 != epoch {
                    order = (epoch, epoch_order(schedule.n_rows, schedule.seed, epoch as u64));
                }
                let pos = (step - 1) % per_epoch;
                order.1[pos * bs..(pos + 1) * bs].to_vec()
            }
        };
        let loss = batch_gradients(learner, step, &rows)?;
        let value = loss.value;
        if !value.is_finite() {
            let kept = checkpoint::latest(&run.path)
                .map_or("none was written yet".to_string(), |p| format!("the last good one is {}", p.display()));
            bail!("non-finite loss ({value}) at step {step}; training stopped and no checkpoint was written for it ({kept})");
        }
        let lr = learner.learning_rate(step);
        let grad_norm = optimizer.step(&loss.grads, lr, learner.grad_clip())?;
        if step == schedule.steps_done + 1 {
            summary.first_loss = value;
        }
        summary.last_loss = value;
        if learner.logs(step, schedule.last_step) {
            let elapsed = started.elapsed().as_secs_f64().max(1e-9);
            let done = step - schedule.steps_done;
            let rate = (done * bs) as f64 / elapsed;
            let mut line = loss.terms;
            line.insert("step".into(), step.into());
            line.insert(L::LOSS.into(), f64::from(value).into());
            line.insert("lr".into(), lr.into());
            line.insert("grad_norm".into(), grad_norm.into());
            line.insert(format!("{}_per_s", L::ROWS), rate.into());
            log_line(&log, &serde_json::Value::Object(line))?;
            let eta = (schedule.last_step - step) as f64 * elapsed / done as f64;
            progress.update(&format!(
                "  step {step}/{}  {} {value:.3}  {rate:.0} {}/s  ETA {eta:.0} s",
                schedule.last_step,
                L::LOSS,
                L::ROWS
            ));
        }
        let averaged = learner.evaluates(step, schedule.last_step) && optimizer.swap_average()?;
        let after = learner.after_step(step, schedule.last_step, &log);
        if averaged {
            optimizer.swap_average()?;
        }
        after?;
        let due = step % schedule.checkpoint_every.max(1) == 0 || step == schedule.last_step;
        if due || last_checkpoint.elapsed() >= CHECKPOINT_INTERVAL {
            let state = RunState { step, data: learner.data_state()? };
            checkpoint::save(&run.path, map, optimizer, learner.config(), state)?;
            last_checkpoint = Instant::now();
        }
    }
    progress.finish();
    Ok(summary)
}

/// One step's loss value, logged terms and gradients, summed over its micro-batches.
pub struct BatchGradients {
    /// The batch's loss.
    pub value: f32,
    /// Its logged terms.
    pub terms: serde_json::Map<String, serde_json::Value>,
    /// The gradients of `value`.
    pub grads: GradStore,
}

/// The loss and gradients of the batch `rows`: each micro-batch of
/// [`Learner::micro_batch`] rows weighted by its share of the rows, computed in
/// parallel, then summed in micro-batch order (the same sums on any number of threads).
/// Logged terms are the same weighted means (null where a micro-batch has none).
pub fn batch_gradients<L: Learner>(learner: &L, step: usize, rows: &[usize]) -> anyhow::Result<BatchGradients> {
    let per = learner.micro_batch().clamp(1, rows.len().max(1));
    let n = rows.len().max(1) as f64;
    let parts: Vec<(f64, StepLoss, f32, GradStore)> = rows
        .par_chunks(per)
        .map(|chunk| -> anyhow::Result<_> {
            let weight = chunk.len() as f64 / n;
            let loss = learner.loss(step, chunk)?;
            let value = loss.total.to_scalar::<f32>()?;
            let grads = if weight == 1.0 { loss.total.backward()? } else { (&loss.total * weight)?.backward()? };
            Ok((weight, loss, value, grads))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut parts = parts.into_iter();
    let (weight, first, value, mut grads) = parts.next().context("a batch without rows")?;
    let mut total = weight * f64::from(value);
    let mut terms: serde_json::Map<String, serde_json::Value> =
        first.terms.into_iter().map(|(k, v)| (k, scaled(&v, weight))).collect();
    for (weight, loss, value, more) in parts {
        total += weight * f64::from(value);
        for (key, v) in loss.terms {
            let sum = match (terms.get(&key).and_then(|t| t.as_f64()), v.as_f64()) {
                (Some(a), Some(b)) => serde_json::json!(a + weight * b),
                _ => serde_json::Value::Null,
            };
            terms.insert(key, sum);
        }
        for id in more.get_ids().copied().collect::<Vec<_>>() {
            let g = more.get_id(id).expect("an id the store listed").clone();
            let summed = match grads.get_id(id) {
                Some(acc) => (acc + g)?,
                None => g,
            };
            grads.insert_id(id, summed);
        }
    }
    Ok(BatchGradients { value: total as f32, terms, grads })
}

/// `v * weight` for a number; anything else as it is.
fn scaled(v: &serde_json::Value, weight: f64) -> serde_json::Value {
    match v.as_f64() {
        Some(x) if weight != 1.0 => serde_json::json!(x * weight),
        _ => v.clone(),
    }
}

#[cfg(test)]
mod tests {
    use candle_core::Var;

    use super::*;

    /// Least squares of a linear map `y = x w`: a mean over rows, as [`Learner`] asks.
    struct Squares {
        w: Var,
        x: Vec<[f32; 3]>,
        y: Vec<f32>,
        per: usize,
    }

    impl Learner for Squares {
        type Config = ();
        const LOSS: &'static str = "loss";
        const ROWS: &'static str = "rows";

        fn config(&self) -> &() {
            &()
        }

        fn loss(&self, _step: usize, rows: &[usize]) -> anyhow::Result<StepLoss> {
            let x: Vec<f32> = rows.iter().flat_map(|&r| self.x[r]).collect();
            let y: Vec<f32> = rows.iter().map(|&r| self.y[r]).collect();
            let x = Tensor::from_vec(x, (rows.len(), 3), &Device::Cpu)?;
            let y = Tensor::from_vec(y, (rows.len(), 1), &Device::Cpu)?;
            let total = (x.matmul(self.w.as_tensor())? - y)?.sqr()?.mean_all()?;
            let first = self.x[rows[0]][0];
            let terms = serde_json::json!({ "first_x": first, "none": null });
            let serde_json::Value::Object(terms) = terms else { unreachable!("a JSON object") };
            Ok(StepLoss { total, terms })
        }

        fn micro_batch(&self) -> usize {
            self.per
        }

        fn learning_rate(&self, _step: usize) -> f64 {
            0.1
        }

        fn grad_clip(&self) -> f64 {
            0.0
        }

        fn logs(&self, _step: usize, _last_step: usize) -> bool {
            true
        }
    }

    #[test]
    fn micro_batches_sum_to_the_whole_batch_gradient() {
        let w = Var::from_tensor(&Tensor::new(&[[0.5f32], [-1.0], [2.0]], &Device::Cpu).unwrap()).unwrap();
        let x: Vec<[f32; 3]> = (0..7).map(|i| [i as f32, 1.0 - 0.3 * i as f32, (i * i) as f32 * 0.1]).collect();
        let y: Vec<f32> = (0..7).map(|i| (i as f32).sin()).collect();
        let rows: Vec<usize> = vec![6, 0, 3, 5, 1, 2, 4];
        // The mean squared error's gradient written out: 2/n sum_r (x_r w - y_r) x_r.
        let wv = [0.5f64, -1.0, 2.0];
        let mut expected = [0.0f64; 3];
        let mut loss = 0.0f64;
        for &r in &rows {
            let e = (0..3).map(|j| f64::from(x[r][j]) * wv[j]).sum::<f64>() - f64::from(y[r]);
            loss += e * e / 7.0;
            for j in 0..3 {
                expected[j] += 2.0 * e * f64::from(x[r][j]) / 7.0;
            }
        }
        for per in [1, 2, 3, 7, usize::MAX] {
            let learner = Squares { w: w.clone(), x: x.clone(), y: y.clone(), per };
            let got = batch_gradients(&learner, 1, &rows).unwrap();
            let g = got.grads.get(w.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            for j in 0..3 {
                let tol = 1e-5 * expected[j].abs().max(1.0);
                assert!((f64::from(g[j]) - expected[j]).abs() < tol, "per {per}: {g:?} against {expected:?}");
            }
            assert!((f64::from(got.value) - loss).abs() < 1e-5 * loss, "per {per}: {} against {loss}", got.value);
            // Terms are the rows-weighted means of the micro-batches' (first rows 6, 0, 3, ...).
            let first_x: Vec<f64> = rows.chunks(per.min(7)).map(|c| f64::from(x[c[0]][0])).collect();
            let weights: Vec<f64> = rows.chunks(per.min(7)).map(|c| c.len() as f64 / 7.0).collect();
            let mean: f64 = first_x.iter().zip(&weights).map(|(a, b)| a * b).sum();
            let logged = got.terms["first_x"].as_f64().unwrap();
            assert!((logged - mean).abs() < 1e-9, "per {per}: {logged} against {mean}");
            assert!(got.terms["none"].is_null());
        }
    }
}
