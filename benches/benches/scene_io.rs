//! Parse throughput (MB/s) and tokenization (scenes/s) on real WOMD scenarios.
//!
//! `cargo bench -p nashformer-bench --bench scene_io`

// criterion's macros define undocumented functions.
#![allow(missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use nashformer_bench::{payloads, scenario_bench_file};
use nashformer_scene::{
    decode_scenario, proto, tokenize, ReadOptions, RecordLocation, ScenarioReader, TokenizerConfig,
};
use prost::Message;

fn parse(c: &mut Criterion) {
    let path = scenario_bench_file();
    let bytes = std::fs::read(&path).expect("bench file");
    let records = payloads(&bytes);
    let at = RecordLocation { path: path.clone(), record_index: 0, byte_offset: 0 };
    let mut group = c.benchmark_group("parse");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.sample_size(20);
    group.bench_function("wire_decode", |b| {
        b.iter(|| {
            for r in &records {
                black_box(proto::Scenario::decode(*r).expect("decodes"));
            }
        })
    });
    group.bench_function("decode_to_scenario", |b| {
        b.iter(|| {
            for r in &records {
                black_box(decode_scenario(r, &at).expect("decodes"));
            }
        })
    });
    group.bench_function("read_file", |b| {
        b.iter(|| {
            let reader = ScenarioReader::open(&path, ReadOptions::default()).expect("opens");
            for s in reader {
                black_box(s.expect("reads"));
            }
        })
    });
    group.finish();
}

fn tokenization(c: &mut Criterion) {
    let path = scenario_bench_file();
    let scenes: Vec<_> =
        ScenarioReader::open(&path, ReadOptions::default()).expect("opens").map(|s| s.expect("reads")).collect();
    let cfg = TokenizerConfig::default();
    let tokenizable: Vec<_> = scenes.iter().filter(|s| tokenize(s, &cfg).is_ok()).cloned().collect();
    let mut group = c.benchmark_group("tokenize");
    group.throughput(Throughput::Elements(tokenizable.len() as u64));
    group.sample_size(20);
    group.bench_function("tokenize", |b| {
        b.iter(|| {
            for s in &tokenizable {
                black_box(tokenize(s, &cfg).expect("tokenizes"));
            }
        })
    });
    let bytes = std::fs::read(&path).expect("bench file");
    let records = payloads(&bytes);
    let at = RecordLocation { path: path.clone(), record_index: 0, byte_offset: 0 };
    group.throughput(Throughput::Elements(records.len() as u64));
    group.bench_function("parse_and_tokenize", |b| {
        b.iter(|| {
            for r in &records {
                let scene = decode_scenario(r, &at).expect("decodes");
                black_box(tokenize(&scene, &cfg).ok());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, parse, tokenization);
criterion_main!(benches);
