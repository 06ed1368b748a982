//! Paths: polylines with arc length, position, heading and curvature along them.

/// A 2-D point (m).
pub type P2 = [f64; 2];

/// A polyline resampled at a fixed spacing, with cumulative arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    points: Vec<P2>,
    /// Arc length at each point, `[points.len()]`.
    s: Vec<f64>,
    /// Heading of each segment, `[points.len() - 1]`, computed when first asked for
    /// (most paths only ever give their points to the map).
    headings: std::cell::OnceCell<Vec<f64>>,
    /// The spacing when the points are evenly spaced (every path built by [`Path::new`]):
    /// then a segment is found by division instead of a search.
    step: Option<f64>,
}

impl Path {
    /// A path through `points` (at least two, not all equal), resampled every `spacing` m.
    pub fn new(points: &[P2], spacing: f64) -> Self {
        let raw = Self::from_points(points.to_vec());
        let n = ((raw.length() / spacing).ceil() as usize).max(1);
        let step = raw.length() / n as f64;
        // Sample positions only grow, so one walk over the raw segments finds them all.
        let mut resampled = Vec::with_capacity(n + 1);
        let mut seg = 0;
        for i in 0..=n {
            let target = (i as f64 * step).min(raw.length());
            while seg + 2 < raw.points.len() && raw.s[seg + 1] < target {
                seg += 1;
            }
            let len = raw.s[seg + 1] - raw.s[seg];
            let f = if len > 0.0 { ((target - raw.s[seg]) / len).clamp(0.0, 1.0) } else { 0.0 };
            let (a, b) = (raw.points[seg], raw.points[seg + 1]);
            resampled.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
        }
        let mut path = Self::from_points(resampled);
        path.step = Some(step);
        path
    }

    fn from_points(points: Vec<P2>) -> Self {
        let mut s = Vec::with_capacity(points.len());
        let mut total = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                total += dist(points[i - 1], *p);
            }
            s.push(total);
        }
        Self { points, s, headings: std::cell::OnceCell::new(), step: None }
    }

    /// Joins paths end to start (each must start where the previous ends), resampled.
    pub fn join(parts: &[&Path], spacing: f64) -> Self {
        let mut points: Vec<P2> = Vec::new();
        for part in parts {
            for &p in &part.points {
                if points.last().is_none_or(|&q| dist(q, p) > 1e-6) {
                    points.push(p);
                }
            }
        }
        Self::new(&points, spacing)
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        *self.s.last().expect("a path has points")
    }

    /// The resampled points.
    pub fn points(&self) -> &[P2] {
        &self.points
    }

    fn segment(&self, s: f64) -> (usize, f64) {
        let s = s.clamp(0.0, self.length());
        let last = self.points.len() - 2;
        let i = match self.step {
            Some(step) if step > 0.0 => ((s / step) as usize).min(last),
            _ => match self.s.binary_search_by(|v| v.total_cmp(&s)) {
                Ok(i) => i.min(last),
                Err(i) => i.saturating_sub(1).min(last),
            },
        };
        let len = self.s[i + 1] - self.s[i];
        (i, if len > 0.0 { (s - self.s[i]) / len } else { 0.0 })
    }

    /// Position at arc length `s`; beyond the ends the path is extended straight.
    pub fn position(&self, s: f64) -> P2 {
        if s > self.length() || s < 0.0 {
            let n = self.points.len();
            let angle = |a: P2, b: P2| (b[1] - a[1]).atan2(b[0] - a[0]);
            let (edge, h) = if s < 0.0 {
                (self.points[0], angle(self.points[0], self.points[1]))
            } else {
                (self.points[n - 1], angle(self.points[n - 2], self.points[n - 1]))
            };
            let d = if s < 0.0 { s } else { s - self.length() };
            return [edge[0] + d * h.cos(), edge[1] + d * h.sin()];
        }
        let (i, f) = self.segment(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// Heading (rad) at arc length `s`.
    pub fn heading(&self, s: f64) -> f64 {
        let headings = self
            .headings
            .get_or_init(|| self.points.windows(2).map(|w| (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0])).collect());
        headings[self.segment(s).0]
    }

    /// Signed curvature (1/m, left positive) at arc length `s`, from headings 2 m apart.
    pub fn curvature(&self, s: f64) -> f64 {
        let h = 1.0;
        let (s0, s1) = ((s - h).max(0.0), (s + h).min(self.length()));
        if s1 - s0 < 1e-6 {
            return 0.0;
        }
        wrap(self.heading(s1) - self.heading(s0)) / (s1 - s0)
    }

    /// The largest |curvature| within `[s0, s1]`, sampled every metre.
    pub fn max_curvature(&self, s0: f64, s1: f64) -> f64 {
        let n = ((s1 - s0).max(0.0) as usize).max(1);
        (0..=n).map(|i| self.curvature(s0 + (s1 - s0) * i as f64 / n as f64).abs()).fold(0.0, f64::max)
    }

    /// The point at `s` moved `offset` m to the left of the path.
    pub fn offset_position(&self, s: f64, offset: f64) -> P2 {
        let p = self.position(s);
        let h = self.heading(s);
        [p[0] - offset * h.sin(), p[1] + offset * h.cos()]
    }

    /// The whole path moved `offset` m to its left.
    pub fn offset(&self, offset: f64, spacing: f64) -> Path {
        let pts: Vec<P2> = self.s.iter().map(|&s| self.offset_position(s, offset)).collect();
        Path::new(&pts, spacing)
    }
}

/// Euclidean distance (plain `sqrt`: coordinates here are metres, never near overflow).
pub fn dist(a: P2, b: P2) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// Wraps an angle to [-pi, pi).
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    a - TAU * ((a + PI) / TAU).floor()
}

/// Unit vector at `angle`.
pub fn unit(angle: f64) -> P2 {
    [angle.cos(), angle.sin()]
}

/// `a + k b`.
pub fn add(a: P2, b: P2, k: f64) -> P2 {
    [a[0] + k * b[0], a[1] + k * b[1]]
}

/// A cubic Bezier from `p0` heading `h0` to `p3` heading `h3`, with control arms of
/// `reach` times the chord, sampled at 64 points.
pub fn bezier(p0: P2, h0: f64, p3: P2, h3: f64, reach: f64) -> Vec<P2> {
    let chord = dist(p0, p3);
    let p1 = add(p0, unit(h0), reach * chord);
    let p2 = add(p3, unit(h3), -reach * chord);
    (0..=64)
        .map(|i| {
            let t = i as f64 / 64.0;
            let u = 1.0 - t;
            let b = [u * u * u, 3.0 * u * u * t, 3.0 * u * t * t, t * t * t];
            [
                b[0] * p0[0] + b[1] * p1[0] + b[2] * p2[0] + b[3] * p3[0],
                b[0] * p0[1] + b[1] * p1[1] + b[2] * p2[1] + b[3] * p3[1],
            ]
        })
        .collect()
}

/// Where two paths first come within `radius` of each other: the arc lengths on each of
/// the first point of `a` (in order along `a`) that has a point of `b` that close, with
/// the closest such point of `b`. `None` if they never do.
///
/// `b`'s points are bucketed in a grid of `radius`-sized cells, so each point of `a`
/// looks at nine cells.
pub fn conflict_point(a: &Path, b: &Path, radius: f64) -> Option<(f64, f64)> {
    use std::collections::HashMap;
    let cell = |p: &P2| ((p[0] / radius).floor() as i64, (p[1] / radius).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>, std::hash::BuildHasherDefault<CellHasher>> =
        HashMap::with_capacity_and_hasher(b.points.len(), Default::default());
    for (j, p) in b.points.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(j);
    }
    let r2 = radius * radius;
    for (i, pa) in a.points.iter().enumerate() {
        let (cx, cy) = cell(pa);
        let mut best: Option<(f64, usize)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &j in grid.get(&(cx + dx, cy + dy)).map_or(&[][..], |v| &v[..]) {
                    let pb = b.points[j];
                    let d2 = (pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2);
                    if d2 < r2 && best.is_none_or(|(bd, bj)| d2 < bd || (d2 == bd && j < bj)) {
                        best = Some((d2, j));
                    }
                }
            }
        }
        if let Some((_, j)) = best {
            return Some((a.s[i], b.s[j]));
        }
    }
    None
}

/// A fast hasher for grid cells (keys are small integer pairs we make ourselves).
#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_path_geometry() {
        let p = Path::new(&[[0.0, 0.0], [10.0, 0.0]], 0.5);
        assert!((p.length() - 10.0).abs() < 1e-9);
        assert_eq!(p.position(2.5), [2.5, 0.0]);
        assert_eq!(p.heading(3.0), 0.0);
        assert_eq!(p.curvature(5.0), 0.0);
        assert_eq!(p.offset_position(5.0, 2.0), [5.0, 2.0]);
        assert_eq!(p.position(12.0), [12.0, 0.0]);
    }

    #[test]
    fn quarter_circle_curvature() {
        // Radius 20: curvature 1/20 = 0.05, left turn.
        let pts: Vec<P2> =
            (0..=90).map(|d| (d as f64).to_radians()).map(|a| [20.0 * a.sin(), 20.0 - 20.0 * a.cos()]).collect();
        let p = Path::new(&pts, 0.5);
        assert!((p.length() - 20.0 * std::f64::consts::FRAC_PI_2).abs() < 0.01);
        assert!((p.curvature(15.0) - 0.05).abs() < 0.002, "{}", p.curvature(15.0));
    }

    #[test]
    fn crossing_paths_conflict() {
        let a = Path::new(&[[-20.0, 0.0], [20.0, 0.0]], 0.5);
        let b = Path::new(&[[0.0, -30.0], [0.0, 30.0]], 0.5);
        let (sa, sb) = conflict_point(&a, &b, 0.6).unwrap();
        assert!((sa - 20.0).abs() < 0.6 && (sb - 30.0).abs() < 0.6, "{sa} {sb}");
        let c = Path::new(&[[-20.0, 5.0], [20.0, 5.0]], 0.5);
        assert!(conflict_point(&a, &c, 0.6).is_none());
    }
}
