//! Model configuration and presets (DESIGN 4).

use nashformer_scene::TokenizerConfig;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::intention::IntentionUnit;

/// How encoder tokens attend to each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Attention {
    /// Every token attends to every valid token.
    Dense,
    /// Each token attends to its `k` nearest valid tokens (by position).
    Local {
        /// Neighbours per token (16 in MTR).
        k: usize,
    },
}

/// The decoder's recipe: how queries move between layers and what the heads predict
/// (DESIGN 4, "Training recipe"; each choice measured in docs/model.md).
///
/// Configs written before these choices existed read as [`DecoderRecipe::original`]
/// (fixed anchors, absolute outputs), so old checkpoints load and predict as before;
/// the presets use [`DecoderRecipe::default`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecoderRecipe {
    /// Each layer's anchors are the previous layer's predicted endpoints (detached), and
    /// their position embedding enters that layer's attention queries (MTR's dynamic
    /// query centres). By default, this is true.
    pub refine_anchors: bool,
    /// Positions are predicted as offsets from a reference path: for the first layer a
    /// curve from the agent along its heading, at its current speed, to its anchor
    /// ([`crate::reference`]), for later layers (with `refine_anchors`) the previous
    /// layer's path (detached). Otherwise the heads emit absolute metres. By default, this
    /// is false.
    pub anchor_relative: bool,
    /// Map segments each query cross-attends to, chosen by their distance to the query's
    /// current path (the previous layer's prediction; for the first layer the reference
    /// path of `anchor_relative`), besides all agent tokens (MTR's map collection along
    /// each query's path); 0 attends to every token. By default, this is 16 (measured on
    /// the `tiny` preset's 48 segments, docs/model.md).
    pub map_along_path: usize,
    /// The heads' positions and velocities are their raw outputs times this many metres
    /// (metres per second), so that a unit of the residual stream spans a useful distance
    /// from the first step on. A config without it reads 1 (the raw outputs, as before).
    /// By default, this is 1.
    #[serde(default = "unit_scale")]
    pub output_scale: f32,
    /// The cross-agent fusion also reads both targets' current velocity and acceleration
    /// in the view's frame ([`crate::ModelInput::target_state`]), so that the kinematic
    /// state reaches every query without passing through the encoders' pooling. A config
    /// without it reads false. By default, this is false.
    #[serde(default)]
    pub state_context: bool,
    /// Before each decoder layer, every query adds an embedding of its joint mode's pair
    /// features ([`crate::pair::pair_features`]): where its own agent's path and the other
    /// target's (the previous layer's prediction, detached; for the first layer the
    /// reference paths) come closest, when each gets there, and how close the two come at
    /// the same time. A config without it reads false. By default, this is false.
    #[serde(default)]
    pub pair_features: bool,
}

fn unit_scale() -> f32 {
    1.0
}

impl Default for DecoderRecipe {
    fn default() -> Self {
        Self {
            refine_anchors: true,
            anchor_relative: false,
            map_along_path: 16,
            output_scale: 1.0,
            state_context: false,
            pair_features: false,
        }
    }
}

impl DecoderRecipe {
    /// The decoder before the recipe was tuned: fixed anchors, absolute outputs, every token.
    pub fn original() -> Self {
        Self {
            refine_anchors: false,
            anchor_relative: false,
            map_along_path: 0,
            output_scale: 1.0,
            state_context: false,
            pair_features: false,
        }
    }
}

fn original_recipe() -> DecoderRecipe {
    DecoderRecipe::original()
}

/// Sizes and choices of the predictor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// How scenes are cut into tokens (agent and map counts, history and future lengths).
    pub tokenizer: TokenizerConfig,
    /// Width of agent tokens, encoder and queries.
    pub hidden: usize,
    /// Width of the map polyline encoder (projected to `hidden` for the encoder).
    pub map_hidden: usize,
    /// Attention heads (must divide `hidden`).
    pub n_heads: usize,
    /// Transformer encoder layers.
    pub encoder_layers: usize,
    /// Dense or k-nearest-neighbour local attention in the encoder.
    pub attention: Attention,
    /// Hidden width of the cross-agent fusion MLP.
    pub fusion_hidden: usize,
    /// Decoder layers before the final one (their outputs feed the game module).
    pub decoder_layers: usize,
    /// Joint motion queries K.
    pub n_queries: usize,
    /// Predict every agent's future from the encoder too (MTR's dense future prediction).
    pub dense_future: bool,
    /// How the decoder's layers build on each other and what the heads emit.
    #[serde(default = "original_recipe")]
    pub decoder: DecoderRecipe,
    /// The encoders read positions, sizes, velocities and accelerations in units of this
    /// many metres (m/s, m/s^2), so that their inputs are near unit scale like the one-hot
    /// channels. A config without it reads 1 (raw metres, as before). By default, this is 1.
    #[serde(default = "unit_scale")]
    pub input_scale: f32,
    /// The map encoder reads each point's map type as a one-hot of the
    /// [`nashformer_scene::token::N_MAP_TYPES`] ids instead of the id as one number (which
    /// orders lanes, lines and edges on one axis). A config without it reads false (the
    /// number, as before). By default, this is false.
    #[serde(default)]
    pub map_type_one_hot: bool,
    /// A layer norm inside the agent and map polyline encoders' per-point MLPs, before
    /// each ReLU ([`crate::Mlp::with_norm`]). A config without it reads false (no norm, as
    /// before). By default, this is false.
    #[serde(default)]
    pub polyline_norm: bool,
    /// The map encoder reads each lane point's speed limit
    /// ([`nashformer_scene::token::map_channel::SPEED_LIMIT`]); without it, only the
    /// channels before it. A config without it reads false (as it trained, before the
    /// channel existed); the `tiny` preset reads it (measured better on the demo's plan
    /// over three seeds, docs/model.md e53), `small` and `paper` not (not measured).
    #[serde(default)]
    pub map_speed_limit: bool,
    /// Joint intention points, `[n_queries][4]`: both targets' endpoints, each in its
    /// own frame (see `intention_points`). Empty until computed.
    #[serde(default)]
    pub intention_points: Vec<[f32; 4]>,
    /// The unit of `intention_points`: metres, or seconds at each agent's current speed
    /// (docs/model.md). A config without it reads metres; the `tiny` preset uses the
    /// current speed (measured better on the demo's plan over three seeds, docs/model.md),
    /// `small` and `paper` metres (MTR's).
    #[serde(default)]
    pub intention_unit: IntentionUnit,
}

impl ModelConfig {
    /// A named preset: `tiny` (trains on 2 CPU cores in minutes), `small`, `paper` (the
    /// paper's sizes).
    pub fn preset(name: &str) -> Result<Self> {
        let tok = |max_agents, max_map_segments| TokenizerConfig {
            max_agents,
            max_map_segments,
            ..TokenizerConfig::default()
        };
        Ok(match name {
            "tiny" => ModelConfig {
                tokenizer: tok(16, 48),
                hidden: 64,
                map_hidden: 64,
                n_heads: 4,
                encoder_layers: 2,
                attention: Attention::Dense,
                fusion_hidden: 128,
                decoder_layers: 2,
                n_queries: 16,
                dense_future: false,
                decoder: DecoderRecipe::default(),
                input_scale: 1.0,
                map_type_one_hot: false,
                polyline_norm: false,
                map_speed_limit: true,
                intention_points: Vec::new(),
                intention_unit: IntentionUnit::CurrentSpeed,
            },
            "small" => ModelConfig {
                tokenizer: TokenizerConfig { agent_futures: true, ..tok(32, 128) },
                hidden: 128,
                map_hidden: 128,
                n_heads: 4,
                encoder_layers: 4,
                attention: Attention::Local { k: 16 },
                fusion_hidden: 256,
                decoder_layers: 2,
                n_queries: 32,
                dense_future: true,
                decoder: DecoderRecipe::default(),
                input_scale: 1.0,
                map_type_one_hot: false,
                polyline_norm: false,
                map_speed_limit: false,
                intention_points: Vec::new(),
                intention_unit: IntentionUnit::Metres,
            },
            "paper" => ModelConfig {
                tokenizer: TokenizerConfig { agent_futures: true, ..tok(128, 768) },
                hidden: 512,
                map_hidden: 256,
                n_heads: 8,
                encoder_layers: 6,
                attention: Attention::Local { k: 16 },
                fusion_hidden: 1280,
                decoder_layers: 3,
                n_queries: 100,
                dense_future: true,
                decoder: DecoderRecipe::default(),
                input_scale: 1.0,
                map_type_one_hot: false,
                polyline_norm: false,
                map_speed_limit: false,
                intention_points: Vec::new(),
                intention_unit: IntentionUnit::Metres,
            },
            other => {
                return Err(Error::Config {
                    field: "preset".into(),
                    value: other.into(),
                    reason: "unknown preset; use tiny, small or paper".into(),
                })
            }
        })
    }

    /// Checks every value, naming the first that is wrong.
    pub fn check(&self) -> Result<()> {
        self.tokenizer.check().map_err(|e| Error::Config {
            field: "tokenizer".into(),
            value: String::new(),
            reason: e.to_string(),
        })?;
        let bad = |field: &str, value: String, reason: &str| {
            Err(Error::Config { field: field.into(), value, reason: reason.into() })
        };
        for (field, v) in [
            ("hidden", self.hidden),
            ("map_hidden", self.map_hidden),
            ("n_heads", self.n_heads),
            ("n_queries", self.n_queries),
            ("fusion_hidden", self.fusion_hidden),
        ] {
            if v == 0 {
                return bad(field, v.to_string(), "must be at least 1");
            }
        }
        if self.hidden % (2 * self.n_heads) != 0 || self.hidden % 4 != 0 {
            return bad("hidden", self.hidden.to_string(), "must be a multiple of 4 and of 2 x n_heads");
        }
        if self.dense_future && !self.tokenizer.agent_futures {
            return bad(
                "dense_future",
                "true".into(),
                "needs tokenizer.agent_futures = true (the targets of the dense head)",
            );
        }
        if let Attention::Local { k } = self.attention {
            if k == 0 {
                return bad("attention.local.k", k.to_string(), "must be at least 1");
            }
        }
        if !self.intention_points.is_empty() && self.intention_points.len() != self.n_queries {
            return bad(
                "intention_points",
                format!("{} points", self.intention_points.len()),
                "must hold exactly n_queries points (or none, before they are computed)",
            );
        }
        if self.intention_points.iter().flatten().any(|v| !v.is_finite()) {
            return bad("intention_points", "non-finite".into(), "must be finite");
        }
        if !(self.input_scale.is_finite() && self.input_scale > 0.0) {
            return bad("input_scale", self.input_scale.to_string(), "must be a positive number of metres");
        }
        let scale = self.decoder.output_scale;
        if !(scale.is_finite() && scale > 0.0) {
            return bad("decoder.output_scale", scale.to_string(), "must be a positive number of metres");
        }
        Ok(())
    }

    /// Future steps predicted.
    pub fn n_future(&self) -> usize {
        self.tokenizer.n_future
    }
}
