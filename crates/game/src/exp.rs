//! `exp` for Mean Shift's Boltzmann weights and the utility model's scoring (its
//! log-sum-exp over the action grid and its `tanh`), in plain f32 arithmetic: no library
//! call, so a loop of it vectorises, and the same operations (no fused multiply-adds)
//! give the same bits on every vector width.
//!
//! The usual reduction: `x = n ln 2 + r` with `n` the nearest integer to `x / ln 2`
//! (rounded by adding and subtracting `1.5 * 2^23`, which leaves it in the sum's low
//! bits), `ln 2` split in two parts so that
//! `n ln2_hi` is exact, `e^r` by a degree-7 polynomial on `|r| <= ln 2 / 2` (the
//! minimax coefficients of Cephes' `expf`), then `2^n` built from exponent bits in two
//! halves, so that results below the smallest normal number round once into the
//! subnormals. Within 1 ulp of the exact value (tested against f64).

const LOG2E: f32 = std::f32::consts::LOG2_E;
/// `ln 2` to 9 significant bits (`n ln2_hi` is exact for `|n| < 2^15`), and the rest.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;
/// Adding and subtracting this rounds to the nearest integer (below `2^22` in size).
const ROUNDER: f32 = 12_582_912.0;
/// Below this, `e^x` is 0 in f32 (half the smallest subnormal is at -103.97).
const FLOOR: f32 = -104.0;
const P: [f32; 6] = [1.987_569_1e-4, 1.398_199_9e-3, 8.333_452e-3, 4.166_579_6e-2, 1.666_666_5e-1, 0.5];

/// `e^x` for finite `x <= 0` (the kernel's `A_k - max A`, a grid value minus its row's
/// largest, `-2|x|` of a `tanh`); 0 below -104.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    let x = x.max(FLOOR);
    let rounded = x * LOG2E + ROUNDER;
    let n = rounded - ROUNDER;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let mut y = P[0];
    for &p in &P[1..] {
        y = y * r + p;
    }
    let y = (y * (r * r) + r) + 1.0;
    // 2^n as two powers of two of at most half its size, each a normal number. `n` as an
    // integer from the rounded sum's bits (its last place is 1: the integer sits in the
    // low bits), without a float-to-integer conversion's range checks.
    let n = (rounded.to_bits() as i32).wrapping_sub(ROUNDER.to_bits() as i32);
    let (low, high) = (n >> 1, n - (n >> 1));
    let power = |e: i32| f32::from_bits(((e + 127) as u32) << 23);
    y * power(high) * power(low)
}

#[cfg(test)]
mod tests {
    use super::exp_nonpositive;

    /// The distance in units in the last place between two non-negative floats.
    fn ulps(a: f32, b: f32) -> u32 {
        a.to_bits().abs_diff(b.to_bits())
    }

    #[test]
    fn within_one_ulp_of_f64_over_the_whole_range() {
        // Every 2^-14 from -104 to 0 (1.7 million points), against f64's exp rounded to
        // f32 (correctly rounded but for rare double-rounding ties, a half ulp at most).
        let mut worst = (0, 0.0f32);
        let mut x = 0.0f32;
        while x >= -104.0 {
            let want = (x as f64).exp() as f32;
            let got = exp_nonpositive(x);
            let e = ulps(got, want);
            if e > worst.0 {
                worst = (e, x);
            }
            x -= 1.0 / 16384.0;
        }
        assert!(worst.0 <= 1, "{} ulp at x = {}", worst.0, worst.1);
    }

    #[test]
    fn exact_at_zero_and_zero_far_below() {
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-0.0), 1.0);
        assert_eq!(exp_nonpositive(-104.0), 0.0);
        assert_eq!(exp_nonpositive(-1e30), 0.0);
        assert_eq!(exp_nonpositive(f32::MIN), 0.0);
        // The smallest subnormal (2^-149 = e^-103.28) is reached, not flushed to 0.
        assert_eq!(exp_nonpositive(-103.28), f32::from_bits(1));
    }
}
