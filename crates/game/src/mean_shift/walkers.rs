//! The seeds' climb: every candidate starts a walker at its endpoint; all walkers step
//! together and converged ones are frozen.
//!
//! Walkers that stand on bit-identical points are merged: the same point gives the same
//! window, the same next point and the same shift, so from then on one walker does the
//! work of all of them and the result is exactly what each would have reached alone.
//! With a flat kernel this happens after one step for every seed whose window holds the
//! same candidates, so after the first step only a handful of walkers remain.

use super::kernel::{Kernel, Lanes, LANES};
use super::pool::Scratch;
use super::{lanes_below, masks, MeanShift};
use pulp::Simd;

/// Walker slots that are free in a [`PointTable`].
const EMPTY: u32 = u32::MAX;

/// A set of points (`[I * 2]` f32, compared by bits), for merging walkers and grouping
/// converged points: the first [`LANES`] distinct points are kept as keys of their bits
/// (a few distinct points are the common case), compared with a whole block of lanes at
/// once by [`PointSet::insert_block`] or one by one by [`PointSet::insert`]; the rest go
/// to a hash table.
pub(crate) struct PointSet {
    /// The first [`LANES`] distinct points' bits (points of up to four coordinates, zeros
    /// past the last; larger ones all go to the table).
    keys: [[u32; 4]; LANES],
    /// Their ids.
    ids: [u32; LANES],
    /// How many of `keys` hold points.
    n: usize,
    /// Points past the first [`LANES`] (made when first needed).
    table: Option<PointTable>,
    /// Whether the table holds any point.
    in_table: bool,
    /// Points it was made for.
    capacity: usize,
}

/// Which lanes of `bits` (coordinate `c` of lane `l` at `bits[c][l]`) are `key`, as a mask.
#[inline(always)]
fn lanes_matching<S: Simd, const D: usize>(simd: S, bits: &[[u32; LANES]; D], key: &[u32; 4]) -> u32 {
    (0..D).fold(lanes_below(LANES), |same, c| same & masks::where_u32_is(simd, &bits[c], key[c]))
}

impl PointSet {
    /// A set for up to `n` points.
    #[inline(always)]
    pub(crate) fn new(n: usize) -> Self {
        Self { keys: [[0; 4]; LANES], ids: [0; LANES], n: 0, table: None, in_table: false, capacity: n }
    }

    /// Empties the set.
    #[inline(always)]
    pub(crate) fn clear(&mut self) {
        self.n = 0;
        if self.in_table {
            if let Some(table) = &mut self.table {
                table.clear();
            }
            self.in_table = false;
        }
    }

    /// Inserts point `id` (at `points[id * dim..]`): returns the id of a bit-identical
    /// point already in the set, or `id` itself when it is new.
    #[inline(always)]
    pub(crate) fn insert(&mut self, id: usize, points: &[f32], dim: usize) -> usize {
        let point = &points[id * dim..(id + 1) * dim];
        if dim <= 4 {
            let mut key = [0u32; 4];
            for (k, v) in key.iter_mut().zip(point) {
                *k = v.to_bits();
            }
            for l in 0..self.n {
                if self.keys[l] == key {
                    return self.ids[l] as usize;
                }
            }
            if self.n < LANES {
                self.keys[self.n] = key;
                self.ids[self.n] = id as u32;
                self.n += 1;
                return id;
            }
        }
        self.in_table = true;
        self.table.get_or_insert_with(|| PointTable::new(self.capacity)).insert(id, points, dim)
    }

    /// [`PointSet::insert`] for the lanes in mask `lanes` of a block of points of `D <= 4`
    /// coordinates (coordinate `c` of lane `l` at `rows[c][l]`, id `ids[l]`), in lane
    /// order, every lane tested against each key at once: writes each lane's id (its own
    /// when new) to `found` and returns the masks of the new lanes and of the lanes left
    /// for [`PointSet::insert`] (new to the keys when they are full; their points must
    /// be written first, for the table).
    #[inline(always)]
    pub(crate) fn insert_block<S: Simd, const D: usize>(
        &mut self,
        simd: S,
        rows: &[Lanes],
        ids: &[u32; LANES],
        lanes: u32,
        found: &mut [u32; LANES],
    ) -> (u32, u32) {
        let mut bits = [[0u32; LANES]; D];
        for (b, row) in bits.iter_mut().zip(rows) {
            for l in 0..LANES {
                b[l] = row[l].to_bits();
            }
        }
        // Each lane takes the id of the first key it matches (ids by mask, a select).
        let take = |found: &mut [u32; LANES], same: u32, id: u32| {
            for (l, f) in found.iter_mut().enumerate() {
                if same >> l & 1 != 0 {
                    *f = id;
                }
            }
        };
        let mut open = lanes;
        for k in 0..self.n {
            let same = lanes_matching(simd, &bits, &self.keys[k]) & open;
            take(found, same, self.ids[k]);
            open &= !same;
        }
        // The lowest open lane is a new point: it and the open lanes on the same bits
        // take its id.
        let mut new = 0;
        while open != 0 && self.n < LANES {
            let l = open.trailing_zeros() as usize;
            let mut key = [0u32; 4];
            for (c, b) in bits.iter().enumerate() {
                key[c] = b[l];
            }
            (self.keys[self.n], self.ids[self.n]) = (key, ids[l]);
            self.n += 1;
            let same = lanes_matching(simd, &bits, &key) & open;
            take(found, same, ids[l]);
            new |= 1 << l;
            open &= !same;
        }
        (new, open)
    }
}

/// An open-addressing set of points (`[I * 2]` f32, compared by bits). Its slots come
/// from the thread's pool.
struct PointTable {
    slots: Scratch<u32>,
    mask: usize,
}

impl PointTable {
    /// A table for up to `n` points.
    fn new(n: usize) -> Self {
        let size = (2 * n).next_power_of_two().max(16);
        Self { slots: Scratch::filled(size, EMPTY), mask: size - 1 }
    }

    /// Empties the table.
    #[inline(always)]
    fn clear(&mut self) {
        self.slots.fill(EMPTY);
    }

    /// Inserts point `id` (at `points[id * dim..]`): returns the id of a bit-identical
    /// point already in the table, or `id` itself when it is new.
    #[inline(always)]
    fn insert(&mut self, id: usize, points: &[f32], dim: usize) -> usize {
        let key = &points[id * dim..(id + 1) * dim];
        // Coordinates mixed by rotations (independent, so they overlap), then one multiply.
        let mut mixed: u64 = 0;
        for (i, v) in key.iter().enumerate() {
            mixed ^= u64::from(v.to_bits()).rotate_left(17 * i as u32);
        }
        let mut slot = (mixed.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32) as usize & self.mask;
        loop {
            let there = self.slots[slot];
            if there == EMPTY {
                self.slots[slot] = id as u32;
                return id;
            }
            let other = &points[there as usize * dim..(there as usize + 1) * dim];
            if other.iter().zip(key).all(|(a, b)| a.to_bits() == b.to_bits()) {
                return there as usize;
            }
            slot = (slot + 1) & self.mask;
        }
    }
}

/// Where the seeds climbed to.
pub(crate) struct Climb {
    /// Each seed's converged point, `[K, I * 2]`.
    pub(crate) points: Vec<f32>,
    /// A seed whose point is bitwise seed `s`'s (the walker `s` followed; `s` itself
    /// when never merged or not known), `[K]`.
    pub(crate) roots: Scratch<u32>,
    /// Window evaluations made (each against all K candidates).
    pub(crate) evaluations: usize,
}

impl MeanShift {
    /// Which lanes moved at least `tol` (the mean over agents of the distances moved), as
    /// a mask. For one or two agents from the squared distances, without square roots:
    /// one agent moved `tol` when `s >= tol^2`; two agents when not `sqrt(s1) + sqrt(s2)
    /// < 2 tol` (the kernel's window test, the same operations). A NaN never moves.
    #[inline(always)]
    fn moving<S: Simd>(&self, simd: S, squared: &[Lanes; 2], shift: &Lanes, n_agents: usize) -> u32 {
        match n_agents {
            1 => {
                let limit = simd.splat_f32s(self.tol * self.tol);
                masks::where_f32::<S, 1>([&squared[0]], |[s]| simd.greater_than_or_equal_f32s(s, limit))
            }
            2 => {
                let limit = simd.splat_f32s((2.0 * self.tol) * (2.0 * self.tol));
                let (zero, four) = (simd.splat_f32s(0.0), simd.splat_f32s(4.0));
                let inside = masks::where_f32::<S, 2>([&squared[0], &squared[1]], |[s1, s2]| {
                    let r = simd.sub_f32s(limit, simd.add_f32s(s1, s2));
                    let product = simd.mul_f32s(four, simd.mul_f32s(s1, s2));
                    simd.and_m32s(simd.greater_than_f32s(r, zero), simd.less_than_f32s(product, simd.mul_f32s(r, r)))
                });
                let ordered = masks::where_f32::<S, 2>([&squared[0], &squared[1]], |[s1, s2]| {
                    let sum = simd.add_f32s(s1, s2);
                    simd.equal_f32s(sum, sum)
                });
                !inside & ordered
            }
            n => {
                let (n, tol) = (simd.splat_f32s(n as f32), simd.splat_f32s(self.tol));
                masks::where_f32::<S, 1>([shift], |[s]| simd.greater_than_or_equal_f32s(simd.div_f32s(s, n), tol))
            }
        }
    }

    /// Climbs every seed to its converged point.
    #[inline(always)]
    pub(crate) fn converge<S: Simd>(&self, simd: S, kernel: &Kernel, n_agents: usize) -> Climb {
        let k = kernel.len();
        let dim = n_agents * 2;
        // Every walker's point is written by the first step (its candidate's endpoint
        // when its window is empty).
        let mut x = vec![0f32; k * dim];
        // A merged walker follows the one it merged into.
        let mut parent = Scratch::iota(k);
        let mut active = Scratch::iota(k);
        let mut set = PointSet::new(k);
        let (mut block, mut sums) = (Scratch::filled(dim, [0f32; LANES]), Scratch::filled(dim, [0f32; LANES]));
        let mut mass = [0f32; LANES];
        let mut evaluations = 0;
        for iteration in 0..self.max_iters {
            if active.is_empty() {
                break;
            }
            evaluations += active.len();
            set.clear();
            // Walkers still moving are packed to the front of `active` as they are seen
            // (never past the block being read).
            let mut still = 0;
            for start in (0..active.len()).step_by(LANES) {
                let lanes = (active.len() - start).min(LANES);
                // Each lane's walker: in the first step the walkers in order, after it the
                // active ones (spare lanes repeat the last; their results are not read).
                let mut ids = [0u32; LANES];
                for (l, id) in ids.iter_mut().enumerate() {
                    *id = (start + l) as u32;
                }
                if iteration == 0 {
                    // Every walker still stands on its own candidate: the kernel's rows of
                    // coordinates are the block (padding in spare lanes).
                    for (c, row) in block.iter_mut().enumerate() {
                        *row = *kernel.row(c, start / LANES);
                    }
                } else {
                    for l in 0..LANES {
                        ids[l] = active[start + l.min(lanes - 1)];
                        for (c, row) in block.iter_mut().enumerate() {
                            row[l] = x[ids[l] as usize * dim + c];
                        }
                    }
                }
                kernel.step_block(&block, &mut sums, &mut mass, lanes);
                // Next points and how far they moved, for the whole block at once (lanes
                // with an empty window are skipped below): squared distances per agent for
                // one or two agents, else the summed distances. One division per lane, then
                // products (a division costs several).
                let (mut squared, mut shift) = ([[0f32; LANES]; 2], [0f32; LANES]);
                let mut inverse = [0f32; LANES];
                for l in 0..LANES {
                    inverse[l] = 1.0 / mass[l];
                }
                for a in 0..n_agents {
                    // Local copies of the rows, so that the lanes vectorise.
                    let (sx, sy, bx, by) = (sums[2 * a], sums[2 * a + 1], block[2 * a], block[2 * a + 1]);
                    let (mut nx, mut ny, mut moved) = ([0f32; LANES], [0f32; LANES], [0f32; LANES]);
                    for l in 0..LANES {
                        (nx[l], ny[l]) = (sx[l] * inverse[l], sy[l] * inverse[l]);
                        let (dx, dy) = (bx[l] - nx[l], by[l] - ny[l]);
                        moved[l] = dx * dx + dy * dy;
                    }
                    if n_agents <= 2 {
                        squared[a] = moved;
                    } else {
                        for l in 0..LANES {
                            shift[l] += moved[l].sqrt();
                        }
                    }
                    (sums[2 * a], sums[2 * a + 1]) = (nx, ny);
                }
                let moving = self.moving(simd, &squared, &shift, n_agents);
                // Lane masks: walkers with a non-empty window (an empty one: the walker
                // stays, and stops; a mass is a sum of finite weights >= 0, never NaN), and
                // those still moving.
                let zero = simd.splat_f32s(0.0);
                let valid =
                    masks::where_f32::<S, 1>([&mass], |[m]| simd.greater_than_f32s(m, zero)) & lanes_below(lanes);
                let going = valid & moving;
                if iteration == 0 {
                    for_lanes(lanes_below(lanes) & !valid, |l| write_point(&mut x, ids[l] as usize, &block, l));
                }
                // A moving walker follows the first one on the same bits, if any (walkers
                // come in seed order); only new points are written (and stopped ones): a
                // merged walker's point is its root's, copied at the end.
                // (Lanes not moving keep their own id: in the first step, their parent.)
                let mut found = ids;
                let (mut new, rest) = match dim {
                    2 => set.insert_block::<S, 2>(simd, &sums, &ids, going, &mut found),
                    4 => set.insert_block::<S, 4>(simd, &sums, &ids, going, &mut found),
                    _ => (0, going),
                };
                for_lanes((valid & !going) | new | rest, |l| write_point(&mut x, ids[l] as usize, &sums, l));
                for_lanes(rest, |l| {
                    let first = set.insert(ids[l] as usize, &x, dim) as u32;
                    found[l] = first;
                    new |= u32::from(first == ids[l]) << l;
                });
                if iteration == 0 {
                    // The block's walkers are consecutive, each still its own parent: one
                    // copy for all lanes.
                    parent[start..start + lanes].copy_from_slice(&found[..lanes]);
                } else {
                    for_lanes(going, |l| parent[ids[l] as usize] = found[l]);
                }
                for_lanes(new, |l| {
                    active[still] = ids[l];
                    still += 1;
                });
            }
            active.truncate(still);
        }
        // Walkers merge into earlier ones (the set returns the first inserted, and
        // `active` stays in seed order), so in seed order a parent's parent is already
        // its root.
        match dim {
            2 => follow_roots::<2>(&mut parent, &mut x),
            4 => follow_roots::<4>(&mut parent, &mut x),
            _ => {
                for seed in 0..k {
                    let root = parent[parent[seed] as usize] as usize;
                    debug_assert!(root <= seed);
                    parent[seed] = root as u32;
                    x.copy_within(root * dim..(root + 1) * dim, seed * dim);
                }
            }
        }
        Climb { points: x, roots: parent, evaluations }
    }
}

/// Points of `D` coordinates: each seed's parent becomes its root (a parent's parent, in
/// seed order) and its point the root's, copied without a branch (a root copies itself).
#[inline(always)]
fn follow_roots<const D: usize>(parent: &mut [u32], x: &mut [f32]) {
    for seed in 0..parent.len() {
        let root = parent[parent[seed] as usize] as usize;
        debug_assert!(root <= seed);
        parent[seed] = root as u32;
        let point: [f32; D] = x[root * D..(root + 1) * D].try_into().expect("D coordinates");
        x[seed * D..(seed + 1) * D].copy_from_slice(&point);
    }
}

/// Runs `f` for each lane in mask `lanes`, lowest first.
#[inline(always)]
fn for_lanes(mut lanes: u32, mut f: impl FnMut(usize)) {
    while lanes != 0 {
        f(lanes.trailing_zeros() as usize);
        lanes &= lanes - 1;
    }
}

/// Writes lane `l` of `rows` (one row per coordinate) as walker `walker`'s point.
#[inline(always)]
fn write_point(x: &mut [f32], walker: usize, rows: &[Lanes], l: usize) {
    let dim = rows.len();
    match dim {
        2 => x[walker * 2..walker * 2 + 2].copy_from_slice(&[rows[0][l], rows[1][l]]),
        4 => x[walker * 4..walker * 4 + 4].copy_from_slice(&[rows[0][l], rows[1][l], rows[2][l], rows[3][l]]),
        _ => {
            for (c, row) in rows.iter().enumerate() {
                x[walker * dim + c] = row[l];
            }
        }
    }
}
