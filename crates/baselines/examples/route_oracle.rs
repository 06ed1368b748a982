//! How close the lane graph's routes come to the targets' logged futures (a measurement
//! for docs/model.md, not a predictor): per target, the mean distance of its logged
//! points from the nearest of its `agent_routes`, and the mean displacement of the best
//! trajectory along any of its routes with `lane-templates`' three speed profiles or with
//! 25 (decelerations 0.5 to 4 m/s^2 down to 0 to 100 % of the current speed), and which
//! route rank was best.
//!
//! `cargo run --release -p nashformer-baselines --example route_oracle -- FILE...`

use nashformer_baselines::{agent_routes, roll, target_starts, LaneTemplateParams, SpeedProfile};
use nashformer_scene::{read_scenarios, target_pair};

fn main() {
    let params = LaneTemplateParams::default();
    let (mut n, mut lat, mut grid3, mut rich, mut nroutes) = (0usize, 0.0, 0.0, 0.0, 0usize);
    let mut by_rank = [0usize; 8];
    for file in std::env::args().skip(1) {
        for scenario in read_scenarios(&file).expect("read") {
            let Ok(pair) = target_pair(&scenario) else { continue };
            let Ok((_, starts)) = target_starts(&scenario) else { continue };
            for (agent, &track) in pair.iter().enumerate() {
                let gt: Vec<(usize, [f64; 2])> = scenario.tracks[track].states[scenario.current_time_index + 1..]
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.valid)
                    .map(|(i, s)| (i, [s.x, s.y]))
                    .collect();
                let routes = agent_routes(&scenario, track, &params).expect("routes");
                nroutes += routes.len();
                let ade = |traj: &[[f64; 2]]| {
                    gt.iter().map(|(i, p)| (traj[*i][0] - p[0]).hypot(traj[*i][1] - p[1])).sum::<f64>()
                        / gt.len() as f64
                };
                let v = starts[agent].speed();
                let three = [
                    SpeedProfile::constant(v),
                    SpeedProfile { initial_speed: v, deceleration: 1.5, final_speed: 0.5 * v },
                    SpeedProfile::braking(v, 3.0),
                ];
                let mut richp = Vec::new();
                for frac in [0.0, 0.25, 0.5, 0.75, 1.0] {
                    for dec in [0.5, 1.0, 2.0, 3.0, 4.0] {
                        richp.push(SpeedProfile { initial_speed: v, deceleration: dec, final_speed: frac * v });
                    }
                }
                let mut best_lat = f64::INFINITY;
                let (mut b3, mut br, mut best_route) = (f64::INFINITY, f64::INFINITY, 0);
                for (r, route) in routes.iter().enumerate() {
                    let l = gt.iter().map(|(_, p)| route.path.project(*p).distance).sum::<f64>() / gt.len() as f64;
                    best_lat = best_lat.min(l);
                    for p in &three {
                        b3 = b3.min(ade(&roll(&route.path, route.start_arc, route.lateral, p)));
                    }
                    for p in &richp {
                        let a = ade(&roll(&route.path, route.start_arc, route.lateral, p));
                        if a < br {
                            br = a;
                            best_route = r;
                        }
                    }
                }
                by_rank[best_route.min(7)] += 1;
                lat += best_lat;
                grid3 += b3;
                rich += br;
                n += 1;
            }
        }
    }
    let n_f = n as f64;
    println!("agents {n}: routes/agent {:.2}; min over routes of mean distance to route {:.3} m; ADE 3 profiles {:.3}; ADE 25 profiles {:.3}; best route rank {:?}",
        nroutes as f64 / n_f, lat / n_f, grid3 / n_f, rich / n_f, by_rank);
}
