//! The game module's utility model, trained with the IRL loss on logged trajectories
//! (what `nashformer train-utility` runs), saved and loaded.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_game::features::{logged_pairs, STATE_DIM};
use nashformer_game::{UtilityConfig, UtilityModel};
use nashformer_scene::{ReadOptions, ScenarioReader};

use crate::checkpoint;
use crate::data::epoch_order;
use crate::init::deterministic_init;
use crate::optimizer::AdamW;
use crate::predictor::log_line;

/// The settings of a utility run, saved with its checkpoints.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UtilityRunConfig {
    /// The model.
    pub utility: UtilityConfig,
    /// Optimiser steps.
    pub steps: usize,
    /// (state, action) pairs per step.
    pub batch_size: usize,
    /// AdamW learning rate.
    pub learning_rate: f64,
    /// Seed of the initialisation and the data order.
    pub seed: u64,
}

fn pairs(files: &[PathBuf]) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
    let (mut x, mut u) = (Vec::new(), Vec::new());
    for file in files {
        for scenario in ScenarioReader::open(file, ReadOptions::default())? {
            let (sx, su) = logged_pairs(&scenario?, 0.1);
            x.extend(sx);
            u.extend(su);
        }
    }
    Ok((x, u))
}

/// Mean log density of the actions (shifted by `perturb`, clamped to the grid).
fn mean_log_likelihood(
    model: &UtilityModel,
    x: &[f32],
    u: &[f32],
    perturb: [f32; 2],
    device: &Device,
) -> anyhow::Result<f32> {
    let n = u.len() / 2;
    let shifted: Vec<f32> =
        u.chunks(2).flat_map(|a| model.config().clamp([a[0] + perturb[0], a[1] + perturb[1]])).collect();
    let xs = Tensor::from_slice(x, (n, STATE_DIM), device)?;
    let us = Tensor::from_vec(shifted, (n, 2), device)?;
    Ok(model.advantage(&xs, &us)?.mean_all()?.to_scalar::<f32>()?)
}

/// Writes the model atomically as `out/utility/`.
pub fn save_utility(out: &Path, map: &VarMap, cfg: &UtilityConfig) -> anyhow::Result<()> {
    let tmp = out.join(".utility.tmp");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp)?;
    map.save(tmp.join("weights.safetensors"))?;
    std::fs::write(tmp.join("config.json"), serde_json::to_string_pretty(cfg)?)?;
    let dest = out.join("utility");
    let old = out.join("utility.old");
    let _ = std::fs::remove_dir_all(&old);
    if dest.exists() {
        std::fs::rename(&dest, &old)?;
    }
    std::fs::rename(&tmp, &dest).with_context(|| format!("installing {}", dest.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Loads a model saved by `train-utility` (the run directory or its `utility/`).
pub fn load_utility(dir: &Path, device: &Device) -> anyhow::Result<(UtilityModel, VarMap)> {
    let dir = if dir.join("utility").is_dir() { dir.join("utility") } else { dir.to_path_buf() };
    let text = std::fs::read_to_string(dir.join("config.json"))
        .with_context(|| format!("{}: no utility config.json", dir.display()))?;
    let cfg: UtilityConfig =
        serde_json::from_str(&text).with_context(|| format!("{}: bad utility config", dir.display()))?;
    let mut map = VarMap::new();
    let model = UtilityModel::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, device))?;
    map.load(dir.join("weights.safetensors")).with_context(|| format!("loading {}", dir.display()))?;
    Ok((model, map))
}

/// A utility-model training job, resolved.
#[derive(Debug, Clone)]
pub struct UtilityJob {
    /// Training files.
    pub data: Vec<PathBuf>,
    /// Held-out files (may be empty).
    pub val: Vec<PathBuf>,
    /// Output directory.
    pub out: PathBuf,
    /// Optimiser steps.
    pub steps: usize,
    /// (state, action) pairs per step.
    pub batch_size: usize,
    /// AdamW learning rate.
    pub learning_rate: f64,
    /// Seed of the initialisation and the data order.
    pub seed: u64,
    /// Continue from the checkpoint in `out` (its saved settings replace these).
    pub resume: bool,
    /// Checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Stop after this many steps in all (checkpoint only, no installed model).
    pub max_steps: Option<usize>,
}

/// What a utility training run measured.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct UtilitySummary {
    /// Training (state, action) pairs.
    pub pairs: usize,
    /// IRL loss of the first step this invocation ran (after the checkpoint when resumed).
    pub first_loss: f32,
    /// IRL loss of the last step.
    pub last_loss: f32,
    /// Held-out mean log-likelihood of the logged actions and of actions with 1.5 m/s^2
    /// more acceleration (when held-out files were given).
    pub held_out: Option<[f32; 2]>,
}

/// Trains the utility model with the IRL loss and writes it atomically to `out/utility/`.
pub fn train_utility(job: &UtilityJob) -> anyhow::Result<UtilitySummary> {
    if job.steps == 0 || job.batch_size == 0 || job.max_steps == Some(0) {
        bail!("--steps, --batch-size and --max-steps must be at least 1");
    }
    let device = Device::Cpu;
    let (x, u) = pairs(&job.data)?;
    let n = u.len() / 2;
    if n == 0 {
        bail!("no vehicle with three consecutive observed steps in the data");
    }
    std::fs::create_dir_all(&job.out).with_context(|| format!("creating {}", job.out.display()))?;
    let resume_from = if job.resume {
        Some(
            checkpoint::latest(&job.out)
                .with_context(|| format!("--resume: {} has no checkpoint", job.out.display()))?,
        )
    } else {
        None
    };
    let run_cfg = match &resume_from {
        Some(found) => checkpoint::load_any_config::<UtilityRunConfig>(found)?,
        None => UtilityRunConfig {
            utility: UtilityConfig::default(),
            steps: job.steps,
            batch_size: job.batch_size,
            learning_rate: job.learning_rate,
            seed: job.seed,
        },
    };
    let cfg = run_cfg.utility.clone();
    eprintln!("training the utility model on {n} logged (state, action) pairs");
    let mut map = VarMap::new();
    let model = UtilityModel::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    deterministic_init(&map, run_cfg.seed)?;
    let mut optimizer = AdamW::new(&map, 0.0)?;
    let clamped: Vec<f32> = u.chunks(2).flat_map(|a| cfg.clamp([a[0], a[1]])).collect();
    let bs = run_cfg.batch_size.min(n);
    let per_epoch = (n / bs).max(1);
    let metrics = job.out.join("metrics.jsonl");
    let mut first_step = 1;
    match &resume_from {
        Some(found) => {
            let state = checkpoint::load(found, &mut map, Some(&mut optimizer), &device)?;
            checkpoint::truncate_log(&metrics, state.step)?;
            eprintln!("resumed from {} at step {}", found.display(), state.step);
            first_step = state.step + 1;
        }
        None => {
            let _ = std::fs::remove_file(&metrics);
        }
    }
    let started = Instant::now();
    let mut progress = crate::progress::Progress::stderr();
    let mut order = Vec::new();
    let (mut first_loss, mut last_loss) = (f32::NAN, f32::NAN);
    let last_step = job.max_steps.map_or(run_cfg.steps, |m| m.min(run_cfg.steps));
    for step in first_step..=last_step {
        if order.is_empty() || (step - 1) % per_epoch == 0 {
            order = epoch_order(n, run_cfg.seed, ((step - 1) / per_epoch) as u64);
        }
        let pos = (step - 1) % per_epoch;
        let rows = &order[pos * bs..(pos + 1) * bs];
        let bx: Vec<f32> = rows.iter().flat_map(|&r| x[r * STATE_DIM..(r + 1) * STATE_DIM].iter().copied()).collect();
        let bu: Vec<f32> = rows.iter().flat_map(|&r| clamped[2 * r..2 * r + 2].iter().copied()).collect();
        let loss = model
            .irl_loss(&Tensor::from_vec(bx, (bs, STATE_DIM), &device)?, &Tensor::from_vec(bu, (bs, 2), &device)?)?;
        let value = loss.to_scalar::<f32>()?;
        if !value.is_finite() {
            bail!("non-finite IRL loss at step {step}; no model was written for it");
        }
        optimizer.step(&loss, run_cfg.learning_rate, 1.0)?;
        if step == first_step {
            first_loss = value;
        }
        last_loss = value;
        if step == 1 || step % 20 == 0 || step == run_cfg.steps {
            let done = (step + 1 - first_step) * bs;
            let line = serde_json::json!({ "step": step, "irl_loss": value, "pairs_per_s": done as f64 / started.elapsed().as_secs_f64() });
            log_line(&metrics, &line)?;
            progress.update(&format!("  step {step}/{}  IRL loss {value:.3}", run_cfg.steps));
        }
        if step % job.checkpoint_every.max(1) == 0 || step == last_step {
            checkpoint::save(&job.out, &map, &optimizer, &run_cfg, checkpoint::RunState { step })?;
        }
    }
    progress.finish();
    if last_step < run_cfg.steps {
        eprintln!("stopped at step {last_step} of {} (--max-steps); continue with --resume", run_cfg.steps);
        return Ok(UtilitySummary { pairs: n, first_loss, last_loss, held_out: None });
    }
    let mut held_out = None;
    if !job.val.is_empty() {
        let (vx, vu) = pairs(&job.val)?;
        if !vu.is_empty() {
            let logged = mean_log_likelihood(&model, &vx, &vu, [0.0, 0.0], &device)?;
            let perturbed = mean_log_likelihood(&model, &vx, &vu, [1.5, 0.0], &device)?;
            let line = serde_json::json!({ "validation": { "pairs": vu.len() / 2, "logged_log_likelihood": logged, "perturbed_log_likelihood": perturbed } });
            log_line(&metrics, &line)?;
            eprintln!("held-out log-likelihood: logged {logged:.3}, accel +1.5 m/s^2 {perturbed:.3}");
            held_out = Some([logged, perturbed]);
        }
    }
    save_utility(&job.out, &map, &cfg)?;
    Ok(UtilitySummary { pairs: n, first_loss, last_loss, held_out })
}
