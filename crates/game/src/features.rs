//! Joint-state features and actions of agents, for the utility model (DESIGN 5.1).
//!
//! An agent's state at a step, in its own frame: its speed, previous acceleration and
//! yaw rate; the other target's relative position, velocity and distance; the nearest
//! other agents' relative positions and velocities; its offset and heading relative to
//! the nearest lane centreline. Its action: (longitudinal acceleration, yaw rate) from
//! finite differences of the next step.

use nashformer_scene::{MapFeatureKind, Scenario};

/// Nearest other agents described in a state.
pub const N_NEIGHBOURS: usize = 4;
/// Width of a state's features.
pub const STATE_DIM: usize = 3 + 5 + 5 * N_NEIGHBOURS + 4;

/// One agent's kinematic state at a step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematic {
    /// Position (m).
    pub x: f32,
    /// Position (m).
    pub y: f32,
    /// Heading (rad).
    pub heading: f32,
    /// Speed (m/s).
    pub speed: f32,
}

fn wrap(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    a - TAU * ((a + PI) / TAU).floor()
}

/// Lane centreline points of a scenario with their directions, `(x, y, heading)`, in a
/// uniform grid for nearest-point queries.
///
/// The grid is dense over the points' bounding box (a cell's points are one slice of a
/// cell-sorted copy), so a query reads cells by index; cells are [`LANE_CELL`] m wide,
/// wider (doubling) where the box would otherwise hold more than about four cells a point.
#[derive(Debug, Clone, Default)]
pub struct LaneIndex {
    points: Vec<[f32; 3]>,
    /// The points sorted by cell, as `(x, y, index into points)`.
    sorted: Vec<(f32, f32, u32)>,
    /// Cell `c`'s points are `sorted[starts[c]..starts[c + 1]]`; cells row by row from
    /// `origin`, `dims[0]` to a row.
    starts: Vec<u32>,
    /// The lowest occupied cell on each axis.
    origin: [i32; 2],
    /// Cells on each axis.
    dims: [i32; 2],
    /// Cell width (m).
    cell: f32,
}

/// Narrowest grid cell of [`LaneIndex`] (m).
const LANE_CELL: f32 = 4.0;

impl LaneIndex {
    /// Indexes points `(x, y, heading)`.
    pub fn new(points: Vec<[f32; 3]>) -> Self {
        let finite: Vec<&[f32; 3]> = points.iter().filter(|p| p[0].is_finite() && p[1].is_finite()).collect();
        let lo = finite.iter().fold([f32::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
        let hi = finite.iter().fold([f32::NEG_INFINITY; 2], |m, p| [m[0].max(p[0]), m[1].max(p[1])]);
        let mut cell = LANE_CELL;
        let budget = 4.0 * points.len() as f64 + 1024.0;
        // Widen the cells until the box fits the budget (and cell numbers an `i32`).
        while finite.len() > 1
            && ((((hi[0] - lo[0]) / cell) as f64 + 1.0) * (((hi[1] - lo[1]) / cell) as f64 + 1.0) > budget)
        {
            cell *= 2.0;
        }
        let cell_of = |x: f32, y: f32| ((x / cell).floor() as i32, (y / cell).floor() as i32);
        let (origin, dims) = if finite.is_empty() {
            ([0, 0], [1, 1])
        } else {
            let (x0, y0) = cell_of(lo[0], lo[1]);
            let (x1, y1) = cell_of(hi[0], hi[1]);
            ([x0, y0], [x1 - x0 + 1, y1 - y0 + 1])
        };
        // Points that are not finite are never the nearest: not indexed.
        let slot = |p: &[f32; 3]| {
            let (cx, cy) = cell_of(p[0], p[1]);
            ((cy - origin[1]) * dims[0] + (cx - origin[0])) as usize
        };
        let n_cells = (dims[0] * dims[1]) as usize;
        let mut starts = vec![0u32; n_cells + 1];
        for p in &finite {
            starts[slot(p) + 1] += 1;
        }
        for c in 0..n_cells {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut sorted = vec![(0.0, 0.0, 0u32); finite.len()];
        for (i, p) in points.iter().enumerate().filter(|(_, p)| p[0].is_finite() && p[1].is_finite()) {
            let c = slot(p);
            sorted[fill[c] as usize] = (p[0], p[1], i as u32);
            fill[c] += 1;
        }
        Self { points, sorted, starts, origin, dims, cell }
    }

    /// Keeps in `best` (squared distance, index) the nearer of it and the points of cell
    /// `(cx, cy)` (nothing outside the grid).
    fn scan_cell(&self, cx: i32, cy: i32, x: f32, y: f32, best: &mut Option<(f32, u32)>) {
        let (gx, gy) = (cx - self.origin[0], cy - self.origin[1]);
        if gx < 0 || gy < 0 || gx >= self.dims[0] || gy >= self.dims[1] {
            return;
        }
        let c = (gy * self.dims[0] + gx) as usize;
        for &(px, py, i) in &self.sorted[self.starts[c] as usize..self.starts[c + 1] as usize] {
            let d = (px - x).powi(2) + (py - y).powi(2);
            if best.is_none_or(|(bd, bi)| d < bd || (d == bd && i < bi)) {
                *best = Some((d, i));
            }
        }
    }

    /// The point nearest to `(x, y)` (ties: the earlier point), searched ring by ring of
    /// cells around the query's cell until no nearer point can remain (every unscanned
    /// point lies outside the square of rings done, at least the query's distance from
    /// that square's edge away). A query far outside the indexed cells (where the rings
    /// up to the first point would visit more cells than there are points, or cell
    /// numbers would not fit an `i32`) scans every point: the same answer, in bounded time.
    pub fn nearest(&self, x: f32, y: f32) -> Option<[f32; 3]> {
        if self.sorted.is_empty() {
            return None;
        }
        let cell = self.cell;
        let [x0, y0] = self.origin;
        let (x1, y1) = (x0 + self.dims[0] - 1, y0 + self.dims[1] - 1);
        let (fx, fy) = (x / cell, y / cell);
        let outside = (x0 as f32 - fx).max(fx - x1 as f32).max(y0 as f32 - fy).max(fy - y1 as f32);
        let rings_worth_it = (self.sorted.len() as f32 / 8.0).max(4.0);
        // NaN (a non-finite query) compares false: scanned too.
        if outside.partial_cmp(&rings_worth_it) != Some(std::cmp::Ordering::Less) {
            return self.nearest_by_scan(x, y);
        }
        let (cx, cy) = (fx.floor() as i32, fy.floor() as i32);
        // Rings before `first` and after `last` hold no occupied cell.
        let first = (x0 - cx).max(cx - x1).max(y0 - cy).max(cy - y1).max(0);
        let last = (cx - x0).max(x1 - cx).max(cy - y0).max(y1 - cy);
        let mut best: Option<(f32, u32)> = None;
        for ring in first..=last {
            if ring == 0 {
                self.scan_cell(cx, cy, x, y, &mut best);
            } else {
                // The ring's perimeter: its top and bottom rows, then its side columns.
                for d in -ring..=ring {
                    self.scan_cell(cx + d, cy - ring, x, y, &mut best);
                    self.scan_cell(cx + d, cy + ring, x, y, &mut best);
                }
                for d in 1 - ring..ring {
                    self.scan_cell(cx - ring, cy + d, x, y, &mut best);
                    self.scan_cell(cx + ring, cy + d, x, y, &mut best);
                }
            }
            // The distance from the query to the edge of the square of rings done (less a
            // centimetre for rounding: stopping later is always right).
            let r = ring as f32;
            let reach = (x - (cx as f32 - r) * cell)
                .min((cx as f32 + r + 1.0) * cell - x)
                .min(y - (cy as f32 - r) * cell)
                .min((cy as f32 + r + 1.0) * cell - y)
                - 0.01;
            if reach > 0.0 && best.is_some_and(|(bd, _)| bd < reach * reach) {
                break;
            }
        }
        best.map(|(_, i)| self.points[i as usize])
    }

    /// [`LaneIndex::nearest`] by looking at every point.
    fn nearest_by_scan(&self, x: f32, y: f32) -> Option<[f32; 3]> {
        let mut best: Option<(f32, usize)> = None;
        for (i, p) in self.points.iter().enumerate().filter(|(_, p)| p[0].is_finite() && p[1].is_finite()) {
            let d = (p[0] - x).powi(2) + (p[1] - y).powi(2);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i));
            }
        }
        best.map(|(_, i)| self.points[i])
    }
}

/// The lane centreline points of a scenario, with their directions `(x, y, heading)`, indexed.
pub fn lane_index(scenario: &Scenario) -> LaneIndex {
    let mut out = Vec::new();
    for f in &scenario.map_features {
        if let MapFeatureKind::Lane(l) = &f.kind {
            for w in l.polyline.windows(2) {
                let h = ((w[1].y - w[0].y) as f32).atan2((w[1].x - w[0].x) as f32);
                out.push([w[0].x as f32, w[0].y as f32, h]);
            }
        }
    }
    LaneIndex::new(out)
}

/// The action taken from `now` to `next` over `dt` s: (acceleration, yaw rate).
pub fn action(now: &Kinematic, next: &Kinematic, dt: f32) -> [f32; 2] {
    [(next.speed - now.speed) / dt, wrap(next.heading - now.heading) / dt]
}

/// The state features of `me` given the previous step, the other target and others.
pub fn state_features(
    me: &Kinematic,
    previous: Option<&Kinematic>,
    other: Option<&Kinematic>,
    others: &[Kinematic],
    lanes: &LaneIndex,
    dt: f32,
    out: &mut Vec<f32>,
) {
    let (s, c) = me.heading.sin_cos();
    let local = |k: &Kinematic| {
        let (dx, dy) = (k.x - me.x, k.y - me.y);
        let (vx, vy) = (k.speed * k.heading.cos(), k.speed * k.heading.sin());
        let (mvx, mvy) = (me.speed * c, me.speed * s);
        [c * dx + s * dy, -s * dx + c * dy, c * (vx - mvx) + s * (vy - mvy), -s * (vx - mvx) + c * (vy - mvy)]
    };
    let prev = previous.map_or([0.0, 0.0], |p| action(p, me, dt));
    out.extend_from_slice(&[me.speed / 10.0, prev[0] / 3.0, prev[1]]);
    match other {
        Some(o) => {
            let r = local(o);
            out.extend_from_slice(&[
                r[0] / 20.0,
                r[1] / 20.0,
                r[2] / 10.0,
                r[3] / 10.0,
                (r[0].hypot(r[1]) / 20.0).min(5.0),
            ]);
        }
        None => out.extend_from_slice(&[0.0, 0.0, 0.0, 0.0, 5.0]),
    }
    let mut near: Vec<(f32, [f32; 4])> = others.iter().map(local).map(|r| (r[0].hypot(r[1]), r)).collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    for j in 0..N_NEIGHBOURS {
        match near.get(j) {
            Some(&(d, r)) if d < 60.0 => {
                out.extend_from_slice(&[r[0] / 20.0, r[1] / 20.0, r[2] / 10.0, r[3] / 10.0, 1.0])
            }
            _ => out.extend_from_slice(&[0.0, 0.0, 0.0, 0.0, 0.0]),
        }
    }
    match lanes.nearest(me.x, me.y) {
        Some(l) => {
            let (ls, lc) = l[2].sin_cos();
            let lateral = -ls * (me.x - l[0]) + lc * (me.y - l[1]);
            let dh = wrap(me.heading - l[2]);
            out.extend_from_slice(&[lateral.clamp(-10.0, 10.0) / 2.0, dh.sin(), dh.cos(), 1.0]);
        }
        None => out.extend_from_slice(&[0.0, 0.0, 1.0, 0.0]),
    }
}

/// Logged (state, action) pairs of every vehicle of a scenario with three consecutive
/// valid steps; the other target is the nearest other vehicle.
pub fn logged_pairs(scenario: &Scenario, dt: f32) -> (Vec<f32>, Vec<f32>) {
    let lanes = lane_index(scenario);
    let n = scenario.n_steps();
    let kin = |s: &nashformer_scene::ObjectState| Kinematic {
        x: s.x as f32,
        y: s.y as f32,
        heading: s.heading,
        speed: s.speed(),
    };
    let (mut states, mut actions) = (Vec::new(), Vec::new());
    for t in 1..n.saturating_sub(1) {
        let present: Vec<(usize, Kinematic)> = scenario
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, tr)| tr.states[t].valid)
            .map(|(i, tr)| (i, kin(&tr.states[t])))
            .collect();
        for &(i, me) in &present {
            let track = &scenario.tracks[i];
            if track.object_type != nashformer_scene::ObjectType::Vehicle
                || !(track.states[t - 1].valid && track.states[t + 1].valid)
            {
                continue;
            }
            let others: Vec<Kinematic> = present.iter().filter(|(j, _)| *j != i).map(|(_, k)| *k).collect();
            let other = others
                .iter()
                .min_by(|a, b| {
                    ((a.x - me.x).powi(2) + (a.y - me.y).powi(2))
                        .total_cmp(&((b.x - me.x).powi(2) + (b.y - me.y).powi(2)))
                })
                .copied();
            let rest: Vec<Kinematic> = others.iter().filter(|k| Some(**k) != other).copied().collect();
            let prev = kin(&track.states[t - 1]);
            state_features(&me, Some(&prev), other.as_ref(), &rest, &lanes, dt, &mut states);
            actions.extend_from_slice(&action(&me, &kin(&track.states[t + 1]), dt));
        }
    }
    (states, actions)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Numbers in [0, 1) from a fixed linear congruential sequence.
    fn uniform(seed: u64) -> impl FnMut() -> f32 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// The nearest finite point by looking at every one (ties: the earlier point).
    fn brute_nearest(points: &[[f32; 3]], x: f32, y: f32) -> Option<[f32; 3]> {
        points
            .iter()
            .enumerate()
            .filter(|(_, p)| p[0].is_finite() && p[1].is_finite())
            .min_by(|a, b| {
                ((a.1[0] - x).powi(2) + (a.1[1] - y).powi(2))
                    .total_cmp(&((b.1[0] - x).powi(2) + (b.1[1] - y).powi(2)))
                    .then(a.0.cmp(&b.0))
            })
            .map(|(_, p)| *p)
    }

    #[test]
    fn grid_nearest_equals_brute_force() {
        let mut rand = uniform(12345);
        let points: Vec<[f32; 3]> =
            (0..500).map(|_| [400.0 * rand() - 200.0, 300.0 * rand() - 150.0, rand()]).collect();
        let index = LaneIndex::new(points.clone());
        // Queries near the points, and far ones (up to 4 km) beyond the occupied cells.
        for q in 0..400 {
            let span = if q < 300 { 900.0 } else { 8000.0 };
            let (x, y) = (span * rand() - span / 2.0, span * rand() - span / 2.0);
            assert_eq!(index.nearest(x, y), brute_nearest(&points, x, y), "query ({x}, {y})");
        }
        assert_eq!(LaneIndex::new(Vec::new()).nearest(0.0, 0.0), None);
        // Of two far points the one straight along an axis (520 m away) is nearer than the
        // diagonal one (713 m), though the diagonal one's cells lie fewer rings out.
        let (corner, straight) = ([508.0, 508.0, 0.0], [524.0, 4.0, 1.0]);
        assert_eq!(LaneIndex::new(vec![corner, straight]).nearest(4.0, 4.0), Some(straight));
    }

    #[test]
    fn wide_maps_and_points_that_are_not_finite() {
        // Two clusters 60 km apart (the grid widens its cells to stay small) and a point
        // that is not finite (never the answer): against a brute force over finite points.
        let mut rand = uniform(777);
        let mut points: Vec<[f32; 3]> = (0..300)
            .map(|i| {
                let off = if i % 2 == 0 { 0.0 } else { 60_000.0 };
                [off + 100.0 * rand(), 80.0 * rand() - 40.0, i as f32]
            })
            .collect();
        points.insert(7, [f32::NAN, 3.0, -1.0]);
        points.insert(9, [f32::INFINITY, 0.0, -2.0]);
        let index = LaneIndex::new(points.clone());
        assert!(index.starts.len() <= 4 * points.len() + 1026, "{} cells", index.starts.len() - 1);
        for _ in 0..300 {
            let (x, y) = (61_000.0 * rand() - 500.0, 200.0 * rand() - 100.0);
            assert_eq!(index.nearest(x, y), brute_nearest(&points, x, y), "query ({x}, {y})");
        }
        assert_eq!(LaneIndex::new(vec![[f32::NAN, 0.0, 0.0]]).nearest(0.0, 0.0), None);
    }

    #[test]
    fn far_queries_are_answered_at_once() {
        // A query 1e6 m (or 1e30 m) away used to walk every empty ring of 8 m cells up to
        // the map: minutes for one point. Now a scan: the nearest point, at once.
        let points: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 * 3.0, (i % 7) as f32, 0.0]).collect();
        let index = LaneIndex::new(points.clone());
        let start = std::time::Instant::now();
        for (x, y) in [(1e6, 0.0), (-1e6, 5e5), (1e30, -1e30), (0.0, f32::MAX)] {
            assert_eq!(index.nearest(x, y), brute_nearest(&points, x, y), "query ({x}, {y})");
        }
        assert!(start.elapsed().as_secs_f64() < 1.0, "{:?}", start.elapsed());
    }
}
