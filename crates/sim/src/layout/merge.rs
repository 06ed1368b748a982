//! A highway on-ramp: a ramp with an acceleration lane merging into the right lane of a
//! two-lane carriageway.

use super::{mph, LaneGeom, Layout, LayoutKind, Maneuver, Route, SPACING};
use crate::path::{bezier, Path, P2};
use crate::rng::Rng;

/// A random on-ramp: highway 55–65 mph, lanes 3.5–3.9 m, the ramp joining at 6–14
/// degrees into a 50–90 m acceleration lane.
pub fn merge(rng: &mut Rng) -> Layout {
    let w = rng.range(3.5, 3.9);
    let alpha = rng.range(6.0, 14.0).to_radians();
    let taper = rng.range(50.0, 90.0);
    let x_merge = rng.range(10.0, 30.0);
    let (x_start, x_end) = (-rng.range(160.0, 200.0), rng.range(200.0, 240.0));
    let ramp_length = rng.range(70.0, 100.0);
    let highway = mph(rng.range(55.0, 65.0));
    let ramp_limit = mph(rng.range(35.0, 45.0));

    let accel_start: P2 = [x_merge - taper, -w];
    let ramp_start: P2 = [accel_start[0] - ramp_length * alpha.cos(), -w - ramp_length * alpha.sin()];
    let mut ramp_pts = bezier(ramp_start, alpha, accel_start, 0.0, 0.35);
    ramp_pts.push([x_merge - 25.0, -w]);
    ramp_pts.extend(bezier([x_merge - 25.0, -w], 0.0, [x_merge, 0.0], 0.0, 0.35));
    let ramp = Path::new(&ramp_pts, SPACING);
    let right_before = Path::new(&[[x_start, 0.0], [x_merge, 0.0]], SPACING);
    let right_after = Path::new(&[[x_merge, 0.0], [x_end, 0.0]], SPACING);
    let left = Path::new(&[[x_start, w], [x_end, w]], SPACING);
    let (ramp_id, before_id, after_id, left_id) = (3000, 3001, 3002, 3003);
    let lane = |id, path: &Path, limit, entry: Vec<i64>, exit: Vec<i64>| LaneGeom {
        id,
        path: path.clone(),
        speed_limit: limit,
        lane_type: 1,
        interpolating: false,
        entry,
        exit,
    };
    let lanes = vec![
        lane(ramp_id, &ramp, ramp_limit, vec![], vec![after_id]),
        lane(before_id, &right_before, highway, vec![], vec![after_id]),
        lane(after_id, &right_after, highway, vec![ramp_id, before_id], vec![]),
        lane(left_id, &left, highway, vec![], vec![]),
    ];
    let route = |lanes: Vec<i64>, parts: &[&Path], maneuver, approach, has_priority, _entry: f64| {
        Route::new(
            lanes,
            parts.iter().map(|&p| p.clone()).collect(),
            maneuver,
            approach,
            has_priority,
            None,
            highway,
            w,
        )
    };
    let routes = vec![
        route(
            vec![before_id, after_id],
            &[&right_before, &right_after],
            Maneuver::Through,
            0,
            true,
            right_before.length(),
        ),
        route(vec![ramp_id, after_id], &[&ramp, &right_after], Maneuver::Merge, 1, false, ramp.length()),
        route(vec![left_id], &[&left], Maneuver::Through, 2, true, left.length()),
    ];
    let ramp_right_edge = ramp.offset(-(w / 2.0 + 2.0), SPACING);
    let mut right_edge: Vec<P2> = ramp_right_edge.points().iter().copied().filter(|p| p[0] < x_merge).collect();
    right_edge.push([x_merge + 20.0, -w / 2.0 - 2.0]);
    right_edge.push([x_end, -w / 2.0 - 2.0]);
    let gore_end = accel_start[0] - 5.0;
    let ramp_left_edge: Vec<P2> =
        ramp.offset(w / 2.0 + 0.3, SPACING).points().iter().copied().filter(|p| p[0] < gore_end).collect();
    let road_edges = vec![
        (1, vec![[x_start, w * 1.5 + 2.0], [x_end, w * 1.5 + 2.0]]),
        (1, right_edge),
        (1, vec![[x_start, -w / 2.0 - 0.3], [gore_end, -w / 2.0 - 0.3]]),
        (1, ramp_left_edge),
    ];
    let road_lines = vec![
        (1, vec![[x_start, w / 2.0], [x_end, w / 2.0]]),
        (1, vec![[accel_start[0], -w / 2.0], [x_merge - 25.0, -w / 2.0]]),
    ];
    Layout {
        kind: LayoutKind::Merge,
        lane_width: w,
        lanes,
        road_lines,
        road_edges,
        stop_signs: vec![],
        crosswalks: vec![],
        routes,
        conflicting_approaches: vec![(1, 0)],
        parking_offset: w / 2.0 + 1.3,
    }
}
