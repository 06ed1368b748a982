//! The coverage loss `L_cov = KL(q || q*)` (paper eq. 17) as a differentiable candle loss.

use candle_core::{Tensor, D};

use crate::labels::PredictedHistogram;

/// Mean over scenes of `sum_m q_m (ln q_m - ln q*_m)`.
///
/// `q` comes from the mode logits: the softmax probabilities summed per nearest-LNE label
/// (or, with [`PredictedHistogram::SummedLogits`], a softmax over labels of the summed
/// logits); gradients flow into `logits` only.
///
/// # Shapes
/// - `logits`: `[B, K]`; `labels[b]`: `[K]` mode index per candidate; `targets[b]`: `[M_b]`.
pub fn coverage_loss(
    logits: &Tensor,
    labels: &[Vec<usize>],
    targets: &[Vec<f32>],
    variant: PredictedHistogram,
) -> candle_core::Result<Tensor> {
    let (b, k) = logits.dims2()?;
    let mut total: Option<Tensor> = None;
    for s in 0..b {
        let m = targets[s].len();
        let mut assign = vec![0f32; k * m];
        for (c, &l) in labels[s].iter().enumerate() {
            assign[c * m + l] = 1.0;
        }
        let assign = Tensor::from_vec(assign, (k, m), logits.device())?.to_dtype(logits.dtype())?;
        let row = logits.get(s)?.unsqueeze(0)?;
        let q = match variant {
            PredictedHistogram::SummedProbabilities => candle_nn::ops::softmax(&row, D::Minus1)?.matmul(&assign)?,
            PredictedHistogram::SummedLogits => candle_nn::ops::softmax(&row.matmul(&assign)?, D::Minus1)?,
        };
        let target = Tensor::from_slice(&targets[s], (1, m), logits.device())?.to_dtype(logits.dtype())?;
        let kl = (&q * (q.clamp(1e-12, 1.0)?.log()? - target.clamp(1e-12, 1.0)?.log()?)?)?.sum_all()?;
        total = Some(match total {
            Some(t) => (t + kl)?,
            None => kl,
        });
    }
    total.expect("at least one scene") / b as f64
}
