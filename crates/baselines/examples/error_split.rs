//! Where a predictor's error lies: for each scene of a predictions file (`nashformer
//! predict`'s JSON lines, which name their scenario files), the joint mode nearest the
//! logged future (mean displacement over both targets and every valid step), and its
//! error split along and across the lane-graph route nearest each target's logged path
//! (`agent_routes`): the across-route distance of its points, the arc-length difference
//! of their projections, and the error left if its points were moved onto the route at
//! their arc length. Also the displacement at 1, 2, 3, 5 and 8 s against constant
//! velocity's. A measurement for docs/model.md, not a metric (`nashformer metrics` is).
//!
//! `cargo run --release -p nashformer-baselines --example error_split -- PREDICTIONS.jsonl`
//! (with `predict --samples`, rewrite `modes` from `samples.trajectories` to see all K).

use std::collections::HashMap;

use nashformer_baselines::{agent_routes, LaneTemplateParams};
use nashformer_scene::read_scenarios;

fn main() {
    let path = std::env::args().nth(1).expect("predictions file");
    let params = LaneTemplateParams::default();
    let mut scenes = HashMap::new();
    let text = std::fs::read_to_string(&path).expect("read");
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("json")).collect();
    let (mut n, mut ade, mut snapped, mut cross, mut along) = (0usize, 0.0, 0.0, 0.0, 0.0);
    let horizons = [9usize, 19, 29, 49, 79];
    let (mut at, mut cv_at, mut at_n) = ([0.0f64; 5], [0.0f64; 5], [0usize; 5]);
    for line in &lines {
        let file = line["scenario_file"].as_str().unwrap().to_string();
        if !scenes.contains_key(&file) {
            let all = read_scenarios(&file).expect("scenarios");
            let map: HashMap<String, _> = all.into_iter().map(|s| (s.id.clone(), s)).collect();
            scenes.insert(file.clone(), map);
        }
        let scenario = &scenes[&file][line["scenario_id"].as_str().unwrap()];
        let ids: Vec<i32> = line["object_ids"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap() as i32).collect();
        let tracks: Vec<usize> = ids.iter().map(|&id| scenario.track_index_of(id).unwrap()).collect();
        let now = scenario.current_time_index;
        let gts: Vec<Vec<(usize, [f64; 2])>> = tracks
            .iter()
            .map(|&t| {
                scenario.tracks[t].states[now + 1..]
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.valid)
                    .map(|(i, s)| (i, [s.x, s.y]))
                    .collect()
            })
            .collect();
        let modes = line["modes"].as_array().unwrap();
        let traj = |m: &serde_json::Value, a: usize| -> Vec<[f64; 2]> {
            m["trajectories"][a]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
                .collect()
        };
        let agent_ade = |t: &[[f64; 2]], gt: &[(usize, [f64; 2])]| {
            gt.iter().map(|(i, p)| (t[*i][0] - p[0]).hypot(t[*i][1] - p[1])).sum::<f64>() / gt.len() as f64
        };
        let best = modes
            .iter()
            .map(|m| (0..2).map(|a| agent_ade(&traj(m, a), &gts[a])).sum::<f64>() / 2.0)
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        n += 1;
        ade += best.1;
        for a in 0..2 {
            let t = traj(&modes[best.0], a);
            let gt = &gts[a];
            let routes = agent_routes(scenario, tracks[a], &params).expect("routes");
            let route = routes
                .iter()
                .min_by(|r, q| {
                    let d = |r: &nashformer_baselines::Route| {
                        gt.iter().map(|(_, p)| r.path.project(*p).distance).sum::<f64>()
                    };
                    d(r).total_cmp(&d(q))
                })
                .unwrap();
            let (mut c, mut l, mut s) = (0.0, 0.0, 0.0);
            for (i, p) in gt {
                let pp = route.path.project(t[*i]);
                let pg = route.path.project(*p);
                c += pp.distance;
                l += (pp.arc_length - pg.arc_length).abs();
                let q = route.path.point_at(pp.arc_length);
                s += (q[0] - p[0]).hypot(q[1] - p[1]);
            }
            let st = &scenario.tracks[tracks[a]].states[now];
            for (h, &step) in horizons.iter().enumerate() {
                if let Some((_, p)) = gt.iter().find(|(i, _)| *i == step) {
                    at[h] += (t[step][0] - p[0]).hypot(t[step][1] - p[1]);
                    let tt = (step + 1) as f64 * 0.1;
                    cv_at[h] += (st.x + f64::from(st.vx) * tt - p[0]).hypot(st.y + f64::from(st.vy) * tt - p[1]);
                    at_n[h] += 1;
                }
            }
            let m = gt.len() as f64;
            cross += c / m / 2.0;
            along += l / m / 2.0;
            snapped += s / m / 2.0;
        }
    }
    let f = n as f64;
    for h in 0..5 {
        println!(
            "at {:.0} s: best mode {:.3} m, constant velocity {:.3} m",
            (horizons[h] + 1) as f64 / 10.0,
            at[h] / at_n[h] as f64,
            cv_at[h] / at_n[h] as f64
        );
    }
    println!("scenes {n}: best-mode ADE {:.3}; across-route {:.3}; along-route {:.3}; the same modes snapped onto the logged route {:.3}", ade / f, cross / f, along / f, snapped / f);
}
