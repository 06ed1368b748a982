//! Negative log-likelihood of the ground truth under the positive mode's bivariate
//! Gaussians (paper's L_acc, MTR's GMM loss restricted to the positive mode).

use candle_core::{Tensor, D};

/// By default, log sigma is clamped to [ln 0.2, 5] (sigma between 0.2 m and 148 m) and
/// rho to [-0.5, 0.5], as in MTR.
pub const LOG_SIGMA_RANGE: (f64, f64) = (-1.609_437_912_434_100_4, 5.0);
/// See [`LOG_SIGMA_RANGE`].
pub const RHO_LIMIT: f64 = 0.5;

/// Mean over observed steps (both agents, all scenes) of
/// `ln(2 pi) + ln sx + ln sy + ln(1 - rho^2) / 2 + (zx^2 + zy^2 - 2 rho zx zy) / (2 (1 - rho^2))`
/// with `zx = (x - mu_x) / sx`, `zy = (y - mu_y) / sy`.
///
/// # Shapes
/// - `positive`: `[B, 2, F, 7]` (mu_x, mu_y, log sx, log sy, rho, ...); `future`: `[B, 2, F, 4]`;
///   `valid`: `[B, 2, F]`. Returns a scalar.
pub fn gmm_nll(positive: &Tensor, future: &Tensor, valid: &Tensor) -> candle_core::Result<Tensor> {
    let ch = |t: &Tensor, i: usize| t.narrow(D::Minus1, i, 1).and_then(|x| x.squeeze(D::Minus1));
    let (mx, my) = (ch(positive, 0)?, ch(positive, 1)?);
    let lsx = ch(positive, 2)?.clamp(LOG_SIGMA_RANGE.0, LOG_SIGMA_RANGE.1)?;
    let lsy = ch(positive, 3)?.clamp(LOG_SIGMA_RANGE.0, LOG_SIGMA_RANGE.1)?;
    let rho = ch(positive, 4)?.clamp(-RHO_LIMIT, RHO_LIMIT)?;
    let (gx, gy) = (ch(future, 0)?, ch(future, 1)?);
    let zx = ((gx - mx)? / lsx.exp()?)?;
    let zy = ((gy - my)? / lsy.exp()?)?;
    let one_minus = (1.0 - rho.sqr()?)?;
    let quad = ((zx.sqr()? + zy.sqr()?)? - ((&rho * 2.0)? * (&zx * &zy)?)?)?;
    let nll = ((((&lsx + &lsy)? + (one_minus.log()? * 0.5)?)? + (quad / (one_minus * 2.0)?)?)?
        + (2.0 * std::f64::consts::PI).ln())?;
    let total = valid.sum_all()?.clamp(1.0, f64::INFINITY)?;
    (nll * valid)?.sum_all()?.div(&total)
}
