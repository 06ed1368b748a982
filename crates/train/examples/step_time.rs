//! Times candle's forward pass and training step on a batch written by `nashformer
//! export-batch`, with the run's weights: the candle half of `scripts/torch_vs_candle.sh`.
//!
//! `cargo run --release -p nashformer-train --example step_time -- RUN_DIR BATCH [REPEATS]`
//! (threads: `RAYON_NUM_THREADS`, as candle reads it). Prints one JSON object: medians of
//! the forward pass as `eval` runs it (`NashFormer::forward_parallel`, `candle_fwd_ms`), of
//! the whole batch in one pass (`candle_fwd_whole_ms`), of the training step as `train`
//! runs it (forward, loss, backward per micro-batch of `optim.micro_batch` scenes in parallel, AdamW;
//! `candle_step_ms`) and of the same step on the whole batch at once
//! (`candle_step_whole_ms`), of the AdamW update alone within the first
//! (`candle_adamw_ms`), and the peak resident memory (`candle_peak_mb`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_losses::{total_loss, Targets};
use nashformer_model::{ModelInput, NashFormer};
use nashformer_train::checkpoint;
use nashformer_train::config::TrainConfig;
use nashformer_train::learner::{batch_gradients, Learner, StepLoss};
use nashformer_train::optimizer::AdamW;

/// The exported batch, cut into scenes on demand.
struct Exported<'a> {
    model: &'a NashFormer,
    cfg: &'a TrainConfig,
    tensors: std::collections::HashMap<String, Tensor>,
}

impl Exported<'_> {
    /// The input and targets of the contiguous scenes `rows`.
    fn rows(&self, rows: &[usize]) -> anyhow::Result<(ModelInput, Targets)> {
        let (start, n) = (rows[0], rows.len());
        anyhow::ensure!(rows.windows(2).all(|w| w[1] == w[0] + 1), "micro-batches are contiguous rows");
        let views = |name: &str| -> anyhow::Result<Tensor> {
            Ok(self.tensors.get(name).with_context(|| format!("the batch has no {name}"))?.narrow(
                0,
                2 * start,
                2 * n,
            )?)
        };
        let scenes = |name: &str| -> anyhow::Result<Tensor> {
            Ok(self.tensors.get(name).with_context(|| format!("the batch has no {name}"))?.narrow(0, start, n)?)
        };
        let input = ModelInput {
            batch_size: n,
            agents: views("input.agents")?,
            agents_valid: views("input.agents_valid")?,
            map: views("input.map")?,
            map_valid: views("input.map_valid")?,
            token_mask: views("input.token_mask")?,
            token_xy: views("input.token_xy")?,
            local_bias: self.tensors.contains_key("input.local_bias").then(|| views("input.local_bias")).transpose()?,
            other_pose: views("input.other_pose")?,
            target_state: views("input.target_state")?,
        };
        let dense = match self.tensors.contains_key("target.dense_future") {
            true => Some((scenes("target.dense_future")?, scenes("target.dense_valid")?)),
            false => None,
        };
        let targets = Targets { future: scenes("target.future")?, valid: scenes("target.valid")?, dense };
        Ok((input, targets))
    }
}

impl Learner for Exported<'_> {
    type Config = TrainConfig;
    const LOSS: &'static str = "loss";
    const ROWS: &'static str = "scenes";

    fn config(&self) -> &TrainConfig {
        self.cfg
    }

    fn loss(&self, _step: usize, rows: &[usize]) -> anyhow::Result<StepLoss> {
        let (input, targets) = self.rows(rows)?;
        let out = self.model.forward(&input)?;
        let loss = total_loss(&out, &targets, &self.cfg.loss)?;
        Ok(StepLoss { total: loss.total, terms: serde_json::Map::new() })
    }

    fn micro_batch(&self) -> usize {
        self.cfg.optim.micro_batch
    }

    fn learning_rate(&self, _step: usize) -> f64 {
        1e-4
    }

    fn grad_clip(&self) -> f64 {
        self.cfg.optim.grad_clip
    }

    fn logs(&self, _step: usize, _last_step: usize) -> bool {
        false
    }
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn peak_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(args.len() >= 2, "usage: step_time RUN_DIR BATCH [REPEATS]");
    let (run, batch) = (PathBuf::from(&args[0]), PathBuf::from(&args[1]));
    let repeats: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let device = Device::Cpu;
    let found = checkpoint::latest(&run).context("no checkpoint in the run directory")?;
    let cfg = checkpoint::load_config(&found)?;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    checkpoint::load(&found, &mut map, None, &device)?;
    let tensors = candle_core::safetensors::load(&batch, &device)?;
    let b = tensors.get("target.future").context("the batch has no target.future")?.dim(0)?;
    let learner = Exported { model: &model, cfg: &cfg, tensors };
    let rows: Vec<usize> = (0..b).collect();
    let (input, targets) = learner.rows(&rows)?;
    let mut optimizer = AdamW::new(&map, cfg.optim.weight_decay)?;
    let (mut fwd, mut fwd_whole, mut step, mut whole, mut adamw) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..repeats + 2 {
        let t = Instant::now();
        let out = model.forward_parallel(&input)?;
        out.prediction().trajectories.sum_all()?.to_scalar::<f32>()?;
        let f = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let out = model.forward(&input)?;
        out.prediction().trajectories.sum_all()?.to_scalar::<f32>()?;
        let fw = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let grads = batch_gradients(&learner, 1, &rows)?;
        let o = Instant::now();
        optimizer.step(&grads.grads, 1e-4, cfg.optim.grad_clip)?;
        let (s, o) = (t.elapsed().as_secs_f64() * 1e3, o.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let out = model.forward(&input)?;
        let loss = total_loss(&out, &targets, &cfg.loss)?;
        optimizer.step(&loss.total.backward()?, 1e-4, cfg.optim.grad_clip)?;
        let w = t.elapsed().as_secs_f64() * 1e3;
        // The first two rounds warm the allocator and the caches.
        if i >= 2 {
            fwd.push(f);
            fwd_whole.push(fw);
            step.push(s);
            adamw.push(o);
            whole.push(w);
        }
    }
    let threads = std::env::var("RAYON_NUM_THREADS").ok().and_then(|s| s.parse::<usize>().ok());
    println!(
        "{}",
        serde_json::json!({
            "scenes": b,
            "threads": threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
            "micro_batch": cfg.optim.micro_batch,
            "candle_fwd_ms": median(fwd),
            "candle_fwd_whole_ms": median(fwd_whole),
            "candle_step_ms": median(step),
            "candle_step_whole_ms": median(whole),
            "candle_adamw_ms": median(adamw),
            "candle_peak_mb": peak_mb(),
        })
    );
    Ok(())
}
