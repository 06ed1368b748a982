//! Generating a whole benchmark split: shards of WOMD TFRecords, `labels.jsonl`, `manifest.json`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::config::SimConfig;
use crate::scene::generate_scene;
use crate::Error;

/// One scene's encoded record, its labels line and its labels, or why it failed.
type Made = Result<(Vec<u8>, String, crate::scene::SceneLabels), Error>;

/// What to generate and where.
#[derive(Debug, Clone)]
pub struct GenerateOptions {
    /// Output directory (created if missing).
    pub out: PathBuf,
    /// Number of scenes.
    pub n_scenes: u64,
    /// Seed: the same seed gives byte-identical files.
    pub seed: u64,
    /// Scenes per TFRecord shard. By default, 500.
    pub shard_size: u64,
    /// The generator settings.
    pub config: SimConfig,
    /// Write into a directory that already holds files (an earlier split's shards that
    /// this run does not replace are removed); otherwise such a directory is an error.
    pub overwrite: bool,
}

/// `manifest.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Manifest {
    /// Always `nashformer-sim`.
    pub generator: &'static str,
    /// The crate version that wrote the files.
    pub version: &'static str,
    /// The seed.
    pub seed: u64,
    /// Scenes written.
    pub n_scenes: u64,
    /// Scenes per shard.
    pub shard_size: u64,
    /// The settings.
    pub config: SimConfig,
    /// Shard file names, in order.
    pub shards: Vec<String>,
    /// Scenes per layout.
    pub layouts: BTreeMap<String, u64>,
    /// Drawn outcomes by name.
    pub outcomes: BTreeMap<String, u64>,
    /// Scenes by the probability of their most likely outcome, in tenths: `"0.5-0.6": n`.
    pub max_probability_histogram: BTreeMap<String, u64>,
}

/// What a run wrote.
#[derive(Debug, Clone)]
pub struct GenerateSummary {
    /// The manifest (also written to `manifest.json`).
    pub manifest: Manifest,
    /// Shard paths.
    pub shard_paths: Vec<PathBuf>,
    /// The labels file.
    pub labels_path: PathBuf,
    /// Shards of an earlier run in the same directory that this run's do not replace
    /// (another shard count), removed so that the directory holds this split only.
    pub removed: Vec<PathBuf>,
}

/// Whether `name` is a shard name this generator writes: `sim-NNNNN-of-NNNNN.tfrecord`.
fn is_shard_name(name: &str) -> bool {
    let Some(rest) = name.strip_prefix("sim-").and_then(|r| r.strip_suffix(".tfrecord")) else { return false };
    let digits = |s: &str| s.len() == 5 && s.bytes().all(|b| b.is_ascii_digit());
    rest.split_once("-of-").is_some_and(|(a, b)| digits(a) && digits(b))
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

fn json_err(what: impl Into<String>) -> impl FnOnce(serde_json::Error) -> Error {
    let what = what.into();
    move |source| Error::Json { what, source }
}

/// Generates `n_scenes` scenes in parallel; `progress(done, total)` is called after each shard.
pub fn generate(opts: &GenerateOptions, progress: &mut dyn FnMut(u64, u64)) -> Result<GenerateSummary, Error> {
    opts.config.check()?;
    if opts.shard_size == 0 {
        return Err(Error::InvalidConfig { field: "shard_size", reason: "must be at least 1".into() });
    }
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    if !opts.overwrite && std::fs::read_dir(&opts.out).map_err(io_err(&opts.out))?.next().is_some() {
        return Err(Error::NotEmpty { path: opts.out.clone() });
    }
    let n_shards = opts.n_scenes.div_ceil(opts.shard_size).max(1);
    let mut manifest = Manifest {
        generator: "nashformer-sim",
        version: env!("CARGO_PKG_VERSION"),
        seed: opts.seed,
        n_scenes: opts.n_scenes,
        shard_size: opts.shard_size,
        config: opts.config.clone(),
        shards: Vec::new(),
        layouts: BTreeMap::new(),
        outcomes: BTreeMap::new(),
        max_probability_histogram: BTreeMap::new(),
    };
    let labels_path = opts.out.join("labels.jsonl");
    let mut labels_lines: Vec<u8> = Vec::new();
    let mut shard_paths = Vec::new();
    // Shards are written on their own thread while the next one is generated.
    let (sender, receiver) = std::sync::mpsc::sync_channel::<(PathBuf, Vec<Vec<u8>>)>(1);
    let writer = std::thread::spawn(move || -> Result<(), Error> {
        for (path, payloads) in receiver {
            nashformer_scene::write_atomically(&path, |file| {
                let sink = std::io::BufWriter::with_capacity(1 << 20, file);
                let sink = nashformer_scene::write_payloads(sink, &payloads)?;
                sink.into_inner().map_err(|e| e.into_error())?.sync_all()
            })?;
        }
        Ok(())
    });
    let mut failure: Option<Error> = None;
    for shard in 0..n_shards {
        let first = shard * opts.shard_size;
        let last = (first + opts.shard_size).min(opts.n_scenes);
        let made: Vec<Made> = (first..last)
            .into_par_iter()
            .map(|index| {
                let scene = generate_scene(&opts.config, opts.seed, index)?;
                let payload = nashformer_scene::encode_scenario(&scene.scenario);
                let line =
                    serde_json::to_string(&scene.labels).map_err(json_err(format!("the labels of scene {index}")))?;
                Ok((payload, line, scene.labels))
            })
            .collect();
        let name = format!("sim-{shard:05}-of-{n_shards:05}.tfrecord");
        let path = opts.out.join(&name);
        let mut payloads = Vec::with_capacity(made.len());
        for item in made {
            let (payload, line, labels) = match item {
                Ok(v) => v,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            };
            payloads.push(payload);
            labels_lines.extend_from_slice(line.as_bytes());
            labels_lines.push(b'\n');
            *manifest.layouts.entry(labels.layout.name().to_string()).or_default() += 1;
            *manifest.outcomes.entry(labels.outcome.clone()).or_default() += 1;
            let max_p = labels.outcomes.iter().map(|o| o.probability).fold(0.0, f64::max);
            let tenth = ((max_p * 10.0).floor() as u64).min(9);
            *manifest
                .max_probability_histogram
                .entry(format!("{:.1}-{:.1}", tenth as f64 / 10.0, (tenth + 1) as f64 / 10.0))
                .or_default() += 1;
        }
        if failure.is_some() || sender.send((path.clone(), payloads)).is_err() {
            break;
        }
        manifest.shards.push(name);
        shard_paths.push(path);
        progress(last, opts.n_scenes);
    }
    drop(sender);
    let written = writer.join().map_err(|_| Error::WriterPanicked)?;
    if let Some(e) = failure {
        return Err(e);
    }
    written?;
    nashformer_scene::write_atomically(&labels_path, |mut file| file.write_all(&labels_lines))?;
    let manifest_path = opts.out.join("manifest.json");
    let text = serde_json::to_string_pretty(&manifest).map_err(json_err("the manifest"))?;
    nashformer_scene::write_atomically(&manifest_path, |mut file| file.write_all(text.as_bytes()))?;
    let mut removed = Vec::new();
    for entry in std::fs::read_dir(&opts.out).map_err(io_err(&opts.out))? {
        let path = entry.map_err(io_err(&opts.out))?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        if is_shard_name(&name) && !manifest.shards.contains(&name) {
            std::fs::remove_file(&path).map_err(io_err(&path))?;
            removed.push(path);
        }
    }
    removed.sort();
    Ok(GenerateSummary { manifest, shard_paths, labels_path, removed })
}
