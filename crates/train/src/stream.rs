//! Training scenes read as a stream through a seeded shuffle buffer, so that memory holds
//! the buffer and not the dataset.
//!
//! The stream passes over the files again and again, each pass in its own seeded order
//! ([`epoch_order`] over the files), and reads each file front to back on a background
//! thread (parse and tokenize run beside training). The scenes enter a buffer of
//! `capacity`; each draw takes a seeded random one out and the next scene of the stream
//! takes its place. What a checkpoint needs to continue the same sequence is
//! [`StreamState`]: the file and record the stream has reached, the draw generator, and the
//! records in the buffer, which a resumed run reads again by their byte offsets.

use std::path::PathBuf;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Mutex;

use anyhow::{bail, Context};
use nashformer_model::rng::XorShift64;
use nashformer_model::ModelConfig;
use nashformer_scene::{tokenize, ReadOptions, RecordLocation, Scenario, ScenarioReader, SceneTokens, TokenizerConfig};
use serde::{Deserialize, Serialize};

use crate::data::{epoch_order, say_skipped_records, tokenized, Dataset, SceneStream, StreamedScene};

/// Scenes read ahead of the buffer by the background thread.
const READ_AHEAD: usize = 16;

/// A record's place: the file's index in the stream's file list, its byte offset and its
/// index in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordAt {
    /// Index in the stream's files.
    pub file: usize,
    /// Byte offset of the record in the file.
    pub offset: u64,
    /// Index of the record in the file.
    pub index: u64,
}

/// Where the stream stands, saved with each checkpoint.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StreamState {
    /// The pass over the files being read (its file order is `epoch_order(n_files, seed, pass)`).
    pub pass: u64,
    /// Position in that order of the file being read.
    pub position: usize,
    /// The next record of that file to read (byte offset, index).
    pub next: [u64; 2],
    /// The draw generator's state.
    pub rng: u64,
    /// The buffered scenes' records, in buffer order.
    pub buffer: Vec<RecordAt>,
}

/// One scene of the stream with the place of its record.
struct Streamed {
    at: RecordAt,
    scenario: Scenario,
    tokens: SceneTokens,
}

/// Where the stream stands: the pass, the position in its file order, the next record of
/// that file (byte offset, index).
type Place = (u64, usize, [u64; 2]);

/// What the reading thread sends: a scene and where the stream stands after it.
type Message = anyhow::Result<(Streamed, Place)>;

/// The shuffle-buffered stream of a training set's scenes.
pub struct ShuffleStream {
    capacity: usize,
    rng: XorShift64,
    buffer: Vec<Streamed>,
    /// Where the stream stands after the last scene that entered the buffer.
    reached: Place,
    /// The reading thread's scenes (behind a lock only so that the stream can sit in a
    /// learner shared across threads; one thread draws).
    incoming: Mutex<Receiver<Message>>,
    /// Time the draws spent waiting for the reading thread (the first fill included).
    waited: std::time::Duration,
}

impl ShuffleStream {
    /// A stream over `files` from its start: seeded by `seed`, holding `capacity` scenes.
    pub fn new(
        files: Vec<PathBuf>,
        tokenizer: TokenizerConfig,
        options: ReadOptions,
        capacity: usize,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let state = StreamState { pass: 0, position: 0, next: [0, 0], rng: draw_seed(seed), buffer: Vec::new() };
        Self::resume(files, tokenizer, options, capacity, seed, &state)
    }

    /// The stream continued from `state` (what [`ShuffleStream::state`] gave): the buffered
    /// records are read again and the stream goes on where it stood.
    pub fn resume(
        files: Vec<PathBuf>,
        tokenizer: TokenizerConfig,
        options: ReadOptions,
        capacity: usize,
        seed: u64,
        state: &StreamState,
    ) -> anyhow::Result<Self> {
        if files.is_empty() {
            bail!("no training files to stream");
        }
        if capacity == 0 {
            bail!("the shuffle buffer must hold at least one scene");
        }
        if state.position >= files.len() || state.buffer.iter().any(|r| r.file >= files.len()) {
            bail!(
                "the saved stream state names a file beyond the {} training files: resume with the same --data",
                files.len()
            );
        }
        let mut buffer = Vec::with_capacity(capacity);
        for at in &state.buffer {
            buffer.push(read_at(&files, &tokenizer, options, *at)?);
        }
        let reached = (state.pass, state.position, state.next);
        let (send, incoming) = sync_channel(READ_AHEAD);
        let reader = Reader { files, tokenizer, options, seed, at: reached };
        std::thread::Builder::new()
            .name("nashformer-stream".into())
            .spawn(move || reader.run(&send))
            .context("starting the stream's reading thread")?;
        Ok(Self {
            capacity,
            rng: XorShift64(state.rng),
            buffer,
            reached,
            incoming: Mutex::new(incoming),
            waited: std::time::Duration::ZERO,
        })
    }

    /// Where the stream stands (for a checkpoint).
    pub fn state(&self) -> StreamState {
        StreamState {
            pass: self.reached.0,
            position: self.reached.1,
            next: self.reached.2,
            rng: self.rng.0,
            buffer: self.buffer.iter().map(|s| s.at).collect(),
        }
    }

    /// The next `n` scenes: the buffer filled up, then `n` seeded draws out of it.
    pub fn draw(&mut self, n: usize) -> anyhow::Result<Dataset> {
        let incoming = self.incoming.get_mut().map_err(|_| anyhow::anyhow!("the stream's lock was poisoned"))?;
        let mut scenarios = Vec::with_capacity(n);
        let mut tokens = Vec::with_capacity(n);
        for _ in 0..n {
            while self.buffer.len() < self.capacity {
                let asked = std::time::Instant::now();
                let (scene, after) = incoming.recv().context("the stream's reading thread stopped")??;
                self.waited += asked.elapsed();
                self.reached = after;
                self.buffer.push(scene);
            }
            let pick = (self.rng.next_u64() % self.buffer.len() as u64) as usize;
            let scene = self.buffer.swap_remove(pick);
            scenarios.push(scene.scenario);
            tokens.push(scene.tokens);
        }
        Ok(Dataset { scenarios, tokens, skipped: 0, skipped_corrupt: 0 })
    }

    /// How long the draws have waited for scenes from the reading thread, the buffer's
    /// first fill included: what streaming cost the steps.
    pub fn waited(&self) -> std::time::Duration {
        self.waited
    }
}

/// What one pass over the training files found: counts, and the joint endpoint pairs
/// the intention points are fitted to.
pub struct EndpointPass {
    /// Scenes with a target pair.
    pub n_scenes: usize,
    /// Scenarios without a target pair.
    pub skipped: usize,
    /// Corrupt records stepped over (with `skip_corrupt`).
    pub skipped_corrupt: u64,
    /// The endpoint pairs in `cfg.intention_unit` ([`Dataset::endpoint_pairs`]).
    pub pairs: Vec<[f32; 4]>,
}

/// Reads `files` once, keeping only the endpoint pairs (memory: one scene and the pairs).
pub fn endpoint_pass(files: &[PathBuf], cfg: &ModelConfig, options: ReadOptions) -> anyhow::Result<EndpointPass> {
    let mut pass = EndpointPass { n_scenes: 0, skipped: 0, skipped_corrupt: 0, pairs: Vec::new() };
    let mut stream = SceneStream::new(files, &cfg.tokenizer, options);
    for item in stream.by_ref() {
        match item? {
            StreamedScene::Scene { tokens, .. } => {
                pass.n_scenes += 1;
                pass.pairs.extend(nashformer_model::endpoint_pair(&tokens, cfg.intention_unit));
            }
            StreamedScene::NoTargetPair { .. } => pass.skipped += 1,
        }
    }
    pass.skipped_corrupt = stream.skipped_corrupt();
    if pass.n_scenes == 0 {
        bail!("no scenario with a target pair in {} file(s)", files.len());
    }
    Ok(pass)
}

/// The draw generator's first state for a run's seed (distinct from the file orders').
fn draw_seed(seed: u64) -> u64 {
    (seed ^ 0xa076_1d64_78bd_642f).wrapping_mul(0xe703_7ed1_a0b4_28db) | 1
}

/// Reads the one scene at `at` (a record the stream read before).
fn read_at(
    files: &[PathBuf],
    tokenizer: &TokenizerConfig,
    options: ReadOptions,
    at: RecordAt,
) -> anyhow::Result<Streamed> {
    let path = &files[at.file];
    let mut reader = ScenarioReader::open(path, options)?;
    reader.seek(&RecordLocation { path: path.clone(), record_index: at.index, byte_offset: at.offset });
    let scenario = reader.next().with_context(|| {
        format!("{}: no record at byte {} (the file changed since the checkpoint?)", path.display(), at.offset)
    })??;
    let tokens = tokenize(&scenario, tokenizer).with_context(|| {
        format!("{}: record {} (byte {}) from the saved stream state", path.display(), at.index, at.offset)
    })?;
    Ok(Streamed { at, scenario, tokens })
}

/// The background half of a stream: passes over the files in their seeded orders, from
/// `at` on, sending every scene with a target pair.
struct Reader {
    files: Vec<PathBuf>,
    tokenizer: TokenizerConfig,
    options: ReadOptions,
    seed: u64,
    at: Place,
}

type Sender = std::sync::mpsc::SyncSender<Message>;

impl Reader {
    fn run(mut self, send: &Sender) {
        // Whether the pass being read has found a scene with a target pair; only a pass
        // read from its start (not one resumed inside) can show that the files have none.
        let mut found = false;
        let mut whole_pass = self.at.1 == 0 && self.at.2 == [0, 0];
        loop {
            let (pass, position, next) = self.at;
            let file = epoch_order(self.files.len(), self.seed, pass)[position];
            match self.read_file(file, next, send) {
                Ok(Some(sent)) => found |= sent,
                Ok(None) => return,
                Err(e) => {
                    let _ = send.send(Err(e));
                    return;
                }
            }
            if position + 1 < self.files.len() {
                self.at = (pass, position + 1, [0, 0]);
                continue;
            }
            if !found && whole_pass {
                let n = self.files.len();
                let _ = send.send(Err(anyhow::anyhow!("no scenario with a target pair in the {n} training file(s)")));
                return;
            }
            self.at = (pass + 1, 0, [0, 0]);
            found = false;
            whole_pass = true;
        }
    }

    /// Sends the scenes of file `file` from record `next` on; whether it sent any, or
    /// `None` when the receiver has gone (the stream was dropped).
    fn read_file(&self, file: usize, next: [u64; 2], send: &Sender) -> anyhow::Result<Option<bool>> {
        let path = &self.files[file];
        let mut reader = ScenarioReader::open(path, self.options)?;
        reader.seek(&RecordLocation { path: path.clone(), record_index: next[1], byte_offset: next[0] });
        let mut sent = false;
        while let Some(scenario) = reader.next() {
            let scenario = scenario?;
            let record = reader.last_record().expect("a scenario was read").clone();
            let after = reader.next_record();
            let Some(tokens) = tokenized(&scenario, &self.tokenizer)? else { continue };
            let at = RecordAt { file, offset: record.byte_offset, index: record.record_index };
            let after = (self.at.0, self.at.1, [after.byte_offset, after.record_index]);
            if send.send(Ok((Streamed { at, scenario, tokens }, after))).is_err() {
                return Ok(None);
            }
            sent = true;
        }
        // Said once, on the first pass over the file.
        if self.at.0 == 0 {
            say_skipped_records(path, &reader);
        }
        Ok(Some(sent))
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use nashformer_sim::{generate, GenerateOptions, SimConfig};

    use super::*;
    use crate::data::tfrecord_files;

    /// `n` generated scenes in shards of `shard` (so, many small files), and their files.
    fn shards(n: u64, shard: u64) -> (tempfile::TempDir, Vec<PathBuf>) {
        let dir = tempfile::tempdir().unwrap();
        let opts = GenerateOptions {
            out: dir.path().to_path_buf(),
            n_scenes: n,
            seed: 11,
            shard_size: shard,
            config: SimConfig::default(),
            overwrite: false,
        };
        generate(&opts, &mut |_, _| {}).unwrap();
        let files = tfrecord_files(&[dir.path().to_path_buf()]).unwrap();
        (dir, files)
    }

    fn stream(files: &[PathBuf], capacity: usize, seed: u64) -> ShuffleStream {
        ShuffleStream::new(files.to_vec(), TokenizerConfig::default(), ReadOptions::default(), capacity, seed).unwrap()
    }

    /// The scenario ids of `batches` draws of `size` scenes.
    fn ids(s: &mut ShuffleStream, batches: usize, size: usize) -> Vec<String> {
        (0..batches).flat_map(|_| s.draw(size).unwrap().scenarios.into_iter().map(|sc| sc.id)).collect()
    }

    #[test]
    fn the_same_seed_draws_the_same_scenes_and_a_resumed_stream_continues_them() {
        let (_dir, files) = shards(40, 6);
        assert_eq!(files.len(), 7);
        // 25 batches of 8: five passes over the 40 scenes, across pass boundaries.
        let whole = ids(&mut stream(&files, 10, 3), 25, 8);
        assert_eq!(whole, ids(&mut stream(&files, 10, 3), 25, 8), "the same seed, the same order");
        assert_ne!(whole, ids(&mut stream(&files, 10, 4), 25, 8), "another seed, another order");
        // Stopped after 7 batches (inside the second pass), resumed from the state alone.
        let mut first = stream(&files, 10, 3);
        let mut resumed_ids = ids(&mut first, 7, 8);
        let state = first.state();
        drop(first);
        let json = serde_json::to_value(&state).unwrap();
        let state: StreamState = serde_json::from_value(json).unwrap();
        let mut resumed =
            ShuffleStream::resume(files.clone(), TokenizerConfig::default(), ReadOptions::default(), 10, 3, &state)
                .unwrap();
        resumed_ids.extend(ids(&mut resumed, 18, 8));
        assert_eq!(resumed_ids, whole);
    }

    #[test]
    fn each_pass_draws_every_scene_once_up_to_the_buffer() {
        let (_dir, files) = shards(30, 4);
        let n = 30;
        let capacity = 6;
        let drawn = ids(&mut stream(&files, capacity, 9), 3 * n / 5, 5);
        // After 3 passes' worth of draws, 3n + capacity scenes have entered the buffer and
        // `capacity` of them are still in it: every scene is drawn 2 to 4 times, 3n in all.
        let mut counts: HashMap<&str, usize> = HashMap::new();
        for id in &drawn {
            *counts.entry(id).or_default() += 1;
        }
        assert_eq!(counts.len(), n, "every scene is drawn");
        assert!(counts.values().all(|&c| (2..=4).contains(&c)), "{counts:?}");
        // The buffer shuffles across files: the first 10 draws come from several shards.
        let shard_of = |id: &str| id.rsplit('_').next().unwrap().parse::<usize>().unwrap() / 4;
        let first: std::collections::HashSet<usize> = drawn[..10].iter().map(|id| shard_of(id)).collect();
        assert!(first.len() >= 2, "{:?}", &drawn[..10]);
    }

    #[test]
    fn a_state_from_other_files_is_refused() {
        let (_dir, files) = shards(8, 4);
        let mut s = stream(&files, 4, 1);
        s.draw(2).unwrap();
        let mut state = s.state();
        state.buffer[0].file = 5;
        let err =
            ShuffleStream::resume(files.clone(), TokenizerConfig::default(), ReadOptions::default(), 4, 1, &state)
                .err()
                .unwrap();
        assert!(err.to_string().contains("beyond the 2 training files"), "{err}");
        assert!(ShuffleStream::new(files, TokenizerConfig::default(), ReadOptions::default(), 0, 1).is_err());
    }
}
