//! The utility model's scoring of one scene's candidates, the coverage loss's largest
//! cost in training: 64 joint candidates of 80 steps for two agents are 10,240 (state,
//! action) rows, each scored against the 441-point action grid.
//!
//! - `utility/tensor` and `utility/values`: the advantage of those rows through candle's
//!   tensors (`UtilityModel::advantage`, read back) and as plain numbers
//!   (`advantage_values`), for a fresh model (`mild`) and for the same model with its
//!   state output scaled by 40 (`sharp`: most grid cells hundreds of nats below the best,
//!   as in a trained model, where the library `expf` takes its underflow path).
//! - `utility/cumulative_advantages`: the whole scoring of a generated scene (state
//!   features of every step, then the advantages), sharp model.
//!
//! `cargo bench -p nashformer-bench --bench utility`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nashformer_game::features::STATE_DIM;
use nashformer_game::{cumulative_advantages, UtilityConfig, UtilityModel};
use nashformer_scene::target_pair;
use nashformer_sim::{generate_scene, SimConfig};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

const CANDIDATES: usize = 64;
const STEPS: usize = 80;

fn sharpen(map: &VarMap) {
    for (name, var) in map.data().lock().expect("vars").iter() {
        if name.starts_with("state_out") {
            var.set(&(var.as_tensor() * 40.0).expect("scale")).expect("set");
        }
    }
}

fn utility(c: &mut Criterion) {
    let mut group = c.benchmark_group("utility");
    group.sample_size(20);
    let map = VarMap::new();
    let model = UtilityModel::new(&UtilityConfig::default(), VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu))
        .expect("model");
    let n = CANDIDATES * STEPS * 2;
    let x: Vec<f32> = (0..n * STATE_DIM).map(|i| ((i * 7919 % 997) as f32 / 997.0 - 0.5) * 4.0).collect();
    let u: Vec<f32> = (0..n).flat_map(|i| [(i % 11) as f32 - 6.0, ((i % 7) as f32 - 3.0) / 3.0]).collect();
    let x = Tensor::from_vec(x, (n, STATE_DIM), &Device::Cpu).expect("states");
    let u = Tensor::from_vec(u, (n, 2), &Device::Cpu).expect("actions");
    group.throughput(Throughput::Elements(n as u64));
    for sharpness in ["mild", "sharp"] {
        if sharpness == "sharp" {
            sharpen(&map);
        }
        group.bench_with_input(BenchmarkId::new("tensor", sharpness), &sharpness, |b, _| {
            b.iter(|| black_box(model.advantage(&x, &u).expect("advantage").to_vec1::<f32>().expect("read")))
        });
        group.bench_with_input(BenchmarkId::new("values", sharpness), &sharpness, |b, _| {
            b.iter(|| black_box(model.advantage_values(&x, &u).expect("advantage")))
        });
    }

    // Candidates: the logged future of both targets, shifted sideways by up to +-3 m.
    let scene = generate_scene(&SimConfig::default(), 1, 0).expect("scene").scenario;
    let pair = target_pair(&scene).expect("pair");
    let now = scene.current_time_index;
    let candidates: Vec<[Vec<[f32; 2]>; 2]> = (0..CANDIDATES)
        .map(|k| {
            let shift = (k as f32 / (CANDIDATES - 1) as f32 - 0.5) * 6.0;
            pair.map(|i| {
                scene.tracks[i].states[now + 1..now + 1 + STEPS]
                    .iter()
                    .map(|s| [s.x as f32 + shift, s.y as f32 - shift])
                    .collect()
            })
        })
        .collect();
    group.throughput(Throughput::Elements(CANDIDATES as u64));
    group.bench_function("cumulative_advantages", |b| {
        b.iter(|| {
            black_box(cumulative_advantages(&model, &scene, pair, &candidates, 0.1, &Device::Cpu).expect("scores"))
        })
    });
    group.finish();
}

criterion_group!(benches, utility);
criterion_main!(benches);
