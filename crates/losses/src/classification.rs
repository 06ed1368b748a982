//! Cross-entropy of the positive joint mode over the K mode logits (paper's L_class).

use candle_core::{Tensor, D};

/// `-mean_b log softmax(logits_b)[positive_b]`.
///
/// # Shapes
/// - `logits`: `[B, K]`; returns a scalar.
pub fn classification_loss(logits: &Tensor, positive: &[u32]) -> candle_core::Result<Tensor> {
    let log_p = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let idx = Tensor::from_slice(positive, (positive.len(), 1), logits.device())?;
    log_p.gather(&idx, 1)?.mean_all()?.neg()
}
