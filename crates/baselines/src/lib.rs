//! Non-learned joint predictors that every model is compared with.
//!
//! Each baseline takes a world-frame [`nashformer_scene::Scenario`] and returns, for its
//! interactive target pair ([`nashformer_scene::target_pair`]), at most six
//! [`JointPrediction`]s: a confidence and, per agent, the world-frame (x, y) at all 80
//! future steps at 10 Hz ([`JointPrediction::at_prediction_steps`] gives WOMD's 16 points
//! at 2 Hz).
//!
//! - [`constant_velocity`] (`cv`): one mode along the current velocity.
//! - [`constant_heading_braking`] (`cv-braking`): constant heading, braking at 0 / 1.5 /
//!   3 m/s^2, the six joint pairs with the least total braking ([`BRAKING_MODES`]).
//! - [`lane_templates()`] (`lane-templates`): routes through the lane graph
//!   ([`agent_routes`]), classed straight / left / right, with keep / slow / stop
//!   profiles; joint templates ranked by [`fit_templates`] on logged scenes and stored as
//!   JSON ([`Templates`]), the six most frequent the scene has taken.
//! - [`predict`]: any of them by [`BaselineKind`].
//!
//! [`LaneSnapper`] redraws any predictor's paths along their nearest lane route (a map
//! prior; see its module).
//!
//! Shared pieces: [`agent_start`] (the current state, with a finite-difference velocity
//! when the logged one is missing), [`SpeedProfile`] and [`roll`] (a speed profile along a
//! [`Polyline`] by arc length).
//!
//! ```
//! use nashformer_baselines::{predict, BaselineKind, N_FUTURE_STEPS};
//! use nashformer_scene::testdata::synthetic_crossing;
//!
//! let scenario = synthetic_crossing(0);
//! let modes = predict(BaselineKind::Cv, &scenario, None).unwrap();
//! assert_eq!(modes.len(), 1);
//! assert_eq!(modes[0].trajectories[0].len(), N_FUTURE_STEPS);
//! // Track 1 drives east at 8 m/s from x = -32 at the current step: x = -32 + 8 t.
//! let end = modes[0].trajectories[0][N_FUTURE_STEPS - 1];
//! assert!((end[0] - 32.0).abs() < 1e-4);
//! ```

mod braking;
mod cv;
mod error;
mod kind;
mod lane_snap;
pub mod lane_templates;
mod path;
mod prediction;
mod profile;
mod start;

pub use braking::{constant_heading_braking, BRAKING_MODES, DECELERATIONS};
pub use cv::constant_velocity;
pub use error::{Error, Result};
pub use kind::{predict, BaselineKind};
pub use lane_snap::{LaneSnapper, SnapParams, Snapped};
pub use lane_templates::{
    agent_routes, fit_templates, lane_templates, AgentTemplate, JointTemplate, LaneTemplateParams, ProfileKind, Route,
    RouteClass, Templates, MAX_TEMPLATES,
};
pub use path::{roll, Polyline, Projection};
pub use prediction::{prediction_points, JointPrediction, DT, MAX_MODES, N_FUTURE_STEPS, PREDICTION_STRIDE};
pub use profile::SpeedProfile;
pub use start::{agent_start, target_starts, AgentStart};
