//! Locating the real scenario files that tests and benches read (`../shared/data`).
//!
//! The directory is `$NASHFORMER_SHARED_DATA` when set, else the first `shared/data`
//! found beside an ancestor of the crate. A user's clone usually has none: tests then
//! skip with a message, except under CI (`CI=true`), where missing data is a failure.

use std::path::PathBuf;

/// The environment variable that overrides where the shared data lives.
pub const SHARED_DATA_ENV: &str = "NASHFORMER_SHARED_DATA";

/// The shared data directory, if one exists.
pub fn shared_data_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os(SHARED_DATA_ENV) {
        let dir = PathBuf::from(dir);
        return dir.is_dir().then_some(dir);
    }
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .map(|a| a.join("shared").join("data"))
        .find(|d| d.join("README.md").is_file())
}

/// A file under the shared data directory, for a test named `who`.
///
/// Returns `None` (after saying the test is skipped, and why) when the data is missing;
/// panics instead when `CI=true`, because CI must test against the real files.
pub fn shared_file(who: &str, relative: &str) -> Option<PathBuf> {
    let found = shared_data_dir()
        .map(|d| d.join(relative))
        .filter(|p| p.is_file());
    if found.is_none() {
        let why = format!("{who}: shared data file {relative} not found (set {SHARED_DATA_ENV} or place the data in ../shared/data)");
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{why}; under CI missing data is a failure");
        }
        eprintln!("SKIPPED {why}");
    }
    found
}

/// The four real Scenario files named in `shared/data/README.md`, relative to the data dir.
pub const REAL_SCENARIO_FILES: [&str; 4] = [
    "womd/motion_data_one_scenario.tfrecord",
    "womd/womd_scenario_input.tfrecord",
    "womd/real_extra.tfrecord",
    "nuscenes/nuscenes_mini.tfrecord",
];
