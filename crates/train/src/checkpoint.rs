//! Checkpoints: `RUN_DIR/checkpoint/` holds `weights.safetensors`, `optimizer.safetensors`,
//! `state.json` and `config.json`. A new one is written to a temporary directory and
//! swapped in by renames, so a crash leaves either the old or the new one complete.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use candle_core::Device;
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::config::TrainConfig;
use super::optimizer::AdamW;

/// Where a run is in its schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunState {
    /// Optimiser steps done.
    pub step: usize,
}

fn dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

/// Writes a checkpoint of the run (`cfg`: the run's resolved config, saved beside the weights).
pub fn save(run: &Path, map: &VarMap, optimizer: &AdamW, cfg: &impl Serialize, state: RunState) -> anyhow::Result<()> {
    let tmp = run.join(".checkpoint.tmp");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let write = || -> anyhow::Result<()> {
        map.save(tmp.join("weights.safetensors"))?;
        candle_core::safetensors::save(&optimizer.state(), tmp.join("optimizer.safetensors"))?;
        std::fs::write(tmp.join("state.json"), serde_json::to_string_pretty(&state)?)?;
        std::fs::write(tmp.join("config.json"), serde_json::to_string_pretty(cfg)?)?;
        for f in ["weights.safetensors", "optimizer.safetensors", "state.json", "config.json"] {
            std::fs::File::open(tmp.join(f))?.sync_all()?;
        }
        Ok(())
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e.context(format!("writing a checkpoint in {}", run.display())));
    }
    install_dir(&tmp, &dir(run))
}

/// Swaps the complete directory `tmp` in as `dest` by renames (the old `dest` moved to
/// `dest.old` first and removed last), so that a crash leaves a complete `dest` or
/// `dest.old`.
pub fn install_dir(tmp: &Path, dest: &Path) -> anyhow::Result<()> {
    let mut old = dest.as_os_str().to_owned();
    old.push(".old");
    let old = PathBuf::from(old);
    let _ = std::fs::remove_dir_all(&old);
    if dest.exists() {
        std::fs::rename(dest, &old).with_context(|| format!("moving {} aside", dest.display()))?;
    }
    std::fs::rename(tmp, dest).with_context(|| format!("installing {}", dest.display()))?;
    let _ = std::fs::remove_dir_all(&old);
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
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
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
    nashformer_scene::write_atomically(path, |mut f| std::io::Write::write_all(&mut f, kept.as_bytes()))?;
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
    }
    Ok(state)
}
