//! Training the joint predictor: data, deterministic initialisation, the optimisation
//! loop, logging, validation and checkpoints.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use nashformer_losses::total_loss;
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig};
use nashformer_model::{endpoint_pair, intention_points, NashFormer};

use crate::checkpoint::{self, RunState};
use crate::config::TrainConfig;
use crate::data::{epoch_order, Dataset};
use crate::evaluation::predictions as evaluate;
use crate::game::{self as coverage};
use crate::init::deterministic_init;
use crate::optimizer::AdamW;
use crate::progress::Progress;

/// What `train` was asked to do, resolved.
pub struct TrainRun {
    /// The configuration (from the checkpoint when resuming).
    pub cfg: TrainConfig,
    /// Training files.
    pub train_files: Vec<PathBuf>,
    /// Validation files.
    pub val_files: Vec<PathBuf>,
    /// Run directory.
    pub out: PathBuf,
    /// Continue from the run directory's checkpoint.
    pub resume: bool,
    /// Stop once this many optimiser steps are done (the schedule still spans `optim.steps`).
    pub max_steps: Option<usize>,
    /// Where the tensors live.
    pub device: Device,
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

/// Mean WOMD headline metrics of the 6 most probable modes on a dataset; how spread the
/// modes are (`top_mode_entropy`: entropy of which mode is the most probable, over the
/// scenes, ln K at most, 0 when one mode always wins; `mode_entropy`: mean entropy of a
/// scene's mode probabilities); and the mean coverage KL when a utility model is given.
pub fn validate(
    model: &NashFormer,
    data: &Dataset,
    batch_size: usize,
    device: &Device,
    coverage: Option<&coverage::GameModule>,
) -> anyhow::Result<serde_json::Value> {
    let mut acc = MetricsAccumulator::new(MotionMetricsConfig::default())?;
    let mut means = coverage::GameMeans::default();
    let cfg = model.config();
    let mut top_counts = vec![0usize; cfg.n_queries];
    let mut entropy_sum = 0.0f64;
    for start in (0..data.len()).step_by(batch_size) {
        let indices: Vec<usize> = (start..(start + batch_size).min(data.len())).collect();
        let (input, _, batch) = data.batch(&indices, cfg, device)?;
        let out = model.forward(&input)?;
        if let Some(cov) = coverage {
            let scenes: Vec<_> =
                indices.iter().map(|&i| (&data.scenarios[i], data.tokens[i].target_track_indices)).collect();
            means.add(cov, &out, &batch, &scenes)?;
        }
        let pred = out.prediction();
        let modes = evaluate::world_modes(&batch, &pred.trajectories, &pred.logits)?;
        for (j, (all, probs)) in modes.into_iter().enumerate() {
            let top = evaluate::top_modes(&probs, evaluate::N_PREDICTIONS);
            top_counts[top[0]] += 1;
            entropy_sum += entropy(probs.iter().map(|&p| f64::from(p)));
            let total: f32 = top.iter().map(|&m| probs[m]).sum();
            let chosen: Vec<_> = top.iter().map(|&m| all[m].clone()).collect();
            let weights: Vec<f32> = top.iter().map(|&m| probs[m] / total.max(1e-12)).collect();
            let i = indices[j];
            evaluate::add_scene(&mut acc, &data.scenarios[i], data.tokens[i].target_track_indices, &chosen, &weights)?;
        }
    }
    let mut metrics = evaluate::headline(&acc.report());
    let n_scenes: usize = top_counts.iter().sum();
    if n_scenes > 0 {
        let shares = top_counts.iter().map(|&c| c as f64 / n_scenes as f64);
        metrics["top_mode_entropy"] = serde_json::json!(entropy(shares));
        metrics["mode_entropy"] = serde_json::json!(entropy_sum / n_scenes as f64);
    }
    if let (Some(kl), Some(equilibria)) = (means.kl(), means.equilibria()) {
        metrics["coverage_kl"] = serde_json::json!(kl);
        metrics["equilibria"] = serde_json::json!(equilibria);
    }
    Ok(metrics)
}

/// Shannon entropy (nats) of a distribution.
fn entropy(p: impl Iterator<Item = f64>) -> f64 {
    p.filter(|&x| x > 0.0).map(|x| -x * x.ln()).sum()
}

/// A trained predictor from a run directory's newest checkpoint, its config and its step.
pub fn load_trained(run: &Path, device: &Device) -> anyhow::Result<(NashFormer, TrainConfig, usize)> {
    let found =
        checkpoint::latest(run).with_context(|| format!("{}: no checkpoint in this run directory", run.display()))?;
    let cfg = checkpoint::load_config(&found)?;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, device))?;
    let state = checkpoint::load(&found, &mut map, None, device)?;
    Ok((model, cfg, state.step))
}

/// Runs (or resumes) training; returns the run directory.
pub fn train_predictor(mut job: TrainRun) -> anyhow::Result<PathBuf> {
    let device = job.device.clone();
    std::fs::create_dir_all(&job.out).with_context(|| format!("creating {}", job.out.display()))?;
    let resume_from = if job.resume {
        let found = checkpoint::latest(&job.out)
            .with_context(|| format!("--resume: {} has no checkpoint", job.out.display()))?;
        job.cfg = checkpoint::load_config(&found)?;
        Some(found)
    } else {
        None
    };
    job.cfg.check()?;
    let train = Dataset::load(&job.train_files, &job.cfg.model)?;
    let val = if job.val_files.is_empty() { None } else { Some(Dataset::load(&job.val_files, &job.cfg.model)?) };
    eprintln!(
        "training on {} scenes ({} without a target pair skipped){}",
        train.len(),
        train.skipped,
        val.as_ref().map_or(String::new(), |v| format!(", validating on {}", v.len()))
    );
    if job.cfg.model.intention_points.is_empty() {
        let pairs: Vec<[f32; 4]> = train.tokens.iter().filter_map(endpoint_pair).collect();
        job.cfg.model.intention_points = intention_points(&pairs, job.cfg.model.n_queries, job.cfg.seed);
        eprintln!("computed {} joint intention points from {} endpoint pairs", job.cfg.model.n_queries, pairs.len());
    }
    let cfg = job.cfg.clone();
    std::fs::write(job.out.join("config.json"), serde_json::to_string_pretty(&cfg)?)?;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    deterministic_init(&map, cfg.seed)?;
    let mut optimizer = AdamW::new(&map, cfg.optim.weight_decay)?;
    let coverage = cfg.game.as_ref().map(coverage::GameModule::load).transpose()?;
    let mut state = RunState { step: 0 };
    if let Some(found) = &resume_from {
        state = checkpoint::load(found, &mut map, Some(&mut optimizer), &device)?;
        eprintln!("resumed from {} at step {}", found.display(), state.step);
    }
    let metrics_path = job.out.join("metrics.jsonl");
    if resume_from.is_some() {
        checkpoint::truncate_log(&metrics_path, state.step)?;
    } else {
        let _ = std::fs::remove_file(&metrics_path);
    }
    let bs = cfg.optim.batch_size.min(train.len());
    let per_epoch = (train.len() / bs).max(1);
    let last_step = job.max_steps.map_or(cfg.optim.steps, |m| m.min(cfg.optim.steps));
    let started = Instant::now();
    let first_step = state.step;
    let mut progress = Progress::stderr();
    while state.step < last_step {
        let step = state.step + 1;
        let epoch = ((step - 1) / per_epoch) as u64;
        let pos = (step - 1) % per_epoch;
        let order = epoch_order(train.len(), cfg.seed, epoch);
        let indices = &order[pos * bs..(pos + 1) * bs];
        let (input, targets, batch) = train.batch(indices, &cfg.model, &device)?;
        let out = model.forward(&input)?;
        let mut loss = total_loss(&out, &targets, &cfg.model.intention_points, &cfg.loss)?;
        let mut coverage_value = None;
        if let Some(cov) = coverage.as_ref().filter(|c| c.cfg.gamma > 0.0) {
            let scenes: Vec<_> =
                indices.iter().map(|&i| (&train.scenarios[i], train.tokens[i].target_track_indices)).collect();
            let l_cov = cov.loss(&out, &batch, &scenes)?;
            coverage_value = Some(l_cov.to_scalar::<f32>()?);
            loss.total = (loss.total + (l_cov * cov.cfg.gamma)?)?;
        }
        let value = loss.total.to_scalar::<f32>()?;
        if !value.is_finite() {
            let kept = checkpoint::latest(&job.out)
                .map_or("none was written yet".to_string(), |p| format!("the last good one is {}", p.display()));
            bail!("non-finite loss ({value}) at step {step}; training stopped and no checkpoint was written for it ({kept})");
        }
        let lr = cfg.optim.learning_rate_at(step);
        let grad_norm = optimizer.step(&loss.total, lr, cfg.optim.grad_clip)?;
        state.step = step;
        let elapsed = started.elapsed().as_secs_f64().max(1e-9);
        let scenes_per_s = ((step - first_step) * bs) as f64 / elapsed;
        if step % cfg.optim.log_every == 0 || step == last_step {
            log_line(
                &metrics_path,
                &serde_json::json!({
                    "step": step, "loss": value, "nll": loss.nll, "classification": loss.classification,
                    "velocity": loss.velocity, "dense": loss.dense, "coverage": coverage_value, "lr": lr, "grad_norm": grad_norm, "scenes_per_s": scenes_per_s,
                }),
            )?;
            let eta = (last_step - step) as f64 * elapsed / (step - first_step) as f64;
            progress.update(&format!(
                "  step {step}/{last_step}  loss {value:.3}  {scenes_per_s:.0} scenes/s  ETA {eta:.0} s"
            ));
        }
        let validate_now = cfg.optim.validate_every > 0 && step % cfg.optim.validate_every == 0;
        if let Some(v) = &val {
            if validate_now || step == last_step {
                let metrics = validate(&model, v, bs, &device, coverage.as_ref())?;
                log_line(&metrics_path, &serde_json::json!({ "step": step, "validation": metrics }))?;
            }
        }
        if step % cfg.optim.checkpoint_every == 0 || step == last_step {
            checkpoint::save(&job.out, &map, &optimizer, &cfg, state)?;
        }
    }
    progress.finish();
    Ok(job.out)
}
