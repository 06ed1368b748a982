//! One batch of a run's inputs, targets, outputs, loss terms and gradients in a
//! safetensors file (`nashformer export-batch`): what an independent implementation
//! (`scripts/torch_reference.py`) needs to check the model against candle's.
//!
//! Tensors (`B` scenes, `V = 2B` views; shapes as in [`ModelInput`], [`Targets`] and
//! [`nashformer_model::LayerOutput`]):
//! - `input.agents`, `input.agents_valid`, `input.map`, `input.map_valid`,
//!   `input.token_mask`, `input.token_xy`, `input.other_pose`, `input.target_state`,
//!   and `input.local_bias` with local attention;
//! - `target.future`, `target.valid`, and `target.dense_future`, `target.dense_valid`
//!   with a dense head;
//! - `output.layer.{i}.trajectories` `[B, 2, K, F, 7]`, `output.layer.{i}.logits`
//!   `[B, K]`, `output.layer.{i}.anchors` `[B, 2, K, 2]` per decoder layer, and
//!   `output.dense_future` with a dense head;
//! - `loss.total`, `loss.nll`, `loss.classification`, `loss.velocity`, `loss.dense`
//!   (`[1]`; the parts are means over layers), `loss.positive` `[B]` (i64, the last
//!   layer's positive modes);
//! - `grad.<variable>`: the gradient of `loss.total` for every variable of the model
//!   (the names of the checkpoint's `weights.safetensors`).
//!
//! The header's metadata: `format` ([`FORMAT`]), `config` (the run's config JSON),
//! `step` (the checkpoint's) and `scenes` (a JSON list of the scenario ids).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_losses::{total_loss, Targets};
use nashformer_model::{ModelInput, NashFormer};

use crate::checkpoint;
use crate::data::{tfrecord_files, Dataset};

/// The `format` of an export's metadata.
pub const FORMAT: &str = "nashformer-export-batch/1";

/// What [`export_batch`] wrote.
#[derive(Debug, Clone)]
pub struct Exported {
    /// Scenes in the batch.
    pub n_scenes: usize,
    /// Tensors written.
    pub n_tensors: usize,
    /// The total loss of the batch.
    pub loss: f32,
    /// The checkpoint's step.
    pub step: usize,
}

/// Exports the first `n_scenes` scenes of `data` (with a target pair) as one batch of the
/// newest checkpoint of `run`, with candle's forward, loss and gradients, to `out`
/// (written atomically).
pub fn export_batch(run: &Path, data: &[PathBuf], n_scenes: usize, out: &Path) -> anyhow::Result<Exported> {
    if n_scenes == 0 {
        bail!("--scenes must be at least 1");
    }
    let found =
        checkpoint::latest(run).with_context(|| format!("{}: no checkpoint in this run directory", run.display()))?;
    let cfg = checkpoint::load_config(&found)?;
    let device = Device::Cpu;
    let mut map = VarMap::new();
    let model = NashFormer::new(&cfg.model, VarBuilder::from_varmap(&map, DType::F32, &device))?;
    let state = checkpoint::load(&found, &mut map, None, &device)?;
    let dataset = Dataset::load(&tfrecord_files(data)?, &cfg.model)?;
    if dataset.len() < n_scenes {
        bail!("--scenes {n_scenes}: the data has only {} scenes with a target pair", dataset.len());
    }
    let rows: Vec<usize> = (0..n_scenes).collect();
    let (input, targets, _) = dataset.batch(&rows, &cfg.model, &device)?;
    let output = model.forward(&input)?;
    let loss = total_loss(&output, &targets, &cfg.loss)?;
    let grads = loss.total.backward()?;

    let mut tensors = input_tensors(&input);
    target_tensors(&targets, &mut tensors);
    for (i, layer) in output.layers.iter().enumerate() {
        tensors.insert(format!("output.layer.{i}.trajectories"), layer.trajectories.clone());
        tensors.insert(format!("output.layer.{i}.logits"), layer.logits.clone());
        tensors.insert(format!("output.layer.{i}.anchors"), layer.anchors.clone());
    }
    if let Some(dense) = &output.dense_future {
        tensors.insert("output.dense_future".into(), dense.clone());
    }
    let scalar = |x: f32| Tensor::new(&[x], &device);
    tensors.insert("loss.total".into(), loss.total.reshape(1)?);
    tensors.insert("loss.nll".into(), scalar(loss.nll)?);
    tensors.insert("loss.classification".into(), scalar(loss.classification)?);
    tensors.insert("loss.velocity".into(), scalar(loss.velocity)?);
    tensors.insert("loss.dense".into(), scalar(loss.dense)?);
    let positive: Vec<i64> = loss.positive.iter().map(|&p| i64::from(p)).collect();
    tensors.insert("loss.positive".into(), Tensor::new(positive.as_slice(), &device)?);
    for (name, var) in map.data().lock().expect("var map lock").iter() {
        let grad = grads.get(var.as_tensor()).with_context(|| format!("variable {name} got no gradient"))?;
        tensors.insert(format!("grad.{name}"), grad.clone());
    }
    let total = loss.total.to_scalar::<f32>()?;

    let ids: Vec<&str> = rows.iter().map(|&r| dataset.scenarios[r].id.as_str()).collect();
    let metadata = HashMap::from([
        ("format".to_string(), FORMAT.to_string()),
        ("config".to_string(), serde_json::to_string(&cfg)?),
        ("step".to_string(), state.step.to_string()),
        ("scenes".to_string(), serde_json::to_string(&ids)?),
    ]);
    let contiguous: Vec<(String, Tensor)> =
        tensors.into_iter().map(|(k, t)| Ok((k, t.contiguous()?))).collect::<candle_core::Result<_>>()?;
    let bytes = safetensors::serialize(contiguous.iter().map(|(k, t)| (k.as_str(), t)), Some(metadata))?;
    nashformer_scene::write_atomically(out, |mut f| {
        std::io::Write::write_all(&mut f, &bytes)?;
        f.sync_all()
    })?;
    Ok(Exported { n_scenes, n_tensors: contiguous.len(), loss: total, step: state.step })
}

/// The model input's tensors by their export names.
fn input_tensors(input: &ModelInput) -> HashMap<String, Tensor> {
    let mut out = HashMap::from([
        ("input.agents".to_string(), input.agents.clone()),
        ("input.agents_valid".to_string(), input.agents_valid.clone()),
        ("input.map".to_string(), input.map.clone()),
        ("input.map_valid".to_string(), input.map_valid.clone()),
        ("input.token_mask".to_string(), input.token_mask.clone()),
        ("input.token_xy".to_string(), input.token_xy.clone()),
        ("input.other_pose".to_string(), input.other_pose.clone()),
        ("input.target_state".to_string(), input.target_state.clone()),
    ]);
    if let Some(bias) = &input.local_bias {
        out.insert("input.local_bias".into(), bias.clone());
    }
    out
}

/// The targets' tensors by their export names, added to `out`.
fn target_tensors(targets: &Targets, out: &mut HashMap<String, Tensor>) {
    out.insert("target.future".into(), targets.future.clone());
    out.insert("target.valid".into(), targets.valid.clone());
    if let Some((future, valid)) = &targets.dense {
        out.insert("target.dense_future".into(), future.clone());
        out.insert("target.dense_valid".into(), valid.clone());
    }
}
