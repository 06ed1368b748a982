//! Dense future loss: every agent's future predicted from the encoder (MTR's auxiliary
//! dense prediction), L1 on position and velocity.

use candle_core::{Tensor, D};

/// Mean over observed (agent, step) pairs of `|x - gx| + |y - gy| + |vx - gvx| + |vy - gvy|`.
///
/// # Shapes
/// - `predicted`, `future`: `[B, 2, A, F, 4]`; `valid`: `[B, 2, A, F]`. Returns a scalar.
pub fn dense_future_loss(predicted: &Tensor, future: &Tensor, valid: &Tensor) -> candle_core::Result<Tensor> {
    let l1 = (predicted - future)?.abs()?.sum(D::Minus1)?;
    let total = valid.sum_all()?.clamp(1.0, f64::INFINITY)?;
    (l1 * valid)?.sum_all()?.div(&total)
}
