//! Scenarios, WOMD IO and tokenization for nashformer.
//!
//! - [`Scenario`]: the world-frame scene model (tracks, map, signals, prediction requests).
//! - [`ScenarioReader`] / [`write_scenarios`]: native WOMD `Scenario` TFRecord reading and
//!   writing, CRC-checked and streaming, with a `skip_corrupt` mode; no TensorFlow or
//!   `protoc` needed. [`tfrecord`] has the framing alone; [`tf_example`] reads WOMD's
//!   other format (`tf.Example` records) into the same model, detected per record.
//! - [`target_pair`]: the interactive pair to predict jointly.
//! - [`tokenize`]: agent-centric inputs of both target agents ([`SceneTokens`]), and
//!   [`collate`] to pad several scenes into a [`Batch`].
//! - [`ScenarioSummary`]: what `nashformer inspect` prints.
//!
//! ```
//! use nashformer_scene::{decode_scenario, encode_scenario, RecordLocation, Scenario};
//!
//! let scenario = Scenario { id: "demo".into(), timestamps: vec![0.0, 0.1], ..Default::default() };
//! let bytes = encode_scenario(&scenario);
//! let at = RecordLocation { path: "<memory>".into(), record_index: 0, byte_offset: 0 };
//! assert_eq!(decode_scenario(&bytes, &at).unwrap(), scenario);
//! ```

mod batch;
mod convert;
mod error;
mod fast_decode;
mod pair;
pub mod proto;
mod scenario;
mod summary;
pub mod testdata;
pub mod tf_example;
pub mod tfrecord;
pub mod token;
mod wire;
mod womd;

pub use batch::{collate, Batch, Padding};
pub use convert::{scenario_from_proto, scenario_to_proto};
pub use error::{Error, RecordLocation, Result};
pub use pair::target_pair;
pub use scenario::*;
pub use summary::{MapFeatureCounts, ScenarioSummary, TrackTypeCounts};
pub use token::{tokenize, tokenize_pair, MapRanking, SceneTokens, TargetView, TokenizerConfig};
pub use womd::{
    decode_scenario, decode_scenario_with_prost, encode_scenario, read_scenarios, write_atomically, write_payloads,
    write_scenarios, ReadOptions, ScenarioReader,
};
