//! A T-junction: a major road with right of way and a minor road with a stop sign.

use super::four_way::Arms;
use super::{mph, Layout, LayoutKind};
use crate::rng::Rng;

/// A random T-junction: the minor road meets the major one at 70–110 degrees; lanes
/// 3.2–3.8 m; major 30–45 mph, minor 20–30 mph; the minor approach has a stop sign.
pub fn t_junction(rng: &mut Rng) -> Layout {
    use std::f64::consts::{PI, TAU};
    let angle = rng.range(70.0, 110.0).to_radians();
    // Arms in counter-clockwise order: 0 east (major), 1 west (major), 2 the minor road.
    let headings = vec![0.0, PI, TAU - angle];
    let lane_width = rng.range(3.2, 3.8);
    let min_angle = angle.min(PI - angle);
    let arms = Arms {
        headings,
        lane_width,
        shoulder: 2.5,
        length: rng.range(110.0, 140.0),
        inner: lane_width / min_angle.sin() + rng.range(6.0, 9.0),
    };
    let (major, minor) = (mph(rng.range(30.0, 45.0)), mph(rng.range(20.0, 30.0)));
    let speed_limit = move |k: usize| if k == 2 { minor } else { major };
    let (lanes, mut routes) = arms.lanes_and_routes(2000, &speed_limit, &|_, _| true);
    let stop_sign_lane = 2000 + 10 * 2;
    for route in &mut routes {
        route.has_priority = route.approach != 2;
        if route.approach == 2 {
            route.stop_line = Some(route.junction_entry - 1.0);
        }
    }
    let road_lines = (0..3).map(|k| (7, arms.centre_line(k))).collect();
    let road_edges = (0..3).map(|k| (1, arms.corner_edge(k, (k + 1) % 3))).collect();
    let sign = arms.at(2, arms.inner + 1.5, lane_width + 1.2);
    Layout {
        kind: LayoutKind::TJunction,
        lane_width,
        lanes,
        road_lines,
        road_edges,
        stop_signs: vec![(sign, vec![stop_sign_lane])],
        crosswalks: vec![],
        routes,
        conflicting_approaches: vec![(2, 0), (2, 1), (0, 1)],
        parking_offset: lane_width / 2.0 + 1.3,
    }
}
