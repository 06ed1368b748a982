//! Map polylines cut into fixed-length segments, and the per-view choice of segments.

use crate::scenario::{MapFeatureKind, Point3, Scenario};
use crate::token::config::{map_channel as mc, MapRanking, TokenizerConfig};
use crate::token::frame::FastFrame;
use crate::token::TargetView;

/// Number of distinct map type ids (0 is padding).
pub const N_MAP_TYPES: usize = 21;

/// The map type id of a feature: lanes 1–4 (by lane type), road lines 5–13 (by line
/// type), road edges 14–16 (by edge type), stop sign 17, crosswalk 18, speed bump 19,
/// driveway 20. Type codes outside WOMD's ranges fall back to the kind's "unknown" id.
pub fn map_type_id(kind: &MapFeatureKind) -> Option<u8> {
    let clamp = |code: i32, n: i32| {
        if (0..n).contains(&code) {
            code as u8
        } else {
            0
        }
    };
    Some(match kind {
        MapFeatureKind::Lane(l) => 1 + clamp(l.lane_type, 4),
        MapFeatureKind::RoadLine(l) => 5 + clamp(l.line_type, 9),
        MapFeatureKind::RoadEdge(e) => 14 + clamp(e.edge_type, 3),
        MapFeatureKind::StopSign(_) => 17,
        MapFeatureKind::Crosswalk(_) => 18,
        MapFeatureKind::SpeedBump(_) => 19,
        MapFeatureKind::Driveway(_) => 20,
        MapFeatureKind::Unset => return None,
    })
}

/// A run of at most `points_per_segment` points of one feature's polyline: points
/// `start..start + len` of the run `run_start..run_end` (a stretch without gaps) of the
/// feature's points, or of the resampled polygon at `densified[..]`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    feature_index: usize,
    densified: bool,
    run_start: usize,
    run_end: usize,
    start: usize,
    len: usize,
    type_id: u8,
    centroid: [f64; 2],
}

/// Every map feature of a scenario cut into segments, in the world frame. Built once per
/// scenario (one pass over the points, summing centroids) and shared by both target
/// views; only the segments a view keeps are expanded into point features.
#[derive(Debug, Clone, Default)]
pub struct MapSegments {
    segments: Vec<Segment>,
    /// Resampled polygon points, which polygon segments index into.
    densified: Vec<Point3>,
}

impl MapSegments {
    /// Cuts the scenario's map into segments.
    pub fn build(scenario: &Scenario, cfg: &TokenizerConfig) -> Self {
        let mut out = MapSegments::default();
        let mut resampled: Vec<Point3> = Vec::new();
        for (feature_index, feature) in scenario.map_features.iter().enumerate() {
            let Some(type_id) = map_type_id(&feature.kind) else { continue };
            let raw = feature.kind.points();
            if feature.kind.is_polygon() {
                resampled.clear();
                densify_closed(raw, cfg.polygon_spacing, &mut resampled);
                let base = out.densified.len();
                out.densified.extend_from_slice(&resampled);
                out.push_polyline(&resampled, base, true, type_id, feature_index, cfg);
            } else {
                out.push_polyline(raw, 0, false, type_id, feature_index, cfg);
            }
        }
        out
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// True when the map has no segments.
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// Splits a polyline at gaps wider than `break_distance`, then into chunks.
    /// `base` is where `points` starts in its source.
    fn push_polyline(
        &mut self,
        points: &[Point3],
        base: usize,
        densified: bool,
        type_id: u8,
        feature_index: usize,
        cfg: &TokenizerConfig,
    ) {
        let gap2 = cfg.break_distance * cfg.break_distance;
        let chunk = cfg.points_per_segment;
        let mut run_start = 0;
        for i in 1..=points.len() {
            let breaks = i == points.len() || {
                let (a, b) = (points[i - 1], points[i]);
                (b.x - a.x).powi(2) + (b.y - a.y).powi(2) + (b.z - a.z).powi(2) > gap2
            };
            if !breaks {
                continue;
            }
            for start in (run_start..i).step_by(chunk) {
                let len = chunk.min(i - start);
                let (sx, sy) = points[start..start + len].iter().fold((0.0, 0.0), |(x, y), p| (x + p.x, y + p.y));
                self.segments.push(Segment {
                    feature_index,
                    densified,
                    run_start: base + run_start,
                    run_end: base + i,
                    start: base + start,
                    len,
                    type_id,
                    centroid: [sx / len as f64, sy / len as f64],
                });
            }
            run_start = i;
        }
    }

    /// Chooses the `max_map_segments` segments nearest to the point `ahead` metres ahead
    /// of the frame (or, with [`MapRanking::Ray`], to the straight line from the frame's
    /// origin to that point), nearest first (ties by segment order), and writes them
    /// in the frame into `view`: `map [n, points_per_segment, MAP_CHANNELS]`, `map_valid [n,
    /// points_per_segment]`, `map_feature_indices [n]` and `n_segments = n`. `scenario` must
    /// be the one the segments were built from.
    pub(crate) fn write_view(
        &self,
        scenario: &Scenario,
        frame: &FastFrame,
        ahead: f64,
        cfg: &TokenizerConfig,
        view: &mut TargetView,
    ) {
        let (map, valid, feature_indices) = (&mut view.map, &mut view.map_valid, &mut view.map_feature_indices);
        let (ux, uy) = (frame.cos, frame.sin);
        let distance2 = |c: [f64; 2]| -> f64 {
            let (dx, dy) = (c[0] - frame.x, c[1] - frame.y);
            // Distance along the heading of the point on the ranking path nearest `c`.
            let along = match cfg.map_ranking {
                MapRanking::Point => ahead,
                MapRanking::Ray => (dx * ux + dy * uy).clamp(0.0, ahead),
            };
            (dx - along * ux).powi(2) + (dy - along * uy).powi(2)
        };
        let mut ranked: Vec<(f64, usize)> =
            self.segments.iter().enumerate().map(|(i, s)| (distance2(s.centroid), i)).collect();
        let n = ranked.len().min(cfg.max_map_segments);
        let by_distance = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if n < ranked.len() {
            ranked.select_nth_unstable_by(n, by_distance);
            ranked.truncate(n);
        }
        ranked.sort_unstable_by(by_distance);

        let p = cfg.points_per_segment;
        map.clear();
        map.resize(n * p * mc::MAP_CHANNELS, 0.0);
        valid.clear();
        valid.resize(n * p, false);
        feature_indices.clear();
        for (slot, &(_, seg_index)) in ranked.iter().enumerate() {
            let seg = self.segments[seg_index];
            feature_indices.push(seg.feature_index);
            let source = if seg.densified {
                &self.densified[..]
            } else {
                scenario.map_features[seg.feature_index].kind.points()
            };
            let run = &source[seg.run_start..seg.run_end];
            let speed_limit = lane_speed_limit(&scenario.map_features[seg.feature_index].kind);
            for j in 0..seg.len {
                let i = seg.start - seg.run_start + j;
                let pt = run[i];
                let prev = if i > 0 { run[i - 1] } else { pt };
                let d = match run.get(i + 1) {
                    Some(next) => [next.x - pt.x, next.y - pt.y, next.z - pt.z],
                    None => [pt.x - prev.x, pt.y - prev.y, pt.z - prev.z],
                };
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let tangent = if norm > 1e-9 { [d[0] / norm, d[1] / norm, d[2] / norm] } else { [0.0; 3] };
                let (x, y) = frame.point(pt.x, pt.y);
                let (tx, ty) = frame.vector(tangent[0], tangent[1]);
                let (px, py) = frame.point(prev.x, prev.y);
                let row = &mut map[(slot * p + j) * mc::MAP_CHANNELS..][..mc::MAP_CHANNELS];
                row[mc::X] = x;
                row[mc::Y] = y;
                row[mc::Z] = (pt.z - frame.z) as f32;
                row[mc::TX] = tx;
                row[mc::TY] = ty;
                row[mc::TZ] = tangent[2] as f32;
                row[mc::NX] = -ty;
                row[mc::NY] = tx;
                row[mc::TYPE_ID] = f32::from(seg.type_id);
                row[mc::PREV_X] = px;
                row[mc::PREV_Y] = py;
                row[mc::VALID] = 1.0;
                row[mc::SPEED_LIMIT] = speed_limit;
                valid[slot * p + j] = true;
            }
        }
        view.n_segments = n;
    }
}

/// Metres per second in a mile per hour.
const MPS_PER_MPH: f64 = 0.44704;

/// The speed limit (m/s) of a lane feature: 0 where it has none (WOMD writes 0), where
/// it is not positive or not finite in f32, and for every other kind of feature.
fn lane_speed_limit(kind: &MapFeatureKind) -> f32 {
    let MapFeatureKind::Lane(lane) = kind else { return 0.0 };
    let limit = (lane.speed_limit_mph * MPS_PER_MPH) as f32;
    if limit.is_finite() && limit > 0.0 {
        limit
    } else {
        0.0
    }
}

/// Most resampled points per polygon edge.
const MAX_STEPS_PER_EDGE: usize = 4096;

/// The closed polygon `points` resampled so that consecutive points are at most `spacing` apart.
fn densify_closed(points: &[Point3], spacing: f64, out: &mut Vec<Point3>) {
    if points.len() < 2 {
        out.extend_from_slice(points);
        return;
    }
    for (i, a) in points.iter().enumerate() {
        let b = points[(i + 1) % points.len()];
        let length = ((b.x - a.x).powi(2) + (b.y - a.y).powi(2) + (b.z - a.z).powi(2)).sqrt();
        // Capped so that a corrupt far-away vertex cannot blow up memory.
        // The relative slack keeps an edge of exactly k spacings at k steps after rounding.
        let steps = ((length / spacing * (1.0 - 1e-9)).ceil() as usize).clamp(1, MAX_STEPS_PER_EDGE);
        for s in 0..steps {
            let f = s as f64 / steps as f64;
            out.push(Point3 { x: a.x + f * (b.x - a.x), y: a.y + f * (b.y - a.y), z: a.z + f * (b.z - a.z) });
        }
    }
    out.push(points[0]);
}
