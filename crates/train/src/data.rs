//! Training data: scenarios read, tokenized and batched.

use std::path::PathBuf;

use anyhow::{bail, Context};
use candle_core::Device;
use nashformer_losses::Targets;
use nashformer_model::rng::XorShift64;
use nashformer_model::{IntentionUnit, ModelConfig, ModelInput};
use nashformer_scene::{collate, tokenize, Padding, ReadOptions, Scenario, ScenarioReader, SceneTokens};

/// The TFRecord files of `inputs`: files as given; directories by their TFRecord files
/// (`*.tfrecord`, and WOMD's shard names such as `training.tfrecord-00000-of-01000`,
/// [`is_tfrecord_name`]), sorted; and a pattern with `*` or `?` in its file name (quoted,
/// so that the shell leaves it) by the files of its directory it matches, sorted.
pub fn tfrecord_files(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let found = listed(input, &|name| is_tfrecord_name(name))?;
            if found.is_empty() {
                bail!(
                    "{}: no TFRecord files in this directory (*.tfrecord or *.tfrecord-NNNNN-of-NNNNN)",
                    input.display()
                );
            }
            files.extend(found);
        } else if let Some(pattern) = glob_pattern(input) {
            let dir = match input.parent() {
                Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
                _ => PathBuf::from("."),
            };
            let found = listed(&dir, &|name| glob_match(pattern.as_bytes(), name.as_bytes()))?;
            if found.is_empty() {
                bail!("{}: no file matches this pattern", input.display());
            }
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    Ok(files)
}

/// Whether a file name is a TFRecord's: `*.tfrecord` or `*.tfrecord-DIGITS-of-DIGITS`.
pub fn is_tfrecord_name(name: &str) -> bool {
    if name.ends_with(".tfrecord") {
        return true;
    }
    let Some((_, shard)) = name.rsplit_once(".tfrecord-") else { return false };
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    shard.split_once("-of-").is_some_and(|(i, n)| digits(i) && digits(n))
}

/// The file-name part of `path` when it is a pattern (holds `*` or `?`) and no such file exists.
fn glob_pattern(path: &std::path::Path) -> Option<String> {
    let name = path.file_name()?.to_str()?;
    (name.contains(['*', '?']) && !path.exists()).then(|| name.to_string())
}

/// Shell-style matching of a whole name: `*` any run of characters, `?` any one.
fn glob_match(pattern: &[u8], name: &[u8]) -> bool {
    let (mut p, mut n) = (0, 0);
    // Where the last `*` was and the name position it matched up to.
    let mut star: Option<(usize, usize)> = None;
    while n < name.len() {
        match pattern.get(p) {
            Some(b'*') => {
                star = Some((p, n));
                p += 1;
            }
            Some(&c) if c == b'?' || c == name[n] => {
                p += 1;
                n += 1;
            }
            _ => match star {
                Some((sp, sn)) => {
                    p = sp + 1;
                    n = sn + 1;
                    star = Some((sp, sn + 1));
                }
                None => return false,
            },
        }
    }
    pattern[p..].iter().all(|&c| c == b'*')
}

/// The files of `dir` whose names pass `keep`, sorted.
fn listed(dir: &std::path::Path, keep: &dyn Fn(&str) -> bool) -> anyhow::Result<Vec<PathBuf>> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.file_name().and_then(|n| n.to_str()).is_some_and(keep))
        .collect();
    found.sort();
    Ok(found)
}

/// One scenario of a [`SceneStream`].
pub enum StreamedScene {
    /// A scenario with a target pair, tokenized; `file` indexes the stream's files.
    Scene {
        /// The scenario.
        scenario: Box<Scenario>,
        /// Its tokens.
        tokens: Box<SceneTokens>,
        /// Index of its file in the stream's files.
        file: usize,
    },
    /// A scenario without an interactive target pair (nothing to predict).
    NoTargetPair {
        /// The scenario's id.
        id: String,
        /// Index of its file.
        file: usize,
    },
}

/// The scenarios of files read one at a time and tokenized, so that memory holds one
/// record and what the caller keeps. With `skip_corrupt`, each file's skipped records are
/// counted and its first error said on stderr.
pub struct SceneStream<'a> {
    files: &'a [PathBuf],
    tokenizer: &'a nashformer_scene::TokenizerConfig,
    options: ReadOptions,
    next_file: usize,
    reader: Option<ScenarioReader>,
    skipped_corrupt: u64,
    skipped_no_pair: usize,
}

impl<'a> SceneStream<'a> {
    /// A stream over `files` (in order) with `options` (e.g. `skip_corrupt`).
    pub fn new(files: &'a [PathBuf], tokenizer: &'a nashformer_scene::TokenizerConfig, options: ReadOptions) -> Self {
        Self { files, tokenizer, options, next_file: 0, reader: None, skipped_corrupt: 0, skipped_no_pair: 0 }
    }

    /// The next at most `n` scenes with a target pair, as a dataset (`None` at the end);
    /// the scenarios without one are counted ([`SceneStream::skipped_no_pair`]).
    pub fn next_batch(&mut self, n: usize) -> Option<anyhow::Result<Dataset>> {
        let mut batch = Dataset { scenarios: Vec::new(), tokens: Vec::new(), skipped: 0, skipped_corrupt: 0 };
        while batch.len() < n {
            match self.next() {
                None => break,
                Some(Err(e)) => return Some(Err(e)),
                Some(Ok(StreamedScene::Scene { scenario, tokens, .. })) => {
                    batch.scenarios.push(*scenario);
                    batch.tokens.push(*tokens);
                }
                Some(Ok(StreamedScene::NoTargetPair { .. })) => self.skipped_no_pair += 1,
            }
        }
        (!batch.is_empty()).then_some(Ok(batch))
    }

    /// Scenarios without a target pair that [`SceneStream::next_batch`] stepped over.
    pub fn skipped_no_pair(&self) -> usize {
        self.skipped_no_pair
    }

    /// Corrupt records stepped over so far (with `skip_corrupt`).
    pub fn skipped_corrupt(&self) -> u64 {
        self.skipped_corrupt + self.reader.as_ref().map_or(0, ScenarioReader::n_skipped)
    }

    fn next_scenario(&mut self) -> Option<anyhow::Result<(Scenario, usize)>> {
        loop {
            if self.reader.is_none() {
                let path = self.files.get(self.next_file)?;
                match ScenarioReader::open(path, self.options) {
                    Ok(r) => self.reader = Some(r),
                    Err(e) => {
                        self.next_file = self.files.len();
                        return Some(Err(e.into()));
                    }
                }
                self.next_file += 1;
            }
            let reader = self.reader.as_mut().expect("opened above");
            match reader.next() {
                Some(r) => return Some(r.map(|s| (s, self.next_file - 1)).map_err(Into::into)),
                None => {
                    say_skipped_records(&self.files[self.next_file - 1], reader);
                    self.skipped_corrupt += reader.n_skipped();
                    self.reader = None;
                }
            }
        }
    }
}

impl Iterator for SceneStream<'_> {
    type Item = anyhow::Result<StreamedScene>;

    fn next(&mut self) -> Option<Self::Item> {
        let (scenario, file) = match self.next_scenario()? {
            Ok(s) => s,
            Err(e) => return Some(Err(e)),
        };
        Some(tokenized(&scenario, self.tokenizer).map(|tokens| match tokens {
            Some(tokens) => StreamedScene::Scene { scenario: Box::new(scenario), tokens: Box::new(tokens), file },
            None => StreamedScene::NoTargetPair { id: scenario.id, file },
        }))
    }
}

/// A scenario's tokens; `None` when it has no interactive target pair (nothing to
/// predict), an error naming it otherwise.
pub(crate) fn tokenized(
    scenario: &Scenario,
    tokenizer: &nashformer_scene::TokenizerConfig,
) -> anyhow::Result<Option<SceneTokens>> {
    match tokenize(scenario, tokenizer) {
        Ok(tokens) => Ok(Some(tokens)),
        Err(nashformer_scene::Error::NoTargetPair { .. }) => Ok(None),
        Err(e) => Err(anyhow::Error::from(e).context(format!("tokenizing scenario {}", scenario.id))),
    }
}

/// Says on stderr how many corrupt records a finished reader of `path` stepped over, and
/// the first one's error (nothing when there were none).
pub(crate) fn say_skipped_records(path: &std::path::Path, reader: &ScenarioReader) {
    if let Some(first) = reader.skip_errors().first() {
        eprintln!("{}: skipped {} corrupt record(s); first: {first}", path.display(), reader.n_skipped());
    }
}

/// ", N corrupt records skipped" when there were any (for the commands' summaries).
pub(crate) fn corrupt_note(n: u64) -> String {
    if n > 0 {
        format!(", {n} corrupt records skipped")
    } else {
        String::new()
    }
}

/// Tokenized scenes with their scenarios (for evaluation in the world frame).
pub struct Dataset {
    /// The scenarios, in file order.
    pub scenarios: Vec<Scenario>,
    /// Their tokens, `[scenarios.len()]`.
    pub tokens: Vec<SceneTokens>,
    /// Scenarios skipped because they have no target pair.
    pub skipped: usize,
    /// Corrupt records stepped over (only when read with `skip_corrupt`).
    pub skipped_corrupt: u64,
}

impl Dataset {
    /// Reads and tokenizes every scenario of `files`; scenarios without a target pair are
    /// skipped and counted.
    pub fn load(files: &[PathBuf], cfg: &ModelConfig) -> anyhow::Result<Self> {
        Self::load_with(files, cfg, ReadOptions::default())
    }

    /// [`Dataset::load`] with read options (e.g. `skip_corrupt`: corrupt records are
    /// stepped over, counted in `skipped_corrupt`, each file's first reported on stderr;
    /// [`SceneStream`]).
    pub fn load_with(files: &[PathBuf], cfg: &ModelConfig, options: ReadOptions) -> anyhow::Result<Self> {
        let mut scenarios = Vec::new();
        let mut tokens = Vec::new();
        let mut skipped = 0;
        let mut stream = SceneStream::new(files, &cfg.tokenizer, options);
        for item in stream.by_ref() {
            match item? {
                StreamedScene::Scene { scenario, tokens: t, .. } => {
                    tokens.push(*t);
                    scenarios.push(*scenario);
                }
                StreamedScene::NoTargetPair { .. } => skipped += 1,
            }
        }
        let skipped_corrupt = stream.skipped_corrupt();
        if tokens.is_empty() {
            bail!("no scenario with a target pair in {} file(s)", files.len());
        }
        Ok(Self { scenarios, tokens, skipped, skipped_corrupt })
    }

    /// Scenes.
    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    /// Whether there is no scene (never true of a loaded dataset).
    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// The joint endpoint pairs `[x0, y0, x1, y1]` of the scenes whose targets both have
    /// a valid final state (what the intention points are fitted to), in `unit`.
    pub fn endpoint_pairs(&self, unit: IntentionUnit) -> Vec<[f32; 4]> {
        self.tokens.iter().filter_map(|t| nashformer_model::endpoint_pair(t, unit)).collect()
    }

    /// The mean distance (m) from each scene's ground-truth endpoints to its nearest joint
    /// intention point (see [`nashformer_model::nearest_anchor_distance`]), over the
    /// scenes where both targets have a valid final state; `None` when there is none.
    pub fn mean_anchor_distance(&self, points: &[[f32; 4]], unit: IntentionUnit) -> Option<f64> {
        let d: Vec<f32> =
            self.tokens.iter().filter_map(|t| nashformer_model::nearest_anchor_distance(t, points, unit)).collect();
        (!d.is_empty()).then(|| d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64)
    }

    /// The scenarios at `indices` with their target pairs (track indices).
    pub fn scenes(&self, indices: &[usize]) -> Vec<(&Scenario, [usize; 2])> {
        indices.iter().map(|&i| (&self.scenarios[i], self.tokens[i].target_track_indices)).collect()
    }

    /// The model input and targets of the scenes at `indices`.
    pub fn batch(
        &self,
        indices: &[usize],
        cfg: &ModelConfig,
        device: &Device,
    ) -> anyhow::Result<(ModelInput, Targets, nashformer_scene::Batch)> {
        let scenes: Vec<SceneTokens> = indices.iter().map(|&i| self.tokens[i].clone()).collect();
        let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax)?;
        let input = ModelInput::from_batch(&batch, cfg, device)?;
        let targets = Targets::from_batch(&batch, device)?;
        Ok((input, targets, batch))
    }
}

/// The order of the scenes in epoch `epoch`: a permutation determined by the seed alone,
/// so that a resumed run sees the same batches.
pub fn epoch_order(n: usize, seed: u64, epoch: u64) -> Vec<usize> {
    let mut rng =
        XorShift64(seed ^ (epoch.wrapping_add(1)).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5851_f42d_4c95_7f2d);
    let mut next = move || rng.next_u64();
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, (next() % (i as u64 + 1)) as usize);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn womd_shard_names_are_tfrecords() {
        for name in ["a.tfrecord", "training.tfrecord-00000-of-01000", "validation_interactive.tfrecord-00149-of-00150"]
        {
            assert!(is_tfrecord_name(name), "{name}");
        }
        for name in
            ["a.tfrecord.gz", "training.tfrecord-00000", "x.tfrecord-0-of-", "x.tfrecord-a-of-1", "labels.jsonl"]
        {
            assert!(!is_tfrecord_name(name), "{name}");
        }
    }

    #[test]
    fn patterns_match_like_the_shell() {
        let m = |p: &str, n: &str| glob_match(p.as_bytes(), n.as_bytes());
        assert!(m("training.tfrecord-*", "training.tfrecord-00000-of-01000"));
        assert!(m("*.tfrecord", "a.tfrecord"));
        assert!(m("*-of-*", "x-of-y"));
        assert!(m("a?c", "abc"));
        assert!(m("*a*a*", "banana"));
        assert!(!m("*a*a*", "bnn"));
        assert!(!m("a?c", "ac"));
        assert!(!m("training.tfrecord-*", "validation.tfrecord-00000-of-00150"));
        assert!(m("*", ""));
        assert!(!m("?", ""));
    }

    #[test]
    fn a_pattern_lists_its_directory_sorted_and_a_miss_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["b.tfrecord-00001-of-00002", "b.tfrecord-00000-of-00002", "c.txt"] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        let found = tfrecord_files(&[dir.path().join("b.tfrecord-*")]).unwrap();
        let names: Vec<_> = found.iter().map(|p| p.file_name().unwrap().to_str().unwrap().to_string()).collect();
        assert_eq!(names, ["b.tfrecord-00000-of-00002", "b.tfrecord-00001-of-00002"]);
        assert_eq!(tfrecord_files(&[dir.path().to_path_buf()]).unwrap(), found);
        let err = tfrecord_files(&[dir.path().join("z*")]).unwrap_err();
        assert!(err.to_string().contains("no file matches"), "{err}");
    }
}
