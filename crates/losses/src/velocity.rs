//! L1 loss of the positive mode's velocities (MTR's velocity regression).

use candle_core::{Tensor, D};

/// Mean over observed steps of `|vx - gt_vx| + |vy - gt_vy|`.
///
/// # Shapes
/// - `positive`: `[B, 2, F, 7]` (vx, vy at 5, 6); `future`: `[B, 2, F, 4]` (vx, vy at 2, 3);
///   `valid`: `[B, 2, F]`. Returns a scalar.
pub fn velocity_loss(positive: &Tensor, future: &Tensor, valid: &Tensor) -> candle_core::Result<Tensor> {
    let pred = positive.narrow(D::Minus1, 5, 2)?;
    let gt = future.narrow(D::Minus1, 2, 2)?;
    let l1 = (pred - gt)?.abs()?.sum(D::Minus1)?;
    let total = valid.sum_all()?.clamp(1.0, f64::INFINITY)?;
    (l1 * valid)?.sum_all()?.div(&total)
}
