//! The Boltzmann-weighted flat kernel over K candidates' endpoints: the hot loop.
//!
//! Two loop orders over the same window test:
//! - [`Kernel::step_block`] moves up to [`LANES`] walkers at once, one walker per lane
//!   (a half-width block when at most half as many are left), over every candidate in
//!   turn (its coordinates broadcast): each lane accumulates its own walker's sums, so
//!   there is no horizontal reduction. This is the climb.
//! - [`Kernel::weights`] evaluates one point against [`LANES`] candidates at a time
//!   (a structure of arrays padded to a multiple of [`LANES`], padding weight 0), and
//!   writes every candidate's weight: for mode masses and trajectories.
//!
//! Every loop runs over fixed `[f32; LANES]` arrays, so the compiler vectorises it at
//! whatever width the dispatching caller enables (SSE2, AVX2 or AVX-512); the
//! arithmetic (no fused multiply-adds, fixed summation order) is the same on every
//! path, and so is the result, bit for bit.
//!
//! The window test avoids square roots where it can (`d` is the sum over agents of
//! per-agent Euclidean distances, `L = I b`):
//! - one agent: `s < b^2` with `s` the squared distance;
//! - two agents: `sqrt(s1) + sqrt(s2) < L` exactly when `r = L^2 - s1 - s2 > 0` and
//!   `4 s1 s2 < r^2` (square both sides twice; both sides are non-negative);
//! - more agents: the sum of square roots.

use super::endpoint_at;
use super::pool::Scratch;
use crate::exp::exp_nonpositive;

/// Walkers per block and candidates per chunk: one AVX-512 register of f32, two AVX2 or
/// four SSE registers.
pub(crate) const LANES: usize = 16;

/// One lane's worth of f32.
pub(crate) type Lanes = [f32; LANES];

/// The kernel's candidates and weights.
pub(crate) struct Kernel {
    /// Candidates, `K`.
    k: usize,
    /// `K` rounded up to a multiple of [`LANES`].
    padded: usize,
    n_agents: usize,
    /// Coordinate `c` of agent `a` of candidate `j` at `soa[(2 a + c) padded + j]`.
    soa: Scratch<f32>,
    /// Candidate `j`'s record at `terms[j (4 I + 1)..]` for one or two agents (its `I * 2`
    /// coordinates, its weight `w_j`, then the terms `w_j e_j` of the window's sums), at
    /// `terms[j (2 I + 1)..]` for more (coordinates and weight).
    terms: Scratch<f32>,
    /// `exp(A_j - max A)`, 0 for padding, `[padded]`.
    boltzmann: Scratch<f32>,
    /// `b^2` (one agent), `(2 b)^2` (two agents) or `I b` (more).
    limit: f32,
}

/// `v[at..at + LANES]` as an array (one bounds check per chunk, none per lane).
#[inline(always)]
fn chunk(v: &[f32], at: usize) -> &Lanes {
    v[at..at + LANES].try_into().expect("chunks lie inside the padded arrays")
}

/// The first `N` lanes of a row.
#[inline(always)]
fn first<const N: usize>(row: &Lanes) -> [f32; N] {
    row[..N].try_into().expect("N is at most LANES")
}

/// The sum of a chunk's lanes in a fixed order (a pairwise tree).
#[inline(always)]
fn lane_sum(v: &Lanes) -> f32 {
    let mut half = *v;
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            half[l] += half[l + width];
        }
        width /= 2;
    }
    half[0]
}

/// The largest of a chunk's lanes (no NaN among them) by a pairwise tree of selects:
/// a fold of `f32::max` is a chain of NaN-aware compares.
#[inline(always)]
pub(crate) fn lane_max(v: &Lanes) -> f32 {
    let mut half = *v;
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            half[l] = if half[l + width] > half[l] { half[l + width] } else { half[l] };
        }
        width /= 2;
    }
    half[0]
}

/// The squared distance of a coordinate difference.
#[inline(always)]
fn squared(dx: f32, dy: f32) -> f32 {
    dx * dx + dy * dy
}

/// `sum + v` where `inside`, else `sum` (a merge-masked add). The same bits as adding
/// 0 outside: a sum that starts at +0 never becomes -0.
#[inline(always)]
fn masked_add(sum: f32, v: f32, inside: bool) -> f32 {
    if inside {
        sum + v
    } else {
        sum
    }
}

/// Two agents: whether `sqrt(s1) + sqrt(s2) < L` (`limit = L^2`), without square roots.
#[inline(always)]
fn inside_two(s1: f32, s2: f32, limit: f32) -> bool {
    let r = limit - (s1 + s2);
    (r > 0.0) & (4.0 * (s1 * s2) < r * r)
}

/// The records and coordinate rows of `I` agents (`D = 2 I` coordinates, one or two
/// agents): coordinates, weight, then the terms `w_j e_j`; with the sizes known, each
/// part of a record is one store.
#[inline(always)]
fn fill_records<const I: usize, const D: usize>(
    trajectories: &[f32],
    n_steps: usize,
    boltzmann: &[f32],
    terms: &mut [f32],
    soa: &mut [f32],
    padded: usize,
) {
    for (j, record) in terms.chunks_exact_mut(2 * D + 1).enumerate() {
        let w = boltzmann[j];
        let mut e = [0f32; D];
        for a in 0..I {
            let at = endpoint_at(j, a, I, n_steps);
            (e[2 * a], e[2 * a + 1]) = (trajectories[at], trajectories[at + 1]);
        }
        record[..D].copy_from_slice(&e);
        record[D] = w;
        record[D + 1..].copy_from_slice(&e.map(|v| w * v));
        for (c, &v) in e.iter().enumerate() {
            soa[c * padded + j] = v;
        }
    }
}

impl Kernel {
    /// The kernel over the endpoints of `trajectories` (`[K, I, T, 2]`) with `scores` `[K]`.
    #[inline(always)]
    pub(crate) fn new(trajectories: &[f32], scores: &[f32], n_agents: usize, n_steps: usize, bandwidth: f32) -> Self {
        let k = scores.len();
        let dim = 2 * n_agents;
        let padded = k.div_ceil(LANES) * LANES;
        // The best score, lane-wise: whole chunks, then the rest in the first lanes.
        let mut lanes = [f32::NEG_INFINITY; LANES];
        let mut chunks = scores.chunks_exact(LANES);
        for chunk in &mut chunks {
            for (b, &a) in lanes.iter_mut().zip(chunk) {
                *b = if a > *b { a } else { *b };
            }
        }
        for (b, &a) in lanes.iter_mut().zip(chunks.remainder()) {
            *b = if a > *b { a } else { *b };
        }
        let best = lane_max(&lanes);
        let mut boltzmann = Scratch::filled(padded, 0f32);
        for (b, &a) in boltzmann.iter_mut().zip(scores) {
            *b = exp_nonpositive(a - best);
        }
        // Each candidate's record: its coordinates and weight, then for one or two
        // agents the terms of the window's sums.
        let stride = if n_agents <= 2 { 2 * dim + 1 } else { dim + 1 };
        let mut soa = Scratch::filled(dim * padded, 0f32);
        let mut terms = Scratch::filled(stride * k, 0f32);
        match n_agents {
            1 => fill_records::<1, 2>(trajectories, n_steps, &boltzmann, &mut terms, &mut soa, padded),
            2 => fill_records::<2, 4>(trajectories, n_steps, &boltzmann, &mut terms, &mut soa, padded),
            _ => {
                for (j, record) in terms.chunks_exact_mut(stride).enumerate() {
                    for a in 0..n_agents {
                        let at = endpoint_at(j, a, n_agents, n_steps);
                        for c in 0..2 {
                            soa[(2 * a + c) * padded + j] = trajectories[at + c];
                            record[2 * a + c] = trajectories[at + c];
                        }
                    }
                    record[dim] = boltzmann[j];
                }
            }
        }
        let limit = match n_agents {
            1 => bandwidth * bandwidth,
            2 => (2.0 * bandwidth) * (2.0 * bandwidth),
            n => n as f32 * bandwidth,
        };
        Self { k, padded, n_agents, soa, terms, boltzmann, limit }
    }

    /// Candidates, `K`.
    pub(crate) fn len(&self) -> usize {
        self.k
    }

    /// `K` rounded up to a multiple of [`LANES`].
    pub(crate) fn padded(&self) -> usize {
        self.padded
    }

    /// The windows of `walkers` (at most [`LANES`]) walkers, one per lane: `x[c]` holds
    /// coordinate `c` (`I * 2` of them) of every lane's point; the weighted sums of the
    /// candidates' coordinates go to `sums[c]` (not yet divided) and the total weights to
    /// `mass`. Lanes past `walkers` may hold anything afterwards.
    #[inline(always)]
    pub(crate) fn step_block(&self, x: &[Lanes], sums: &mut [Lanes], mass: &mut Lanes, walkers: usize) {
        // Up to 8 walkers take half-width registers (measured faster than a full-width
        // block); each lane's arithmetic is the same at either width.
        match (self.n_agents, walkers <= LANES / 2) {
            (1, true) => self.step_block_one::<{ LANES / 2 }>(x, sums, mass),
            (1, false) => self.step_block_one::<LANES>(x, sums, mass),
            (2, true) => self.step_block_two::<{ LANES / 2 }>(x, sums, mass),
            (2, false) => self.step_block_two::<LANES>(x, sums, mass),
            (_, true) => self.step_block_many::<{ LANES / 2 }>(x, sums, mass),
            (_, false) => self.step_block_many::<LANES>(x, sums, mass),
        }
    }

    #[inline(always)]
    fn step_block_one<const N: usize>(&self, x: &[Lanes], sums: &mut [Lanes], mass: &mut Lanes) {
        let (x0, x1) = (first::<N>(&x[0]), first::<N>(&x[1]));
        let (mut m, mut a0, mut a1) = ([0f32; N], [0f32; N], [0f32; N]);
        for e in self.terms.chunks_exact(5) {
            let (e0, e1) = (e[0], e[1]);
            // Lanes outside the window keep their sums: one masked add per sum.
            // (The test in a loop of its own: fused with the adds, the sums went to memory.)
            let mut inside = [false; N];
            for l in 0..N {
                inside[l] = squared(x0[l] - e0, x1[l] - e1) < self.limit;
            }
            let (w, w0, w1) = (e[2], e[3], e[4]);
            for l in 0..N {
                m[l] = masked_add(m[l], w, inside[l]);
                a0[l] = masked_add(a0[l], w0, inside[l]);
                a1[l] = masked_add(a1[l], w1, inside[l]);
            }
        }
        sums[0][..N].copy_from_slice(&a0);
        sums[1][..N].copy_from_slice(&a1);
        mass[..N].copy_from_slice(&m);
    }

    #[inline(always)]
    fn step_block_two<const N: usize>(&self, x: &[Lanes], sums: &mut [Lanes], mass: &mut Lanes) {
        let (x0, x1, x2, x3) = (first::<N>(&x[0]), first::<N>(&x[1]), first::<N>(&x[2]), first::<N>(&x[3]));
        let mut m = [0f32; N];
        let (mut a0, mut a1, mut a2, mut a3) = ([0f32; N], [0f32; N], [0f32; N], [0f32; N]);
        for e in self.terms.chunks_exact(9) {
            let (e0, e1, e2, e3) = (e[0], e[1], e[2], e[3]);
            let mut inside = [false; N];
            for l in 0..N {
                let s1 = squared(x0[l] - e0, x1[l] - e1);
                let s2 = squared(x2[l] - e2, x3[l] - e3);
                inside[l] = inside_two(s1, s2, self.limit);
            }
            // Lanes outside the window keep their sums: one masked add per sum.
            let (w, w0, w1, w2, w3) = (e[4], e[5], e[6], e[7], e[8]);
            for l in 0..N {
                m[l] = masked_add(m[l], w, inside[l]);
                a0[l] = masked_add(a0[l], w0, inside[l]);
                a1[l] = masked_add(a1[l], w1, inside[l]);
                a2[l] = masked_add(a2[l], w2, inside[l]);
                a3[l] = masked_add(a3[l], w3, inside[l]);
            }
        }
        for (row, acc) in sums.iter_mut().zip([a0, a1, a2, a3]) {
            row[..N].copy_from_slice(&acc);
        }
        mass[..N].copy_from_slice(&m);
    }

    #[inline(always)]
    fn step_block_many<const N: usize>(&self, x: &[Lanes], sums: &mut [Lanes], mass: &mut Lanes) {
        let dim = 2 * self.n_agents;
        sums.iter_mut().for_each(|s| *s = [0.0; LANES]);
        *mass = [0.0; LANES];
        for e in self.terms.chunks_exact(dim + 1) {
            let mut d = [0f32; N];
            for a in 0..self.n_agents {
                for l in 0..N {
                    d[l] += squared(x[2 * a][l] - e[2 * a], x[2 * a + 1][l] - e[2 * a + 1]).sqrt();
                }
            }
            let mut w = [0f32; N];
            for l in 0..N {
                w[l] = if d[l] < self.limit { e[dim] } else { 0.0 };
                mass[l] += w[l];
            }
            for (c, sum) in sums.iter_mut().enumerate().take(dim) {
                for l in 0..N {
                    sum[l] += w[l] * e[c];
                }
            }
        }
    }

    /// Each candidate's weight at `x` (`[I * 2]`) into `w` (`[K]` rounded up to
    /// [`Kernel::padded`], padding weights 0); returns their sum.
    #[inline(always)]
    pub(crate) fn weights(&self, x: &[f32], w: &mut [f32]) -> f32 {
        let mut total = [0f32; LANES];
        for (c, out) in w.chunks_exact_mut(LANES).enumerate().take(self.padded / LANES) {
            let wc = match self.n_agents {
                1 => self.chunk_one(c, x),
                2 => self.chunk_two(c, x),
                _ => self.chunk_many(c, x),
            };
            for l in 0..LANES {
                total[l] += wc[l];
            }
            out.copy_from_slice(&wc);
        }
        lane_sum(&total)
    }

    /// The rows of chunk `c`: coordinate `d` of candidates `c LANES..(c + 1) LANES`.
    #[inline(always)]
    pub(crate) fn row(&self, d: usize, c: usize) -> &Lanes {
        chunk(&self.soa, d * self.padded + c * LANES)
    }

    #[inline(always)]
    fn chunk_one(&self, c: usize, x: &[f32]) -> Lanes {
        let (b, e0, e1) = (chunk(&self.boltzmann, c * LANES), self.row(0, c), self.row(1, c));
        let mut w = [0f32; LANES];
        for l in 0..LANES {
            w[l] = if squared(x[0] - e0[l], x[1] - e1[l]) < self.limit { b[l] } else { 0.0 };
        }
        w
    }

    #[inline(always)]
    fn chunk_two(&self, c: usize, x: &[f32]) -> Lanes {
        let b = chunk(&self.boltzmann, c * LANES);
        let (e0, e1, e2, e3) = (self.row(0, c), self.row(1, c), self.row(2, c), self.row(3, c));
        let mut w = [0f32; LANES];
        for l in 0..LANES {
            let s1 = squared(x[0] - e0[l], x[1] - e1[l]);
            let s2 = squared(x[2] - e2[l], x[3] - e3[l]);
            w[l] = if inside_two(s1, s2, self.limit) { b[l] } else { 0.0 };
        }
        w
    }

    #[inline(always)]
    fn chunk_many(&self, c: usize, x: &[f32]) -> Lanes {
        let b = chunk(&self.boltzmann, c * LANES);
        let mut d = [0f32; LANES];
        for a in 0..self.n_agents {
            let (ex, ey) = (self.row(2 * a, c), self.row(2 * a + 1, c));
            for l in 0..LANES {
                d[l] += squared(x[2 * a] - ex[l], x[2 * a + 1] - ey[l]).sqrt();
            }
        }
        let mut w = [0f32; LANES];
        for l in 0..LANES {
            w[l] = if d[l] < self.limit { b[l] } else { 0.0 };
        }
        w
    }
}
