//! The error type of the baselines crate.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong predicting with a baseline or fitting lane templates.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The scenario has no interactive pair of target agents.
    #[error("scenario {scenario_id:?}: no interactive target pair to predict: {reason}")]
    NoTargetPair {
        /// The scenario's id.
        scenario_id: String,
        /// Why none was found.
        reason: String,
    },
    /// A track index past the scenario's tracks.
    #[error("scenario {scenario_id:?}: no track at index {track_index} (it has {n_tracks})")]
    NoSuchTrack {
        /// The scenario's id.
        scenario_id: String,
        /// The index given.
        track_index: usize,
        /// Tracks in the scenario.
        n_tracks: usize,
    },
    /// A target's current state cannot start a prediction (non-finite position).
    #[error("scenario {scenario_id:?}: track {track_id} at step {step}: {reason}")]
    BadState {
        /// The scenario's id.
        scenario_id: String,
        /// The track's id.
        track_id: i32,
        /// The time step.
        step: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// No scenario given to the lane-template fit could be used.
    #[error(
        "fitting lane templates: none of the {n_scenarios} scenarios can be used \
         ({n_no_pair} without a target pair, {n_no_future} without a logged future of both targets)"
    )]
    NothingToFit {
        /// Scenarios given.
        n_scenarios: usize,
        /// Of those, without a target pair.
        n_no_pair: usize,
        /// Of those, where a target has no valid state at the 2 Hz future steps.
        n_no_future: usize,
    },
    /// Fitted lane templates (or their parameters) break a rule.
    #[error("invalid lane templates: {field}: {reason}")]
    InvalidTemplates {
        /// The offending field, e.g. `templates[2].confidence`.
        field: String,
        /// The rule it breaks.
        reason: String,
    },
    /// Lane-snapping parameters break a rule.
    #[error("invalid lane-snapping parameters: {field}: {reason}")]
    InvalidSnapParams {
        /// The offending field, e.g. `max_deviation`.
        field: String,
        /// The rule it breaks.
        reason: String,
    },
    /// An unknown baseline name.
    #[error("unknown baseline kind {given:?}: expected one of cv, cv-braking, lane-templates")]
    UnknownKind {
        /// The name given.
        given: String,
    },
    /// Reading a lane-templates file failed.
    #[error("{path}: {source}", path = path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A lane-templates file is not valid JSON of the expected shape (or could not be
    /// written as JSON).
    #[error("{path}: not a lane-templates JSON: {source}", path = path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        #[source]
        source: serde_json::Error,
    },
    /// Writing a lane-templates file failed.
    #[error(transparent)]
    Scene(#[from] nashformer_scene::Error),
}
