//! Mean Shift per scene: the fast path against the straightforward reference, for K in
//! {16, 32, 64, 100, 256} joint samples of I in {1, 2} agents over T = 80 steps, and a
//! batch of 1,024 scenes across threads.
//!
//! Inputs look like a predictor's: endpoints in 4 clusters with 3 m spread, paths
//! straight-ish towards them, scores spread over 4 units. Fixed seed.
//! `cargo bench -p nashformer-bench --bench mean_shift`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nashformer_bench::Rng;
use nashformer_game::{reference_fit, MeanShift};

const T: usize = 80;

/// `[K, I, T, 2]` samples and `[K]` scores.
pub fn scene(rng: &mut Rng, k: usize, agents: usize) -> (Vec<f32>, Vec<f32>) {
    let centres: Vec<[f32; 2]> = (0..4).map(|_| [rng.range(20.0, 60.0), rng.range(-25.0, 25.0)]).collect();
    let mut traj = Vec::with_capacity(k * agents * T * 2);
    for c in 0..k {
        let centre = centres[c % 4];
        for a in 0..agents {
            let end = [centre[0] + rng.range(-3.0, 3.0) + 5.0 * a as f32, centre[1] + rng.range(-3.0, 3.0)];
            let bend = rng.range(-2.0, 2.0);
            for t in 1..=T {
                let f = t as f32 / T as f32;
                traj.extend_from_slice(&[f * end[0], f * end[1] + bend * f * (1.0 - f)]);
            }
        }
    }
    let scores = (0..k).map(|_| rng.range(-2.0, 2.0)).collect();
    (traj, scores)
}

fn per_scene(c: &mut Criterion) {
    let ms = MeanShift::params(10.0).check().expect("params");
    let mut group = c.benchmark_group("mean_shift");
    group.sample_size(20);
    for agents in [1usize, 2] {
        for k in [16usize, 32, 64, 100, 256] {
            let mut rng = Rng(0x5eed + k as u64);
            let (traj, scores) = scene(&mut rng, k, agents);
            let id = format!("K{k}_I{agents}");
            group.bench_with_input(BenchmarkId::new("fast", &id), &id, |b, _| {
                b.iter(|| black_box(ms.fit(&traj, &scores, agents, T).expect("fit")))
            });
            group.bench_with_input(BenchmarkId::new("fast_baseline", &id), &id, |b, _| {
                b.iter(|| black_box(ms.fit_baseline(&traj, &scores, agents, T).expect("fit")))
            });
            group.bench_with_input(BenchmarkId::new("reference", &id), &id, |b, _| {
                b.iter(|| black_box(reference_fit(&ms, &traj, &scores, agents, T).expect("fit")))
            });
        }
    }
    group.finish();
}

fn batch(c: &mut Criterion) {
    let ms = MeanShift::params(10.0).check().expect("params");
    let mut rng = Rng(0xba7c);
    let scenes: Vec<(Vec<f32>, Vec<f32>)> = (0..1024).map(|_| scene(&mut rng, 100, 2)).collect();
    let refs: Vec<(&[f32], &[f32])> = scenes.iter().map(|(t, s)| (t.as_slice(), s.as_slice())).collect();
    let mut group = c.benchmark_group("mean_shift_batch");
    group.sample_size(10);
    group.throughput(Throughput::Elements(1024));
    group.bench_function("1024_scenes_K100_I2_threads", |b| b.iter(|| black_box(ms.fit_many(&refs, 2, T))));
    group.finish();
}

criterion_group!(benches, per_scene, batch);
criterion_main!(benches);
