//! The seeds' climb: every candidate starts a walker at its endpoint; all walkers step
//! together and converged ones are frozen.
//!
//! Walkers that stand on bit-identical points are merged: the same point gives the same
//! window, the same next point and the same shift, so from then on one walker does the
//! work of all of them and the result is exactly what each would have reached alone.
//! With a flat kernel this happens after one step for every seed whose window holds the
//! same candidates, so after the first step only a handful of walkers remain.

use super::kernel::{inside_two, Kernel, Lanes, LANES};
use super::pool::Scratch;
use super::MeanShift;

/// Walker slots that are free in a [`PointTable`].
const EMPTY: u32 = u32::MAX;

/// A set of points (`[I * 2]` f32, compared by bits), for merging walkers and grouping
/// converged points: the first [`LANES`] distinct points are compared one by one as
/// packed bits (a few distinct points are the common case); the rest go to a hash table.
pub(crate) struct PointSet {
    /// The first [`LANES`] distinct points' bits, packed (points of up to four
    /// coordinates; larger ones all go to the table).
    keys: [u128; LANES],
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

impl PointSet {
    /// A set for up to `n` points.
    #[inline(always)]
    pub(crate) fn new(n: usize) -> Self {
        Self { keys: [0; LANES], ids: [0; LANES], n: 0, table: None, in_table: false, capacity: n }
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
            // Four places written out, so that every shift is a constant.
            let bits = |c: usize| point.get(c).map_or(0, |v| u128::from(v.to_bits()));
            let key = bits(0) | bits(1) << 32 | bits(2) << 64 | bits(3) << 96;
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
    /// Which lanes moved at least `tol` (the mean over agents of the distances moved).
    /// For one or two agents from the squared distances, without square roots: one
    /// agent moved `tol` when `s >= tol^2`; two agents when not `sqrt(s1) + sqrt(s2) <
    /// 2 tol` (the kernel's window test). A NaN never moves.
    #[inline(always)]
    fn moving(&self, squared: &[Lanes; 2], shift: &Lanes, n_agents: usize) -> [bool; LANES] {
        let mut moving = [false; LANES];
        match n_agents {
            1 => {
                let limit = self.tol * self.tol;
                for l in 0..LANES {
                    moving[l] = squared[0][l] >= limit;
                }
            }
            2 => {
                let limit = (2.0 * self.tol) * (2.0 * self.tol);
                for l in 0..LANES {
                    let (s1, s2) = (squared[0][l], squared[1][l]);
                    moving[l] = !inside_two(s1, s2, limit) & !(s1 + s2).is_nan();
                }
            }
            n => {
                for l in 0..LANES {
                    moving[l] = shift[l] / n as f32 >= self.tol;
                }
            }
        }
        moving
    }

    /// Climbs every seed to its converged point.
    #[inline(always)]
    pub(crate) fn converge(&self, kernel: &Kernel, n_agents: usize) -> Climb {
        let k = kernel.len();
        let dim = n_agents * 2;
        // Every walker's point is written by the first step (its candidate's endpoint
        // when its window is empty).
        let mut x = vec![0f32; k * dim];
        // A merged walker follows the one it merged into.
        let mut parent = Scratch::from_iter(0..k as u32);
        let mut active = Scratch::from_iter(0..k as u32);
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
                if iteration == 0 {
                    // Every walker still stands on its own candidate, in order: the
                    // kernel's rows of coordinates are the block (padding in spare lanes).
                    for (c, row) in block.iter_mut().enumerate() {
                        *row = *kernel.row(c, start / LANES);
                    }
                } else {
                    for l in 0..LANES {
                        // Spare lanes repeat the last walker; their results are not read.
                        let walker = active[start + l.min(lanes - 1)] as usize;
                        for (c, row) in block.iter_mut().enumerate() {
                            row[l] = x[walker * dim + c];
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
                let moving = self.moving(&squared, &shift, n_agents);
                for l in 0..lanes {
                    let walker = active[start + l] as usize;
                    if mass[l] <= 0.0 {
                        // An empty window: the walker stays (and stops).
                        if iteration == 0 {
                            write_point(&mut x, walker, &block, l);
                        }
                        continue;
                    }
                    write_point(&mut x, walker, &sums, l);
                    if moving[l] {
                        // Still moving: it follows an earlier walker on the same bits, if
                        // any (walkers come in seed order).
                        let first = set.insert(walker, &x, dim);
                        parent[walker] = first as u32;
                        if first == walker {
                            active[still] = walker as u32;
                            still += 1;
                        }
                    }
                }
            }
            active.truncate(still);
        }
        // Walkers merge into earlier ones (the set returns the first inserted, and
        // `active` stays in seed order), so in seed order a parent's parent is already
        // its root.
        for seed in 0..k {
            let root = parent[parent[seed] as usize];
            debug_assert!(root as usize <= seed);
            if root as usize != seed {
                parent[seed] = root;
                copy_point(&mut x, root as usize, seed, dim);
            }
        }
        Climb { points: x, roots: parent, evaluations }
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

/// Copies point `from` over point `to` (`from < to`).
#[inline(always)]
fn copy_point(x: &mut [f32], from: usize, to: usize, dim: usize) {
    let (head, tail) = x.split_at_mut(to * dim);
    let source = &head[from * dim..(from + 1) * dim];
    match dim {
        2 => tail[..2].copy_from_slice(&<[f32; 2]>::try_from(source).expect("two coordinates")),
        4 => tail[..4].copy_from_slice(&<[f32; 4]>::try_from(source).expect("four coordinates")),
        _ => tail[..dim].copy_from_slice(source),
    }
}
