//! Where a predictor's joint misses lie (a measurement for docs/model.md, not a metric:
//! `nashformer metrics` is): for each scene of a predictions file and each of WOMD's
//! miss horizons (3, 5 and 8 s), the mode nearest to matching (the least, over modes, of
//! the largest of both targets' lateral and longitudinal errors, each over its threshold
//! times the speed scale), and for the misses which target and which direction fails
//! there, whether the mode is behind or ahead, and how probable the drawn outcome was
//! among the scene's outcomes (its rank, and whether it is a timing variant of a more
//! probable outcome with the same routes and order).
//!
//! `cargo run --release -p nashformer-train --example miss_split -- PREDICTIONS.jsonl LABELS.jsonl`

use std::collections::HashMap;

use nashformer_metrics::womd::MotionMetricsConfig;
use nashformer_scene::read_scenarios;

fn main() {
    let mut args = std::env::args().skip(1);
    let predictions = args.next().expect("predictions file");
    let labels = args.next().expect("labels.jsonl");
    let cfg = MotionMetricsConfig::default();
    let labels: HashMap<String, serde_json::Value> = std::fs::read_to_string(&labels)
        .expect("read labels")
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("json");
            (v["scenario_id"].as_str().unwrap().to_string(), v)
        })
        .collect();
    let mut scenes = HashMap::new();
    // The metrics' horizons (3, 5, 8 s by default): the index of each among the predicted
    // 10 Hz future steps, and its lateral and longitudinal thresholds.
    let horizons: Vec<(usize, f64, f64)> = cfg
        .step_configurations
        .iter()
        .map(|c| {
            let step = cfg.track_step(c.measurement_step) - cfg.track_history_samples - 1;
            (step, f64::from(c.lateral_miss_threshold), f64::from(c.longitudinal_miss_threshold))
        })
        .collect();
    assert_eq!(horizons.len(), 3, "the default configuration's three horizons");
    let mut n = [0usize; 3];
    let mut misses = [0usize; 3];
    // per horizon: bottleneck [agent first / second / no order][lon behind, lon ahead, lateral]
    let mut why = [[[0usize; 3]; 3]; 3];
    // per horizon: misses by drawn rank (0, 1, 2+) and scenes by rank
    let mut by_rank = [[0usize; 3]; 3];
    let mut scenes_by_rank = [[0usize; 3]; 3];
    // misses where the drawn outcome shares routes and order with a more probable one
    let mut variant_misses = [0usize; 3];
    let mut variant_scenes = [0usize; 3];
    let mut ratio_sum = [0.0f64; 3];
    for line in std::fs::read_to_string(&predictions).expect("read").lines() {
        let line: serde_json::Value = serde_json::from_str(line).expect("json");
        let file = line["scenario_file"].as_str().unwrap().to_string();
        if !scenes.contains_key(&file) {
            let all = read_scenarios(&file).expect("scenarios");
            let map: HashMap<String, _> = all.into_iter().map(|s| (s.id.clone(), s)).collect();
            scenes.insert(file.clone(), map);
        }
        let id = line["scenario_id"].as_str().unwrap();
        let scenario = &scenes[&file][id];
        let label = &labels[id];
        let ids: Vec<i64> = line["object_ids"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
        let tracks: Vec<usize> = ids.iter().map(|&i| scenario.track_index_of(i as i32).unwrap()).collect();
        let now = scenario.current_time_index;
        let outcomes = label["outcomes"].as_array().unwrap();
        let drawn_name = label["outcome"].as_str().unwrap();
        let drawn = outcomes.iter().find(|o| o["name"] == drawn_name).unwrap();
        let p_drawn = drawn["probability"].as_f64().unwrap();
        let rank = outcomes.iter().filter(|o| o["probability"].as_f64().unwrap() > p_drawn).count().min(2);
        let same_class = |o: &serde_json::Value| o["first"] == drawn["first"] && o["routes"] == drawn["routes"];
        let variant = outcomes.iter().any(|o| o["probability"].as_f64().unwrap() > p_drawn && same_class(o));
        let first = drawn["first"].as_i64();
        let modes = line["modes"].as_array().unwrap();
        for (h, &(step, lat_t, lon_t)) in horizons.iter().enumerate() {
            let states: Vec<_> = tracks.iter().map(|&t| scenario.tracks[t].states[now + 1 + step]).collect();
            if !states.iter().all(|s| s.valid) {
                continue;
            }
            n[h] += 1;
            scenes_by_rank[h][rank] += 1;
            if variant {
                variant_scenes[h] += 1;
            }
            // (normalised error, agent, kind) of each mode's worst agent
            let mut best: Option<(f64, usize, usize)> = None;
            for m in modes {
                let mut worst = (0.0f64, 0usize, 0usize);
                for a in 0..2 {
                    let gt = states[a];
                    let cur = scenario.tracks[tracks[a]].states[now];
                    let scale = f64::from(cfg.speed_scale(cur.vx.hypot(cur.vy)));
                    let p = &m["trajectories"][a][step];
                    let (ex, ey) = (p[0].as_f64().unwrap() - gt.x, p[1].as_f64().unwrap() - gt.y);
                    let (s, c) = f64::from(gt.heading).sin_cos();
                    let (lon, lat) = (c * ex + s * ey, -s * ex + c * ey);
                    let (lon_n, lat_n) = (lon.abs() / (lon_t * scale), lat.abs() / (lat_t * scale));
                    let kind = if lat_n > lon_n {
                        2
                    } else if lon < 0.0 {
                        0
                    } else {
                        1
                    };
                    if lon_n.max(lat_n) > worst.0 {
                        worst = (lon_n.max(lat_n), a, kind);
                    }
                }
                if best.is_none_or(|b| worst.0 < b.0) {
                    best = Some(worst);
                }
            }
            let (err, agent, kind) = best.unwrap();
            if err > 1.0 {
                misses[h] += 1;
                by_rank[h][rank] += 1;
                if variant {
                    variant_misses[h] += 1;
                }
                ratio_sum[h] += err;
                let role = match first {
                    Some(f) if f == ids[agent] => 0,
                    Some(_) => 1,
                    None => 2,
                };
                why[h][role][kind] += 1;
            }
        }
    }
    for (h, &(step, _, _)) in horizons.iter().enumerate() {
        println!(
            "at {} s: {} of {} scenes missed ({:.3}); mean worst error / threshold of the nearest mode {:.2}",
            (step + 1) / 10,
            misses[h],
            n[h],
            misses[h] as f64 / n[h] as f64,
            ratio_sum[h] / misses[h].max(1) as f64
        );
        for (r, name) in ["most probable", "second", "third or later"].iter().enumerate() {
            println!(
                "  drawn outcome {name}: {} of {} scenes missed ({:.3})",
                by_rank[h][r],
                scenes_by_rank[h][r],
                by_rank[h][r] as f64 / scenes_by_rank[h][r].max(1) as f64
            );
        }
        println!(
            "  drawn outcome a timing variant of a more probable one (same routes and order): {} of {} missed",
            variant_misses[h], variant_scenes[h]
        );
        for (role, name) in ["the target passing first", "the target passing second", "no order"].iter().enumerate() {
            let w = why[h][role];
            println!("  fails at {name}: behind {}, ahead {}, lateral {}", w[0], w[1], w[2]);
        }
    }
}
