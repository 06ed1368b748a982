//! The game module's utility model, trained with the IRL loss on logged trajectories
//! (what `nashformer train-utility` runs), saved and loaded.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_game::features::{logged_pairs, STATE_DIM};
use nashformer_game::{UtilityConfig, UtilityModel};
use nashformer_scene::{ReadOptions, ScenarioReader};

use crate::checkpoint::write_dir;
use crate::init::deterministic_init;
use crate::learner::{fit, log_line, Learner, RunDir, Schedule, StepLoss};
use crate::optimizer::AdamW;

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

/// Writes the model atomically as `out/utility/` (`weights.safetensors`, `config.json`).
pub fn save_utility(out: &Path, map: &VarMap, cfg: &UtilityConfig) -> anyhow::Result<()> {
    write_dir(&out.join("utility"), |tmp| {
        map.save(tmp.join("weights.safetensors"))?;
        std::fs::write(tmp.join("config.json"), serde_json::to_string_pretty(cfg)?)?;
        Ok(())
    })
    .with_context(|| format!("writing the utility model in {}", out.display()))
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
    /// The model (hidden width, action grid) of a new run; a resumed run keeps its own.
    pub utility: UtilityConfig,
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
    /// Start again in `out`, removing the run there.
    pub overwrite: bool,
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
    if !(job.learning_rate.is_finite() && job.learning_rate > 0.0) {
        bail!("--learning-rate {}: must be a positive number", job.learning_rate);
    }
    job.utility.check()?;
    let device = Device::Cpu;
    let (x, u) = pairs(&job.data)?;
    let n = u.len() / 2;
    if n == 0 {
        bail!("no vehicle with three consecutive observed steps in the data");
    }
    let run = RunDir::open(&job.out, job.resume, job.overwrite)?;
    let run_cfg = match run.saved_config::<UtilityRunConfig>()? {
        Some(saved) => saved,
        None => UtilityRunConfig {
            utility: job.utility.clone(),
            steps: job.steps,
            batch_size: job.batch_size,
            learning_rate: job.learning_rate,
            seed: job.seed,
        },
    };
    let cfg = run_cfg.utility.clone();
    // A resumed run's saved model (it may come from elsewhere).
    cfg.check()?;
    eprintln!("training the utility model on {n} logged (state, action) pairs");
    let mut map = VarMap::new();
    let model = UtilityModel::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    deterministic_init(&map, run_cfg.seed)?;
    let mut optimizer = AdamW::new(&map, 0.0)?;
    let steps_done = run.restore(&mut map, &mut optimizer, &device)?.step;
    let actions: Vec<f32> = u.chunks(2).flat_map(|a| cfg.clamp([a[0], a[1]])).collect();
    let schedule = Schedule {
        steps_done,
        last_step: job.max_steps.map_or(run_cfg.steps, |m| m.min(run_cfg.steps)),
        n_rows: n,
        batch_size: run_cfg.batch_size,
        seed: run_cfg.seed,
        checkpoint_every: job.checkpoint_every,
    };
    let mut learner = Utility { model: &model, cfg: &run_cfg, states: &x, actions: &actions, device: &device };
    let fitted = fit(&mut learner, &run, &map, &mut optimizer, &schedule)?;
    let summary =
        UtilitySummary { pairs: n, first_loss: fitted.first_loss, last_loss: fitted.last_loss, held_out: None };
    if schedule.last_step < run_cfg.steps {
        eprintln!("stopped at step {} of {} (--max-steps); continue with --resume", schedule.last_step, run_cfg.steps);
        return Ok(summary);
    }
    let held_out = held_out_likelihood(&model, &job.val, &run.log(), &device)?;
    save_utility(&job.out, &map, &cfg)?;
    Ok(UtilitySummary { held_out, ..summary })
}

/// The held-out log-likelihood of logged actions and of actions with 1.5 m/s^2 more
/// acceleration, logged to `log`; `None` without held-out pairs.
fn held_out_likelihood(
    model: &UtilityModel,
    files: &[PathBuf],
    log: &Path,
    device: &Device,
) -> anyhow::Result<Option<[f32; 2]>> {
    if files.is_empty() {
        return Ok(None);
    }
    let (vx, vu) = pairs(files)?;
    if vu.is_empty() {
        return Ok(None);
    }
    let logged = mean_log_likelihood(model, &vx, &vu, [0.0, 0.0], device)?;
    let perturbed = mean_log_likelihood(model, &vx, &vu, [1.5, 0.0], device)?;
    let line = serde_json::json!({ "validation": { "pairs": vu.len() / 2, "logged_log_likelihood": logged, "perturbed_log_likelihood": perturbed } });
    log_line(log, &line)?;
    eprintln!("held-out log-likelihood: logged {logged:.3}, accel +1.5 m/s^2 {perturbed:.3}");
    Ok(Some([logged, perturbed]))
}

/// The utility model as [`fit`] trains it: the IRL loss on batches of logged (state,
/// action) pairs, a constant learning rate, the gradient norm clipped to 1.
struct Utility<'a> {
    model: &'a UtilityModel,
    cfg: &'a UtilityRunConfig,
    /// `[n, STATE_DIM]` states, flat.
    states: &'a [f32],
    /// `[n, 2]` actions clamped to the model's grid, flat.
    actions: &'a [f32],
    device: &'a Device,
}

impl Learner for Utility<'_> {
    type Config = UtilityRunConfig;
    const LOSS: &'static str = "irl_loss";
    const ROWS: &'static str = "pairs";

    fn config(&self) -> &UtilityRunConfig {
        self.cfg
    }

    fn loss(&self, _step: usize, rows: &[usize]) -> anyhow::Result<StepLoss> {
        let x: Vec<f32> =
            rows.iter().flat_map(|&r| &self.states[r * STATE_DIM..(r + 1) * STATE_DIM]).copied().collect();
        let u: Vec<f32> = rows.iter().flat_map(|&r| &self.actions[2 * r..2 * r + 2]).copied().collect();
        let n = rows.len();
        let total = self
            .model
            .irl_loss(&Tensor::from_vec(x, (n, STATE_DIM), self.device)?, &Tensor::from_vec(u, (n, 2), self.device)?)?;
        Ok(StepLoss { total, terms: serde_json::Map::new() })
    }

    fn learning_rate(&self, _step: usize) -> f64 {
        self.cfg.learning_rate
    }

    fn grad_clip(&self) -> f64 {
        1.0
    }

    fn logs(&self, step: usize, last_step: usize) -> bool {
        step == 1 || step % 20 == 0 || step == last_step
    }
}
