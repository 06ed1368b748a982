//! Mean Shift over joint trajectories (DESIGN 5.2, paper eq. 12, interpreted).
//!
//! Every candidate is a seed; a seed moves to the Boltzmann-weighted mean of the
//! candidates within the bandwidth, `w_k = exp(A_k - max_j A_j) 1{d(x, tau_k) < b}`,
//! until it stops moving. The kernel reads endpoints only, so the iteration runs on the
//! `I x 2` endpoint numbers; a mode's full trajectory is formed once, from the weights
//! at its converged point. Converged points closer than the merge radius are one mode;
//! its score is the largest member score (the max-pooling of eq. 13).
//!
//! [`MeanShift::fit`] detects the CPU's vector instructions at run time (AVX-512, AVX2
//! or the baseline) and runs the whole fit compiled for them; the result is bitwise the
//! same on every path ([`MeanShift::fit_baseline`] runs the baseline one).

mod form;
mod kernel;
mod masks;
#[cfg(all(test, target_arch = "x86_64"))]
mod paths;
mod pool;
mod walkers;
mod weights;

use serde::Serialize;

use crate::error::{Error, Result};
use kernel::{lane_max, Kernel, Lanes, LANES};
use pool::Scratch;
use walkers::{Climb, PointSet};
pub use weights::KernelWeights;

/// Mean Shift parameters, checked by [`MeanShiftParams::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShiftParams {
    bandwidth: f32,
    max_iters: usize,
    tol: f32,
    merge_radius: Option<f32>,
}

impl MeanShiftParams {
    /// The most iterations per seed. By default, this is 50.
    pub fn max_iters(mut self, max_iters: usize) -> Self {
        self.max_iters = max_iters;
        self
    }

    /// A seed has converged when it moves less than this (m). By default, this is 1e-3.
    pub fn tol(mut self, tol: f32) -> Self {
        self.tol = tol;
        self
    }

    /// Converged points closer than this (m) are one mode. By default, this is half the bandwidth.
    pub fn merge_radius(mut self, merge_radius: f32) -> Self {
        self.merge_radius = Some(merge_radius);
        self
    }

    /// Validates the parameters.
    pub fn check(self) -> Result<MeanShift> {
        let positive = |name: &'static str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::Param { name, value: v.to_string(), reason: "must be a finite number > 0" })
            }
        };
        positive("bandwidth", self.bandwidth)?;
        positive("tol", self.tol)?;
        if self.max_iters == 0 {
            return Err(Error::Param { name: "max_iters", value: "0".into(), reason: "must be at least 1" });
        }
        let merge_radius = self.merge_radius.unwrap_or(self.bandwidth / 2.0);
        if !(merge_radius.is_finite() && merge_radius >= 0.0) {
            return Err(Error::Param {
                name: "merge_radius",
                value: merge_radius.to_string(),
                reason: "must be a finite number >= 0",
            });
        }
        Ok(MeanShift { bandwidth: self.bandwidth, max_iters: self.max_iters, tol: self.tol, merge_radius })
    }
}

/// Validated Mean Shift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShift {
    bandwidth: f32,
    max_iters: usize,
    tol: f32,
    merge_radius: f32,
}

/// A local Nash equilibrium found by Mean Shift.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mode {
    /// Its joint trajectory, `[I, T, 2]`.
    pub trajectory: Vec<f32>,
    /// Its endpoints, `[I, 2]`.
    pub endpoint: Vec<f32>,
    /// The candidates whose seeds converged here.
    pub members: Vec<usize>,
    /// The largest member score.
    pub score: f32,
}

/// What [`MeanShift::fit`] finds.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanShiftResult {
    /// The modes, by score (highest first; ties by endpoint).
    pub modes: Vec<Mode>,
    /// Each candidate's mode index, `[K]`.
    pub labels: Vec<usize>,
    /// Each seed's converged endpoints, `[K, I * 2]`.
    pub converged: Vec<f32>,
    /// Window evaluations the climb made, each against all K candidates: K in the
    /// first iteration, then one per distinct moving point (the cost of the fit).
    pub window_evaluations: usize,
}

impl MeanShift {
    /// Parameters with the given bandwidth (m): 10 m in the paper.
    #[allow(clippy::new_ret_no_self)]
    pub fn params(bandwidth: f32) -> MeanShiftParams {
        MeanShiftParams { bandwidth, max_iters: 50, tol: 1e-3, merge_radius: None }
    }

    /// The bandwidth.
    pub fn bandwidth(&self) -> f32 {
        self.bandwidth
    }

    /// The most iterations per seed.
    pub fn max_iters(&self) -> usize {
        self.max_iters
    }

    /// The convergence tolerance (m).
    pub fn tol(&self) -> f32 {
        self.tol
    }

    /// The merge radius (m): distinct converged points closer than this are one mode.
    pub fn merge_radius(&self) -> f32 {
        self.merge_radius
    }

    /// Runs Mean Shift on K candidates.
    ///
    /// # Shapes
    /// - `trajectories`: `[K, I, T, 2]`; `scores`: `[K]` (cumulative advantages A_k).
    pub fn fit(
        &self,
        trajectories: &[f32],
        scores: &[f32],
        n_agents: usize,
        n_steps: usize,
    ) -> Result<MeanShiftResult> {
        pulp::Arch::new().dispatch(Fit { ms: self, trajectories, scores, n_agents, n_steps })
    }

    /// [`MeanShift::fit`] compiled for the baseline target only, without run-time
    /// dispatch: bitwise the same result, for tests and for measuring what the wider
    /// vector instructions bring.
    ///
    /// # Shapes
    /// - `trajectories`: `[K, I, T, 2]`; `scores`: `[K]`.
    pub fn fit_baseline(
        &self,
        trajectories: &[f32],
        scores: &[f32],
        n_agents: usize,
        n_steps: usize,
    ) -> Result<MeanShiftResult> {
        Fit { ms: self, trajectories, scores, n_agents, n_steps }.run(pulp::Scalar::new())
    }

    /// Runs Mean Shift on many scenes in parallel (rayon), one result per scene.
    pub fn fit_many(
        &self,
        scenes: &[(&[f32], &[f32])],
        n_agents: usize,
        n_steps: usize,
    ) -> Vec<Result<MeanShiftResult>> {
        use rayon::prelude::*;
        scenes.par_iter().map(|(t, s)| self.fit(t, s, n_agents, n_steps)).collect()
    }

    /// Groups converged points into modes (see the module doc) and forms each mode's
    /// full trajectory once from the weights at its point. Bit-identical converged
    /// points are always one mode; distinct ones merge when closer than the merge radius.
    /// Only the climb's roots need comparing. `None` when the fast kernel cannot form the
    /// modes (a window whose weights all underflowed, or sums beyond f32): the fit is then
    /// the reference's.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn modes_from<S: pulp::Simd>(
        &self,
        simd: S,
        kernel: &Kernel,
        trajectories: &[f32],
        scores: &[f32],
        n_agents: usize,
        n_steps: usize,
        climb: Climb,
    ) -> Result<Option<MeanShiftResult>> {
        let Climb { points: converged, roots, evaluations } = climb;
        let k = scores.len();
        let dim = n_agents * 2;
        let point = |p: usize| &converged[p * dim..(p + 1) * dim];
        // The distinct converged points (each named by its first seed) and each seed's.
        let mut set = PointSet::new(k);
        let mut distinct = Scratch::with_capacity(k);
        let mut seed_point = Scratch::filled(k, 0u32);
        for seed in 0..k {
            // A seed's root comes before it (walkers merge into earlier ones).
            let root = roots[seed] as usize;
            debug_assert!(root <= seed);
            seed_point[seed] = if root != seed {
                seed_point[root]
            } else {
                let first = set.insert(seed, &converged, dim);
                if first == seed {
                    distinct.push(seed);
                    distinct.len() as u32 - 1
                } else {
                    seed_point[first]
                }
            };
        }
        // Per distinct point: how many seeds end there, and their best score.
        let (point_size, point_score) = point_sizes_and_scores(&seed_point, scores, distinct.len());
        // Every distinct point's weights: its mass orders the merge, and a mode's
        // trajectory is formed from its representative's.
        let padded = kernel.padded();
        let mut weights = Scratch::filled(distinct.len() * padded, 0f32);
        let mut mass = Scratch::filled(distinct.len(), 0f32);
        for (p, &seed) in distinct.iter().enumerate() {
            mass[p] = kernel.weights(point(seed), &mut weights[p * padded..(p + 1) * padded]);
        }
        // Merge, densest points first (ties by coordinates): order-independent.
        let mut order = Scratch::from_iter(0..distinct.len());
        order.sort_by(|&a, &b| {
            mass[b].total_cmp(&mass[a]).then_with(|| lexicographic(point(distinct[a]), point(distinct[b])))
        });
        let mut reps = Scratch::with_capacity(distinct.len());
        let mut point_mode = Scratch::filled(distinct.len(), 0usize);
        for &p in &order {
            let here = point(distinct[p]);
            match reps.iter().position(|&r| distance(point(distinct[r]), here, n_agents) < self.merge_radius) {
                Some(m) => point_mode[p] = m,
                None => {
                    point_mode[p] = reps.len();
                    reps.push(p);
                }
            }
        }
        // Each mode's score is its best member's; modes by score, then endpoint.
        let mut merged_score = Scratch::filled(reps.len(), f32::NEG_INFINITY);
        let mut merged_size = Scratch::filled(reps.len(), 0usize);
        for (p, &m) in point_mode.iter().enumerate() {
            merged_score[m] = merged_score[m].max(point_score[p]);
            merged_size[m] += point_size[p];
        }
        let mut by_score = Scratch::from_iter(0..reps.len());
        by_score.sort_by(|&a, &b| {
            merged_score[b]
                .total_cmp(&merged_score[a])
                .then_with(|| lexicographic(point(distinct[reps[a]]), point(distinct[reps[b]])))
        });
        let mut rank = Scratch::filled(reps.len(), 0usize);
        for (new, &old) in by_score.iter().enumerate() {
            rank[old] = new;
        }
        // Each mode's trajectory from its window as (candidate, share) pairs. A finite
        // trajectory proves its window's values finite (see `form`); the candidates
        // outside every window are checked after.
        let len = n_agents * n_steps * 2;
        let chunks = padded / LANES;
        // Per chunk of candidates, a bit for each one inside some window.
        let mut covered = Scratch::filled(chunks, 0u32);
        let mut window = Scratch::filled(k, (0u32, 0f32));
        let mut finite = true;
        // Whether some mode's window holds no candidate: in exact arithmetic a converged
        // point's window holds its members; f32 loses them only at absurd magnitudes.
        let mut empty = false;
        let mut modes = Vec::with_capacity(reps.len());
        for &m in by_score.iter() {
            let rep = reps[m];
            let n =
                compact_window(simd, &weights[rep * padded..(rep + 1) * padded], mass[rep], &mut covered, &mut window);
            empty |= n == 0;
            let mut trajectory = vec![0f32; len];
            form::form(simd, trajectories, len, &window[..n], &mut trajectory);
            finite &= all_finite(&trajectory);
            modes.push(Mode {
                trajectory,
                endpoint: point(distinct[rep]).to_vec(),
                members: vec![0; merged_size[m]],
                score: merged_score[m],
            });
        }
        for (c, &bits) in covered.iter().enumerate() {
            // Padding candidates count as covered.
            let mut outside = !bits & lanes_below(k - c * LANES);
            while outside != 0 {
                let j = c * LANES + outside.trailing_zeros() as usize;
                finite &= all_finite(&trajectories[j * len..(j + 1) * len]);
                outside &= outside - 1;
            }
        }
        if !finite || empty || !all_finite(&converged) {
            first_not_finite("trajectories", trajectories)?;
            // Every input is finite, yet a window's weights all underflowed, a sum
            // overflowed, or f32 could not tell its points apart at the bandwidth.
            return Ok(None);
        }
        // Each distinct point's final label, then each seed's; members in seed order, each
        // mode's written at its own cursor (its size is known).
        let point_label = Scratch::from_iter(point_mode.iter().map(|&m| rank[m]));
        let seed_label = Scratch::from_iter(seed_point.iter().map(|&p| point_label[p as usize] as u32));
        fill_members(simd, &seed_label, &mut modes);
        let labels: Vec<usize> = seed_label.iter().map(|&l| l as usize).collect();
        Ok(Some(MeanShiftResult { modes, labels, converged, window_evaluations: evaluations }))
    }
}

/// One fit, run inside [`pulp::Arch::dispatch`] so that everything it inlines is
/// compiled for the detected vector instructions.
struct Fit<'a> {
    ms: &'a MeanShift,
    trajectories: &'a [f32],
    scores: &'a [f32],
    n_agents: usize,
    n_steps: usize,
}

impl pulp::WithSimd for Fit<'_> {
    type Output = Result<MeanShiftResult>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> Self::Output {
        self.run(simd)
    }
}

impl Fit<'_> {
    #[inline(always)]
    fn run<S: pulp::Simd>(self, simd: S) -> Result<MeanShiftResult> {
        let Fit { ms, trajectories, scores, n_agents, n_steps } = self;
        // The trajectories' values are checked while the modes are formed.
        check_shapes(trajectories, scores, n_agents, n_steps)?;
        let kernel = Kernel::new(trajectories, scores, n_agents, n_steps, ms.bandwidth);
        let climb = ms.converge(simd, &kernel, n_agents);
        match ms.modes_from(simd, &kernel, trajectories, scores, n_agents, n_steps, climb)? {
            Some(fit) => Ok(fit),
            // Some window's weights all underflowed (scores hundreds of nats below the
            // best, e.g. raw cumulative advantages): the fast kernel weighs against the
            // scene's best score, so the whole fit is done again by the reference, whose
            // weights are relative to each window's best. It names the values instead
            // where they are beyond f32.
            None => crate::reference::reference_fit(ms, trajectories, scores, n_agents, n_steps),
        }
    }
}

/// A window's `(candidate, share)` pairs into `window` (the candidates of weight `> 0`
/// among `weights`, `[K]` padded, whose sum is `mass`), and their bits into
/// `covered` (one `u32` per chunk of [`LANES`]); returns how many there are. Each chunk
/// is tested at once and only its members visited.
#[inline(always)]
fn compact_window<S: pulp::Simd>(
    simd: S,
    weights: &[f32],
    mass: f32,
    covered: &mut [u32],
    window: &mut [(u32, f32)],
) -> usize {
    let inverse = 1.0 / mass.max(f32::MIN_POSITIVE);
    let zero = simd.splat_f32s(0.0);
    let mut n = 0;
    for (c, bits) in covered.iter_mut().enumerate() {
        let w: &Lanes = weights[c * LANES..(c + 1) * LANES].try_into().expect("a whole chunk");
        let mut inside = masks::where_f32::<S, 1>([w], |[w]| simd.greater_than_f32s(w, zero));
        let mut shares = [0f32; LANES];
        for l in 0..LANES {
            shares[l] = w[l] * inverse;
        }
        *bits |= inside;
        while inside != 0 {
            let l = inside.trailing_zeros() as usize;
            window[n] = ((c * LANES + l) as u32, shares[l]);
            n += 1;
            inside &= inside - 1;
        }
    }
    n
}

/// Per distinct point (`n` of them, `seed_point` `[K]` naming each seed's): how many
/// seeds end there and their best score (finite scores, so a comparison is the
/// maximum). For up to [`LANES`] points, each point's seeds are counted lane-parallel
/// over all seeds (no chain of updates through memory); else seed by seed.
#[inline(always)]
fn point_sizes_and_scores(seed_point: &[u32], scores: &[f32], n: usize) -> (Scratch<usize>, Scratch<f32>) {
    let mut size = Scratch::filled(n, 0usize);
    let mut score = Scratch::filled(n, f32::NEG_INFINITY);
    if n <= LANES {
        let whole = seed_point.len() / LANES * LANES;
        for p in 0..n {
            let (mut count, mut best) = ([0u32; LANES], [f32::NEG_INFINITY; LANES]);
            for (ids, s) in seed_point[..whole].chunks_exact(LANES).zip(scores.chunks_exact(LANES)) {
                for l in 0..LANES {
                    let here = ids[l] == p as u32;
                    count[l] += u32::from(here);
                    best[l] = if here & (s[l] > best[l]) { s[l] } else { best[l] };
                }
            }
            for (&id, &s) in seed_point[whole..].iter().zip(&scores[whole..]) {
                let here = id == p as u32;
                count[0] += u32::from(here);
                best[0] = if here & (s > best[0]) { s } else { best[0] };
            }
            size[p] = count.iter().sum::<u32>() as usize;
            score[p] = lane_max(&best);
        }
    } else {
        for (&p, &s) in seed_point.iter().zip(scores) {
            let p = p as usize;
            size[p] += 1;
            score[p] = if s > score[p] { s } else { score[p] };
        }
    }
    (size, score)
}

/// Each mode's members in seed order (`labels` `[K]`; each mode's `members` already of
/// its size). For up to [`LANES`] modes, each mode's seeds are found lane-parallel over
/// all labels; else seed by seed, at a cursor per mode.
#[inline(always)]
fn fill_members<S: pulp::Simd>(simd: S, labels: &[u32], modes: &mut [Mode]) {
    if modes.len() <= LANES {
        let whole = labels.len() / LANES;
        for (m, mode) in modes.iter_mut().enumerate() {
            let mut n = 0;
            for c in 0..whole {
                let chunk: &[u32; LANES] = labels[c * LANES..(c + 1) * LANES].try_into().expect("a whole chunk");
                let mut here = masks::where_u32_is(simd, chunk, m as u32);
                while here != 0 {
                    mode.members[n] = c * LANES + here.trailing_zeros() as usize;
                    n += 1;
                    here &= here - 1;
                }
            }
            for (seed, &label) in labels.iter().enumerate().skip(whole * LANES) {
                if label as usize == m {
                    mode.members[n] = seed;
                    n += 1;
                }
            }
        }
    } else {
        let mut cursor = Scratch::filled(modes.len(), 0usize);
        for (seed, &label) in labels.iter().enumerate() {
            let label = label as usize;
            modes[label].members[cursor[label]] = seed;
            cursor[label] += 1;
        }
    }
}

/// The low `n` bits of a lane mask (all of them from [`LANES`] on).
#[inline(always)]
pub(crate) fn lanes_below(n: usize) -> u32 {
    if n >= LANES {
        (1u32 << LANES) - 1
    } else {
        (1u32 << n) - 1
    }
}

fn lexicographic(a: &[f32], b: &[f32]) -> std::cmp::Ordering {
    a.iter().zip(b).map(|(x, y)| x.total_cmp(y)).find(|o| o.is_ne()).unwrap_or(std::cmp::Ordering::Equal)
}

/// Checks shapes and values of Mean Shift or labelling inputs.
#[inline(always)]
pub(crate) fn check_inputs(trajectories: &[f32], scores: &[f32], n_agents: usize, n_steps: usize) -> Result<()> {
    check_shapes(trajectories, scores, n_agents, n_steps)?;
    check_finite("trajectories", trajectories)
}

/// Checks the shapes of Mean Shift or labelling inputs, and the scores' values.
#[inline(always)]
fn check_shapes(trajectories: &[f32], scores: &[f32], n_agents: usize, n_steps: usize) -> Result<()> {
    let k = scores.len();
    if k == 0 {
        return Err(Error::Empty("no candidate trajectories (K = 0)"));
    }
    let expected = k * n_agents * n_steps * 2;
    if trajectories.len() != expected || n_agents == 0 || n_steps == 0 {
        return Err(Error::Shape {
            what: "trajectories",
            expected,
            got: trajectories.len(),
            shape: format!("[{k} candidates, {n_agents} agents, {n_steps} steps, 2]"),
        });
    }
    check_finite("scores", scores)
}

/// Checks that every value of `v` is finite: [`all_finite`], then, only when it fails,
/// [`first_not_finite`] for the error.
#[inline(always)]
fn check_finite(what: &'static str, v: &[f32]) -> Result<()> {
    if all_finite(v) {
        Ok(())
    } else {
        first_not_finite(what, v)
    }
}

/// The error naming the first NaN or infinity in `v` (`what`), if there is one: a search
/// value by value.
fn first_not_finite(what: &'static str, v: &[f32]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NotFinite { what, index, value: v[index] }),
        None => Ok(()),
    }
}

/// Whether every value of `v` is finite: an exact test on the exponent bits, which
/// vectorises as a maximum.
#[inline(always)]
pub(crate) fn all_finite(v: &[f32]) -> bool {
    const EXPONENT: u32 = 0x7f80_0000;
    v.iter().fold(0, |m: u32, x| m.max(x.to_bits() & EXPONENT)) < EXPONENT
}

/// Where candidate `c`'s agent `a` ends in a `[K, I, T, 2]` trajectory array.
#[inline(always)]
pub(crate) fn endpoint_at(c: usize, a: usize, n_agents: usize, n_steps: usize) -> usize {
    ((c * n_agents + a) * n_steps + n_steps - 1) * 2
}

/// Endpoints of every candidate, `[K, I * 2]`.
pub(crate) fn endpoints(trajectories: &[f32], k: usize, n_agents: usize, n_steps: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(k * n_agents * 2);
    for c in 0..k {
        for a in 0..n_agents {
            let at = endpoint_at(c, a, n_agents, n_steps);
            out.extend_from_slice(&trajectories[at..at + 2]);
        }
    }
    out
}

/// DESIGN's distance: the mean over agents of the Euclidean distance between endpoints.
#[inline]
pub fn distance(a: &[f32], b: &[f32], n_agents: usize) -> f32 {
    let sum: f32 = (0..n_agents)
        .map(|i| {
            let (dx, dy) = (a[2 * i] - b[2 * i], a[2 * i + 1] - b[2 * i + 1]);
            (dx * dx + dy * dy).sqrt()
        })
        .sum();
    sum / n_agents as f32
}
