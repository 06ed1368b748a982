//! WOMD joint metrics over 10,000 scenarios: scenes/s on one core.
//!
//! Each scenario: a pair of target vehicles on curved paths, 40 other objects (some near
//! the targets' paths, so the overlap test does real work), 6 joint modes spread around
//! the truth. `cargo bench -p nashformer-bench --bench metrics`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use nashformer_bench::Rng;
use nashformer_metrics::womd::*;

fn track(rng: &mut Rng, id: i64, origin: [f32; 2], heading: f32, speed: f32, turn_rate: f32) -> ObjectTrack {
    let mut states = Vec::with_capacity(91);
    let (mut x, mut y, mut h) = (origin[0], origin[1], heading);
    for _ in 0..91 {
        states.push(TrackState {
            x,
            y,
            length: 4.6,
            width: 1.9,
            heading: h,
            vx: speed * h.cos(),
            vy: speed * h.sin(),
            valid: rng.uniform_f32() > 0.01,
        });
        x += 0.1 * speed * h.cos();
        y += 0.1 * speed * h.sin();
        h += 0.1 * turn_rate;
    }
    ObjectTrack { object_id: id, object_type: ObjectType::Vehicle, states }
}

fn scenario(rng: &mut Rng, index: usize) -> ScenarioPredictions {
    let mut objects = Vec::new();
    for (id, origin, heading) in [(1, [-30.0, 0.0], 0.0), (2, [0.0, -30.0], std::f32::consts::FRAC_PI_2)] {
        let (speed, turn) = (rng.range(5.0, 14.0), rng.range(-0.15, 0.15));
        objects.push(track(rng, id, origin, heading, speed, turn));
    }
    for id in 3..43 {
        let origin = [rng.range(-80.0, 80.0), rng.range(-80.0, 80.0)];
        let speed = if rng.uniform_f32() < 0.3 { 0.0 } else { rng.range(2.0, 12.0) };
        let heading = rng.range(-std::f32::consts::PI, std::f32::consts::PI);
        objects.push(track(rng, id, origin, heading, speed, 0.0));
    }
    let modes = (0..6)
        .map(|_| JointMode {
            confidence: rng.uniform_f32(),
            trajectories: objects[..2]
                .iter()
                .map(|o| {
                    let (dx, dy) = (rng.range(-4.0, 4.0), rng.range(-4.0, 4.0));
                    (0..16)
                        .map(|s| {
                            let st = o.states[15 + 5 * s];
                            let f = (s + 1) as f32 / 16.0;
                            [st.x + f * dx, st.y + f * dy]
                        })
                        .collect()
                })
                .collect(),
        })
        .collect();
    ScenarioPredictions {
        scenario_id: format!("bench_{index}"),
        objects,
        predictions: vec![JointPrediction { object_ids: vec![1, 2], modes }],
    }
}

fn metrics(c: &mut Criterion) {
    let mut rng = Rng(0x00c0_ffee);
    let scenarios: Vec<ScenarioPredictions> = (0..10_000).map(|i| scenario(&mut rng, i)).collect();
    let mut group = c.benchmark_group("womd_metrics");
    group.throughput(Throughput::Elements(scenarios.len() as u64));
    group.sample_size(10);
    group.bench_function("score_10000_scenarios", |b| {
        b.iter(|| black_box(score(MotionMetricsConfig::default(), &scenarios).expect("valid")))
    });
    group.finish();
}

criterion_group!(benches, metrics);
criterion_main!(benches);
