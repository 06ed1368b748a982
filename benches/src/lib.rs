//! Shared helpers for nashformer's criterion benches.

use std::path::PathBuf;

/// The real file the IO benches read: `womd/real_extra.tfrecord` from the shared data, or
/// the project's own fixture when the shared data is absent.
pub fn scenario_bench_file() -> PathBuf {
    nashformer_scene::testdata::shared_file("scene_io bench", "womd/real_extra.tfrecord").unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/fixtures/synthetic_crossing.tfrecord")
    })
}

/// Splits a TFRecord file's bytes into its payloads (the file must be well formed).
pub fn payloads(bytes: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos + 16 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos..pos + 8].try_into().expect("8 bytes")) as usize;
        out.push(&bytes[pos + 12..pos + 12 + len]);
        pos += 16 + len;
    }
    out
}

/// The seeded generator of bench inputs (xorshift64*, shared with the weights' initialisation).
pub use nashformer_model::rng::XorShift64Star as Rng;
