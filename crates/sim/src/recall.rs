//! Which ground-truth outcomes a predicted joint sample realises, for outcome recall.
//!
//! Outcomes are compared at the level a prediction can show: each target's route and
//! which target passes the conflict point first. Timing variants of one order
//! (`tight`, `gap`, `stop`) are one class, their probabilities summed. A sample is
//! consistent with a route when it stays on that route's lanes; a sample that has not
//! left the approach shared by several routes is consistent with all of them.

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

/// Whether every point of `path` (`[T, 2]`) is within `tolerance` of the polylines of `lanes`.
fn on_lanes(scenario: &Scenario, lanes: &[i64], path: &[f32], tolerance: f32) -> bool {
    let polylines = lane_polylines(scenario, lanes);
    let t2 = tolerance * tolerance;
    path.chunks_exact(2)
        .all(|p| polylines.iter().any(|line| line.iter().any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) < t2)))
}

/// The classes a predicted joint sample is consistent with.
///
/// `futures`: each target's predicted positions `[T, 2]` in the scenario's world frame,
/// `dt` s apart, from the step after the current one. The order comes from the post-hoc
/// yield labeler; route pairs that never conflict have one class whatever it says.
pub fn realised_classes(labels: &SceneLabels, scenario: &Scenario, futures: [&[f32]; 2], dt: f32) -> Vec<OutcomeClass> {
    let classes = outcome_classes(labels);
    let first = match yield_label(futures[0], futures[1], dt, &InteractionConfig::default()) {
        YieldLabel::SecondYields => Some(0),
        YieldLabel::FirstYields => Some(1),
        YieldLabel::NoConflict => None,
    };
    let mut on_route: Vec<(usize, Vec<i64>, bool)> = Vec::new();
    let mut consistent = |k: usize, lanes: &Vec<i64>| -> bool {
        if let Some((_, _, v)) = on_route.iter().find(|(kk, l, _)| *kk == k && l == lanes) {
            return *v;
        }
        let v = on_lanes(scenario, lanes, futures[k], ROUTE_TOLERANCE_M);
        on_route.push((k, lanes.clone(), v));
        v
    };
    let mut out = Vec::new();
    for (class, _) in &classes {
        if !(consistent(0, &class.lanes[0]) && consistent(1, &class.lanes[1])) {
            continue;
        }
        let conflicting = classes.iter().any(|(c, _)| c.lanes == class.lanes && c.first.is_some());
        if !conflicting || class.first == first {
            out.push(class.clone());
        }
    }
    out
}
