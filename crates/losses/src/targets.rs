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
        Ok(Self {
            future: Tensor::from_vec(future, (b, 2, f, FUTURE_CHANNELS), device)?,
            valid: Tensor::from_vec(valid, (b, 2, f), device)?,
        })
    }
}
