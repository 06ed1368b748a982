//! Candidate routes of an agent through the lane graph.
//!
//! The lanes near the agent whose direction agrees with its heading are matched; from
//! each, `exit_lanes` are followed (every branch) until the route is long enough for 8 s
//! at the current speed plus a margin. Routes are ranked straightest first (the smallest
//! heading change over that length), duplicates dropped, and at most `max_routes` kept.
//! With no lane near (or for pedestrians) the one route is a straight line along the
//! direction of motion.

use std::collections::HashMap;

use nashformer_scene::{MapFeatureKind, ObjectType, Scenario};

use super::templates::LaneTemplateParams;
use crate::error::Result;
use crate::path::Polyline;
use crate::prediction::{DT, N_FUTURE_STEPS};
use crate::start::{agent_start, AgentStart};

/// The most lane sequences followed from one matched lane (dense maps branch a lot).
const MAX_CHAINS_PER_MATCH: usize = 64;

/// The most lanes in one route.
const MAX_CHAIN_LANES: usize = 32;

/// A candidate route of one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// Ids of the lanes followed, in order (empty for the straight-line fallback).
    pub lanes: Vec<i64>,
    /// The lanes' centrelines joined (or the straight line).
    pub path: Polyline,
    /// The arc length of the agent's projection onto `path` now (m).
    pub start_arc: f64,
    /// The agent's signed offset from `path` now, positive on the left (m).
    pub lateral: f64,
    /// Heading change along the route over the required length (rad, left positive).
    pub heading_change: f64,
}

/// The lanes of a scenario with their successors as indices.
pub(crate) struct LaneGraph {
    ids: Vec<i64>,
    paths: Vec<Polyline>,
    exits: Vec<Vec<usize>>,
}

impl LaneGraph {
    /// Every lane with at least two distinct points; exits to unknown lanes are ignored.
    pub(crate) fn new(scenario: &Scenario) -> Self {
        let mut ids = Vec::new();
        let mut paths = Vec::new();
        let mut exit_ids = Vec::new();
        for feature in &scenario.map_features {
            if let MapFeatureKind::Lane(lane) = &feature.kind {
                if let Some(path) = Polyline::new(lane.polyline.iter().map(|p| [p.x, p.y])) {
                    ids.push(feature.id);
                    paths.push(path);
                    exit_ids.push(&lane.exit_lanes);
                }
            }
        }
        let index: HashMap<i64, usize> = ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let exits = exit_ids.iter().map(|e| e.iter().filter_map(|id| index.get(id).copied()).collect()).collect();
        Self { ids, paths, exits }
    }
}

/// The ranked candidate routes of track `track_index` (at least one).
pub fn agent_routes(scenario: &Scenario, track_index: usize, params: &LaneTemplateParams) -> Result<Vec<Route>> {
    params.check()?;
    let start = agent_start(scenario, track_index)?;
    Ok(routes(&LaneGraph::new(scenario), &start, params))
}

/// Route length needed for an agent: 8 s at its current speed plus the margin.
pub(crate) fn required_length(start: &AgentStart, params: &LaneTemplateParams) -> f64 {
    start.speed() * N_FUTURE_STEPS as f64 * DT + params.length_margin
}

pub(crate) fn routes(graph: &LaneGraph, start: &AgentStart, params: &LaneTemplateParams) -> Vec<Route> {
    let required = required_length(start, params);
    let mut found = Vec::new();
    if start.object_type != ObjectType::Pedestrian {
        for (lane, projection) in matched_lanes(graph, start, params) {
            let remaining = required - (graph.paths[lane].length() - projection.arc_length);
            for chain in chains(graph, lane, remaining) {
                if let Some(route) = join(graph, &chain, start.position, required) {
                    found.push(route);
                }
            }
        }
    }
    if found.is_empty() {
        found.push(straight_route(start, required));
    }
    // Straightest first; equal ones keep the order found (nearest lane first).
    found.sort_by(|a, b| a.heading_change.abs().total_cmp(&b.heading_change.abs()));
    let mut kept: Vec<Route> = Vec::new();
    for route in found {
        if kept.len() < params.max_routes && !kept.iter().any(|k| same_route(k, &route, required, params)) {
            kept.push(route);
        }
    }
    kept
}

/// Lanes within `search_radius` whose direction at the nearest point agrees with the box
/// heading, nearest first, at most `overlap_tolerance` farther than the nearest.
fn matched_lanes(
    graph: &LaneGraph,
    start: &AgentStart,
    params: &LaneTemplateParams,
) -> Vec<(usize, crate::path::Projection)> {
    let tolerance = params.heading_tolerance_deg.to_radians();
    let mut matched: Vec<_> = graph
        .paths
        .iter()
        .enumerate()
        .map(|(i, path)| (i, path.project(start.position)))
        .filter(|(i, p)| {
            let turn = wrap_angle(graph.paths[*i].heading_at(p.arc_length) - start.box_heading);
            p.distance <= params.search_radius && turn.abs() <= tolerance
        })
        .collect();
    matched.sort_by(|a, b| a.1.distance.total_cmp(&b.1.distance));
    if let Some(nearest) = matched.first().map(|m| m.1.distance) {
        matched.retain(|m| m.1.distance <= nearest + params.overlap_tolerance);
    }
    matched
}

/// Lane sequences from `first` following exits until `remaining` metres are covered, a
/// lane has no exit, or the caps are reached.
fn chains(graph: &LaneGraph, first: usize, remaining: f64) -> Vec<Vec<usize>> {
    fn extend(graph: &LaneGraph, chain: &mut Vec<usize>, remaining: f64, out: &mut Vec<Vec<usize>>) {
        let last = chain[chain.len() - 1];
        let next: Vec<usize> = graph.exits[last].iter().copied().filter(|n| !chain.contains(n)).collect();
        if remaining <= 0.0 || next.is_empty() || chain.len() >= MAX_CHAIN_LANES {
            out.push(chain.clone());
            return;
        }
        for lane in next {
            if out.len() >= MAX_CHAINS_PER_MATCH {
                return;
            }
            chain.push(lane);
            extend(graph, chain, remaining - graph.paths[lane].length(), out);
            chain.pop();
        }
    }
    let mut out = Vec::new();
    extend(graph, &mut vec![first], remaining, &mut out);
    out
}

/// The route along a lane sequence, from the agent's projection onto its first lane.
fn join(graph: &LaneGraph, chain: &[usize], position: [f64; 2], required: f64) -> Option<Route> {
    let points = chain.iter().flat_map(|&lane| graph.paths[lane].points().iter().copied());
    let path = Polyline::new(points)?;
    // Project onto the first lane only: a later lane may pass nearby (a loop).
    let first = graph.paths[chain[0]].project(position);
    let heading_change = wrap_angle(path.heading_at(first.arc_length + required) - path.heading_at(first.arc_length));
    Some(Route {
        lanes: chain.iter().map(|&lane| graph.ids[lane]).collect(),
        path,
        start_arc: first.arc_length,
        lateral: first.lateral,
        heading_change,
    })
}

fn straight_route(start: &AgentStart, required: f64) -> Route {
    let [x, y] = start.position;
    let [dx, dy] = start.direction();
    // At least 1 m, so that the two points differ even for a margin of 0 at standstill.
    let length = required.max(1.0);
    let path = Polyline::new([[x, y], [x + dx * length, y + dy * length]])
        .expect("a unit direction times a length >= 1 m gives two distinct points");
    Route { lanes: Vec::new(), path, start_arc: 0.0, lateral: 0.0, heading_change: 0.0 }
}

/// Whether two routes run within `duplicate_distance` at a quarter, half and all of the
/// required length.
fn same_route(a: &Route, b: &Route, required: f64, params: &LaneTemplateParams) -> bool {
    [0.25, 0.5, 1.0].iter().all(|f| {
        let p = a.path.point_at(a.start_arc + f * required);
        let q = b.path.point_at(b.start_arc + f * required);
        (p[0] - q[0]).hypot(p[1] - q[1]) <= params.duplicate_distance
    })
}

/// An angle wrapped to [-pi, pi).
fn wrap_angle(angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    angle - TAU * ((angle + PI) / TAU).floor()
}
