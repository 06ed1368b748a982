//! Lane masks of 16-lane blocks as bits (lane `l` at bit `l`), from pulp's vector
//! compares: one compare and one mask move per vector with AVX-512. (A mask built lane
//! by lane, `m |= (test as u32) << l`, compiles to a reduction of several dozen
//! instructions.) Combined with integer `&`, `|` and `!` afterwards.

use pulp::bytemuck;
use pulp::Simd;

use super::kernel::{Lanes, LANES};

/// The bits of one vector compare's mask (`S::F32_LANES` lanes).
#[inline(always)]
fn bits_of<S: Simd>(mask: S::m32s) -> u32 {
    if const { std::mem::size_of::<S::m32s>() == std::mem::size_of::<S::u32s>() && S::F32_LANES > 1 } {
        // A vector of all-ones or all-zeros lanes (AVX2): their sign bits.
        let lanes: S::u32s = bytemuck::cast(mask);
        let lanes = bytemuck::cast_slice::<S::u32s, u32>(std::slice::from_ref(&lanes));
        lanes.iter().enumerate().fold(0, |bits, (l, &x)| bits | (x >> 31) << l)
    } else if const { std::mem::size_of::<S::m32s>() == 2 } {
        // A bit mask (AVX-512).
        u32::from(bytemuck::cast::<S::m32s, u16>(mask))
    } else {
        // One lane (`bool`) or eight as bits.
        u32::from(bytemuck::cast::<S::m32s, u8>(mask))
    }
}

/// The lanes of `R` rows where `test` holds, `test` taking one vector of each row.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // `i` indexes the vectors of every row at once.
pub(crate) fn where_f32<S: Simd, const R: usize>(rows: [&Lanes; R], test: impl Fn([S::f32s; R]) -> S::m32s) -> u32 {
    let n = S::F32_LANES;
    let vectors = rows.map(|row| S::as_simd_f32s(row).0);
    let mut bits = 0;
    for i in 0..LANES / n {
        bits |= bits_of::<S>(test(std::array::from_fn(|r| vectors[r][i]))) << (i * n);
    }
    bits
}

/// The lanes of `row` equal to `value`.
#[inline(always)]
pub(crate) fn where_u32_is<S: Simd>(simd: S, row: &[u32; LANES], value: u32) -> u32 {
    let n = S::U32_LANES;
    let (vectors, _) = S::as_simd_u32s(row);
    let value = simd.splat_u32s(value);
    let mut bits = 0;
    for (i, &v) in vectors.iter().enumerate() {
        bits |= bits_of::<S>(simd.equal_u32s(v, value)) << (i * n);
    }
    bits
}

#[cfg(test)]
mod tests {
    use super::*;
    use pulp::WithSimd;

    struct Check;

    impl pulp::WithSimd for Check {
        type Output = ();

        #[inline(always)]
        fn with_simd<S: Simd>(self, simd: S) {
            // Every lane alone, and patterns, against masks built lane by lane.
            for pattern in (0..LANES).map(|l| 1u32 << l).chain([0, 0xffff, 0x8001, 0x1234, 0xfedc, 0x5555]) {
                let row: Lanes = std::array::from_fn(|l| if pattern >> l & 1 != 0 { 1.0 } else { -1.0 });
                let zero = simd.splat_f32s(0.0);
                assert_eq!(where_f32::<S, 1>([&row], |[v]| simd.greater_than_f32s(v, zero)), pattern);
                let ids: [u32; LANES] = std::array::from_fn(|l| if pattern >> l & 1 != 0 { 99 } else { l as u32 });
                assert_eq!(where_u32_is(simd, &ids, 99), pattern);
            }
        }
    }

    #[test]
    fn masks_match_lane_by_lane_on_every_path() {
        pulp::Arch::new().dispatch(Check);
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = pulp::x86::V3::try_new() {
            Simd::vectorize(avx2, Check);
        }
        Check.with_simd(pulp::Scalar::new());
    }
}
