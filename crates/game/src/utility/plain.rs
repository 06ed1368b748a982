//! The utility model's scoring kernels in plain f32, for scoring without gradients, each
//! compiled for the detected vector instructions:
//! - the value's log-sum-exp over the action grid, row by row: one pass for the maximum,
//!   one for the sum of exponentials, over 16 lanes. A trained model puts most grid cells
//!   hundreds of nats below the best one, and the library `expf` takes its slow underflow
//!   path (errno) for each of them; [`exp_nonpositive`] costs the same for every input,
//!   and the negligible terms are taken as 0;
//! - the action network's `tanh`, from the same exponential (the library `tanhf` is a
//!   scalar call per value).

use candle_core::{CpuStorage, Storage, Tensor};

use crate::exp::exp_nonpositive;

/// Runs `f` on the values of `t` (row-major): in place for a contiguous `f32` tensor on
/// the CPU, on a copy otherwise (converted to `f32`).
pub fn with_values<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    {
        let (storage, layout) = t.storage_and_layout();
        if let (Storage::Cpu(CpuStorage::F32(v)), Some((start, end))) = (&*storage, layout.contiguous_offsets()) {
            return Ok(f(&v[start..end]));
        }
    }
    Ok(f(&t.flatten_all()?.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>()?))
}

/// The activation of a layer scored by [`bias_activation`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Activation {
    /// None: the layer's output as it is.
    Identity,
    /// `max(0, x)`.
    Relu,
    /// `tanh`, as [`tanh_in_place`] computes it.
    Tanh,
}

/// `act(v + bias)` of every row of `values` (`[N, width]`, row-major), `bias` `[width]`
/// (none: 0), as a new vector, in plain loops over contiguous rows (candle's broadcast
/// addition walks an index per value and allocates a tensor per operation).
pub(crate) fn bias_activation(values: &[f32], width: usize, bias: Option<&[f32]>, act: Activation) -> Vec<f32> {
    let mut out = values.to_vec();
    if let Some(bias) = bias {
        for row in out.chunks_exact_mut(width) {
            for (v, b) in row.iter_mut().zip(bias) {
                *v += b;
            }
        }
    }
    match act {
        Activation::Identity => {}
        Activation::Relu => out.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::Tanh => tanh_in_place(&mut out),
    }
    out
}

/// The dot product of each pair of rows of `a` and `b` (both `[N, width]`, row-major):
/// `[N]`.
pub(crate) fn row_dots(a: &[f32], b: &[f32], width: usize) -> Vec<f32> {
    a.chunks_exact(width).zip(b.chunks_exact(width)).map(|(x, y)| x.iter().zip(y).map(|(x, y)| x * y).sum()).collect()
}

/// Values per step of the loops: one 512-bit vector, two 256-bit ones.
const LANES: usize = 16;

/// `ln sum_j e^{v_ij}` of each row `i` of `values` (`[N, width]`, row-major) into `out`
/// (`[N]`). A row holding a NaN gives NaN; a row whose largest value is infinite gives
/// that value (`+inf`, or `-inf` for a row of `-inf`).
///
/// The scoring runs [`log_sum_exp`] inside the grid product's pass (`grid.rs`); this row
/// form, dispatched the same way, is what the tests hold against f64.
///
/// # Panics
/// Where `values.len() != out.len() * width` or `width` is 0 (the caller's shapes).
#[cfg(test)]
pub(crate) fn log_sum_exp_rows(values: &[f32], width: usize, out: &mut [f32]) {
    assert!(
        width > 0 && values.len() == out.len() * width,
        "log-sum-exp rows: {} values for {} rows of {width}",
        values.len(),
        out.len()
    );
    pulp::Arch::new().dispatch(Rows { values, width, out })
}

/// One call, run inside [`pulp::Arch::dispatch`] so that the loops it inlines are
/// compiled for the detected vector width.
#[cfg(test)]
struct Rows<'a> {
    values: &'a [f32],
    width: usize,
    out: &'a mut [f32],
}

#[cfg(test)]
impl pulp::WithSimd for Rows<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for (row, out) in self.values.chunks_exact(self.width).zip(self.out.iter_mut()) {
            *out = log_sum_exp(row);
        }
    }
}

/// `tanh` of every value, in place, within 3e-7 relative of the exact value (tested).
pub(crate) fn tanh_in_place(values: &mut [f32]) {
    pulp::Arch::new().dispatch(Tanh { values })
}

/// One call of [`tanh_in_place`], run inside [`pulp::Arch::dispatch`].
struct Tanh<'a> {
    values: &'a mut [f32],
}

impl pulp::WithSimd for Tanh<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for v in self.values.iter_mut() {
            *v = tanh(*v);
        }
    }
}

/// `tanh(x) = sign(x) (1 - e^{-2|x|}) / (1 + e^{-2|x|})` from `|x| = 0.625` on; below,
/// where the difference would lose digits, Cephes' minimax polynomial for `tanhf` (its
/// published coefficients). NaN stays NaN.
#[inline(always)]
fn tanh(x: f32) -> f32 {
    let a = x.abs();
    // From |x| = 9 on, tanh is within 1 ulp of 1 in f32 (exactly 1 from 13 ln 2 = 9.01);
    // capping keeps `e^{-2|x|}` a normal number (a subnormal result costs a microcode
    // assist per lane).
    let t = exp_nonpositive(-2.0 * a.min(9.0));
    let far = (1.0 - t) / (1.0 + t);
    let s = x * x;
    let near =
        ((((-5.704_988_7e-3 * s + 2.063_909e-2) * s - 5.373_971_6e-2) * s + 1.333_144_2e-1) * s - 3.333_328e-1) * s * a
            + a;
    let y = if a < 0.625 { near } else { far };
    if x.is_nan() {
        x
    } else {
        y.copysign(x)
    }
}

/// Below this, `e^d` (under 1.7e-38; 441 of them are far below the last place of a sum
/// that is at least 1) cannot change the sum.
const NEGLIGIBLE: f32 = -87.0;

/// `e^d` for `d <= 0`, or 0 where it is negligible. Computing those as 0 rather than as
/// subnormal numbers keeps the exponential's products normal: a subnormal result costs a
/// microcode assist per lane, and most grid cells of a trained model lie that far below
/// the best.
#[inline(always)]
fn term(d: f32) -> f32 {
    let e = exp_nonpositive(d.max(NEGLIGIBLE));
    if d < NEGLIGIBLE {
        0.0
    } else {
        e
    }
}

/// `ln sum_j e^{row_j}`, NaN for a row holding one, the maximum where it is infinite.
#[inline(always)]
pub(crate) fn log_sum_exp(row: &[f32]) -> f32 {
    let chunks = row.chunks_exact(LANES);
    let rest = chunks.remainder();
    // Lane-wise maxima, and a lane-wise flag for NaN (which `>` would skip).
    let mut high = [f32::NEG_INFINITY; LANES];
    let mut nan = [0u32; LANES];
    for chunk in chunks.clone() {
        for ((h, n), &v) in high.iter_mut().zip(nan.iter_mut()).zip(chunk) {
            *h = if v > *h { v } else { *h };
            *n |= u32::from(v.is_nan());
        }
    }
    let mut max = f32::NEG_INFINITY;
    let mut any_nan = false;
    for (&h, &n) in high.iter().zip(&nan) {
        max = if h > max { h } else { max };
        any_nan |= n != 0;
    }
    for &v in rest {
        max = if v > max { v } else { max };
        any_nan |= v.is_nan();
    }
    if any_nan {
        return f32::NAN;
    }
    if !max.is_finite() {
        return max;
    }
    let mut sums = [0f32; LANES];
    for chunk in chunks {
        // A chunk whose every value is negligible adds exactly 0 to each lane (`term`'s
        // 0), so its exponentials are skipped: in a trained model most of the grid lies
        // that far below its best cell, in whole chunks (the utility is smooth over it).
        let mut any = false;
        for &v in chunk {
            any |= v - max >= NEGLIGIBLE;
        }
        if !any {
            continue;
        }
        for (s, &v) in sums.iter_mut().zip(chunk) {
            *s += term(v - max);
        }
    }
    let mut sum: f32 = rest.iter().map(|&v| term(v - max)).sum();
    for s in sums {
        sum += s;
    }
    // `sum >= 1`: the largest value contributes `e^0`.
    max + sum.ln()
}

#[cfg(test)]
mod tests {
    use super::{log_sum_exp_rows, tanh_in_place};

    /// The log-sum-exp in f64 from the definition, shifted by the maximum.
    fn reference(row: &[f32]) -> f64 {
        let max = row.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(f64::from(v)));
        max + row.iter().map(|&v| (f64::from(v) - max).exp()).sum::<f64>().ln()
    }

    #[test]
    fn rows_match_f64_at_every_width_and_spread() {
        // Widths around the 16 lanes and the default grid's 441 points; spreads from a
        // flat row to one where most values lie thousands of nats below the largest.
        for width in [1, 2, 15, 16, 17, 31, 441] {
            for spread in [0.0f32, 1.0, 30.0, 300.0, 3000.0] {
                let rows = 5;
                let values: Vec<f32> = (0..rows * width)
                    .map(|i| {
                        let t = ((i * 7919) % 1009) as f32 / 1009.0; // in [0, 1)
                        20.0 - spread * t
                    })
                    .collect();
                let mut out = vec![0f32; rows];
                log_sum_exp_rows(&values, width, &mut out);
                for (row, got) in values.chunks(width).zip(&out) {
                    let want = reference(row);
                    let err = (f64::from(*got) - want).abs();
                    assert!(err <= 4e-6 * (1.0 + want.abs()), "width {width}, spread {spread}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn nan_and_infinities_are_kept() {
        let width = 20;
        let mut values = vec![0f32; 4 * width];
        values[3] = f32::NAN; // row 0, in the lanes
        values[width + 18] = f32::NAN; // row 1, past the lanes
        values[2 * width + 5] = f32::INFINITY;
        values[3 * width..].fill(f32::NEG_INFINITY);
        let mut out = vec![0f32; 4];
        log_sum_exp_rows(&values, width, &mut out);
        assert!(out[0].is_nan() && out[1].is_nan(), "{out:?}");
        assert_eq!(out[2], f32::INFINITY);
        assert_eq!(out[3], f32::NEG_INFINITY);
    }

    #[test]
    fn tanh_within_3e_7_relative_of_f64() {
        // Every 2^-12 over [-20, 20] (163,841 values, both sides of the switch at 0.625),
        // and every 2^-20 near 0, against f64's tanh.
        let mut values: Vec<f32> = (-(20 << 12)..=(20 << 12)).map(|i| i as f32 / 4096.0).collect();
        values.extend((1..4096).map(|i| i as f32 / 1_048_576.0));
        let want: Vec<f64> = values.iter().map(|&x| f64::from(x).tanh()).collect();
        tanh_in_place(&mut values);
        let worst = values
            .iter()
            .zip(&want)
            .map(|(&g, &w)| if w == 0.0 { f64::from(g).abs() } else { (f64::from(g) - w).abs() / w.abs() })
            .fold(0.0, f64::max);
        assert!(worst <= 3e-7, "worst relative error {worst}");
        let mut edges = [0.0f32, -0.0, 1e-30, -1e-30, 1e30, f32::NEG_INFINITY, f32::NAN];
        tanh_in_place(&mut edges);
        assert_eq!(edges[..6], [0.0, -0.0, 1e-30, -1e-30, 1.0, -1.0]);
        assert!(edges[1].is_sign_negative() && edges[6].is_nan());
    }
}
