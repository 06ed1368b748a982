//! A four-way unsignalized intersection: two two-lane roads crossing at an angle.

use super::{mph, LaneGeom, Layout, LayoutKind, Maneuver, Route, SPACING};
use crate::path::{add, bezier, unit, wrap, Path, P2};
use crate::rng::Rng;

/// Lane and edge geometry of the approaches of a junction whose arms leave the origin
/// at the given headings.
pub(crate) struct Arms {
    pub headings: Vec<f64>,
    pub lane_width: f64,
    pub shoulder: f64,
    pub length: f64,
    /// Distance from the centre at which each arm's lanes stop (the junction's edge).
    pub inner: f64,
}

impl Arms {
    pub fn out(&self, k: usize) -> P2 {
        unit(self.headings[k])
    }

    pub fn left(&self, k: usize) -> P2 {
        unit(self.headings[k] + std::f64::consts::FRAC_PI_2)
    }

    /// A point `r` m out along arm `k`, `lateral` m to its left.
    pub fn at(&self, k: usize, r: f64, lateral: f64) -> P2 {
        add(add([0.0, 0.0], self.out(k), r), self.left(k), lateral)
    }

    /// The lane driving in along arm `k` (on the arm's left side, facing the centre).
    pub fn incoming(&self, k: usize) -> Vec<P2> {
        let w = self.lane_width / 2.0;
        vec![self.at(k, self.length, w), self.at(k, self.inner, w)]
    }

    /// The lane driving out along arm `k`.
    pub fn outgoing(&self, k: usize) -> Vec<P2> {
        let w = self.lane_width / 2.0;
        vec![self.at(k, self.inner, -w), self.at(k, self.length, -w)]
    }

    /// The kerb from arm `k`'s left edge round the corner to arm `k2`'s right edge.
    pub fn corner_edge(&self, k: usize, k2: usize) -> Vec<P2> {
        let e = self.lane_width + self.shoulder;
        let r = self.inner + self.shoulder;
        let mut pts = vec![self.at(k, self.length, e), self.at(k, r, e)];
        pts.extend(bezier(
            self.at(k, r, e),
            self.headings[k] + std::f64::consts::PI,
            self.at(k2, r, -e),
            self.headings[k2],
            0.35,
        ));
        pts.push(self.at(k2, self.length, -e));
        pts
    }

    /// The centre line of arm `k` (double yellow).
    pub fn centre_line(&self, k: usize) -> Vec<P2> {
        vec![self.at(k, self.inner, 0.0), self.at(k, self.length, 0.0)]
    }

    /// The connector from arm `a`'s incoming lane to arm `b`'s outgoing lane.
    pub fn connector(&self, a: usize, b: usize) -> Vec<P2> {
        let w = self.lane_width / 2.0;
        let p0 = self.at(a, self.inner, w);
        let p3 = self.at(b, self.inner, -w);
        bezier(p0, self.headings[a] + std::f64::consts::PI, p3, self.headings[b], 0.4)
    }

    /// Straight, left or right for a path from arm `a` to arm `b`.
    pub fn maneuver(&self, a: usize, b: usize) -> Maneuver {
        let turn = wrap(self.headings[b] - (self.headings[a] + std::f64::consts::PI));
        if turn.abs() < 35f64.to_radians() {
            Maneuver::Straight
        } else if turn > 0.0 {
            Maneuver::Left
        } else {
            Maneuver::Right
        }
    }

    /// Lanes (ids from `first_id`) and every route between arms, skipping U-turns and the
    /// pairs `allowed` rejects.
    pub fn lanes_and_routes(
        &self,
        first_id: i64,
        speed_limit: &dyn Fn(usize) -> f64,
        allowed: &dyn Fn(usize, usize) -> bool,
    ) -> (Vec<LaneGeom>, Vec<Route>) {
        let n = self.headings.len();
        let in_id = |k: usize| first_id + 10 * k as i64;
        let out_id = |k: usize| first_id + 10 * k as i64 + 1;
        let conn_id = |a: usize, b: usize| first_id + 100 + 10 * a as i64 + b as i64;
        let mut lanes = Vec::new();
        for k in 0..n {
            let exits: Vec<i64> = (0..n).filter(|&b| b != k && allowed(k, b)).map(|b| conn_id(k, b)).collect();
            let entries: Vec<i64> = (0..n).filter(|&a| a != k && allowed(a, k)).map(|a| conn_id(a, k)).collect();
            lanes.push(LaneGeom {
                id: in_id(k),
                path: Path::new(&self.incoming(k), SPACING),
                speed_limit: speed_limit(k),
                lane_type: 2,
                interpolating: false,
                entry: vec![],
                exit: exits,
            });
            lanes.push(LaneGeom {
                id: out_id(k),
                path: Path::new(&self.outgoing(k), SPACING),
                speed_limit: speed_limit(k),
                lane_type: 2,
                interpolating: false,
                entry: entries,
                exit: vec![],
            });
        }
        let mut routes = Vec::new();
        for a in 0..n {
            for b in (0..n).filter(|&b| b != a && allowed(a, b)) {
                let connector = Path::new(&self.connector(a, b), SPACING);
                lanes.push(LaneGeom {
                    id: conn_id(a, b),
                    path: connector.clone(),
                    speed_limit: speed_limit(a).min(speed_limit(b)),
                    lane_type: 2,
                    interpolating: true,
                    entry: vec![in_id(a)],
                    exit: vec![out_id(b)],
                });
                let approach = Path::new(&self.incoming(a), SPACING);
                let exit = Path::new(&self.outgoing(b), SPACING);
                routes.push(Route::new(
                    vec![in_id(a), conn_id(a, b), out_id(b)],
                    vec![approach, connector, exit],
                    self.maneuver(a, b),
                    a,
                    false,
                    None,
                    speed_limit(a),
                    self.lane_width,
                ));
            }
        }
        (lanes, routes)
    }
}

/// A random four-way intersection: the roads cross at 70–110 degrees, lanes 3.2–3.8 m,
/// 25–40 mph, arms 110–140 m, crosswalks on every arm half of the time.
pub fn four_way(rng: &mut Rng) -> Layout {
    let crossing = rng.range(70.0, 110.0).to_radians();
    let headings = vec![0.0, crossing, std::f64::consts::PI, std::f64::consts::PI + crossing];
    let lane_width = rng.range(3.2, 3.8);
    let min_angle = crossing.min(std::f64::consts::PI - crossing);
    let arms = Arms {
        headings,
        lane_width,
        shoulder: 2.5,
        length: rng.range(110.0, 140.0),
        inner: lane_width / min_angle.sin() + rng.range(6.0, 10.0),
    };
    let limits = [mph(rng.range(25.0, 40.0)), mph(rng.range(25.0, 40.0))];
    let speed_limit = move |k: usize| limits[k % 2];
    let (lanes, routes) = arms.lanes_and_routes(1000, &speed_limit, &|_, _| true);
    let mut road_lines = Vec::new();
    let mut road_edges = Vec::new();
    let mut crosswalks = Vec::new();
    let with_crosswalks = rng.chance(0.5);
    for k in 0..4 {
        road_lines.push((7, arms.centre_line(k)));
        road_edges.push((1, arms.corner_edge(k, (k + 1) % 4)));
        if with_crosswalks {
            let (r0, r1) = (arms.inner + 0.5, arms.inner + 3.5);
            let e = lane_width + 0.5;
            crosswalks.push(vec![arms.at(k, r0, -e), arms.at(k, r1, -e), arms.at(k, r1, e), arms.at(k, r0, e)]);
        }
    }
    // Perpendicular-ish approaches conflict, and so do opposite ones (left turns).
    let conflicting_approaches = vec![(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)];
    Layout {
        kind: LayoutKind::FourWay,
        lane_width,
        lanes,
        road_lines,
        road_edges,
        stop_signs: vec![],
        crosswalks,
        routes,
        conflicting_approaches,
        parking_offset: lane_width / 2.0 + 1.3,
    }
}
