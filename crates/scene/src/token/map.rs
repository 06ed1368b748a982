//! Map polylines cut into fixed-length segments, and the per-view choice of segments.

use crate::scenario::{MapFeatureKind, Point3, Scenario};
use crate::token::config::{map_channel as mc, TokenizerConfig};
use crate::token::frame::FastFrame;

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

/// One point of a world-frame segment.
#[derive(Debug, Clone, Copy)]
struct SegmentPoint {
    pos: [f64; 3],
    tangent: [f64; 3],
    prev: [f64; 2],
}

/// A run of at most `points_per_segment` points.
#[derive(Debug, Clone, Copy)]
struct Segment {
    start: usize,
    len: usize,
    type_id: u8,
    feature_index: usize,
    centroid: [f64; 2],
}

/// Every map feature of a scenario cut into segments, in the world frame. Built once per
/// scenario and shared by both target views.
#[derive(Debug, Clone, Default)]
pub struct MapSegments {
    points: Vec<SegmentPoint>,
    segments: Vec<Segment>,
}

impl MapSegments {
    /// Cuts the scenario's map into segments.
    pub fn build(scenario: &Scenario, cfg: &TokenizerConfig) -> Self {
        let mut out = MapSegments::default();
        let mut run: Vec<Point3> = Vec::new();
        for (feature_index, feature) in scenario.map_features.iter().enumerate() {
            let Some(type_id) = map_type_id(&feature.kind) else {
                continue;
            };
            let raw = feature.kind.points();
            if feature.kind.is_polygon() {
                run.clear();
                densify_closed(raw, cfg.polygon_spacing, &mut run);
                out.push_polyline(&run, type_id, feature_index, cfg);
            } else {
                out.push_polyline(raw, type_id, feature_index, cfg);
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
    fn push_polyline(
        &mut self,
        points: &[Point3],
        type_id: u8,
        feature_index: usize,
        cfg: &TokenizerConfig,
    ) {
        let gap2 = cfg.break_distance * cfg.break_distance;
        let mut run_start = 0;
        for i in 1..=points.len() {
            let breaks = i == points.len() || {
                let (a, b) = (points[i - 1], points[i]);
                (b.x - a.x).powi(2) + (b.y - a.y).powi(2) + (b.z - a.z).powi(2) > gap2
            };
            if breaks {
                self.push_run(
                    &points[run_start..i],
                    type_id,
                    feature_index,
                    cfg.points_per_segment,
                );
                run_start = i;
            }
        }
    }

    fn push_run(&mut self, run: &[Point3], type_id: u8, feature_index: usize, chunk: usize) {
        for (c, chunk_points) in run.chunks(chunk).enumerate() {
            let start = self.points.len();
            let mut centroid = [0.0; 2];
            for (j, p) in chunk_points.iter().enumerate() {
                let i = c * chunk + j;
                let next = run.get(i + 1).copied();
                let prev = if i > 0 { run[i - 1] } else { *p };
                let d = match next {
                    Some(n) => [n.x - p.x, n.y - p.y, n.z - p.z],
                    None if i > 0 => [p.x - prev.x, p.y - prev.y, p.z - prev.z],
                    None => [0.0; 3],
                };
                let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let tangent = if norm > 1e-9 {
                    [d[0] / norm, d[1] / norm, d[2] / norm]
                } else {
                    [0.0; 3]
                };
                self.points.push(SegmentPoint {
                    pos: [p.x, p.y, p.z],
                    tangent,
                    prev: [prev.x, prev.y],
                });
                centroid[0] += p.x;
                centroid[1] += p.y;
            }
            let n = chunk_points.len() as f64;
            self.segments.push(Segment {
                start,
                len: chunk_points.len(),
                type_id,
                feature_index,
                centroid: [centroid[0] / n, centroid[1] / n],
            });
        }
    }

    /// Chooses the `max_map_segments` segments nearest to the point `map_center_ahead`
    /// metres ahead of the frame, nearest first (ties by segment order), and writes them
    /// in the frame: `map [n, points_per_segment, MAP_CHANNELS]`, `valid [n, points_per_segment]`,
    /// `feature_indices [n]`. Returns `n`.
    pub(crate) fn write_view(
        &self,
        frame: &FastFrame,
        cfg: &TokenizerConfig,
        map: &mut Vec<f32>,
        valid: &mut Vec<bool>,
        feature_indices: &mut Vec<usize>,
    ) -> usize {
        let ahead = [
            frame.x + cfg.map_center_ahead * frame.cos,
            frame.y + cfg.map_center_ahead * frame.sin,
        ];
        let mut ranked: Vec<(f64, usize)> = self
            .segments
            .iter()
            .enumerate()
            .map(|(i, s)| {
                (
                    (s.centroid[0] - ahead[0]).powi(2) + (s.centroid[1] - ahead[1]).powi(2),
                    i,
                )
            })
            .collect();
        let n = ranked.len().min(cfg.max_map_segments);
        let by_distance =
            |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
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
            for (j, pt) in self.points[seg.start..seg.start + seg.len]
                .iter()
                .enumerate()
            {
                let (x, y) = frame.point(pt.pos[0], pt.pos[1]);
                let (tx, ty) = frame.vector(pt.tangent[0], pt.tangent[1]);
                let (px, py) = frame.point(pt.prev[0], pt.prev[1]);
                let row = &mut map[(slot * p + j) * mc::MAP_CHANNELS..][..mc::MAP_CHANNELS];
                row[mc::X] = x;
                row[mc::Y] = y;
                row[mc::Z] = (pt.pos[2] - frame.z) as f32;
                row[mc::TX] = tx;
                row[mc::TY] = ty;
                row[mc::TZ] = pt.tangent[2] as f32;
                row[mc::NX] = -ty;
                row[mc::NY] = tx;
                row[mc::TYPE_ID] = f32::from(seg.type_id);
                row[mc::PREV_X] = px;
                row[mc::PREV_Y] = py;
                row[mc::VALID] = 1.0;
                valid[slot * p + j] = true;
            }
        }
        n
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
        let steps =
            ((length / spacing * (1.0 - 1e-9)).ceil() as usize).clamp(1, MAX_STEPS_PER_EDGE);
        for s in 0..steps {
            let f = s as f64 / steps as f64;
            out.push(Point3 {
                x: a.x + f * (b.x - a.x),
                y: a.y + f * (b.y - a.y),
                z: a.z + f * (b.z - a.z),
            });
        }
    }
    out.push(points[0]);
}
