//! `nashformer eval --checkpoint RUN_DIR --data FILES [--sampling nms ...]`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig};
use nashformer_model::NashFormer;
use nashformer_sampling::{JointSamples, Sampler};

use crate::train::data::{tfrecord_files, Dataset};
use crate::train::{checkpoint, evaluate};

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A run directory written by `train` (its config is used).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Scenario TFRecord files or directories to evaluate on.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Sampling methods: nms[:THRESHOLD_M] (2.5 m by default), fps[:TOP_K] (24 by default),
    /// nes[:THRESHOLD_M] (10 m by default; needs a utility model).
    #[arg(long, num_args = 1.., default_values_t = vec!["nms".to_string()])]
    sampling: Vec<String>,
    /// Where to write the JSON report (by default RUN_DIR/eval.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Scenes per forward pass.
    #[arg(long, default_value_t = 16)]
    batch_size: usize,
    /// cpu, cuda or cuda:N.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// A utility model for NES (by default the one the run was trained with, if any).
    #[arg(long)]
    utility: Option<PathBuf>,
    /// Mean Shift bandwidth (m) for NES's equilibrium labels.
    #[arg(long, default_value_t = 10.0)]
    bandwidth: f32,
}

fn parse_sampler(spec: &str) -> anyhow::Result<Sampler> {
    let (name, value) = spec.split_once(':').map_or((spec, None), |(n, v)| (n, Some(v)));
    let number = |default: f32| -> anyhow::Result<f32> {
        value.map_or(Ok(default), |v| v.parse::<f32>().map_err(|_| anyhow!("--sampling {spec}: {v:?} is not a number")))
    };
    Ok(match name {
        "nms" => Sampler::Nms { threshold: number(2.5)? },
        "fps" => Sampler::Fps { top_k: number(24.0)? as usize },
        "nes" => Sampler::Nes { threshold: number(10.0)? },
        other => bail!("--sampling {other:?}: use nms[:THRESHOLD_M] or fps[:TOP_K]"),
    })
}

pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    let samplers = args.sampling.iter().map(|s| parse_sampler(s)).collect::<anyhow::Result<Vec<_>>>()?;
    if args.batch_size == 0 {
        bail!("--batch-size must be at least 1");
    }
    let found = checkpoint::latest(&args.checkpoint)
        .with_context(|| format!("{}: no checkpoint in this run directory", args.checkpoint.display()))?;
    let cfg = checkpoint::load_config(&found)?;
    let device: Device = crate::train::parse_device(&args.device)?;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    let state = checkpoint::load(&found, &mut map, None, &device)?;
    let data = Dataset::load(&tfrecord_files(&args.data)?, &cfg.model)?;
    let needs_labels = samplers.iter().any(|s| matches!(s, Sampler::Nes { .. }));
    let utility_dir = args.utility.clone().or_else(|| cfg.game.as_ref().map(|g| g.utility.clone()));
    let utility = match (needs_labels, utility_dir) {
        (false, _) => None,
        (true, Some(dir)) => Some(crate::cli::train_utility::load_utility(&dir, &device)?.0),
        (true, None) => bail!("--sampling nes needs equilibrium labels: give --utility DIR (a `train-utility` output)"),
    };
    let mean_shift = nashformer_game::MeanShift::params(args.bandwidth).check()?;
    eprintln!("evaluating step {} of {} on {} scenes", state.step, args.checkpoint.display(), data.len());
    let mut accumulators: Vec<MetricsAccumulator> =
        samplers.iter().map(|_| MetricsAccumulator::new(MotionMetricsConfig::default())).collect::<Result<_, _>>()?;
    for start in (0..data.len()).step_by(args.batch_size) {
        let indices: Vec<usize> = (start..(start + args.batch_size).min(data.len())).collect();
        let (input, _, batch) = data.batch(&indices, &cfg.model, &device)?;
        let out = model.forward(&input)?;
        let pred = out.prediction();
        let full = if utility.is_some() {
            Some(crate::train::coverage::world_paths(&batch, &pred.trajectories)?)
        } else {
            None
        };
        for (j, (modes, probs)) in
            evaluate::world_modes(&batch, &pred.trajectories, &pred.logits)?.into_iter().enumerate()
        {
            let t = modes[0][0].len();
            let flat: Vec<f32> =
                modes.iter().flat_map(|m| m.iter().flat_map(|a| a.iter().flatten().copied())).collect();
            let samples = JointSamples::new(&flat, &probs, 2, t)?;
            let i = indices[j];
            // Equilibrium labels of the K samples: Mean Shift on them, scored by the utility model.
            let labels = match (&utility, &full) {
                (Some(model), Some(full)) => {
                    let candidates = &full[j];
                    let scores = nashformer_game::cumulative_advantages(
                        model,
                        &data.scenarios[i],
                        data.tokens[i].target_track_indices,
                        candidates,
                        0.1,
                        &device,
                    )?;
                    let flat_full: Vec<f32> =
                        candidates.iter().flat_map(|m| m.iter().flat_map(|a| a.iter().flatten().copied())).collect();
                    Some(mean_shift.fit(&flat_full, &scores, 2, candidates[0][0].len())?.labels)
                }
                _ => None,
            };
            for (sampler, acc) in samplers.iter().zip(&mut accumulators) {
                let chosen = sampler.select(&samples, labels.as_deref(), evaluate::N_PREDICTIONS)?;
                let picked: Vec<_> = chosen.indices.iter().map(|&k| modes[k].clone()).collect();
                evaluate::add_scene(
                    acc,
                    &data.scenarios[i],
                    data.tokens[i].target_track_indices,
                    &picked,
                    &chosen.weights,
                )?;
            }
        }
    }
    let mut report = serde_json::Map::new();
    println!("{:<12} {:>8} {:>8} {:>9} {:>7} {:>8}", "sampling", "minADE", "minFDE", "miss rate", "mAP", "overlap");
    for (sampler, acc) in samplers.iter().zip(&accumulators) {
        let r = acc.report();
        let f = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        println!(
            "{:<12} {:>8} {:>8} {:>9} {:>7} {:>8}",
            sampler.label(),
            f(r.mean.min_ade),
            f(r.mean.min_fde),
            f(r.mean.miss_rate),
            f(r.mean.map),
            f(r.mean.overlap_rate)
        );
        report.insert(sampler.label(), serde_json::to_value(&r)?);
    }
    let out = args.out.unwrap_or_else(|| args.checkpoint.join("eval.json"));
    let text = serde_json::to_string_pretty(
        &serde_json::json!({ "checkpoint_step": state.step, "n_scenes": data.len(), "results": report }),
    )?;
    nashformer_scene::write_atomically(&out, |mut f| std::io::Write::write_all(&mut f, text.as_bytes()))?;
    eprintln!("report: {}", out.display());
    Ok(ExitCode::SUCCESS)
}
