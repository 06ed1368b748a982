//! Why a predictor's joint samples do not realise the benchmark's outcomes (a measurement
//! for docs/game.md, not part of the pipeline): each of the K samples of every scene, and
//! each scene's 6 samples chosen by NMS (2.5 m), sorted into realises a counted outcome
//! (probability >= 0.05) / realises only a rarer one / both targets on the routes of a
//! counted outcome but in another order / a target off every counted route (how far off,
//! and from which step); and per target, the predicted probability on its counted routes,
//! on its other lane-graph routes and off every route.
//!
//! `cargo run --release -p nashformer-train --example outcome_misses -- RUN DATA`
//! (DATA: a `generate` output directory with its `labels.jsonl`).

use std::path::PathBuf;

use anyhow::Context;
use candle_core::Device;
use nashformer_metrics::coverage::{yield_label, InteractionConfig, YieldLabel};
use nashformer_sampling::Sampler;
use nashformer_scene::{MapFeatureKind, Scenario};
use nashformer_sim::{lane_polylines, outcome_classes, realised_classes, SceneLabels};
use nashformer_train::data::{tfrecord_files, Dataset};
use nashformer_train::evaluation::BenchmarkLabels;
use nashformer_train::evaluation::{evaluate, EvalSettings, SceneDetail};

type JointPath = [Vec<[f32; 2]>; 2];

const DT: f32 = 0.1;
const MIN_P: f64 = 0.05;

/// At a path's first point beyond 2 m of `lanes`: whether its nearest route vertex is the
/// route's last one (the path ran past the route's end), and its distance from any lane.
fn off_kind(scenario: &Scenario, lanes: &[i64], p: [f32; 2]) -> (bool, f32) {
    let lines = lane_polylines(scenario, lanes);
    let d2 = |q: &[f32; 2]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
    let mut best = (f32::INFINITY, false);
    let nl = lines.len();
    for (li, l) in lines.iter().enumerate() {
        for (vi, q) in l.iter().enumerate() {
            if d2(q) < best.0 {
                best = (d2(q), li + 1 == nl && vi + 1 == l.len());
            }
        }
    }
    let any = scenario
        .map_features
        .iter()
        .filter_map(|f| match &f.kind {
            MapFeatureKind::Lane(l) => Some(l),
            _ => None,
        })
        .flat_map(|l| l.polyline.iter())
        .map(|q| ((q.x as f32 - p[0]).powi(2) + (q.y as f32 - p[1]).powi(2)).sqrt())
        .fold(f32::INFINITY, f32::min);
    (best.1, any)
}

/// The largest distance (m) of any point of `path` from the vertices of `lanes`, and the
/// first step farther than 2 m.
fn off_lanes(scenario: &Scenario, lanes: &[i64], path: &[[f32; 2]]) -> (f32, Option<usize>) {
    let lines = lane_polylines(scenario, lanes);
    let mut worst = 0.0f32;
    let mut first = None;
    for (t, p) in path.iter().enumerate() {
        let d = lines
            .iter()
            .flat_map(|l| l.iter())
            .map(|q| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt())
            .fold(f32::INFINITY, f32::min);
        worst = worst.max(d);
        if d >= 2.0 && first.is_none() {
            first = Some(t);
        }
    }
    (worst, first)
}

#[derive(Default, Debug)]
struct Tally {
    n: usize,
    counted: usize,
    rare_only: usize,
    wrong_order: usize,
    off_route: usize,
    off_one: usize,
    off_worst: Vec<f32>,
    off_first: Vec<usize>,
    order_none: usize,
    past_end: usize,
    on_other_lane: usize,
}

impl Tally {
    fn add(&mut self, labels: &SceneLabels, scenario: &Scenario, sample: &JointPath) {
        self.n += 1;
        let flat: [Vec<f32>; 2] = [0, 1].map(|k| sample[k].iter().flat_map(|p| *p).collect());
        let realised = realised_classes(labels, scenario, [&flat[0], &flat[1]], DT);
        let classes = outcome_classes(labels);
        let p_of = |c: &nashformer_sim::OutcomeClass| classes.iter().find(|(x, _)| x == c).map_or(0.0, |(_, p)| *p);
        if realised.iter().any(|c| p_of(c) >= MIN_P) {
            self.counted += 1;
            return;
        }
        if !realised.is_empty() {
            self.rare_only += 1;
            return;
        }
        let counted: Vec<_> = classes.iter().filter(|(_, p)| *p >= MIN_P).collect();
        // Off-route distances against each counted class's route, per agent.
        let mut best = (f32::INFINITY, None, 0usize);
        let mut kind = (false, 0.0f32);
        let mut both_on = false;
        for (c, _) in &counted {
            let o: Vec<(f32, Option<usize>)> = (0..2).map(|k| off_lanes(scenario, &c.lanes[k], &sample[k])).collect();
            if o[0].1.is_none() && o[1].1.is_none() {
                both_on = true;
            }
            let worst = o[0].0.max(o[1].0);
            let first = o.iter().filter_map(|x| x.1).min();
            let n_off = o.iter().filter(|x| x.1.is_some()).count();
            if worst < best.0 {
                best = (worst, first, n_off);
                let k = (0..2).find(|&k| o[k].1 == first && first.is_some()).unwrap_or(0);
                if let Some(t) = first {
                    kind = off_kind(scenario, &c.lanes[k], sample[k][t]);
                }
            }
        }
        if both_on {
            self.wrong_order += 1;
            let first = yield_label(&flat[0], &flat[1], DT, &InteractionConfig::default());
            self.order_none += usize::from(first == YieldLabel::NoConflict);
        } else {
            self.off_route += 1;
            self.off_one += usize::from(best.2 == 1);
            self.off_worst.push(best.0);
            self.past_end += usize::from(kind.0);
            self.on_other_lane += usize::from(!kind.0 && kind.1 < 2.0);
            if let Some(f) = best.1 {
                self.off_first.push(f);
            }
        }
    }

    fn print(&self, name: &str) {
        let n = self.n.max(1) as f64;
        let mut w = self.off_worst.clone();
        w.sort_by(f32::total_cmp);
        let q = |v: &[f32], f: f64| v.get(((v.len() as f64 - 1.0) * f) as usize).copied().unwrap_or(f32::NAN);
        let mut s: Vec<f32> = self.off_first.iter().map(|&x| x as f32 * DT).collect();
        s.sort_by(f32::total_cmp);
        println!(
            "{name}: {} samples; realise a counted outcome {:.3}, only a rarer one {:.3}, on a counted pair's routes in another order {:.3} (no conflict found {:.3}), off every counted pair's routes {:.3} (one target off {:.3})",
            self.n,
            self.counted as f64 / n,
            self.rare_only as f64 / n,
            self.wrong_order as f64 / n,
            self.order_none as f64 / n,
            self.off_route as f64 / n,
            self.off_one as f64 / n
        );
        println!(
            "  off-route samples at their first point beyond 2 m: past the route's last lane's end {:.3}, on another lane {:.3}",
            self.past_end as f64 / self.off_route.max(1) as f64,
            self.on_other_lane as f64 / self.off_route.max(1) as f64
        );
        println!(
            "  off-route samples: worst distance from the nearest counted pair's lanes, quartiles {:.2} / {:.2} / {:.2} m, 90 % {:.2}; first step beyond 2 m at {:.1} / {:.1} / {:.1} s",
            q(&w, 0.25),
            q(&w, 0.5),
            q(&w, 0.75),
            q(&w, 0.9),
            q(&s, 0.25),
            q(&s, 0.5),
            q(&s, 0.75)
        );
    }
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let run = PathBuf::from(args.next().context("usage: outcome_misses RUN DATA")?);
    let data_dir = PathBuf::from(args.next().context("usage: outcome_misses RUN DATA")?);
    let (model, cfg, step) = nashformer_train::load_trained(&run, &Device::Cpu)?;
    let files = tfrecord_files(std::slice::from_ref(&data_dir))?;
    let data = Dataset::load(&files, &cfg.model)?;
    let labels = BenchmarkLabels::find(&[data_dir])?;
    let settings = EvalSettings {
        samplers: vec![Sampler::Nms { threshold: 2.5 }],
        batch_size: 16,
        game: None,
        labels: None,
        keep: (0..data.len()).collect(),
        device: Device::Cpu,
        lane_snap: None,
    };
    let (_, details) = evaluate(&model, &data, &settings, &mut |_, _| {})?;
    let (mut all, mut chosen) = (Tally::default(), Tally::default());
    let mut scenes_with_counted_chosen = 0;
    let mut route_mass = [(0f64, 0usize, 0usize, 0f64); 2];
    for d in &details {
        let scenario = &data.scenarios[d.index];
        let Some(l) = labels.get(&scenario.id) else { continue };
        for s in &d.samples {
            all.add(l, scenario, s);
        }
        let before = chosen.counted;
        for &i in &d.chosen[0] {
            chosen.add(l, scenario, &d.samples[i]);
        }
        scenes_with_counted_chosen += usize::from(chosen.counted > before);
        add_route_mass(&mut route_mass, l, scenario, d);
    }
    for (name, (mass, top, n, any)) in
        ["one counted route of several", "two or more counted routes"].iter().zip(route_mass)
    {
        let nf = n.max(1) as f64;
        println!(
            "targets with {name}: {n}; predicted probability on its counted routes {:.3} (on any of its lane-graph routes {:.3}), most probable sample on a counted one {:.3}",
            mass / nf,
            any / nf,
            top as f64 / nf
        );
    }
    // How many routes each target could take (the lane graph's branches, as lane
    // templates find them) against how many the scene's counted outcomes use.
    let (mut n_targets, mut graph_routes, mut outcome_routes, mut certain_of_several) =
        (0usize, 0usize, 0usize, 0usize);
    for scenario in &data.scenarios {
        let Some(l) = labels.get(&scenario.id) else { continue };
        let classes = outcome_classes(l);
        for (k, id) in l.target_ids.iter().enumerate() {
            let Some(track) = scenario.tracks.iter().position(|t| t.id == *id) else { continue };
            let Ok(routes) = nashformer_baselines::agent_routes(scenario, track, &Default::default()) else { continue };
            let mut used: Vec<&String> =
                classes.iter().filter(|(_, p)| *p >= MIN_P).map(|(c, _)| &c.routes[k]).collect();
            used.sort();
            used.dedup();
            n_targets += 1;
            graph_routes += routes.len();
            outcome_routes += used.len();
            certain_of_several += usize::from(used.len() == 1 && routes.len() >= 2);
        }
    }
    let nt = n_targets.max(1) as f64;
    println!(
        "{n_targets} targets: lane-graph routes per target {:.2}, routes in the counted outcomes {:.2}; one counted route of two or more {:.3}",
        graph_routes as f64 / nt,
        outcome_routes as f64 / nt,
        certain_of_several as f64 / nt
    );
    println!("step {step} of {}, {} scenes", run.display(), details.len());
    all.print("all K samples");
    chosen.print("NMS 2.5 chosen 6");
    println!("scenes where some chosen sample realises a counted outcome: {scenes_with_counted_chosen}");
    Ok(())
}

/// Per target with two lane-graph routes or more, into `acc[slot]` (slot 0: the labels leave
/// it one route, 1: two or more): the predicted probability on samples whose path keeps to
/// one of its counted routes, whether the most probable sample does, the count, and the
/// probability on samples that keep to any of its lane-graph routes.
fn add_route_mass(acc: &mut [(f64, usize, usize, f64); 2], l: &SceneLabels, scenario: &Scenario, d: &SceneDetail) {
    let classes = outcome_classes(l);
    for (k, id) in l.target_ids.iter().enumerate() {
        let Some(track) = scenario.tracks.iter().position(|t| t.id == *id) else { continue };
        let Ok(routes) = nashformer_baselines::agent_routes(scenario, track, &Default::default()) else { continue };
        if routes.len() < 2 {
            continue;
        }
        let mut counted: Vec<&Vec<i64>> =
            classes.iter().filter(|(_, p)| *p >= MIN_P).map(|(c, _)| &c.lanes[k]).collect();
        counted.sort();
        counted.dedup();
        let on = |i: usize| counted.iter().any(|lanes| off_lanes(scenario, lanes, &d.samples[i][k]).1.is_none());
        let total: f32 = d.probabilities.iter().sum();
        let mass: f32 = (0..d.samples.len()).filter(|&i| on(i)).map(|i| d.probabilities[i]).sum::<f32>() / total;
        let top = (0..d.samples.len()).max_by(|&a, &b| d.probabilities[a].total_cmp(&d.probabilities[b])).unwrap_or(0);
        let on_any = |i: usize| {
            routes.iter().any(|r| !r.lanes.is_empty() && off_lanes(scenario, &r.lanes, &d.samples[i][k]).1.is_none())
        };
        let any: f32 = (0..d.samples.len()).filter(|&i| on_any(i)).map(|i| d.probabilities[i]).sum::<f32>() / total;
        let slot = usize::from(counted.len() >= 2);
        acc[slot].0 += f64::from(mass);
        acc[slot].1 += usize::from(on(top));
        acc[slot].2 += 1;
        acc[slot].3 += f64::from(any);
    }
}
