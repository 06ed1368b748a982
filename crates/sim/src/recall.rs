//! Which ground-truth outcomes a predicted joint sample realises, for outcome recall.
//!
//! Outcomes are compared at the level a prediction can show: each target's route and
//! which target passes the conflict point first. Timing variants of one order
//! (`tight`, `gap`, `stop`) are one class, their probabilities summed. A sample is
//! consistent with a route when it stays on that route's lanes; a sample that has not
//! left the approach shared by several routes is consistent with all of them. Who passes
//! first is read along the routes: where the two routes' centrelines first meet (the
//! conflict point, as the generator's game finds it), and which target's path reaches that
//! point's arc length first (after the horizon, at its last speed along the route).
//! [`OutcomeMatcher`] holds what this needs of a scene (its classes, each route's lanes and
//! centreline, each ordered route pair's conflict point), computed once for all its samples.

use nashformer_metrics::coverage::{yield_label, InteractionConfig, YieldLabel};
use nashformer_scene::{MapFeatureKind, Scenario};

use crate::scene::SceneLabels;

/// An outcome as a prediction can realise it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct OutcomeClass {
    /// Each target's route as map lane ids, in `target_ids` order.
    pub lanes: [Vec<i64>; 2],
    /// Each target's maneuver (`straight`, `left`, `right`, `merge`, `through`).
    pub routes: [String; 2],
    /// Which target (0 or 1) passes the conflict point first; `None` when they do not conflict.
    pub first: Option<usize>,
}

/// The scene's outcome classes with their probabilities (summed over timing variants).
pub fn outcome_classes(labels: &SceneLabels) -> Vec<(OutcomeClass, f64)> {
    let mut out: Vec<(OutcomeClass, f64)> = Vec::new();
    for o in &labels.outcomes {
        let key = |k: usize| labels.target_ids[k].to_string();
        let route = |k: usize| o.routes.get(&key(k)).cloned().unwrap_or_default();
        let lanes = |k: usize| o.lanes.get(&key(k)).cloned().unwrap_or_default();
        let first = o.first.map(|id| usize::from(id == labels.target_ids[1]));
        let class = OutcomeClass { lanes: [lanes(0), lanes(1)], routes: [route(0), route(1)], first };
        match out.iter_mut().find(|(c, _)| *c == class) {
            Some((_, p)) => *p += o.probability,
            None => out.push((class, o.probability)),
        }
    }
    out
}

/// By default, a path farther than this (m) from a route's lanes at any point is not on it.
pub const ROUTE_TOLERANCE_M: f32 = 2.0;

/// The centreline points of `lanes` (map lane ids, in their order), one polyline per lane;
/// ids that are not lanes of the scenario are left out.
pub fn lane_polylines(scenario: &Scenario, lanes: &[i64]) -> Vec<Vec<[f32; 2]>> {
    lanes
        .iter()
        .filter_map(|id| scenario.map_features.iter().find(|f| f.id == *id))
        .filter_map(|f| match &f.kind {
            MapFeatureKind::Lane(l) => Some(l.polyline.iter().map(|p| [p.x as f32, p.y as f32]).collect()),
            _ => None,
        })
        .collect()
}

/// Whether every point of `path` (`[T, 2]`) is within `tolerance` of `polylines`.
fn on_lanes(polylines: &[Vec<[f32; 2]>], path: &[f32], tolerance: f32) -> bool {
    let t2 = tolerance * tolerance;
    path.chunks_exact(2)
        .all(|p| polylines.iter().any(|line| line.iter().any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) < t2)))
}

/// The centreline of a route: its lanes' polylines end to end, with arc lengths.
struct Centreline {
    points: Vec<[f32; 2]>,
    /// `s[i]`: arc length (m) of `points[i]`.
    s: Vec<f32>,
}

impl Centreline {
    fn new(polylines: &[Vec<[f32; 2]>]) -> Self {
        let points: Vec<[f32; 2]> = polylines.iter().flatten().copied().collect();
        let mut s = Vec::with_capacity(points.len());
        let mut total = 0.0f32;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                total += dist(points[i - 1], *p);
            }
            s.push(total);
        }
        Self { points, s }
    }

    /// The arc length of `p`'s projection onto the segments between points `lo..hi`, and
    /// its distance from them.
    fn project(&self, p: [f32; 2], lo: usize, hi: usize) -> (f32, f32) {
        let mut best = (f32::INFINITY, 0.0f32);
        for i in lo..hi.saturating_sub(1) {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let len2 = d[0] * d[0] + d[1] * d[1];
            let u =
                if len2 > 0.0 { (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let q = [a[0] + u * d[0], a[1] + u * d[1]];
            let e = dist(p, q);
            if e < best.0 {
                best = (e, self.s[i] + u * (self.s[i + 1] - self.s[i]));
            }
        }
        (best.1, best.0)
    }

    /// When (in steps from the first future one, fractional) the path (`[T, 2]` flat,
    /// `dt` s apart) reaches arc length `at`: the first step whose projection onto the
    /// centreline within [`ORDER_WINDOW_M`] of `at` lies at or beyond it; past the
    /// horizon, its last step's speed along the route held (a path slower than
    /// [`MIN_SPEED`] at the end never arrives). `None` if it never does.
    fn arrival(&self, at: f32, path: &[f32], dt: f32) -> Option<f32> {
        let lo = self.s.partition_point(|&s| s < at - ORDER_WINDOW_M).saturating_sub(1);
        let hi = (self.s.partition_point(|&s| s <= at + ORDER_WINDOW_M) + 1).min(self.points.len());
        let points: Vec<[f32; 2]> = path.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
        if let Some(t) = points.iter().position(|&p| {
            let (s, off) = self.project(p, lo, hi);
            off <= ORDER_WINDOW_M && s >= at
        }) {
            return Some(t as f32);
        }
        let [.., before, last] = points[..] else { return None };
        let (s_before, _) = self.project(before, 0, self.points.len());
        let (s_last, _) = self.project(last, 0, self.points.len());
        let speed = (s_last - s_before) / dt;
        (speed >= MIN_SPEED && s_last < at).then(|| (points.len() - 1) as f32 + (at - s_last) / (speed * dt))
    }
}

/// A target slower than this (m/s) at the horizon's end is waiting: it reaches nothing after it.
const MIN_SPEED: f32 = 0.5;

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Routes whose centrelines come this close (m) share a conflict point (the generator's
/// game uses the same radius on its paths).
const CONFLICT_RADIUS_M: f32 = 1.0;

/// How far (m) around the conflict point a path's points are projected to find when it
/// gets there.
const ORDER_WINDOW_M: f32 = 6.0;

/// The arc lengths on `a` and on `b` of the first point of `a` (in order) that has a point
/// of `b` within [`CONFLICT_RADIUS_M`], with the nearest such point of `b`.
fn conflict_point(a: &Centreline, b: &Centreline) -> Option<(f32, f32)> {
    a.points.iter().enumerate().find_map(|(i, pa)| {
        b.points
            .iter()
            .enumerate()
            .map(|(j, pb)| (dist(*pa, *pb), j))
            .filter(|(d, _)| *d < CONFLICT_RADIUS_M)
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(_, j)| (a.s[i], b.s[j]))
    })
}

/// Which target (0 or 1) passes first the conflict point at arc lengths `at` of their
/// routes along its path (`[T, 2]` flat each, `dt` s apart): the one that reaches it
/// earlier (ties: 0; beyond the horizon at its last speed), or the only one that reaches
/// it. `None` when neither path gets there.
fn first_at(routes: [&Centreline; 2], at: (f32, f32), paths: [&[f32]; 2], dt: f32) -> Option<usize> {
    match (routes[0].arrival(at.0, paths[0], dt), routes[1].arrival(at.1, paths[1], dt)) {
        (Some(a), Some(b)) => Some(usize::from(b < a)),
        (Some(_), None) => Some(0),
        (None, Some(_)) => Some(1),
        (None, None) => None,
    }
}

/// A scene's outcome classes and what matching a predicted joint sample against them
/// needs, computed once for all of the scene's samples.
pub struct OutcomeMatcher {
    classes: Vec<(OutcomeClass, f64)>,
    /// Each distinct route of the classes.
    routes: Vec<Route>,
    /// Each route pair some class of which has an order.
    ordered: Vec<OrderedPair>,
    /// Per class (in `classes`' order): its two routes (indices into `routes`) and its
    /// pair's entry in `ordered`, if the pair has an order.
    class_routes: Vec<([usize; 2], Option<usize>)>,
}

/// A route of a scene's classes: its lane ids, their polylines and its centreline.
struct Route {
    lanes: Vec<i64>,
    polylines: Vec<Vec<[f32; 2]>>,
    centreline: Centreline,
}

/// A route pair (indices into [`OutcomeMatcher`]'s routes) whose outcomes have an order,
/// and the arc lengths on each where their centrelines meet (`None`: they do not).
struct OrderedPair {
    routes: [usize; 2],
    conflict: Option<(f32, f32)>,
}

impl OutcomeMatcher {
    /// The matcher of a scene's labels on its map.
    pub fn new(labels: &SceneLabels, scenario: &Scenario) -> Self {
        let classes = outcome_classes(labels);
        let mut routes: Vec<Route> = Vec::new();
        let mut ordered: Vec<OrderedPair> = Vec::new();
        let mut pairs: Vec<[usize; 2]> = Vec::new();
        for (class, _) in &classes {
            let pair = class.lanes.clone().map(|lanes| match routes.iter().position(|r| r.lanes == lanes) {
                Some(i) => i,
                None => {
                    let polylines = lane_polylines(scenario, &lanes);
                    let centreline = Centreline::new(&polylines);
                    routes.push(Route { lanes, polylines, centreline });
                    routes.len() - 1
                }
            });
            if class.first.is_some() && !ordered.iter().any(|o| o.routes == pair) {
                let conflict = conflict_point(&routes[pair[0]].centreline, &routes[pair[1]].centreline);
                ordered.push(OrderedPair { routes: pair, conflict });
            }
            pairs.push(pair);
        }
        // A pair is ordered when any of its classes has an order, so look it up after all.
        let class_routes =
            pairs.into_iter().map(|pair| (pair, ordered.iter().position(|o| o.routes == pair))).collect();
        Self { classes, routes, ordered, class_routes }
    }

    /// The scene's classes with their probabilities ([`outcome_classes`]).
    pub fn classes(&self) -> &[(OutcomeClass, f64)] {
        &self.classes
    }

    /// The classes a predicted joint sample is consistent with.
    ///
    /// `futures`: each target's predicted positions `[T, 2]` in the scenario's world
    /// frame, `dt` s apart, from the step after the current one. A class needs both targets
    /// on its routes' lanes (within [`ROUTE_TOLERANCE_M`] at every point) and, where the
    /// scene's outcomes give those routes an order, the same target first along them
    /// (where the routes' centrelines do not meet, the post-hoc yield labeler's order);
    /// route pairs that never conflict have one class whatever the order.
    pub fn realised(&self, futures: [&[f32]; 2], dt: f32) -> Vec<OutcomeClass> {
        let mut on_route: Vec<(usize, usize, bool)> = Vec::new();
        let mut consistent = |k: usize, r: usize| -> bool {
            if let Some((_, _, v)) = on_route.iter().find(|(kk, rr, _)| *kk == k && *rr == r) {
                return *v;
            }
            let v = on_lanes(&self.routes[r].polylines, futures[k], ROUTE_TOLERANCE_M);
            on_route.push((k, r, v));
            v
        };
        let mut labelled: Option<Option<usize>> = None;
        let mut yield_order = || -> Option<usize> {
            *labelled.get_or_insert_with(|| {
                match yield_label(futures[0], futures[1], dt, &InteractionConfig::default()) {
                    YieldLabel::SecondYields => Some(0),
                    YieldLabel::FirstYields => Some(1),
                    YieldLabel::NoConflict => None,
                }
            })
        };
        let mut out = Vec::new();
        for ((class, _), &(pair, order)) in self.classes.iter().zip(&self.class_routes) {
            if !(consistent(0, pair[0]) && consistent(1, pair[1])) {
                continue;
            }
            let Some(order) = order.map(|i| &self.ordered[i]) else {
                out.push(class.clone());
                continue;
            };
            let first = match order.conflict {
                Some(at) => first_at(pair.map(|r| &self.routes[r].centreline), at, futures, dt),
                None => yield_order(),
            };
            if class.first == first {
                out.push(class.clone());
            }
        }
        out
    }
}

/// The classes a predicted joint sample is consistent with ([`OutcomeMatcher::realised`];
/// a scene with many samples builds its matcher once instead).
pub fn realised_classes(labels: &SceneLabels, scenario: &Scenario, futures: [&[f32]; 2], dt: f32) -> Vec<OutcomeClass> {
    OutcomeMatcher::new(labels, scenario).realised(futures, dt)
}
