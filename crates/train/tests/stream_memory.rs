//! Streaming the training data holds the shuffle buffer in memory, not the dataset: the
//! resident memory of drawing every scene of many small shards through a small buffer
//! grows by a small fraction of what loading them all does. Its own test binary, so that
//! no other test's allocations share the process. Linux only (reads /proc/self/status).

use nashformer_scene::{ReadOptions, TokenizerConfig};
use nashformer_sim::{generate, GenerateOptions, SimConfig};
use nashformer_train::data::{tfrecord_files, Dataset};
use nashformer_train::stream::ShuffleStream;

/// The process's resident memory (kB), from /proc/self/status; `None` off Linux.
fn resident_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[test]
fn streaming_memory_is_bounded_by_the_buffer_not_the_dataset() {
    let Some(start) = resident_kb() else {
        eprintln!("skipped: /proc/self/status is not readable here (the test reads Linux's VmRSS)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let n_scenes = 480;
    let opts = GenerateOptions {
        out: dir.path().to_path_buf(),
        n_scenes,
        seed: 2,
        shard_size: 20,
        config: SimConfig::default(),
        overwrite: false,
    };
    generate(&opts, &mut |_, _| {}).unwrap();
    let files = tfrecord_files(&[dir.path().to_path_buf()]).unwrap();
    assert_eq!(files.len(), 24);
    let cfg = nashformer_model::ModelConfig::preset("tiny").unwrap();
    let tokenizer: TokenizerConfig = cfg.tokenizer;

    // Every scene drawn once (a whole pass) through a buffer of 16, batches of 8 dropped
    // as a training step would; the resident memory sampled after every draw.
    let base = resident_kb().unwrap();
    let mut stream = ShuffleStream::new(files.clone(), tokenizer, ReadOptions::default(), 16, 5).unwrap();
    let mut peak = base;
    let mut drawn = 0;
    while drawn < n_scenes as usize {
        let batch = stream.draw(8).unwrap();
        drawn += batch.len();
        drop(batch);
        peak = peak.max(resident_kb().unwrap());
    }
    drop(stream);
    let streamed = peak.saturating_sub(base);

    let loaded = Dataset::load(&files, &cfg).unwrap();
    assert_eq!(loaded.len(), n_scenes as usize);
    let held = resident_kb().unwrap().saturating_sub(base);
    eprintln!("resident memory: {start} kB at the start; streaming added at most {streamed} kB, loading all {held} kB");
    // The stream holds at most 16 buffered + 16 read ahead + 8 drawn scenes of 480.
    assert!(held > 20_000, "loading {n_scenes} scenes added only {held} kB: the measurement says nothing");
    assert!(streamed * 4 < held, "streaming added {streamed} kB, a quarter of loading all ({held} kB) or more");
}
