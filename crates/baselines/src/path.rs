//! Polylines by arc length, and rolling a speed profile along one (shared by the
//! baselines).

use crate::profile::SpeedProfile;

/// Points closer than this (m) are merged, so that no segment has zero length.
const MIN_SEGMENT_LENGTH: f64 = 1e-6;

/// A 2-D polyline with the cumulative arc length at each point.
///
/// Positions past either end continue straight along the first or last segment, so a
/// route is never too short for a trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    points: Vec<[f64; 2]>,
    /// `arc[i]`: distance along the polyline from the first point to point `i`.
    arc: Vec<f64>,
}

/// The nearest point of a polyline to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest point (m), in `0..=length`.
    pub arc_length: f64,
    /// Distance from the query point to it (m).
    pub distance: f64,
    /// Signed offset of the query point from the polyline, positive on the left (m).
    pub lateral: f64,
}

impl Polyline {
    /// A polyline through `points` (repeated points dropped); `None` with fewer than two
    /// distinct finite points.
    pub fn new(points: impl IntoIterator<Item = [f64; 2]>) -> Option<Self> {
        let mut kept: Vec<[f64; 2]> = Vec::new();
        let mut arc = Vec::new();
        for p in points.into_iter().filter(|p| p[0].is_finite() && p[1].is_finite()) {
            match kept.last() {
                None => arc.push(0.0),
                Some(last) => {
                    let step = (p[0] - last[0]).hypot(p[1] - last[1]);
                    if step < MIN_SEGMENT_LENGTH {
                        continue;
                    }
                    arc.push(arc[arc.len() - 1] + step);
                }
            }
            kept.push(p);
        }
        (kept.len() >= 2).then_some(Self { points: kept, arc })
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.arc[self.arc.len() - 1]
    }

    /// The points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// Index of the segment holding arc length `s` (the first or last one beyond the ends).
    fn segment_at(&self, s: f64) -> usize {
        self.arc.partition_point(|&a| a <= s).clamp(1, self.points.len() - 1) - 1
    }

    /// Unit direction of segment `i`.
    fn segment_direction(&self, i: usize) -> [f64; 2] {
        let (a, b) = (self.points[i], self.points[i + 1]);
        let length = self.arc[i + 1] - self.arc[i];
        [(b[0] - a[0]) / length, (b[1] - a[1]) / length]
    }

    /// The point at arc length `s`, extrapolated straight beyond the ends.
    pub fn point_at(&self, s: f64) -> [f64; 2] {
        let i = self.segment_at(s);
        let d = self.segment_direction(i);
        let along = s - self.arc[i];
        [self.points[i][0] + d[0] * along, self.points[i][1] + d[1] * along]
    }

    /// Unit tangent at arc length `s` (of the segment holding it).
    pub fn direction_at(&self, s: f64) -> [f64; 2] {
        self.segment_direction(self.segment_at(s))
    }

    /// The point `lateral` metres to the left of the polyline at arc length `s` (right
    /// when negative), extrapolated straight beyond the ends.
    pub fn offset_point(&self, s: f64, lateral: f64) -> [f64; 2] {
        let [x, y] = self.point_at(s);
        let [dx, dy] = self.direction_at(s);
        [x - dy * lateral, y + dx * lateral]
    }

    /// Heading (rad) of the tangent at arc length `s`.
    pub fn heading_at(&self, s: f64) -> f64 {
        let d = self.direction_at(s);
        d[1].atan2(d[0])
    }

    /// The nearest point of the polyline to `p` (the first of equally near ones).
    pub fn project(&self, p: [f64; 2]) -> Projection {
        self.project_segments(p, 0..self.points.len() - 1)
    }

    /// The nearest point to `p` among the segments that overlap arc lengths `from..=to`
    /// (the first or last segment when the range lies beyond an end): a projection that
    /// cannot jump to a distant part of a route passing nearby.
    pub fn project_between(&self, p: [f64; 2], from: f64, to: f64) -> Projection {
        let first = self.segment_at(from.min(to));
        let last = self.segment_at(from.max(to));
        self.project_segments(p, first..last + 1)
    }

    fn project_segments(&self, p: [f64; 2], segments: std::ops::Range<usize>) -> Projection {
        let mut best = Projection { arc_length: 0.0, distance: f64::INFINITY, lateral: 0.0 };
        for i in segments {
            let a = self.points[i];
            let d = self.segment_direction(i);
            let length = self.arc[i + 1] - self.arc[i];
            let rel = [p[0] - a[0], p[1] - a[1]];
            let along = (rel[0] * d[0] + rel[1] * d[1]).clamp(0.0, length);
            let near = [a[0] + d[0] * along, a[1] + d[1] * along];
            let distance = (p[0] - near[0]).hypot(p[1] - near[1]);
            if distance < best.distance {
                let lateral = d[0] * rel[1] - d[1] * rel[0];
                best = Projection { arc_length: self.arc[i] + along, distance, lateral };
            }
        }
        best
    }
}

/// An agent's trajectory along `path`: at future step `k` it is at arc length
/// `start_arc + profile.distance_at(t_k)`, shifted by `lateral` metres to the left of
/// the path there (its offset from the path now), `[N_FUTURE_STEPS]` (x, y).
pub fn roll(path: &Polyline, start_arc: f64, lateral: f64, profile: &SpeedProfile) -> Vec<[f64; 2]> {
    profile.distances().into_iter().map(|s| path.offset_point(start_arc + s, lateral)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_length_positions_on_an_l_shape() {
        // (0,0) -> (10,0) -> (10,10): arc 4 is (4,0), arc 15 is (10,5), arc 25 continues
        // straight up to (10,15); arc -2 continues back to (-2,0).
        let l = Polyline::new([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 10.0]]).unwrap();
        assert_eq!(l.length(), 20.0);
        assert_eq!(l.point_at(4.0), [4.0, 0.0]);
        assert_eq!(l.point_at(15.0), [10.0, 5.0]);
        assert_eq!(l.point_at(25.0), [10.0, 15.0]);
        assert_eq!(l.point_at(-2.0), [-2.0, 0.0]);
        // (3, 1.5) is 1.5 m left of the first segment, at arc 3.
        let p = l.project([3.0, 1.5]);
        assert_eq!((p.arc_length, p.distance, p.lateral), (3.0, 1.5, 1.5));
        // (9, 9) is nearest the second segment (1 m left of it, at arc 19); searched only
        // along arcs 0..=5 it is 9 m from (9, 0), left of the first segment.
        let near = l.project([9.0, 9.0]);
        assert_eq!((near.arc_length, near.distance, near.lateral), (19.0, 1.0, 1.0));
        let early = l.project_between([9.0, 9.0], 5.0, 0.0);
        assert_eq!((early.arc_length, early.distance, early.lateral), (9.0, 9.0, 9.0));
    }

    #[test]
    fn too_few_points_is_none() {
        assert!(Polyline::new([[1.0, 1.0], [1.0, 1.0]]).is_none());
        assert!(Polyline::new([[1.0, 1.0], [f64::NAN, 2.0]]).is_none());
    }
}
