//! The machine's f32 matrix-product rate through candle (the gemm crate its CPU backend
//! calls, on rayon's threads: `RAYON_NUM_THREADS`), for the cost model of
//! docs/performance.md: square products of several sizes, and products of the row counts
//! of one `tiny` micro-batch of 2 scenes (4 views: 3,840 map points of 48 segments x 20
//! points, 704 agent steps of 16 agents x 11) against 64 and 128 columns, the `tiny`
//! widths. Each size runs for about a second after a warm-up; the best rate of its runs.
//!
//! `cargo run --release -p nashformer-train --example matmul_peak`
//! The last line is one JSON object: `{"threads", "peak_gflops", "shapes": {...}}`.

use std::time::Instant;

use candle_core::{Device, Tensor};

/// GFLOP/s of `[m, k] x [k, n]`, the best of repeated products over about a second.
fn rate(m: usize, k: usize, n: usize) -> candle_core::Result<f64> {
    let a = Tensor::randn(0f32, 1.0, (m, k), &Device::Cpu)?;
    let b = Tensor::randn(0f32, 1.0, (k, n), &Device::Cpu)?;
    for _ in 0..3 {
        a.matmul(&b)?;
    }
    let flops = 2.0 * (m * k * n) as f64;
    let mut best = f64::INFINITY;
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < 1.0 {
        let t = Instant::now();
        let c = a.matmul(&b)?;
        std::hint::black_box(&c);
        best = best.min(t.elapsed().as_secs_f64());
    }
    Ok(flops / best / 1e9)
}

fn main() -> candle_core::Result<()> {
    let threads = rayon::current_num_threads();
    let mut peak = 0.0f64;
    for n in [256, 512, 1024, 2048] {
        let r = rate(n, n, n)?;
        println!("{n} x {n} x {n}: {r:.1} GFLOP/s");
        peak = peak.max(r);
    }
    let mut shapes = Vec::new();
    for (m, k, n) in [(3_840, 64, 64), (3_840, 64, 128), (3_840, 128, 64), (64, 3_840, 64), (704, 64, 64)] {
        let r = rate(m, k, n)?;
        println!("{m} x {k} x {n}: {r:.1} GFLOP/s");
        shapes.push(format!("\"{m}x{k}x{n}\": {r:.1}"));
    }
    println!("{{\"threads\": {threads}, \"peak_gflops\": {peak:.1}, \"shapes\": {{{}}}}}", shapes.join(", "));
    Ok(())
}
