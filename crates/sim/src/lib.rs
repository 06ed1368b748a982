//! The built-in interactive benchmark (DESIGN 3.4): WOMD-shaped scenes in which two
//! target agents on conflicting routes face a genuinely uncertain interaction.
//!
//! - [`LayoutKind`]: four-way unsignalized intersection, T-junction with a stop sign,
//!   highway on-ramp merge; geometry randomised per scene.
//! - [`generate_scene`]: a shared 1.1 s history, then the feasible joint outcomes (who
//!   passes the conflict point first, how the other yields, route choice) realised as
//!   trajectories, their payoffs (progress, comfort, safety margin, right of way), and a
//!   Boltzmann draw; context traffic around.
//! - [`OutcomeMatcher`] ([`realised_classes`] for one sample): which ground-truth outcomes
//!   (routes and order) a predicted joint sample realises, for outcome recall.
//! - [`generate`]: many scenes in parallel into WOMD TFRecord shards, `labels.jsonl` and
//!   `manifest.json`.
//!
//! ```
//! use nashformer_sim::{generate_scene, SimConfig};
//!
//! let scene = generate_scene(&SimConfig::default(), 7, 0).unwrap();
//! assert_eq!(scene.scenario.n_steps(), 91);
//! let total: f64 = scene.labels.outcomes.iter().map(|o| o.probability).sum();
//! assert!((total - 1.0).abs() < 1e-9);
//! ```

mod config;
mod error;
mod game;
mod generate;
pub mod layout;
pub mod motion;
pub mod path;
mod recall;
pub mod rng;
mod scene;

pub use config::SimConfig;
pub use error::Error;
pub use generate::{generate, GenerateOptions, GenerateSummary, Manifest};
pub use layout::LayoutKind;
pub use recall::{lane_polylines, outcome_classes, realised_classes, OutcomeClass, OutcomeMatcher, ROUTE_TOLERANCE_M};
pub use scene::{
    generate_scene, generate_scene_as, generate_scene_with_draw, GeneratedScene, InteractionLabels, OutcomeRecord,
    SceneLabels, N_HISTORY, N_STEPS,
};
