//! The modes' full trajectories, and the check that every trajectory value is finite,
//! in as few reads of the trajectories as the windows allow.
//!
//! A mode's trajectory is `sum over its window of share_j trajectory_j`. It is formed in
//! blocks of up to 24 vectors kept in registers while the window's trajectories stream
//! past (one block for two agents over 80 steps), each block read from a vector
//! boundary (every trajectory sits at the same place in a vector when its length in
//! bytes is a multiple of the vector's), so nothing is stored until the block is done. The values before the first boundary and after the
//! last whole vector are summed in two more registers along with the first block.
//!
//! A NaN or infinity makes whatever it is added to non-finite for good (a share times a
//! NaN or an infinity is a NaN or an infinity, even a share of 0), so a finite mode
//! trajectory proves its window's trajectories finite; only candidates outside every
//! window are read again, for their values' exponents.

use pulp::Simd;

/// `out = sum over (j, share_j) in window of share_j trajectory_j`, each trajectory `len`
/// values of `trajectories` (`[K, len]`). Every value sums its terms in window order,
/// starting from 0, so the result is the same at every vector width.
#[inline(always)]
pub(crate) fn form<S: Simd>(simd: S, trajectories: &[f32], len: usize, window: &[(u32, f32)], out: &mut [f32]) {
    let lanes = S::F32_LANES;
    let bytes = lanes * std::mem::size_of::<f32>();
    if lanes == 1 || len < lanes || len * std::mem::size_of::<f32>() % bytes != 0 {
        // No vectors (the baseline build, whose compiler vectorises this loop itself),
        // short trajectories, or ones at different places in a vector: value by value.
        out[..len].fill(0.0);
        for &(j, share) in window {
            let src = &trajectories[j as usize * len..(j as usize + 1) * len];
            for (o, v) in out.iter_mut().zip(src) {
                *o += share * v;
            }
        }
        return;
    }
    let head = trajectories.as_ptr().align_offset(bytes).min(lanes - 1);
    let whole = (len - head) / lanes;
    let tail = len - head - whole * lanes;
    let blocks = Blocks { simd, trajectories, len, window };
    // Up to 24 vectors in registers with AVX-512's 32 registers, 8 with 16; the first
    // block also sums the two edge vectors (see the module doc), if there are any.
    let most = if S::REGISTER_COUNT >= 32 { 24 } else { 8 };
    let mut edges = None;
    let mut done = 0;
    while done < whole {
        let with_edges = head > 0 && edges.is_none();
        let size = (whole - done).min(most - 2 * usize::from(with_edges));
        let e = blocks.sum_of(size, head + done * lanes, with_edges, out);
        if with_edges {
            edges = Some(e);
        }
        done += size;
    }
    if head > 0 {
        let [start, end] = edges.unwrap_or_else(|| blocks.sum::<0, true>(0, out));
        let mut lane_values = [0f32; 64];
        lane_values[..lanes].copy_from_slice(pulp::bytemuck::cast_slice(&[start]));
        out[..head].copy_from_slice(&lane_values[..head]);
        lane_values[..lanes].copy_from_slice(pulp::bytemuck::cast_slice(&[end]));
        out[len - tail..len].copy_from_slice(&lane_values[lanes - tail..lanes]);
    }
}

/// A window's weighted sums, a block of vectors at a time.
struct Blocks<'a, S: Simd> {
    simd: S,
    trajectories: &'a [f32],
    len: usize,
    window: &'a [(u32, f32)],
}

/// `blocks.sum::<N, EDGES>(at, out)` for a run-time `N`.
macro_rules! sum_of_size {
    ($blocks:expr, $n:expr, $edges:literal, $at:expr, $out:expr; $($size:literal)*) => {
        match $n {
            $($size => $blocks.sum::<$size, $edges>($at, $out),)*
            _ => unreachable!("block sizes are 1 to 24 vectors, edges included"),
        }
    };
}

impl<S: Simd> Blocks<'_, S> {
    /// [`Blocks::sum`] for `size` vectors (at most 22 with the edges, else 24).
    #[inline(always)]
    fn sum_of(&self, size: usize, at: usize, edges: bool, out: &mut [f32]) -> [S::f32s; 2] {
        if edges {
            sum_of_size!(self, size, true, at, out; 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22)
        } else {
            sum_of_size!(self, size, false, at, out; 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24)
        }
    }

    /// Sums the `B` vectors from value `at` into `out[at..]`; with `EDGES`, also the
    /// vectors at the start and at the end of each trajectory, which it returns.
    #[inline(always)]
    fn sum<const B: usize, const EDGES: bool>(&self, at: usize, out: &mut [f32]) -> [S::f32s; 2] {
        let Self { simd, trajectories, len, window } = *self;
        let lanes = S::F32_LANES;
        let zero = simd.splat_f32s(0.0);
        let mut acc = [zero; B];
        let (mut start, mut end) = (zero, zero);
        for &(j, share) in window {
            let base = j as usize * len;
            let share = simd.splat_f32s(share);
            let (block, _) = S::as_simd_f32s(&trajectories[base + at..base + at + B * lanes]);
            let block: &[S::f32s; B] = block.try_into().expect("B whole vectors");
            for i in 0..B {
                acc[i] = simd.add_f32s(acc[i], simd.mul_f32s(share, block[i]));
            }
            if EDGES {
                let (first, _) = S::as_simd_f32s(&trajectories[base..base + lanes]);
                let (last, _) = S::as_simd_f32s(&trajectories[base + len - lanes..base + len]);
                start = simd.add_f32s(start, simd.mul_f32s(share, first[0]));
                end = simd.add_f32s(end, simd.mul_f32s(share, last[0]));
            }
        }
        if B > 0 {
            let (outs, _) = S::as_mut_simd_f32s(&mut out[at..at + B * lanes]);
            outs.copy_from_slice(&acc);
        }
        [start, end]
    }
}
