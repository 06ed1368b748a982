//! The value's grid product and its log-sum-exp in one pass, `V_i = ln sum_j e^{g_i . h_j}`
//! for each state row `g_i` against every grid action's `h_j`: tiles of 4 rows by 16 grid
//! points whose sums stay in registers (8 vector accumulators on AVX2, 4 on AVX-512),
//! each row's values reduced while they are in L1. One call runs on one thread (the
//! coverage loss already scores its scenes in parallel), with no intermediate tensor.
//!
//! Every sum is `g_i0 h_0j + g_i1 h_1j + ...` in that order with fused multiply-adds
//! (`f32::mul_add`, exactly rounded on every path), so the result is the same on every
//! vector width.

use super::plain::log_sum_exp;

/// Grid points per tile: one 512-bit vector, two 256-bit ones.
const COLS: usize = 16;
/// State rows per tile.
const ROWS: usize = 4;

/// The grid actions' values `h` laid out for [`grid_log_sum_exp`]: `[width][cols_pad]`,
/// each grid point a column, columns padded with zeros to a multiple of [`COLS`] (their
/// sums are computed and never read).
pub(crate) struct GridValues {
    columns: Vec<f32>,
    width: usize,
    cols: usize,
    cols_pad: usize,
}

impl GridValues {
    /// From `h` (`[cols, width]`, row-major: one grid point a row).
    ///
    /// # Panics
    /// Where `h.len() != cols * width` (the caller's shapes).
    pub(crate) fn new(h: &[f32], cols: usize, width: usize) -> Self {
        assert_eq!(h.len(), cols * width, "grid values: {} values for {cols} points of {width}", h.len());
        let cols_pad = cols.div_ceil(COLS) * COLS;
        let mut columns = vec![0f32; width * cols_pad];
        for (j, point) in h.chunks_exact(width.max(1)).enumerate() {
            for (k, &v) in point.iter().enumerate() {
                columns[k * cols_pad + j] = v;
            }
        }
        Self { columns, width, cols, cols_pad }
    }
}

/// `out[i] = ln sum_j e^{g_i . h_j}` for each row `g_i` of `g` (`[out.len(), width]`,
/// row-major): NaN for a row whose products hold a NaN, the largest where it is infinite
/// (as the row log-sum-exp of `plain.rs`).
///
/// # Panics
/// Where `g.len() != out.len() * width` (the caller's shapes).
pub(crate) fn grid_log_sum_exp(g: &[f32], grid: &GridValues, out: &mut [f32]) {
    assert_eq!(g.len(), out.len() * grid.width, "grid log-sum-exp: {} state values for {} rows", g.len(), out.len());
    pulp::Arch::new().dispatch(Kernel { g, grid, out })
}

/// One call, run inside [`pulp::Arch::dispatch`] so that the loops it inlines are compiled
/// for the detected vector width.
struct Kernel<'a> {
    g: &'a [f32],
    grid: &'a GridValues,
    out: &'a mut [f32],
}

impl pulp::WithSimd for Kernel<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let Kernel { g, grid, out } = self;
        let (width, cols_pad) = (grid.width, grid.cols_pad);
        let mut values = vec![0f32; ROWS * cols_pad];
        for (tile, outs) in out.chunks_mut(ROWS).enumerate() {
            // A last tile of fewer rows repeats its last row (computed, not read).
            let row = |r: usize| {
                let i = tile * ROWS + r.min(outs.len() - 1);
                &g[i * width..(i + 1) * width]
            };
            let rows = [row(0), row(1), row(2), row(3)];
            for j in 0..cols_pad / COLS {
                let mut acc = [[0f32; COLS]; ROWS];
                for k in 0..width {
                    let h = &grid.columns[k * cols_pad + j * COLS..k * cols_pad + (j + 1) * COLS];
                    for (acc, row) in acc.iter_mut().zip(&rows) {
                        let a = row[k];
                        for (s, &hv) in acc.iter_mut().zip(h) {
                            *s = a.mul_add(hv, *s);
                        }
                    }
                }
                for (r, acc) in acc.iter().enumerate() {
                    values[r * cols_pad + j * COLS..r * cols_pad + (j + 1) * COLS].copy_from_slice(acc);
                }
            }
            for (r, o) in outs.iter_mut().enumerate() {
                *o = log_sum_exp(&values[r * cols_pad..r * cols_pad + grid.cols]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{grid_log_sum_exp, GridValues};

    /// `ln sum_j e^{g_i . h_j}` in f64 from the definition.
    fn reference(g: &[f32], h: &[f32], width: usize) -> Vec<f64> {
        g.chunks_exact(width)
            .map(|gi| {
                let v: Vec<f64> = h
                    .chunks_exact(width)
                    .map(|hj| gi.iter().zip(hj).map(|(a, b)| f64::from(*a) * f64::from(*b)).sum())
                    .collect();
                let max = v.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
                max + v.iter().map(|x| (x - max).exp()).sum::<f64>().ln()
            })
            .collect()
    }

    #[test]
    fn matches_f64_for_every_tile_remainder() {
        // Rows around the tile of 4, grid sizes around the 16 lanes (the default 441 =
        // 21 x 21, 121 = 11 x 11), widths of the configurable model; values from a fixed
        // sequence, scaled so that rows range from flat to hundreds of nats of spread.
        let mut state = 99u64;
        let mut rand = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        for (rows, cols, width, scale) in [
            (1, 1, 1, 1.0),
            (3, 15, 8, 1.0),
            (4, 16, 16, 4.0),
            (5, 17, 32, 10.0),
            (9, 121, 32, 20.0),
            (13, 441, 64, 30.0),
        ] {
            let g: Vec<f32> = (0..rows * width).map(|_| scale * rand()).collect();
            let h: Vec<f32> = (0..cols * width).map(|_| rand()).collect();
            let grid = GridValues::new(&h, cols, width);
            let mut out = vec![0f32; rows];
            grid_log_sum_exp(&g, &grid, &mut out);
            for (got, want) in out.iter().zip(reference(&g, &h, width)) {
                // f32 products summed over `width` terms: a few ulps of the terms' size.
                let tol = 1e-5 * (1.0 + want.abs()) + 1e-6 * f64::from(scale) * width as f64;
                assert!((f64::from(*got) - want).abs() <= tol, "{rows}x{cols}x{width}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn nan_and_infinite_rows_as_the_row_log_sum_exp() {
        let (width, cols) = (2, 3);
        let h = [1.0, 0.5, 0.5, 1.0, 1.0, 1.0];
        let grid = GridValues::new(&h, cols, width);
        let g = [f32::NAN, 0.0, f32::INFINITY, 0.0, 0.5, -0.5];
        let mut out = [0f32; 3];
        grid_log_sum_exp(&g, &grid, &mut out);
        assert!(out[0].is_nan());
        assert_eq!(out[1], f32::INFINITY);
        let want = (0.25f64.exp() + (-0.25f64).exp() + 1.0).ln();
        assert!((f64::from(out[2]) - want).abs() < 1e-6, "{} vs {want}", out[2]);
        // No grid points: the log of an empty sum.
        let mut empty = [0f32; 3];
        grid_log_sum_exp(&g, &GridValues::new(&[], 0, width), &mut empty);
        assert_eq!(empty, [f32::NEG_INFINITY; 3]);
    }
}
