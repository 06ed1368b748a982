//! The NashFormer joint predictor in candle (DESIGN 4).
//!
//! - [`ModelConfig`]: sizes and choices, with presets `tiny`, `small`, `paper`.
//! - [`ModelInput`]: tensors from a tokenized [`nashformer_scene::Batch`].
//! - [`NashFormer`]: polyline encoders, a transformer encoder per target view (dense or
//!   k-nearest-neighbour attention), cross-agent fusion, and a decoder of K joint motion
//!   queries anchored at joint intention points; [`ModelOutput`] holds every layer.
//! - [`intention_points`]: k-means over the training set's joint endpoint pairs.

mod config;
mod error;
mod fused;
mod input;
mod intention;
mod layers;
mod linear;
mod model;
mod norm;
pub mod pair;
mod pointnet;
pub mod reference;
pub mod rng;

pub use config::{Attention, DecoderRecipe, ModelConfig};
pub use error::{Error, Result};
pub use input::{ModelInput, STATE_SPEED_UNIT};
pub use intention::{
    current_speed, endpoint_pair, intention_points, nearest_anchor_distance, IntentionUnit, ANCHOR_MIN_SPEED,
};
pub use layers::{position_embedding, Mlp, MultiHeadAttention, PolylineEncoder, TransformerLayer};
pub use linear::Linear;
pub use model::{LayerOutput, ModelOutput, NashFormer, TRAJECTORY_CHANNELS};
pub use norm::LayerNorm;
