//! Ground truth in tensor form.

use candle_core::{Device, Tensor};
use nashformer_scene::token::FUTURE_CHANNELS;
use nashformer_scene::Batch;

/// Each view's own agent's future in its frame.
#[derive(Debug, Clone)]
pub struct Targets {
    /// `[B, 2, F, 4]`: x, y, vx, vy.
    pub future: Tensor,
    /// `[B, 2, F]`: 1 where observed.
    pub valid: Tensor,
    /// Every agent's future in each view's frame, `[B, 2, A, F, 4]`, and where observed,
    /// `[B, 2, A, F]`, when the batch has them (dense future prediction).
    pub dense: Option<(Tensor, Tensor)>,
}

impl Targets {
    /// From a batch: view `v`'s own agent is the first of its two futures.
    pub fn from_batch(batch: &Batch, device: &Device) -> candle_core::Result<Self> {
        let (b, f) = (batch.batch_size, batch.n_future);
        let mut future = Vec::with_capacity(b * 2 * f * FUTURE_CHANNELS);
        let mut valid = Vec::with_capacity(b * 2 * f);
        for view in 0..2 * b {
            let base = view * 2 * f;
            future.extend_from_slice(&batch.future[base * FUTURE_CHANNELS..(base + f) * FUTURE_CHANNELS]);
            valid.extend(batch.future_valid[base..base + f].iter().map(|&v| f32::from(v)));
        }
        let dense = if batch.agents_future.is_empty() {
            None
        } else {
            let a = batch.n_agents;
            let dense_valid: Vec<f32> = batch.agents_future_valid.iter().map(|&v| f32::from(v)).collect();
            Some((
                Tensor::from_slice(&batch.agents_future, (b, 2, a, f, FUTURE_CHANNELS), device)?,
                Tensor::from_vec(dense_valid, (b, 2, a, f), device)?,
            ))
        };
        Ok(Self {
            future: Tensor::from_vec(future, (b, 2, f, FUTURE_CHANNELS), device)?,
            valid: Tensor::from_vec(valid, (b, 2, f), device)?,
            dense,
        })
    }
}
