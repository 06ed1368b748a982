//! The training loss: per decoder layer alpha L_acc + beta L_class + the velocity loss,
//! averaged over layers.

use candle_core::Tensor;
use nashformer_model::ModelOutput;
use serde::{Deserialize, Serialize};

use crate::classification::classification_loss;
use crate::gmm_nll::gmm_nll;
use crate::positive::{gather_positive, positive_modes, PositiveMode};
use crate::targets::Targets;
use crate::velocity::velocity_loss;

/// Loss weights and choices.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    /// Weight of the Gaussian NLL (alpha). By default, this is 1.
    pub alpha: f64,
    /// Weight of the mode classification (beta). By default, this is 1.
    pub beta: f64,
    /// Weight of the velocity L1 loss. By default, this is 0.2 (MTR's).
    pub velocity: f64,
    /// Weight of the dense future loss (when the model predicts dense futures). By default, this is 1.
    pub dense: f64,
    /// How the positive mode is chosen. By default, the nearest intention point (MTR).
    pub positive: PositiveMode,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self { alpha: 1.0, beta: 1.0, velocity: 0.2, dense: 1.0, positive: PositiveMode::NearestIntention }
    }
}

/// The loss and its parts (parts are means over layers, detached values for logging).
#[derive(Debug, Clone)]
pub struct LossBreakdown {
    /// The total, differentiable.
    pub total: Tensor,
    /// Mean Gaussian NLL.
    pub nll: f32,
    /// Mean classification loss.
    pub classification: f32,
    /// Mean velocity loss.
    pub velocity: f32,
    /// Dense future loss (0 without a dense head).
    pub dense: f32,
    /// The final layer's positive modes, `[B]`.
    pub positive: Vec<u32>,
}

/// The loss of a forward pass.
pub fn total_loss(output: &ModelOutput, targets: &Targets, cfg: &LossConfig) -> candle_core::Result<LossBreakdown> {
    let n = output.layers.len() as f64;
    let mut total: Option<Tensor> = None;
    let (mut nll_sum, mut cls_sum, mut vel_sum) = (0.0, 0.0, 0.0);
    let mut last_positive = Vec::new();
    // The positive intention is the first layer's anchors', the same for every layer (MTR).
    let intentions = &output.layers.first().expect("at least one decoder layer").anchors;
    for layer in &output.layers {
        let positive = positive_modes(&layer.trajectories, &targets.future, &targets.valid, intentions, cfg.positive)?;
        let chosen = gather_positive(&layer.trajectories, &positive)?;
        let nll = gmm_nll(&chosen, &targets.future, &targets.valid)?;
        let cls = classification_loss(&layer.logits, &positive)?;
        let vel = velocity_loss(&chosen, &targets.future, &targets.valid)?;
        nll_sum += nll.to_scalar::<f32>()?;
        cls_sum += cls.to_scalar::<f32>()?;
        vel_sum += vel.to_scalar::<f32>()?;
        let layer_loss = (((nll * cfg.alpha)? + (cls * cfg.beta)?)? + (vel * cfg.velocity)?)?;
        total = Some(match total {
            Some(t) => (t + layer_loss)?,
            None => layer_loss,
        });
        last_positive = positive;
    }
    let mut total = (total.expect("at least one decoder layer") / n)?;
    let mut dense_value = 0.0;
    if let (Some(pred), Some((future, valid))) = (&output.dense_future, &targets.dense) {
        let dense = crate::dense::dense_future_loss(pred, future, valid)?;
        dense_value = dense.to_scalar::<f32>()?;
        total = (total + (dense * cfg.dense)?)?;
    }
    Ok(LossBreakdown {
        total,
        nll: nll_sum / n as f32,
        classification: cls_sum / n as f32,
        velocity: vel_sum / n as f32,
        dense: dense_value,
        positive: last_positive,
    })
}
