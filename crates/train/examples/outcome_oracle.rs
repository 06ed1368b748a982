//! What the best possible predictor scores on a split of the built-in benchmark (a
//! measurement for docs/results.md, not a predictor: it reads the generator's hidden
//! state). Given a scene's map and history, the benchmark's future is one of the scene's
//! feasible outcomes, each a fixed joint trajectory, drawn with its probability. This
//! builds each scene with each of its outcomes (`generate_scene_as`), then predicts the
//! `N` most probable outcomes as the joint modes, their probabilities as confidences, and
//! scores them with the official WOMD joint metrics against the split's own futures; plus
//! the outcome recall of those modes (`labels.jsonl`'s rule), and the floor of the miss
//! rate: the probability mass of outcomes that no chosen mode is within the miss
//! thresholds of is what any 6 modes miss on average.
//!
//! `cargo run --release -p nashformer-train --example outcome_oracle -- SEED SCENES [MODES]`
//! (the demo's test split: `2 300`; the independent split: `3 300`).

use std::collections::BTreeMap;

use nashformer_metrics::coverage::{yield_label, InteractionConfig};
use nashformer_metrics::womd::{MetricsAccumulator, MotionMetricsConfig};
use nashformer_sim::{generate_scene, generate_scene_as, lane_polylines, outcome_classes, realised_classes, SimConfig};
use nashformer_train::evaluation::labels::scene_recall;
use nashformer_train::evaluation::predictions::scenario_predictions;

type JointPath = [Vec<[f32; 2]>; 2];

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, default: u64| args.get(i).map_or(Ok(default), |a| a.parse::<u64>());
    let (seed, n_scenes, n_modes) = (arg(0, 2)?, arg(1, 300)?, arg(2, 6)? as usize);
    let cfg = SimConfig::default();
    let mut acc = MetricsAccumulator::new(MotionMetricsConfig::default())?;
    let (mut recall, mut weighted, mut n_recall) = (0.0f64, 0.0f64, 0usize);
    let mut outcomes_per_scene = 0.0f64;
    let (mut counted, mut failed, mut n_shown) = (0.0f64, 0.0f64, 0usize);
    for index in 0..n_scenes {
        let scene = generate_scene(&cfg, seed, index)?;
        let now = scene.scenario.current_time_index;
        let pair = nashformer_scene::target_pair(&scene.scenario)?;
        // Targets by id: context traffic that collides with one outcome is dropped, so the
        // track order can differ between draws.
        let ids = scene.labels.target_ids;
        let future = |s: &nashformer_scene::Scenario| -> anyhow::Result<JointPath> {
            let path = |id: i32| -> anyhow::Result<Vec<[f32; 2]>> {
                let track = s.tracks.iter().find(|t| t.id == id).ok_or_else(|| anyhow::anyhow!("no track {id}"))?;
                Ok(track.states[now + 1..].iter().map(|p| [p.x as f32, p.y as f32]).collect())
            };
            Ok([path(ids[0])?, path(ids[1])?])
        };
        anyhow::ensure!(
            ids.map(|id| scene.scenario.tracks.iter().position(|t| t.id == id)) == pair.map(Some),
            "scene {index}: the labels' targets are not the target pair"
        );
        // Each outcome's joint future, by name.
        let mut futures: BTreeMap<String, JointPath> = BTreeMap::new();
        for o in &scene.labels.outcomes {
            futures.insert(o.name.clone(), future(&generate_scene_as(&cfg, seed, index, &o.name)?.scenario)?);
        }
        let mut ranked: Vec<(f64, &JointPath)> =
            scene.labels.outcomes.iter().filter_map(|o| futures.get(&o.name).map(|f| (o.probability, f))).collect();
        outcomes_per_scene += scene.labels.outcomes.iter().filter(|o| o.probability >= 0.05).count() as f64;
        // Whether each counted outcome's own future realises its class, and if not, why.
        let classes = outcome_classes(&scene.labels);
        for o in scene.labels.outcomes.iter().filter(|o| o.probability >= 0.05) {
            let f = &futures[&o.name];
            let flat = |p: &Vec<[f32; 2]>| -> Vec<f32> { p.iter().flatten().copied().collect() };
            let (a, b) = (flat(&f[0]), flat(&f[1]));
            let realised = realised_classes(&scene.labels, &scene.scenario, [&a, &b], 0.1);
            let own = classes.iter().find(|(c, _)| {
                c.routes == [0, 1].map(|k| o.routes[&ids[k].to_string()].clone())
                    && c.lanes == [0, 1].map(|k| o.lanes[&ids[k].to_string()].clone())
                    && c.first == o.first.map(|id| usize::from(id == ids[1]))
            });
            let Some((own, _)) = own else { continue };
            counted += o.probability;
            if realised.contains(own) {
                continue;
            }
            failed += o.probability;
            let on = |k: usize| -> f32 {
                let lines = lane_polylines(&scene.scenario, &own.lanes[k]);
                f[k].iter()
                    .map(|p| {
                        lines.iter().flatten().map(|q| (q[0] - p[0]).hypot(q[1] - p[1])).fold(f32::INFINITY, f32::min)
                    })
                    .fold(0.0, f32::max)
            };
            let label = yield_label(&a, &b, 0.1, &InteractionConfig::default());
            if n_shown < 25 {
                n_shown += 1;
                println!(
                    "scene {index} {} p {:.2}: off-route {:.2} / {:.2} m, order {:?} labelled {label:?}, realised {}",
                    o.name,
                    o.probability,
                    on(0),
                    on(1),
                    own.first,
                    realised.len()
                );
            }
        }
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        ranked.truncate(n_modes);
        let two_hz = |p: &JointPath| -> JointPath { p.clone().map(|t| t.into_iter().skip(4).step_by(5).collect()) };
        let paths: Vec<JointPath> = ranked.iter().map(|(_, f)| two_hz(f)).collect();
        let weights: Vec<f32> = ranked.iter().map(|(p, _)| *p as f32).collect();
        acc.add(&scenario_predictions(&scene.scenario, pair, &paths, &weights))?;
        let full: Vec<&JointPath> = ranked.iter().map(|(_, f)| *f).collect();
        if let Some(r) = scene_recall(&scene.labels, &scene.scenario, &full, 0.1) {
            recall += f64::from(r.recall);
            weighted += f64::from(r.weighted_recall);
            n_recall += 1;
        }
    }
    println!("counted outcomes whose own future does not realise their class: {:.3} of their mass", failed / counted);
    let report = acc.report();
    let m = &report.mean;
    let g = |v: Option<f32>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    println!(
        "split seed {seed}, {n_scenes} scenes, the {n_modes} most probable outcomes: minADE {} minFDE {} miss rate {} mAP {}",
        g(m.min_ade),
        g(m.min_fde),
        g(m.miss_rate),
        g(m.map)
    );
    println!(
        "outcome recall {:.3} (weighted {:.3}) over {n_recall} scenes; {:.2} outcomes of p >= 0.05 a scene",
        recall / n_recall as f64,
        weighted / n_recall as f64,
        outcomes_per_scene / n_scenes as f64
    );
    for row in &report.breakdown {
        println!("  {:?} step {}: {:?}", row.object_type, row.measurement_step, row.values);
    }
    Ok(())
}
