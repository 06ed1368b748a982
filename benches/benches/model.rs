//! One training step (forward + loss + backward) and one inference batch of 8 scenes of
//! the built-in benchmark, for the `tiny` and `small` presets, on the CPU.
//!
//! `cargo bench -p nashformer-bench --bench model`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nashformer_losses::{total_loss, LossConfig, Targets};
use nashformer_model::{ModelConfig, ModelInput, NashFormer};
use nashformer_scene::{collate, tokenize, Padding};
use nashformer_sim::{generate_scene, SimConfig};

const BATCH: usize = 8;

fn model(c: &mut Criterion) {
    let mut group = c.benchmark_group("model");
    group.sample_size(10);
    group.throughput(Throughput::Elements(BATCH as u64));
    for preset in ["tiny", "small"] {
        let mut cfg = ModelConfig::preset(preset).expect("preset");
        cfg.intention_points = (0..cfg.n_queries).map(|i| [4.0 * i as f32, 0.0, 3.0 * i as f32, 0.0]).collect();
        let map = VarMap::new();
        let net = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).expect("model");
        let scenes: Vec<_> = (0..BATCH as u64)
            .map(|i| {
                tokenize(&generate_scene(&SimConfig::default(), 1, i).expect("scene").scenario, &cfg.tokenizer)
                    .expect("tokens")
            })
            .collect();
        let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax).expect("batch");
        let input = ModelInput::from_batch(&batch, &cfg, &Device::Cpu).expect("input");
        let targets = Targets::from_batch(&batch, &Device::Cpu).expect("targets");
        group.bench_with_input(BenchmarkId::new("inference", preset), &preset, |b, _| {
            b.iter(|| black_box(net.forward(&input).expect("forward")))
        });
        group.bench_with_input(BenchmarkId::new("train_step", preset), &preset, |b, _| {
            b.iter(|| {
                let out = net.forward(&input).expect("forward");
                let loss = total_loss(&out, &targets, &LossConfig::default()).expect("loss");
                black_box(loss.total.backward().expect("backward"))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, model);
criterion_main!(benches);
