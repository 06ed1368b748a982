//! Wire structs of `waymo.open_dataset.Scenario` and `MotionChallengeSubmission` (proto2),
//! written by hand for prost so that no `protoc` is needed.
//!
//! Every proto2 `optional` field is an `Option`, so presence survives a decode / encode
//! round trip and re-encoding a decoded record gives back its bytes. Enums are kept as
//! raw `i32` (wire-identical to the enum) and interpreted in [`crate::scenario`].

#![allow(missing_docs)]

mod map;
mod scenario;
mod submission;

pub use map::*;
pub use scenario::*;
pub use submission::*;
