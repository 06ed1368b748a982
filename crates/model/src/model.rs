//! The NashFormer predictor (DESIGN 4): polyline encoders, a transformer encoder per
//! target view, cross-agent fusion, and a decoder of joint motion queries whose every
//! layer predicts both agents' futures for K joint modes.

use candle_core::{Module, Tensor, D};
use candle_nn::VarBuilder;
use nashformer_scene::token::map_channel::{LEGACY_MAP_CHANNELS, MAP_CHANNELS};
use nashformer_scene::token::N_MAP_TYPES;
use rayon::prelude::*;

use crate::config::ModelConfig;
use crate::error::{Error, Result};
use crate::input::ModelInput;
use crate::intention::IntentionUnit;
use crate::layers::{key_bias, position_embedding, Mlp, MultiHeadAttention, PolylineEncoder, TransformerLayer};
use crate::linear::Linear;
use crate::norm::LayerNorm;
use crate::pair::{pair_features, PAIR_FEATURES};
use crate::reference::reference_paths;
use nashformer_scene::token::agent_channel as ac;

/// Values per agent and future step of a trajectory head: mu_x, mu_y, log sigma_x,
/// log sigma_y, rho, vx, vy.
pub const TRAJECTORY_CHANNELS: usize = 7;

/// One decoder layer's prediction.
#[derive(Debug, Clone)]
pub struct LayerOutput {
    /// Each view's own agent's future for every joint mode, in that agent's frame:
    /// `[B, 2, K, F, TRAJECTORY_CHANNELS]`.
    pub trajectories: Tensor,
    /// One logit per joint mode, `[B, K]`.
    pub logits: Tensor,
    /// The anchors this layer's queries were centred on, each view's own agent's endpoint
    /// in its frame, `[B, 2, K, 2]`: the intention points for the first layer and, with
    /// [`DecoderRecipe::refine_anchors`](crate::DecoderRecipe), the previous layer's
    /// predicted endpoints after it.
    pub anchors: Tensor,
}

/// Everything a forward pass returns, in training and in evaluation.
#[derive(Debug, Clone)]
pub struct ModelOutput {
    /// Every decoder layer's output; the last is the prediction, the earlier ones feed the
    /// game module.
    pub layers: Vec<LayerOutput>,
    /// Every agent's future (x, y, vx, vy) in each view's frame from the encoder,
    /// `[B, 2, A, F, 4]`, when the config asks for it.
    pub dense_future: Option<Tensor>,
}

impl ModelOutput {
    /// The final layer: the prediction.
    pub fn prediction(&self) -> &LayerOutput {
        self.layers.last().expect("the decoder has a final layer")
    }

    /// The outputs of consecutive slices of a batch, put back together in order (every
    /// tensor along its scene dimension).
    pub fn cat(parts: &[ModelOutput]) -> Result<ModelOutput> {
        let first = parts.first().ok_or_else(|| Error::Input {
            what: "outputs to put together".into(),
            expected: "at least one".into(),
            got: "none".into(),
        })?;
        let alike = |p: &ModelOutput| {
            p.layers.len() == first.layers.len() && p.dense_future.is_some() == first.dense_future.is_some()
        };
        if !parts.iter().all(alike) {
            return Err(Error::Input {
                what: "outputs to put together".into(),
                expected: "the same layers and dense futures in every part".into(),
                got: "parts that differ".into(),
            });
        }
        let cat =
            |field: &dyn Fn(&ModelOutput) -> &Tensor| Tensor::cat(&parts.iter().map(field).collect::<Vec<_>>(), 0);
        let layers = (0..first.layers.len())
            .map(|l| {
                Ok(LayerOutput {
                    trajectories: cat(&|p| &p.layers[l].trajectories)?,
                    logits: cat(&|p| &p.layers[l].logits)?,
                    anchors: cat(&|p| &p.layers[l].anchors)?,
                })
            })
            .collect::<Result<_>>()?;
        let dense_future = match first.dense_future {
            Some(_) => Some(cat(&|p| p.dense_future.as_ref().expect("every part has one (checked)"))?),
            None => None,
        };
        Ok(ModelOutput { layers, dense_future })
    }
}

/// The scene encoder of one view: agent and map polylines, then transformer layers.
#[derive(Debug, Clone)]
struct SceneEncoder {
    agent_encoder: PolylineEncoder,
    map_encoder: PolylineEncoder,
    map_projection: Linear,
    position: Linear,
    layers: Vec<TransformerLayer>,
    norm: LayerNorm,
    /// Per-channel factors of the agent and map inputs (`ModelConfig::input_scale`), `None` at 1.
    input_factors: Option<(Vec<f32>, Vec<f32>)>,
    /// `ModelConfig::map_type_one_hot`.
    map_type_one_hot: bool,
    /// Map channels the map encoder reads (the first ones): all with
    /// `ModelConfig::map_speed_limit`, else [`LEGACY_MAP_CHANNELS`].
    map_channels: usize,
}

/// The map points with their type id channel replaced by a one-hot of the
/// [`N_MAP_TYPES`] ids, appended after the other channels.
///
/// # Shapes
/// `map [V, S, P, C_m]` -> `[V, S, P, C_m - 1 + N_MAP_TYPES]`
fn map_type_one_hot(map: &Tensor) -> Result<Tensor> {
    use nashformer_scene::token::map_channel as mc;
    let cm = map.dim(D::Minus1)?;
    let ids = Tensor::arange(0u32, N_MAP_TYPES as u32, map.device())?.to_dtype(map.dtype())?;
    let type_id = map.narrow(D::Minus1, mc::TYPE_ID, 1)?;
    let one_hot = type_id.broadcast_eq(&ids)?.to_dtype(map.dtype())?;
    let before = map.narrow(D::Minus1, 0, mc::TYPE_ID)?;
    let after = map.narrow(D::Minus1, mc::TYPE_ID + 1, cm - mc::TYPE_ID - 1)?;
    Ok(Tensor::cat(&[before, after, one_hot], D::Minus1)?)
}

/// The factors that put the metric channels of agent (`ca` channels, history `h`) and map
/// inputs in units of `scale` metres; the other channels keep a factor 1.
fn input_factors(scale: f32, ca: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    use nashformer_scene::token::map_channel as mc;
    let after = ac::TIME_ONE_HOT + h;
    let mut agents = vec![1.0; ca];
    let metric = [ac::X, ac::Y, ac::Z, ac::LENGTH, ac::WIDTH, ac::HEIGHT];
    let kinematic = [ac::after_time::VX, ac::after_time::VY, ac::after_time::AX, ac::after_time::AY];
    for c in metric.into_iter().chain(kinematic.map(|c| after + c)) {
        agents[c] = 1.0 / scale;
    }
    let mut map = vec![1.0; MAP_CHANNELS];
    for c in [mc::X, mc::Y, mc::Z, mc::PREV_X, mc::PREV_Y, mc::SPEED_LIMIT] {
        map[c] = 1.0 / scale;
    }
    (agents, map)
}

impl SceneEncoder {
    fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.hidden;
        let polyline = if cfg.polyline_norm { PolylineEncoder::with_norm } else { PolylineEncoder::new };
        let map_channels = if cfg.map_speed_limit { MAP_CHANNELS } else { LEGACY_MAP_CHANNELS };
        Ok(Self {
            agent_encoder: polyline(cfg.tokenizer.agent_channels(), d, d, vb.pp("agent_encoder"))?,
            map_encoder: polyline(
                if cfg.map_type_one_hot { map_channels - 1 + N_MAP_TYPES } else { map_channels },
                cfg.map_hidden,
                cfg.map_hidden,
                vb.pp("map_encoder"),
            )?,
            map_projection: Linear::new(cfg.map_hidden, d, vb.pp("map_projection"))?,
            position: Linear::new(d, d, vb.pp("position"))?,
            layers: (0..cfg.encoder_layers)
                .map(|i| TransformerLayer::new(d, cfg.n_heads, vb.pp(format!("layers.{i}"))))
                .collect::<Result<_>>()?,
            norm: LayerNorm::new(d, vb.pp("norm"))?,
            map_type_one_hot: cfg.map_type_one_hot,
            map_channels,
            input_factors: (cfg.input_scale != 1.0)
                .then(|| input_factors(cfg.input_scale, cfg.tokenizer.agent_channels(), cfg.tokenizer.n_history)),
        })
    }

    /// # Shapes
    /// returns tokens `[V, N, d]` (agents first, then map segments)
    fn forward(&self, input: &ModelInput, d: usize) -> Result<Tensor> {
        let (v, a, h, ca) = input.agents.dims4()?;
        let (_, s, p, cm) = input.map.dims4()?;
        let (agents_in, map_in) = match &self.input_factors {
            Some((fa, fm)) => (
                input.agents.broadcast_mul(&Tensor::new(fa.as_slice(), input.agents.device())?)?,
                input.map.broadcast_mul(&Tensor::new(fm.as_slice(), input.map.device())?)?,
            ),
            None => (input.agents.clone(), input.map.clone()),
        };
        let (map_in, cm) = match cm > self.map_channels {
            true => (map_in.narrow(D::Minus1, 0, self.map_channels)?, self.map_channels),
            false => (map_in, cm),
        };
        let (map_in, cm) = match self.map_type_one_hot {
            true => (map_type_one_hot(&map_in)?, cm - 1 + N_MAP_TYPES),
            false => (map_in, cm),
        };
        let agents = self
            .agent_encoder
            .forward(&agents_in.reshape((v * a, h, ca))?, &input.agents_valid.reshape((v * a, h))?)?;
        let map = self.map_encoder.forward(&map_in.reshape((v * s, p, cm))?, &input.map_valid.reshape((v * s, p))?)?;
        let map = self.map_projection.forward(&map)?;
        let tokens = Tensor::cat(&[agents.reshape((v, a, d))?, map.reshape((v, s, d))?], 1)?;
        let mut x = (tokens + self.position.forward(&position_embedding(&input.token_xy, d)?)?)?;
        let bias = match &input.local_bias {
            Some(local) => local.broadcast_add(&key_bias(&input.token_mask)?)?,
            None => key_bias(&input.token_mask)?,
        };
        for layer in &self.layers {
            x = layer.forward(&x, Some(&bias))?;
        }
        Ok(self.norm.forward(&x)?)
    }
}

/// One decoder layer: self-attention among the K queries, cross-attention to the scene
/// tokens, attention between the two agents' queries of the same mode, a feed-forward,
/// and the heads.
#[derive(Debug, Clone)]
struct DecoderLayer {
    norm_self: LayerNorm,
    self_attn: MultiHeadAttention,
    norm_cross: LayerNorm,
    cross_attn: MultiHeadAttention,
    norm_pair: LayerNorm,
    pair_attn: MultiHeadAttention,
    norm_ffn: LayerNorm,
    ffn: Mlp,
    trajectory_head: Mlp,
    logit_head: Mlp,
}

impl DecoderLayer {
    fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.hidden;
        let ln = |name: &str| LayerNorm::new(d, vb.pp(name));
        Ok(Self {
            norm_self: ln("norm_self")?,
            self_attn: MultiHeadAttention::new(d, cfg.n_heads, vb.pp("self_attn"))?,
            norm_cross: ln("norm_cross")?,
            cross_attn: MultiHeadAttention::new(d, cfg.n_heads, vb.pp("cross_attn"))?,
            norm_pair: ln("norm_pair")?,
            pair_attn: MultiHeadAttention::new(d, cfg.n_heads, vb.pp("pair_attn"))?,
            norm_ffn: ln("norm_ffn")?,
            ffn: Mlp::new(&[d, 4 * d, d], vb.pp("ffn"))?,
            trajectory_head: Mlp::new(&[d, d, cfg.n_future() * TRAJECTORY_CHANNELS], vb.pp("trajectory_head"))?,
            logit_head: Mlp::new(&[d, d, 1], vb.pp("logit_head"))?,
        })
    }

    /// # Shapes
    /// - `queries`: `[V, K, d]`; `pos`: the anchors' embedding `[V, K, d]`, added to the
    ///   attention queries (and self-attention keys) when given; `tokens`: `[V, N, d]`;
    ///   `token_bias`: `[V, 1, 1, N]` or per query `[V, 1, K, N]`
    /// - returns the updated queries `[V, K, d]`, head outputs `[V, K, F, 7]`, per-view logits `[V, K]`
    fn forward(
        &self,
        queries: &Tensor,
        pos: Option<&Tensor>,
        tokens: &Tensor,
        token_bias: &Tensor,
        n_future: usize,
    ) -> Result<(Tensor, Tensor, Tensor)> {
        let (v, k, d) = queries.dims3()?;
        let with_pos = |h: Tensor| -> Result<Tensor> {
            Ok(match pos {
                Some(p) => (h + p)?,
                None => h,
            })
        };
        let h = self.norm_self.forward(queries)?;
        let hp = with_pos(h.clone())?;
        let q = (queries + self.self_attn.forward_qkv(&hp, &hp, &h, None)?)?;
        let h = with_pos(self.norm_cross.forward(&q)?)?;
        let q = (&q + self.cross_attn.forward(&h, tokens, Some(token_bias))?)?;
        // Pair attention: for each scene and mode, the two agents' queries attend to each other.
        let h = self.norm_pair.forward(&q)?;
        let pairs = h.reshape((v / 2, 2, k, d))?.transpose(1, 2)?.reshape((v / 2 * k, 2, d))?;
        let mixed = self.pair_attn.forward(&pairs, &pairs, None)?;
        let mixed = mixed.reshape((v / 2, k, 2, d))?.transpose(1, 2)?.reshape((v, k, d))?;
        let q = (&q + mixed)?;
        let h = self.norm_ffn.forward(&q)?;
        let q = (&q + self.ffn.forward(&h)?)?;
        let trajectories = self.trajectory_head.forward(&q)?.reshape((v, k, n_future, 7))?;
        let logits = self.logit_head.forward(&q)?.squeeze(D::Minus1)?;
        Ok((q, trajectories, logits))
    }
}

/// The first layer's reference paths from the anchors and each view's own agent's current
/// speed (see [`crate::reference`]).
///
/// # Shapes
/// - `anchors`: `[V, K, 2]`; returns `[V, K, F, 2]`
fn first_reference(input: &ModelInput, anchors: &Tensor, n_future: usize) -> Result<Tensor> {
    let (v, k, _) = anchors.dims3()?;
    let (_, _, h, _) = input.agents.dims4()?;
    let vx = ac::TIME_ONE_HOT + h + ac::after_time::VX;
    let velocity = input.agents.narrow(1, 0, 1)?.narrow(2, h - 1, 1)?.narrow(3, vx, 2)?.flatten_all()?;
    let velocity = velocity.to_vec1::<f32>()?;
    let speeds: Vec<f32> = velocity.chunks(2).map(|c| c[0].hypot(c[1])).collect();
    let paths = reference_paths(&anchors.flatten_all()?.to_vec1::<f32>()?, &speeds, n_future);
    Ok(Tensor::from_vec(paths, (v, k, n_future, 2), anchors.device())?)
}

/// Metres per intention-point unit for each view's own agent, from its current speed in
/// [`ModelInput::target_state`].
///
/// # Shapes
/// - returns `[V, 1, 1]`
fn anchor_scale(input: &ModelInput, unit: IntentionUnit) -> Result<Tensor> {
    let state = input.target_state.flatten_all()?.to_vec1::<f32>()?;
    let scale: Vec<f32> =
        state.chunks(8).map(|s| unit.metres_per_unit(s[0].hypot(s[1]) * crate::input::STATE_SPEED_UNIT)).collect();
    let v = scale.len();
    Ok(Tensor::from_vec(scale, (v, 1, 1), input.target_state.device())?)
}

/// Future steps between the path points by which a query's map segments are chosen (1 s).
const PATH_STRIDE: usize = 10;

/// Per-query cross-attention bias: every agent token, and the `n_segments` map segments
/// nearest the query's path (its centroid's distance to the agent's position or any
/// path point one second apart); other tokens and padding masked.
///
/// # Shapes
/// - `path`: `[V, K, F, 2]` (detached, in the view's frame); returns `[V, 1, K, N]`
fn path_bias(input: &ModelInput, path: &Tensor, n_segments: usize) -> Result<Tensor> {
    let (v, k, f, _) = path.dims4()?;
    let n = input.token_mask.dim(1)?;
    let a = input.agents.dim(1)?;
    let points = path.flatten_all()?.to_vec1::<f32>()?;
    let xy = input.token_xy.flatten_all()?.to_vec1::<f32>()?;
    let mask = input.token_mask.flatten_all()?.to_vec1::<f32>()?;
    let mut bias = vec![crate::layers::NEG as f32; v * k * n];
    let mut order: Vec<(f32, usize)> = Vec::with_capacity(n);
    for view in 0..v {
        let valid = |t: usize| mask[view * n + t] > 0.5;
        for query in 0..k {
            let row = &mut bias[(view * k + query) * n..(view * k + query + 1) * n];
            let walk = &points[(view * k + query) * f * 2..(view * k + query + 1) * f * 2];
            order.clear();
            for t in a..n {
                if !valid(t) {
                    continue;
                }
                let (x, y) = (xy[(view * n + t) * 2], xy[(view * n + t) * 2 + 1]);
                let nearest = (PATH_STRIDE - 1..f)
                    .step_by(PATH_STRIDE)
                    .map(|s| (walk[2 * s] - x).hypot(walk[2 * s + 1] - y))
                    .fold(x.hypot(y), f32::min);
                order.push((nearest, t));
            }
            order.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
            for &(_, t) in order.iter().take(n_segments) {
                row[t] = 0.0;
            }
            for (t, r) in row.iter_mut().enumerate().take(a) {
                if valid(t) {
                    *r = 0.0;
                }
            }
        }
    }
    Ok(Tensor::from_vec(bias, (v, 1, k, n), path.device())?)
}

/// The pair features of every view and query from their current paths
/// ([`pair_features`]).
///
/// # Shapes
/// - `path`: `[V, K, F, 2]` (detached, in each view's frame); returns `[V, K, PAIR_FEATURES]`
/// - `pose`: [`ModelInput::other_pose`] flat, `[V, 4]`
fn pair_tensor(pose: &[f32], path: &Tensor) -> Result<Tensor> {
    let (v, k, f, _) = path.dims4()?;
    let points = path.flatten_all()?.to_vec1::<f32>()?;
    let features = pair_features(&points, pose, k, f);
    Ok(Tensor::from_vec(features, (v, k, PAIR_FEATURES), path.device())?)
}

/// The joint predictor.
#[derive(Debug, Clone)]
pub struct NashFormer {
    cfg: ModelConfig,
    encoder: SceneEncoder,
    fusion: Mlp,
    query_embedding: Mlp,
    decoder: Vec<DecoderLayer>,
    dense_head: Option<Mlp>,
    /// One embedding of the pair features per decoder layer (`DecoderRecipe::pair_features`;
    /// empty without it).
    pair_embedding: Vec<Mlp>,
    /// Each view's anchors: `[2, K, 2]` (agent slot, mode, endpoint x y).
    anchors: Tensor,
}

impl NashFormer {
    /// Builds the model; weights come from `vb` (fresh or a checkpoint). The config
    /// must hold its intention points.
    pub fn new(cfg: &ModelConfig, vb: VarBuilder) -> Result<Self> {
        cfg.check()?;
        if cfg.intention_points.len() != cfg.n_queries {
            return Err(Error::Config {
                field: "intention_points".into(),
                value: format!("{} points", cfg.intention_points.len()),
                reason: format!("the model needs {} (run `nashformer intention-points`)", cfg.n_queries),
            });
        }
        let d = cfg.hidden;
        let mut anchors = Vec::with_capacity(2 * cfg.n_queries * 2);
        for slot in 0..2 {
            for p in &cfg.intention_points {
                anchors.extend_from_slice(&p[2 * slot..2 * slot + 2]);
            }
        }
        let device = vb.device().clone();
        Ok(Self {
            encoder: SceneEncoder::new(cfg, vb.pp("encoder"))?,
            fusion: Mlp::new(
                &[2 * d + 4 + if cfg.decoder.state_context { 8 } else { 0 }, cfg.fusion_hidden, d],
                vb.pp("fusion"),
            )?,
            query_embedding: Mlp::new(&[d, d, d], vb.pp("query_embedding"))?,
            decoder: (0..=cfg.decoder_layers)
                .map(|i| DecoderLayer::new(cfg, vb.pp(format!("decoder.{i}"))))
                .collect::<Result<_>>()?,
            dense_head: cfg
                .dense_future
                .then(|| Mlp::new(&[d, d, cfg.n_future() * 4], vb.pp("dense_head")))
                .transpose()?,
            pair_embedding: match cfg.decoder.pair_features {
                true => (0..=cfg.decoder_layers)
                    .map(|i| Mlp::new(&[PAIR_FEATURES, d, d], vb.pp(format!("pair_embedding.{i}"))))
                    .collect::<Result<_>>()?,
                false => Vec::new(),
            },
            anchors: Tensor::from_vec(anchors, (2, cfg.n_queries, 2), &device)?,
            cfg: cfg.clone(),
        })
    }

    /// The config the model was built with.
    pub fn config(&self) -> &ModelConfig {
        &self.cfg
    }

    /// [`Self::forward`] of slices of the batch on rayon's threads (one slice per thread),
    /// the outputs put back together in scene order: a scene's outputs do not depend on
    /// the other scenes of its batch, so the values are the forward pass's, computed on
    /// every core (candle runs its element-wise operations on one; on a GPU it is the
    /// forward pass). For inference: a training step slices its batch itself and sums the
    /// slices' gradients.
    ///
    /// # Shapes
    /// As [`Self::forward`].
    pub fn forward_parallel(&self, input: &ModelInput) -> Result<ModelOutput> {
        let b = input.batch_size;
        let per = b.div_ceil(rayon::current_num_threads().max(1)).max(1);
        if per >= b || !input.agents.device().is_cpu() {
            return self.forward(input);
        }
        let starts: Vec<usize> = (0..b).step_by(per).collect();
        let parts: Vec<ModelOutput> =
            starts.par_iter().map(|&s| self.forward(&input.scenes(s, per.min(b - s))?)).collect::<Result<_>>()?;
        ModelOutput::cat(&parts)
    }

    /// The forward pass (pure: the same in training and evaluation).
    ///
    /// # Shapes
    /// See [`ModelInput`] (`V = 2B`); returns per layer trajectories `[B, 2, K, F, 7]` and
    /// logits `[B, K]`, and optionally dense futures `[B, 2, A, F, 4]`.
    pub fn forward(&self, input: &ModelInput) -> Result<ModelOutput> {
        let d = self.cfg.hidden;
        let (k, f) = (self.cfg.n_queries, self.cfg.n_future());
        let b = input.batch_size;
        let v = 2 * b;
        let tokens = self.encoder.forward(input, d)?;
        // Cross-agent fusion: each view's target token with the other view's and its pose.
        let own = tokens.narrow(1, 0, 1)?.squeeze(1)?.contiguous()?;
        let swap: Vec<u32> = (0..v as u32).map(|i| i ^ 1).collect();
        let other = own.index_select(&Tensor::new(swap.as_slice(), own.device())?, 0)?;
        let fused = match self.cfg.decoder.state_context {
            true => Tensor::cat(&[&own, &other, &input.other_pose, &input.target_state], D::Minus1)?,
            false => Tensor::cat(&[&own, &other, &input.other_pose], D::Minus1)?,
        };
        let fused = self.fusion.forward(&fused)?;
        // Queries: each view's own anchors, embedded, plus the fused context.
        let mut anchors = self.anchors.unsqueeze(0)?.repeat((b, 1, 1, 1))?.reshape((v, k, 2))?;
        if self.cfg.intention_unit != IntentionUnit::Metres {
            anchors = anchors.broadcast_mul(&anchor_scale(input, self.cfg.intention_unit)?)?;
        }
        let mut queries =
            self.query_embedding.forward(&position_embedding(&anchors, d)?)?.broadcast_add(&fused.unsqueeze(1)?)?;
        let recipe = self.cfg.decoder;
        // The path each query is on: where its map segments are gathered (see
        // `DecoderRecipe::map_along_path`), and, with `anchor_relative`, what it predicts
        // offsets from.
        // Positions and velocities scaled, the spread channels left as they are.
        let output_scale = (recipe.output_scale != 1.0).then(|| {
            let s = recipe.output_scale;
            Tensor::new(&[s, s, 1.0, 1.0, 1.0, s, s], tokens.device())
        });
        let output_scale = output_scale.transpose()?;
        let mut path = match recipe.anchor_relative || recipe.map_along_path > 0 || recipe.pair_features {
            true => Some(first_reference(input, &anchors, f)?),
            false => None,
        };
        let token_bias = key_bias(&input.token_mask)?;
        let mut layers = Vec::with_capacity(self.decoder.len());
        let pose = match recipe.pair_features {
            true => input.other_pose.flatten_all()?.to_vec1::<f32>()?,
            false => Vec::new(),
        };
        for (l, layer) in self.decoder.iter().enumerate() {
            if let (Some(embedding), Some(p)) = (self.pair_embedding.get(l), &path) {
                queries = (queries + embedding.forward(&pair_tensor(&pose, p)?)?)?;
            }
            // With refinement, each layer's attention also sees its anchors' embedding (for
            // the first layer computed again rather than shared with the queries', which
            // would change the order gradients are summed in).
            let pos = match recipe.refine_anchors {
                true => Some(self.query_embedding.forward(&position_embedding(&anchors, d)?)?),
                false => None,
            };
            let bias = match (recipe.map_along_path, &path) {
                (0, _) | (_, None) => token_bias.clone(),
                (m, Some(p)) => path_bias(input, p, m)?,
            };
            let layer_anchors = anchors.reshape((b, 2, k, 2))?;
            let (q, head, view_logits) = layer.forward(&queries, pos.as_ref(), &tokens, &bias, f)?;
            queries = q;
            let head = match &output_scale {
                Some(scale) => head.broadcast_mul(scale)?,
                None => head,
            };
            let trajectories = match (&path, recipe.anchor_relative) {
                (Some(p), true) => {
                    Tensor::cat(&[(head.narrow(D::Minus1, 0, 2)? + p)?, head.narrow(D::Minus1, 2, 5)?], D::Minus1)?
                }
                _ => head,
            };
            let predicted = trajectories.narrow(D::Minus1, 0, 2)?.detach();
            if recipe.refine_anchors {
                anchors = predicted.narrow(2, f - 1, 1)?.squeeze(2)?;
            }
            // Without refinement, relative outputs keep the first reference in every layer.
            if recipe.refine_anchors || !recipe.anchor_relative {
                path = Some(predicted);
            }
            let logits = view_logits.reshape((b, 2, k))?.sum(1)?;
            layers.push(LayerOutput {
                trajectories: trajectories.reshape((b, 2, k, f, 7))?,
                logits,
                anchors: layer_anchors,
            });
        }
        let dense_future = match &self.dense_head {
            Some(head) => {
                let a = input.agents.dim(1)?;
                let agent_tokens = tokens.narrow(1, 0, a)?;
                Some(head.forward(&agent_tokens)?.reshape((b, 2, a, f, 4))?)
            }
            None => None,
        };
        Ok(ModelOutput { layers, dense_future })
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device};

    use super::*;

    /// Two points of types 3 (a lane) and 17 (a stop sign): the id channel leaves, the
    /// other channels keep their order, and the one-hot has a single 1 at the id.
    #[test]
    fn the_map_type_becomes_a_one_hot() {
        use nashformer_scene::token::map_channel as mc;
        let mut rows = vec![0f32; 2 * MAP_CHANNELS];
        for (i, row) in rows.chunks_mut(MAP_CHANNELS).enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = (100 * i + c) as f32;
            }
        }
        rows[mc::TYPE_ID] = 3.0;
        rows[MAP_CHANNELS + mc::TYPE_ID] = 17.0;
        let map = Tensor::from_vec(rows.clone(), (1, 1, 2, MAP_CHANNELS), &Device::Cpu).unwrap();
        let out = map_type_one_hot(&map).unwrap();
        assert_eq!(out.dims(), &[1, 1, 2, MAP_CHANNELS - 1 + N_MAP_TYPES]);
        let out = out.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let width = MAP_CHANNELS - 1 + N_MAP_TYPES;
        for (i, id) in [(0usize, 3usize), (1, 17)] {
            let got = &out[i * width..(i + 1) * width];
            let kept: Vec<f32> =
                (0..MAP_CHANNELS).filter(|&c| c != mc::TYPE_ID).map(|c| rows[i * MAP_CHANNELS + c]).collect();
            assert_eq!(&got[..MAP_CHANNELS - 1], kept.as_slice());
            let mut want = vec![0f32; N_MAP_TYPES];
            want[id] = 1.0;
            assert_eq!(&got[MAP_CHANNELS - 1..], want.as_slice());
        }
    }

    #[test]
    fn input_factors_scale_the_metric_channels_only() {
        use nashformer_scene::token::map_channel as mc;
        let h = 11;
        let ca = ac::TIME_ONE_HOT + h + 8;
        let (agents, map) = input_factors(20.0, ca, h);
        let after = ac::TIME_ONE_HOT + h;
        let scaled: Vec<usize> = (0..ca).filter(|&c| agents[c] != 1.0).collect();
        let mut want = vec![ac::X, ac::Y, ac::Z, ac::LENGTH, ac::WIDTH, ac::HEIGHT];
        want.extend(
            [ac::after_time::VX, ac::after_time::VY, ac::after_time::AX, ac::after_time::AY].map(|c| after + c),
        );
        assert_eq!(scaled, want);
        assert!(scaled.iter().all(|&c| agents[c] == 0.05));
        let scaled: Vec<usize> = (0..MAP_CHANNELS).filter(|&c| map[c] != 1.0).collect();
        assert_eq!(scaled, vec![mc::X, mc::Y, mc::Z, mc::PREV_X, mc::PREV_Y, mc::SPEED_LIMIT]);
    }

    /// Two agents and four segments (the last padding); query 0 drives along +x to 80 m,
    /// query 1 along +y. Distances worked out by hand from the path points one second
    /// apart (10, 20, ..., 80 m) and the agent's position: for query 0 the segments at
    /// (10, 0) and (50, 0) lie on the path (0 m) and (10, 30) is 30 m off; for query 1,
    /// (10, 0) is 10 m from the agent, (10, 30) 10 m from (0, 30), (50, 0) 50 m away.
    #[test]
    fn each_query_sees_the_agents_and_the_segments_nearest_its_path() {
        let dev = Device::Cpu;
        let (v, a, s, f) = (2, 2, 4, 80);
        let n = a + s;
        let xy: Vec<f32> = [[0.0, 0.0], [5.0, 5.0], [10.0, 0.0], [50.0, 0.0], [10.0, 30.0], [0.0, -3.0]]
            .iter()
            .flatten()
            .copied()
            .collect();
        let mask = [1f32, 1.0, 1.0, 1.0, 1.0, 0.0];
        let zeros = |shape: &[usize]| Tensor::zeros(shape, DType::F32, &dev).unwrap();
        let input = ModelInput {
            batch_size: 1,
            agents: zeros(&[v, a, 1, 1]),
            agents_valid: zeros(&[v, a, 1]),
            map: zeros(&[v, s, 1, 1]),
            map_valid: zeros(&[v, s, 1]),
            token_mask: Tensor::from_vec([mask, mask].concat(), (v, n), &dev).unwrap(),
            token_xy: Tensor::from_vec([xy.clone(), xy].concat(), (v, n, 2), &dev).unwrap(),
            local_bias: None,
            other_pose: zeros(&[v, 4]),
            target_state: zeros(&[v, 8]),
        };
        let mut path = Vec::new();
        for _view in 0..v {
            for axis in 0..2 {
                for t in 1..=f {
                    let d = t as f32;
                    path.extend(if axis == 0 { [d, 0.0] } else { [0.0, d] });
                }
            }
        }
        let path = Tensor::from_vec(path, (v, 2, f, 2), &dev).unwrap();
        let bias = path_bias(&input, &path, 2).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let open = |row: &[f32]| row.iter().map(|&b| b == 0.0).collect::<Vec<_>>();
        for view in 0..v {
            let rows = &bias[view * 2 * n..(view + 1) * 2 * n];
            assert_eq!(open(&rows[..n]), [true, true, true, true, false, false], "query 0");
            assert_eq!(open(&rows[n..]), [true, true, true, false, true, false], "query 1");
        }
    }
}
