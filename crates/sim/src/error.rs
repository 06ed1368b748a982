//! What can go wrong generating the benchmark.

use std::path::PathBuf;

/// An error of the benchmark generator, naming the setting, scene or file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A [`crate::SimConfig`] or [`crate::GenerateOptions`] value is out of range.
    #[error("invalid generator setting {field}: {reason}")]
    InvalidConfig {
        /// The setting, e.g. `temperature`.
        field: &'static str,
        /// Why it is wrong, with its value.
        reason: String,
    },
    /// A scene found no feasible interaction within its attempts.
    #[error("scene {index} ({layout}) found no feasible interaction in {attempts} attempts")]
    NoInteraction {
        /// The scene's index in the run.
        index: u64,
        /// Its layout.
        layout: &'static str,
        /// Attempts made.
        attempts: usize,
    },
    /// A scene was asked for an outcome that is not among its feasible ones.
    #[error("scene {index} has no feasible outcome named {outcome:?}")]
    UnknownOutcome {
        /// The scene's index in the run.
        index: u64,
        /// The name asked for.
        outcome: String,
    },
    /// Writing a file of the split failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Writing a shard, `labels.jsonl` or `manifest.json` failed (the error names the file).
    #[error(transparent)]
    Write(#[from] nashformer_scene::Error),
    /// Encoding a scene's labels or the manifest as JSON failed.
    #[error("encoding {what} as JSON: {source}")]
    Json {
        /// What was being encoded.
        what: String,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// The output directory holds files and overwriting was not asked for.
    #[error("{} is not empty; choose another directory, or overwrite it (--overwrite)", path.display())]
    NotEmpty {
        /// The directory.
        path: PathBuf,
    },
    /// The thread writing the shards stopped unexpectedly.
    #[error("the shard writer thread panicked")]
    WriterPanicked,
}
