//! `nashformer analyze --input FILE.json [--bandwidth B]`: the game analysis (Mean
//! Shift modes, nearest-LNE labels, histograms, NES) on predictions from any model.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context};
use nashformer_game::{predicted_histogram, target_histogram, MeanShift};
use nashformer_sampling::{nes, JointSamples};
use serde_json::{json, Value};

/// Arguments of `analyze`.
#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// JSON: `{"bandwidth"?, "rho"?, "n_select"?, "scenes": [{"id", "trajectories": [K][I][T][2], "weights"?: [K], "scores"?: [K]}]}`.
    #[arg(long)]
    input: PathBuf,
    /// Mean Shift bandwidth in metres (overrides the input's; 10 by default).
    #[arg(long)]
    bandwidth: Option<f32>,
    /// A utility model checkpoint to score trajectories that come without scores.
    #[arg(long)]
    utility: Option<PathBuf>,
}

/// A scene's trajectories as a flat `[K, I, T, 2]` array with its sizes, checked for raggedness.
fn trajectories(scene: &str, value: &Value) -> anyhow::Result<(Vec<f32>, usize, usize, usize)> {
    let field = |path: String, why: &str| anyhow!("scene {scene:?}: {path}: {why}");
    let ks = value.as_array().ok_or_else(|| field("trajectories".into(), "must be an array [K][I][T][2]"))?;
    if ks.is_empty() {
        return Err(field("trajectories".into(), "is empty (K = 0)"));
    }
    let (mut n_agents, mut n_steps) = (None, None);
    let mut flat = Vec::new();
    for (k, agents) in ks.iter().enumerate() {
        let agents =
            agents.as_array().ok_or_else(|| field(format!("trajectories[{k}]"), "must be an array of agents"))?;
        if *n_agents.get_or_insert(agents.len()) != agents.len() || agents.is_empty() {
            return Err(field(
                format!("trajectories[{k}]"),
                &format!("has {} agents, expected {}", agents.len(), n_agents.unwrap_or(0)),
            ));
        }
        for (i, steps) in agents.iter().enumerate() {
            let steps = steps
                .as_array()
                .ok_or_else(|| field(format!("trajectories[{k}][{i}]"), "must be an array of steps"))?;
            if *n_steps.get_or_insert(steps.len()) != steps.len() || steps.is_empty() {
                return Err(field(
                    format!("trajectories[{k}][{i}]"),
                    &format!("has {} steps, expected {}", steps.len(), n_steps.unwrap_or(0)),
                ));
            }
            for (t, xy) in steps.iter().enumerate() {
                let path = || format!("trajectories[{k}][{i}][{t}]");
                let xy = xy.as_array().filter(|a| a.len() == 2).ok_or_else(|| field(path(), "must be [x, y]"))?;
                for v in xy {
                    let v = v.as_f64().ok_or_else(|| field(path(), "holds a non-number"))?;
                    if !v.is_finite() {
                        return Err(field(path(), "is not finite"));
                    }
                    flat.push(v as f32);
                }
            }
        }
    }
    Ok((flat, ks.len(), n_agents.unwrap_or(0), n_steps.unwrap_or(0)))
}

fn numbers(scene: &str, name: &str, value: &Value, k: usize) -> anyhow::Result<Vec<f32>> {
    let items = value.as_array().ok_or_else(|| anyhow!("scene {scene:?}: {name}: must be an array of {k} numbers"))?;
    if items.len() != k {
        bail!("scene {scene:?}: {name}: has {} values for {k} trajectories", items.len());
    }
    items
        .iter()
        .enumerate()
        .map(|(i, v)| match v.as_f64() {
            Some(x) if x.is_finite() => Ok(x as f32),
            _ => Err(anyhow!("scene {scene:?}: {name}[{i}]: must be a finite number")),
        })
        .collect()
}

/// Scores from the utility model: the scene names its scenario (`scenario_file`,
/// `scenario_id`) and its trajectories are both targets' world positions at the `T` steps
/// after the current one, `dt` (0.1 by default) s apart.
fn score_with_utility(
    model: &nashformer_game::UtilityModel,
    id: &str,
    scene: &Value,
    flat: &[f32],
    k: usize,
    n_agents: usize,
    n_steps: usize,
) -> anyhow::Result<Vec<f32>> {
    if n_agents != 2 {
        bail!("scene {id:?}: trajectories: scoring needs the 2 target agents, got {n_agents}");
    }
    let file = scene
        .get("scenario_file")
        .and_then(Value::as_str)
        .ok_or_else(|| anyhow!("scene {id:?}: scenario_file: needed to score with --utility"))?;
    let wanted = scene
        .get("scenario_id")
        .and_then(Value::as_str)
        .ok_or_else(|| anyhow!("scene {id:?}: scenario_id: needed to score with --utility"))?;
    let dt = scene.get("dt").and_then(Value::as_f64).unwrap_or(0.1) as f32;
    let scenario = nashformer_scene::ScenarioReader::open(file, nashformer_scene::ReadOptions::default())?
        .find(|s| s.as_ref().map_or(true, |s| s.id == wanted))
        .transpose()?
        .ok_or_else(|| anyhow!("scene {id:?}: {file}: no scenario {wanted:?}"))?;
    let pair = nashformer_scene::target_pair(&scenario)?;
    let candidates: Vec<[Vec<[f32; 2]>; 2]> = (0..k)
        .map(|c| {
            let agent = |a: usize| -> Vec<[f32; 2]> {
                let base = (c * 2 + a) * n_steps * 2;
                flat[base..base + n_steps * 2].chunks(2).map(|p| [p[0], p[1]]).collect()
            };
            [agent(0), agent(1)]
        })
        .collect();
    Ok(nashformer_game::cumulative_advantages(model, &scenario, pair, &candidates, dt, &candle_core::Device::Cpu)?)
}

/// `[I * T * 2]` as `[I][T][2]`.
fn nested(flat: &[f32], n_steps: usize) -> Vec<Vec<[f32; 2]>> {
    flat.chunks(n_steps * 2).map(|agent| agent.chunks(2).map(|p| [p[0], p[1]]).collect()).collect()
}

pub fn run(args: AnalyzeArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let input: Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", args.input.display()))?;
    let number = |key: &str, default: f64| -> anyhow::Result<f64> {
        match input.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(v) => v.as_f64().ok_or_else(|| anyhow!("{}: {key} must be a number", args.input.display())),
        }
    };
    let bandwidth = args.bandwidth.map_or_else(|| number("bandwidth", 10.0), |b| Ok(f64::from(b)))? as f32;
    let rho = number("rho", 1.0)? as f32;
    let n_select = number("n_select", 6.0)?;
    if !(n_select >= 1.0 && n_select.fract() == 0.0) {
        bail!("{}: n_select must be a whole number >= 1", args.input.display());
    }
    let mean_shift = MeanShift::params(bandwidth).check()?;
    let utility = args
        .utility
        .as_ref()
        .map(|dir| super::train_utility::load_utility(dir, &candle_core::Device::Cpu).map(|(m, _)| m))
        .transpose()?;
    let scenes = input
        .get("scenes")
        .and_then(Value::as_array)
        .ok_or_else(|| anyhow!("{}: needs a \"scenes\" array", args.input.display()))?;
    let mut out = Vec::with_capacity(scenes.len());
    for (s, scene) in scenes.iter().enumerate() {
        let id = scene.get("id").and_then(Value::as_str).map_or_else(|| format!("#{s}"), str::to_string);
        let (flat, k, n_agents, n_steps) = trajectories(&id, scene.get("trajectories").unwrap_or(&Value::Null))?;
        let scores = match (scene.get("scores"), &utility) {
            (Some(v), _) => numbers(&id, "scores", v, k)?,
            (None, Some(model)) => score_with_utility(model, &id, scene, &flat, k, n_agents, n_steps)?,
            (None, None) => bail!("scene {id:?}: scores: missing; give them, or --utility DIR with the scene's scenario_file and scenario_id"),
        };
        let weights = scene.get("weights").map(|v| numbers(&id, "weights", v, k)).transpose()?;
        if let Some(w) = &weights {
            if w.iter().any(|&x| x < 0.0) {
                bail!("scene {id:?}: weights: must be >= 0");
            }
        }
        let fit = mean_shift.fit(&flat, &scores, n_agents, n_steps).with_context(|| format!("scene {id:?}"))?;
        let m = fit.modes.len();
        let mode_scores: Vec<f32> = fit.modes.iter().map(|mode| mode.score).collect();
        let selection_weights = weights.clone().unwrap_or_else(|| vec![1.0 / k as f32; k]);
        let samples =
            JointSamples::new(&flat, &selection_weights, n_agents, n_steps).with_context(|| format!("scene {id:?}"))?;
        let chosen = nes(&samples, &fit.labels, bandwidth, n_select as usize)?;
        let mut entry = json!({
            "id": id,
            "modes": fit.modes.iter().map(|mode| json!({ "trajectory": nested(&mode.trajectory, n_steps), "members": mode.members, "score": mode.score })).collect::<Vec<_>>(),
            "labels": fit.labels,
            "scores": scores,
            "target_histogram": target_histogram(&mode_scores, rho),
            "nes": chosen.indices,
        });
        if let Some(w) = &weights {
            entry["predicted_histogram"] = json!(predicted_histogram(&fit.labels, w, m));
        }
        out.push(entry);
    }
    println!("{}", serde_json::to_string(&json!({ "scenes": out }))?);
    Ok(ExitCode::SUCCESS)
}
