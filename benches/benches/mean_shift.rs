//! Mean Shift per scene: the fast path (dispatched to the CPU's widest vector
//! instructions, and its baseline build) against the straightforward reference, for K in
//! {16, 32, 64, 100, 256} joint samples of I in {1, 2} agents over T = 80 steps; a batch
//! of 1,024 scenes across threads; and the machine's peaks that the cost model in
//! docs/performance.md divides by.
//!
//! Inputs look like a predictor's: endpoints in 4 clusters with 3 m spread, paths
//! straight-ish towards them, scores spread over 4 units. Fixed seed. The trajectories
//! start 16 bytes past a cache-line boundary (where an allocator's 16-byte alignment
//! leaves them three times in four: the slower case; `fast_aligned` at K = 100, I = 2
//! has them on the boundary), and the bench allocates with mimalloc, as the
//! `nashformer` binary does.
//! `cargo bench -p nashformer-bench --bench mean_shift`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nashformer_bench::Rng;
use nashformer_game::{reference_fit, MeanShift};

const T: usize = 80;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `values` copied to start `offset` bytes (a multiple of 4) past a 64-byte boundary:
/// the buffer and where they start in it.
fn placed(values: &[f32], offset: usize) -> (Vec<f32>, usize) {
    let mut buffer = vec![0f32; values.len() + 16];
    let start = (buffer.as_ptr().align_offset(64) + offset / 4) % 16;
    buffer[start..start + values.len()].copy_from_slice(values);
    (buffer, start)
}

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
            let (values, scores) = scene(&mut rng, k, agents);
            let (buffer, start) = placed(&values, 16);
            let traj = &buffer[start..start + values.len()];
            let id = format!("K{k}_I{agents}");
            group.bench_with_input(BenchmarkId::new("fast", &id), &id, |b, _| {
                b.iter(|| black_box(ms.fit(traj, &scores, agents, T).expect("fit")))
            });
            if (k, agents) == (100, 2) {
                let (buffer, start) = placed(&values, 0);
                let aligned = &buffer[start..start + values.len()];
                group.bench_with_input(BenchmarkId::new("fast_aligned", &id), &id, |b, _| {
                    b.iter(|| black_box(ms.fit(aligned, &scores, agents, T).expect("fit")))
                });
            }
            group.bench_with_input(BenchmarkId::new("fast_baseline", &id), &id, |b, _| {
                b.iter(|| black_box(ms.fit_baseline(traj, &scores, agents, T).expect("fit")))
            });
            group.bench_with_input(BenchmarkId::new("reference", &id), &id, |b, _| {
                b.iter(|| black_box(reference_fit(&ms, traj, &scores, agents, T).expect("fit")))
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

/// Twenty-four independent chains of `x = x a + b` (a multiply and an add, not fused, as
/// in the kernel): the rate of vector floating-point operations one core sustains. Twelve
/// chains are too few here: each step waits on the one before it (a multiply, then an
/// add), and twelve in flight left the two vector ports a third idle.
struct FpChains<const CHAINS: usize>(usize);

impl<const CHAINS: usize> pulp::WithSimd for FpChains<CHAINS> {
    type Output = f32;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> f32 {
        let (a, b) = (simd.splat_f32s(black_box(0.999)), simd.splat_f32s(black_box(0.001)));
        let mut x = [simd.splat_f32s(1.0); CHAINS];
        for _ in 0..self.0 {
            for v in x.iter_mut() {
                *v = simd.add_f32s(simd.mul_f32s(*v, a), b);
            }
        }
        x.iter().map(|v| simd.reduce_sum_f32s(*v)).sum()
    }
}

/// A lane-wise sum over a buffer (four 16-lane accumulators): the rate at which one core
/// streams data that sits in its L2 cache.
struct Stream<'a>(&'a [f32]);

impl pulp::WithSimd for Stream<'_> {
    type Output = f32;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f32 {
        let (mut a0, mut a1, mut a2, mut a3) = ([0f32; 16], [0f32; 16], [0f32; 16], [0f32; 16]);
        for block in self.0.chunks_exact(64) {
            for l in 0..16 {
                a0[l] += block[l];
                a1[l] += block[16 + l];
                a2[l] += block[32 + l];
                a3[l] += block[48 + l];
            }
        }
        (0..16).map(|l| (a0[l] + a1[l]) + (a2[l] + a3[l])).sum()
    }
}

fn machine(c: &mut Criterion) {
    let arch = pulp::Arch::new();
    let mut group = c.benchmark_group("machine");
    group.sample_size(20);
    let iterations = 10_000;
    // Two vector operations per chain and iteration.
    group.throughput(Throughput::Elements(2 * 24 * iterations as u64));
    group.bench_function("fp_vector_ops", |b| b.iter(|| black_box(arch.dispatch(FpChains::<24>(iterations)))));
    // Half-width registers (the climb's blocks of at most 8 walkers): 14 chains fill
    // AVX2's 16 registers.
    #[cfg(target_arch = "x86_64")]
    if let Some(v3) = pulp::x86::V3::try_new() {
        group.throughput(Throughput::Elements(2 * 14 * iterations as u64));
        group.bench_function("fp_vector_ops_256", |b| {
            b.iter(|| black_box(pulp::Simd::vectorize(v3, FpChains::<14>(iterations))))
        });
    }
    // The input of one K = 100, I = 2, T = 80 scene: 128,000 bytes, from a 64-byte
    // boundary, as the mode trajectories read it (a load across two cache lines costs
    // two).
    let buffer = vec![1.0f32; 100 * 2 * T * 2 + 16];
    let head = buffer.as_ptr().align_offset(64);
    let input = &buffer[head..head + 100 * 2 * T * 2];
    group.throughput(Throughput::Bytes(4 * input.len() as u64));
    group.bench_function("stream_128KB", |b| b.iter(|| black_box(arch.dispatch(Stream(black_box(input))))));
    group.finish();
}

criterion_group!(benches, per_scene, batch, machine);
criterion_main!(benches);
