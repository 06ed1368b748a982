//! Predicted paths redrawn on the lane graph ("lane snapping"): a map prior for any
//! predictor's output.
//!
//! Each vehicle's candidate routes are found as the lane-templates baseline finds them
//! ([`agent_routes`], every branch kept). A predicted path is projected onto each route
//! point by point, each point searched only a little behind and ahead of the previous
//! one's arc length, so the projection follows the route and cannot jump to a part of it
//! that passes nearby. The route with the smallest mean distance whose every point is
//! within `max_deviation` wins, and the path is redrawn along its centreline at the same
//! arc lengths: the predicted progress (timing, speed, stops) is kept, the lateral error
//! removed (`keep_lateral` keeps a share of it). A path that leaves every route by more
//! than `max_deviation` (a lane change, a turn the map does not have, a pedestrian) is
//! left as it is.

use nashformer_scene::{ObjectType, Scenario};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::lane_templates::{agent_routes, LaneTemplateParams, Route};

/// How far behind the previous point's arc length a point is searched for (m).
const SEARCH_BEHIND: f64 = 2.0;

/// How far ahead of the previous point's arc length, beyond the distance between the
/// two points, a point is searched for (m).
const SEARCH_AHEAD: f64 = 5.0;

/// Parameters of [`LaneSnapper`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SnapParams {
    /// A path is snapped to a route only when every point is within this of it (m). By
    /// default, this is 3.
    pub max_deviation: f64,
    /// The share of each point's lateral offset from the route that is kept (0: on the
    /// centreline; 1: the path unchanged where it projects inside the route). By default,
    /// this is 0.
    pub keep_lateral: f64,
    /// The route search. By default, the lane templates' with every route kept (up to 16)
    /// and 80 m beyond 8 s at the current speed, for paths that speed up.
    pub routes: LaneTemplateParams,
}

impl Default for SnapParams {
    fn default() -> Self {
        Self {
            max_deviation: 3.0,
            keep_lateral: 0.0,
            routes: LaneTemplateParams { max_routes: 16, length_margin: 80.0, ..LaneTemplateParams::default() },
        }
    }
}

impl SnapParams {
    /// Checks every value's range.
    pub fn check(&self) -> Result<()> {
        let bad = |field: &str, reason: String| Error::InvalidSnapParams { field: field.into(), reason };
        if !(self.max_deviation.is_finite() && self.max_deviation > 0.0) {
            return Err(bad("max_deviation", format!("{} is not a finite number > 0", self.max_deviation)));
        }
        if !(0.0..=1.0).contains(&self.keep_lateral) {
            return Err(bad("keep_lateral", format!("{} is not in [0, 1]", self.keep_lateral)));
        }
        self.routes.check().map_err(|e| bad("routes", e.to_string()))
    }
}

/// A path redrawn along a route.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapped {
    /// The new points, one per input point (world frame, m).
    pub points: Vec<[f64; 2]>,
    /// The route's lane ids, in order.
    pub lanes: Vec<i64>,
    /// The largest distance of an input point from the route (m).
    pub deviation: f64,
}

/// The candidate routes of some tracks of one scenario, ready to snap their paths.
#[derive(Debug, Clone)]
pub struct LaneSnapper {
    routes: Vec<Vec<Route>>,
    params: SnapParams,
}

impl LaneSnapper {
    /// The routes of the tracks `agents` (indices into `scenario.tracks`): every lane route
    /// of a vehicle; none for other types, whose paths are never snapped.
    pub fn new(scenario: &Scenario, agents: &[usize], params: &SnapParams) -> Result<Self> {
        params.check()?;
        let routes = agents
            .iter()
            .map(|&i| match scenario.tracks.get(i).map(|t| t.object_type) {
                Some(ObjectType::Vehicle) => {
                    Ok(agent_routes(scenario, i, &params.routes)?.into_iter().filter(|r| !r.lanes.is_empty()).collect())
                }
                Some(_) => Ok(Vec::new()),
                None => Err(Error::NoSuchTrack {
                    scenario_id: scenario.id.clone(),
                    track_index: i,
                    n_tracks: scenario.tracks.len(),
                }),
            })
            .collect::<Result<_>>()?;
        Ok(Self { routes, params: params.clone() })
    }

    /// The number of candidate routes of `agents[agent]`.
    pub fn n_routes(&self, agent: usize) -> usize {
        self.routes.get(agent).map_or(0, Vec::len)
    }

    /// `path` (the agent's world-frame points at consecutive future steps) redrawn along
    /// its nearest route, or `None` when no route holds every point within
    /// `max_deviation` (or `agent` is not one of the snapper's).
    pub fn snap(&self, agent: usize, path: &[[f64; 2]]) -> Option<Snapped> {
        let mut best: Option<(&Route, Followed)> = None;
        for route in self.routes.get(agent)? {
            let Some(followed) = self.follow(route, path) else { continue };
            if best.as_ref().is_none_or(|(_, b)| followed.mean_distance < b.mean_distance) {
                best = Some((route, followed));
            }
        }
        let (route, Followed { along, deviation, .. }) = best?;
        let keep = self.params.keep_lateral;
        let points = along.iter().map(|&(s, lateral)| route.path.offset_point(s, lateral * keep)).collect();
        Some(Snapped { points, lanes: route.lanes.clone(), deviation })
    }

    /// How `path` follows `route`: `None` when a point is farther than `max_deviation`
    /// (or not finite), or the path is empty.
    fn follow(&self, route: &Route, path: &[[f64; 2]]) -> Option<Followed> {
        if path.is_empty() {
            return None;
        }
        let mut arc = route.start_arc;
        let mut previous = route.path.point_at(route.start_arc);
        let mut along = Vec::with_capacity(path.len());
        let (mut total, mut deviation) = (0.0, 0.0f64);
        for &p in path {
            let step = (p[0] - previous[0]).hypot(p[1] - previous[1]);
            let near = route.path.project_between(p, arc - SEARCH_BEHIND, arc + step + SEARCH_AHEAD);
            if near.distance.is_nan() || near.distance > self.params.max_deviation {
                return None;
            }
            total += near.distance;
            deviation = deviation.max(near.distance);
            arc = near.arc_length;
            previous = p;
            along.push((near.arc_length, near.lateral));
        }
        let mean_distance = total / along.len() as f64;
        Some(Followed { along, mean_distance, deviation })
    }
}

/// A path projected onto one route.
struct Followed {
    /// Each point's arc length along the route and signed offset from it (m).
    along: Vec<(f64, f64)>,
    /// The points' mean distance from the route (m).
    mean_distance: f64,
    /// The largest (m).
    deviation: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nashformer_scene::testdata::synthetic_crossing;

    /// The centreline of track 1's lane in the synthetic crossing (it drives east along it
    /// at 8 m/s from x = -32 now; see `nashformer_scene::testdata`).
    const LANE_Y: f64 = -1.75;

    /// An eastbound path at 8 m/s, `offset(k)` m left of the lane at step k.
    fn eastbound(offset: impl Fn(usize) -> f64) -> Vec<[f64; 2]> {
        (1..=80).map(|k| [-32.0 + 0.8 * k as f64, LANE_Y + offset(k)]).collect()
    }

    fn snapper(params: &SnapParams) -> LaneSnapper {
        let scenario = synthetic_crossing(0);
        LaneSnapper::new(&scenario, &[0, 1], params).unwrap()
    }

    #[test]
    fn a_path_beside_its_lane_is_redrawn_on_the_centreline_at_the_same_progress() {
        let s = snapper(&SnapParams::default());
        assert!(s.n_routes(0) >= 1);
        // 1.5 m left of the lane, drifting by up to 1 m more: every point within 3 m.
        let path = eastbound(|k| 1.5 + (k as f64 / 80.0));
        let snapped = s.snap(0, &path).expect("within 3 m of the lane");
        assert_eq!(snapped.points.len(), 80);
        for (p, q) in path.iter().zip(&snapped.points) {
            // On the centreline, at the same x (the lane runs along x).
            assert!((q[0] - p[0]).abs() < 1e-9 && (q[1] - LANE_Y).abs() < 1e-9, "{p:?} -> {q:?}");
        }
        assert!((snapped.deviation - 2.5).abs() < 1e-9, "{}", snapped.deviation);
        // Keeping half the offset puts each point halfway.
        let half = snapper(&SnapParams { keep_lateral: 0.5, ..SnapParams::default() });
        let h = half.snap(0, &path).unwrap();
        assert!((h.points[79][1] - LANE_Y - 1.25).abs() < 1e-9, "{:?}", h.points[79]);
    }

    #[test]
    fn a_path_that_leaves_every_route_is_not_snapped() {
        let s = snapper(&SnapParams::default());
        // Drifting 5 m off the lane by the end.
        assert!(s.snap(0, &eastbound(|k| 5.0 * k as f64 / 80.0)).is_none());
        // A wider tolerance takes it.
        let wide = snapper(&SnapParams { max_deviation: 6.0, ..SnapParams::default() });
        assert!(wide.snap(0, &eastbound(|k| 5.0 * k as f64 / 80.0)).is_some());
        // Not one of the snapper's agents, or no points: nothing.
        assert!(s.snap(2, &eastbound(|_| 0.0)).is_none());
        assert!(s.snap(0, &[]).is_none());
        let mut broken = eastbound(|_| 0.0);
        broken[40][1] = f64::NAN;
        assert!(s.snap(0, &broken).is_none(), "a non-finite point is not snapped");
    }

    #[test]
    fn bad_parameters_are_named() {
        let scenario = synthetic_crossing(0);
        for (params, field) in [
            (SnapParams { max_deviation: 0.0, ..SnapParams::default() }, "max_deviation"),
            (SnapParams { keep_lateral: 1.5, ..SnapParams::default() }, "keep_lateral"),
        ] {
            let err = LaneSnapper::new(&scenario, &[0], &params).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
        let err = LaneSnapper::new(&scenario, &[99], &SnapParams::default()).unwrap_err().to_string();
        assert!(err.contains("no track at index 99"), "{err}");
    }
}
