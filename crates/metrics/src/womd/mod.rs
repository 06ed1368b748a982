//! The official WOMD joint motion metrics: minADE, minFDE, miss rate, overlap rate, mAP
//! and soft mAP, by object type and measurement step.
//!
//! Definitions follow the Waymo Open Dataset toolkit (`motion_metrics.cc`,
//! `motion_metrics_utils.cc`); each function documents the rule it implements.

mod ap;
mod compute;
mod config;
mod input;
mod overlap;
mod trajectory_type;

pub use ap::PrSamples;
pub use compute::{score, Breakdown, MetricValues, MetricsAccumulator, MetricsReport};
pub use config::{MotionMetricsConfig, StepConfig};
pub use input::{
    first_repeat, JointMode, JointPrediction, JsonMode, JsonNumber, JsonObject, JsonPrediction, JsonScenario,
    MetricsInput, ObjectTrack, ObjectType, ScenarioPredictions, TrackState,
};
pub use overlap::{boxes_overlap, OrientedBox};
pub use trajectory_type::{classify_track, TrajectoryType};
