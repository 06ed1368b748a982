//! Checkpoints: `RUN_DIR/checkpoint/` holds `weights.safetensors`, `optimizer.safetensors`,
//! `state.json`, `config.json` and, for a run that averages its weights,
//! `average.safetensors` (the weights it is evaluated with). A new one is written to a
//! temporary directory and swapped in by renames, so a crash leaves either the old or the
//! new one complete.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use candle_core::Device;
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::config::TrainConfig;
use super::optimizer::AdamW;

/// Where a run is in its schedule.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunState {
    /// Optimiser steps done.
    pub step: usize,
    /// Where the training data's stream stands, for runs that stream it
    /// ([`crate::stream::StreamState`]); absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<serde_json::Value>,
}

/// The averaged weights' file in a checkpoint (same names as `weights.safetensors`).
pub const AVERAGE_FILE: &str = "average.safetensors";

fn dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

/// Writes a checkpoint of the run (`cfg`: the run's resolved config, saved beside the weights).
pub fn save(run: &Path, map: &VarMap, optimizer: &AdamW, cfg: &impl Serialize, state: RunState) -> anyhow::Result<()> {
    write_dir(&dir(run), |tmp| {
        map.save(tmp.join("weights.safetensors"))?;
        candle_core::safetensors::save(&optimizer.state()?, tmp.join("optimizer.safetensors"))?;
        if let Some(average) = optimizer.average() {
            candle_core::safetensors::save(&average, tmp.join(AVERAGE_FILE))?;
        }
        std::fs::write(tmp.join("state.json"), serde_json::to_string_pretty(&state)?)?;
        std::fs::write(tmp.join("config.json"), serde_json::to_string_pretty(cfg)?)?;
        Ok(())
    })
    .with_context(|| format!("writing a checkpoint in {}", run.display()))
}

/// Writes the directory `dest` atomically: `write` fills a temporary `.NAME.tmp` beside
/// it, every file there is synced, and the whole is swapped in by renames (the old `dest`
/// moved to `dest.old` first and removed last), so that a crash leaves a complete `dest`
/// or `dest.old`. A failed write removes the temporary directory and leaves `dest` as it was.
pub fn write_dir(dest: &Path, write: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (tmp, old) = (dest.with_file_name(format!(".{name}.tmp")), dest.with_file_name(format!("{name}.old")));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let filled = write(&tmp).and_then(|()| {
        for entry in std::fs::read_dir(&tmp)? {
            std::fs::File::open(entry?.path())?.sync_all()?;
        }
        Ok(())
    });
    if let Err(e) = filled {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let _ = std::fs::remove_dir_all(&old);
    if dest.exists() {
        std::fs::rename(dest, &old).with_context(|| format!("moving {} aside", dest.display()))?;
    }
    std::fs::rename(&tmp, dest).with_context(|| format!("installing {}", dest.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Removes a run's checkpoints (the current one, the previous one and an unfinished
/// write), for a run started again in the same directory.
pub fn remove(run: &Path) -> anyhow::Result<()> {
    for d in [dir(run), run.join("checkpoint.old"), run.join(".checkpoint.tmp")] {
        if d.exists() {
            std::fs::remove_dir_all(&d).with_context(|| format!("removing {}", d.display()))?;
        }
    }
    Ok(())
}

/// The newest complete checkpoint directory of a run, if any.
pub fn latest(run: &Path) -> Option<PathBuf> {
    [dir(run), run.join("checkpoint.old")]
        .into_iter()
        .find(|d| d.join("state.json").is_file() && d.join("weights.safetensors").is_file())
}

/// The training config saved with a checkpoint.
pub fn load_config(checkpoint: &Path) -> anyhow::Result<TrainConfig> {
    load_any_config(checkpoint)
}

/// The config (of any run kind) saved with a checkpoint.
pub fn load_any_config<T: serde::de::DeserializeOwned>(checkpoint: &Path) -> anyhow::Result<T> {
    let path = checkpoint.join("config.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not this run's config", path.display()))
}

/// Drops the lines of a `metrics.jsonl` logged after `step` (by a run that died before its
/// next checkpoint), so that a resumed run does not log them twice.
pub fn truncate_log(path: &Path, step: usize) -> anyhow::Result<()> {
    copy_log(path, path, step)
}

/// Writes the lines of the `metrics.jsonl` at `from` logged up to `step` to `to`
/// atomically (`from` may be `to`); a missing log is nothing to copy.
fn copy_log(from: &Path, to: &Path, step: usize) -> anyhow::Result<()> {
    let Ok(text) = std::fs::read_to_string(from) else { return Ok(()) };
    let kept: String = text
        .lines()
        .filter(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["step"].as_u64())
                .is_some_and(|s| s as usize <= step)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    nashformer_scene::write_atomically(to, |mut f| std::io::Write::write_all(&mut f, kept.as_bytes()))?;
    Ok(())
}

/// The run state (the step) saved with a checkpoint.
pub fn load_state(checkpoint: &Path) -> anyhow::Result<RunState> {
    let path = checkpoint.join("state.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: bad state.json", checkpoint.display()))
}

/// Loads weights (into an already-built model's `map`), optimizer state and run state.
pub fn load(
    checkpoint: &Path,
    map: &mut VarMap,
    optimizer: Option<&mut AdamW>,
    device: &Device,
) -> anyhow::Result<RunState> {
    map.load(checkpoint.join("weights.safetensors"))
        .with_context(|| format!("loading weights from {}", checkpoint.display()))?;
    let state = load_state(checkpoint)?;
    if let Some(opt) = optimizer {
        let tensors = candle_core::safetensors::load(checkpoint.join("optimizer.safetensors"), device)
            .with_context(|| format!("loading optimizer state from {}", checkpoint.display()))?;
        if let Err(e) = opt.load_state(&tensors, state.step) {
            bail!("{}: {e}", checkpoint.display());
        }
        if opt.keeps_average() && state.step > 0 {
            let path = checkpoint.join(AVERAGE_FILE);
            if !path.is_file() {
                bail!(
                    "{}: the run averages its weights (optim.average_fraction) but has no {AVERAGE_FILE}",
                    checkpoint.display()
                );
            }
            let saved = candle_core::safetensors::load(&path, device)
                .with_context(|| format!("loading the weight average from {}", path.display()))?;
            if let Err(e) = opt.load_average(&saved) {
                bail!("{}: {e}", path.display());
            }
        }
    }
    Ok(state)
}

/// Loads the averaged weights of a checkpoint into `map` where it has them (a run with
/// `optim.average_fraction`); returns whether it did. `map` is left as it was otherwise.
pub fn load_average(checkpoint: &Path, map: &mut VarMap) -> anyhow::Result<bool> {
    let path = checkpoint.join(AVERAGE_FILE);
    if !path.is_file() {
        return Ok(false);
    }
    map.load(&path).with_context(|| format!("loading the averaged weights from {}", path.display()))?;
    Ok(true)
}

/// Starts the run `out` where the run `from` stands: a copy of `from`'s newest checkpoint
/// (weights, optimizer moments, step and data position) saved with `cfg`, and `from`'s
/// `metrics.jsonl` up to that step, so that resuming `out` continues the same run under
/// `cfg` (e.g. the coverage loss switched on for a base predictor's last steps, the
/// game-aware predictor of the ablation study). `cfg` may differ from the saved config in
/// the losses, the game module and `optim.steps` (at least the step branched at); the
/// model, the rest of the schedule and the seed (so the data order) must be the same, or
/// the copy would not continue the same run. Refuses an `out` that holds a checkpoint.
/// Returns the step branched at.
pub fn branch(from: &Path, out: &Path, cfg: &TrainConfig) -> anyhow::Result<usize> {
    let Some(source) = latest(from) else {
        bail!("{}: no checkpoint to branch from", from.display());
    };
    if let Some(found) = latest(out) {
        bail!("{} already holds a run ({}); remove it or choose another --out", out.display(), found.display());
    }
    let saved = load_config(&source)?;
    let state = load_state(&source)?;
    let schedule = super::config::OptimConfig { steps: saved.optim.steps, ..cfg.optim.clone() };
    for (differs, what) in [
        (saved.model != cfg.model, "its model differs from this config's"),
        (schedule != saved.optim, "its optimiser settings differ (only `optim.steps` may change)"),
        (saved.seed != cfg.seed, "its seed differs (and with it the data order)"),
    ] {
        if differs {
            bail!("cannot branch from {}: {what}", source.display());
        }
    }
    if cfg.optim.steps < state.step {
        bail!(
            "optim.steps = {} but {} is at step {}: a branch continues from there",
            cfg.optim.steps,
            from.display(),
            state.step
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_dir(&dir(out), |tmp| {
        let average = Some(AVERAGE_FILE).filter(|f| source.join(f).is_file());
        for file in ["weights.safetensors", "optimizer.safetensors", "state.json"].into_iter().chain(average) {
            std::fs::copy(source.join(file), tmp.join(file))
                .with_context(|| format!("copying {}", source.join(file).display()))?;
        }
        std::fs::write(tmp.join("config.json"), serde_json::to_string_pretty(cfg)?)?;
        Ok(())
    })
    .with_context(|| format!("writing the branched checkpoint in {}", out.display()))?;
    copy_log(&from.join("metrics.jsonl"), &out.join("metrics.jsonl"), state.step)?;
    Ok(state.step)
}
