//! The training configuration, saved next to the weights.

use anyhow::bail;
use nashformer_losses::LossConfig;
use nashformer_model::ModelConfig;
use serde::{Deserialize, Serialize};

/// The `tiny` preset's peak learning rate.
pub const TINY_LEARNING_RATE: f64 = 3e-3;

/// The `tiny` preset's weight average: about the last 3 % of the steps done
/// (`OptimConfig::average_fraction`; measured in docs/model.md).
pub const TINY_AVERAGE_FRACTION: f64 = 0.03;

/// The coverage loss's default weight gamma (the paper's 10).
pub const DEFAULT_GAMMA: f64 = 10.0;

/// The default Mean Shift bandwidth (m), for the coverage loss and the equilibrium labels.
pub const DEFAULT_BANDWIDTH: f32 = 10.0;

/// The default least share of the predictor's probability an equilibrium must hold
/// (`GameConfig::min_mass`; docs/game.md: with it the equilibria per scene fall from 8.5
/// to 2.2 for 2.05 true outcomes).
pub const DEFAULT_MIN_MASS: f32 = 0.05;

/// The default temperature rho of the coverage loss's target `q* = softmax(rho z_m)` over
/// the equilibria's standardised advantages (`GameConfig::rho`; docs/game.md: with the
/// equilibria pruned by `min_mass`, rho = 0.1 costs the game-aware predictor +2 % minADE
/// for +24 % N_modes over three seeds, where rho = 1 cost +33 % for +8 %).
pub const DEFAULT_RHO: f32 = 0.1;

/// The temperature eq. 14 is written with (DESIGN 5.3), which a config without the key
/// (written before [`DEFAULT_RHO`] changed) reads, as it was trained; `analyze`'s default.
pub const LITERAL_RHO: f32 = 1.0;

/// Optimiser and schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimConfig {
    /// Peak learning rate. By default, 1e-3 ([`TINY_LEARNING_RATE`] in the `tiny` preset).
    pub learning_rate: f64,
    /// AdamW weight decay. By default, 0.01.
    pub weight_decay: f64,
    /// Linear warm-up steps. By default, 50.
    pub warmup_steps: usize,
    /// Steps at which the learning rate is multiplied by `decay_factor`. By default, none.
    pub decay_steps: Vec<usize>,
    /// Step decay factor. By default, 0.5.
    pub decay_factor: f64,
    /// Global gradient-norm clip (0: none). By default, 1.0.
    pub grad_clip: f64,
    /// Scenes per batch. By default, 8.
    pub batch_size: usize,
    /// Scenes per micro-batch: each batch is cut into micro-batches of this many scenes
    /// whose gradients are computed in parallel, one per core, and summed in order (the
    /// same result on any number of cores; the step's gradient is the scene-weighted mean
    /// of theirs). On a GPU, set it to `batch_size`. By default, 2.
    pub micro_batch: usize,
    /// Optimiser steps in the run. By default, 500.
    pub steps: usize,
    /// Log every this many steps. By default, 10.
    pub log_every: usize,
    /// Validate every this many steps (0: only at the end). By default, 100.
    pub validate_every: usize,
    /// Checkpoint every this many steps (and at the end). By default, 100.
    pub checkpoint_every: usize,
    /// Stream the training files through a seeded shuffle buffer of this many scenes
    /// instead of holding them all in memory (0: load them all and draw each epoch as a
    /// seeded permutation). By default, 0.
    pub shuffle_buffer: usize,
    /// Keep a moving average of the weights over about this share of the steps done
    /// (polynomial-decay averaging, `AdamW::with_average`: at step 8,000 and 0.03 about
    /// the last 240 steps, at step 900 about the last 27) and validate, evaluate and
    /// predict with it; training itself runs on the weights as they are. 0: none. By
    /// default, 0 ([`TINY_AVERAGE_FRACTION`] in the `tiny` preset).
    pub average_fraction: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            learning_rate: 1e-3,
            weight_decay: 0.01,
            warmup_steps: 50,
            decay_steps: Vec::new(),
            decay_factor: 0.5,
            grad_clip: 1.0,
            batch_size: 8,
            micro_batch: 2,
            steps: 500,
            log_every: 10,
            validate_every: 100,
            checkpoint_every: 100,
            shuffle_buffer: 0,
            average_fraction: 0.0,
        }
    }
}

impl OptimConfig {
    /// The learning rate of step `step` (1-based): linear warm-up, then step decay.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        let warm = if self.warmup_steps > 0 { (step as f64 / self.warmup_steps as f64).min(1.0) } else { 1.0 };
        let decays = self.decay_steps.iter().filter(|&&s| step > s).count();
        self.learning_rate * warm * self.decay_factor.powi(decays as i32)
    }
}

/// Everything a run is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The model.
    pub model: ModelConfig,
    /// The losses.
    #[serde(default)]
    pub loss: LossConfig,
    /// The optimiser and schedule.
    #[serde(default)]
    pub optim: OptimConfig,
    /// Seed of the weights' initialisation and of the data order.
    #[serde(default)]
    pub seed: u64,
    /// The game-theoretic coverage loss, when a utility model is given.
    #[serde(default)]
    pub game: Option<GameConfig>,
}

/// The coverage loss of the game module (DESIGN 5.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GameConfig {
    /// A frozen utility model from `train-utility`.
    pub utility: std::path::PathBuf,
    /// Weight of L_cov (10 in the paper; 0 only measures it).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Mean Shift bandwidth (m).
    #[serde(default = "default_bandwidth")]
    pub bandwidth: f32,
    /// Temperature of the target histogram, `q* = softmax(rho A_m)`: [`DEFAULT_RHO`] for
    /// new configs ([`GameConfig::new`]); a config without the key reads [`LITERAL_RHO`].
    #[serde(default = "literal_rho")]
    pub rho: f32,
    /// How the equilibria's advantages enter `q*`: `standardized` per scene (the default)
    /// or `raw` (eq. 14 literally, one-hot in practice; see docs/game.md).
    #[serde(default)]
    pub scale: nashformer_game::AdvantageScale,
    /// What weights a candidate inside Mean Shift's window: `advantages` (eq. 12 as
    /// written, the default; a config without the key reads it), `standardized` or `flat`
    /// ([`nashformer_game::KernelWeights`]).
    #[serde(default)]
    pub kernel: nashformer_game::KernelWeights,
    /// Keep only the equilibria whose members hold at least this share of the predictor's
    /// probability, the rest relabelled to their nearest kept one
    /// ([`nashformer_game::keep_heavy_modes`]); 0 keeps every mode Mean Shift finds.
    /// [`DEFAULT_MIN_MASS`] for new configs ([`GameConfig::new`]); a config without the key
    /// (written before it existed) reads 0, as it was trained.
    #[serde(default)]
    pub min_mass: f32,
    /// Score the candidates' cumulative advantages from every this many steps, each scored
    /// step standing for that many ([`nashformer_game::cumulative_advantages_every`]); 1,
    /// the default, sums every step (eq. 11 as written). Cheaper above 1, but not the same
    /// training: docs/game.md measures 5 against 1.
    #[serde(default = "one")]
    pub score_every: usize,
    /// How many of the decoder's earlier layers (those before the final one, counted back
    /// from it) give Mean Shift its candidates: [`DEFAULT_CANDIDATE_LAYERS`] for new
    /// configs, the layer just before the final one; 0 takes every earlier layer. A config
    /// without the key (written before it existed) reads 0, as it was trained.
    #[serde(default)]
    pub candidate_layers: usize,
}

/// [`GameConfig::candidate_layers`] of new configs: the last layer before the final one,
/// so that Mean Shift scores K candidates a scene however deep the decoder (docs/game.md).
pub const DEFAULT_CANDIDATE_LAYERS: usize = 1;

fn one() -> usize {
    1
}

fn default_gamma() -> f64 {
    DEFAULT_GAMMA
}

fn default_bandwidth() -> f32 {
    DEFAULT_BANDWIDTH
}

fn literal_rho() -> f32 {
    LITERAL_RHO
}

impl GameConfig {
    /// The coverage loss with the frozen utility model in `utility` and the defaults:
    /// [`DEFAULT_GAMMA`], [`DEFAULT_BANDWIDTH`], [`DEFAULT_RHO`], standardized advantages,
    /// eq. 12's window weights, [`DEFAULT_MIN_MASS`], every step scored, the candidates of
    /// [`DEFAULT_CANDIDATE_LAYERS`] layer(s).
    pub fn new(utility: impl Into<std::path::PathBuf>) -> Self {
        Self {
            utility: utility.into(),
            gamma: DEFAULT_GAMMA,
            bandwidth: DEFAULT_BANDWIDTH,
            rho: DEFAULT_RHO,
            scale: Default::default(),
            kernel: Default::default(),
            min_mass: DEFAULT_MIN_MASS,
            score_every: 1,
            candidate_layers: DEFAULT_CANDIDATE_LAYERS,
        }
    }

    /// Checks every value, naming the first that is wrong (`game.gamma`, ...).
    pub fn check(&self) -> anyhow::Result<()> {
        if !(self.gamma.is_finite() && self.gamma >= 0.0) {
            bail!("invalid train config game.gamma = {}: must be a finite weight >= 0 (0 only measures the coverage loss)", self.gamma);
        }
        if !(self.bandwidth.is_finite() && self.bandwidth > 0.0) {
            bail!("invalid train config game.bandwidth = {}: must be a positive number of metres", self.bandwidth);
        }
        if !(self.rho.is_finite() && self.rho > 0.0) {
            bail!("invalid train config game.rho = {}: must be a positive number", self.rho);
        }
        if !(0.0..=1.0).contains(&self.min_mass) {
            bail!("invalid train config game.min_mass = {}: must be a share of probability in [0, 1]", self.min_mass);
        }
        if !(1..=80).contains(&self.score_every) {
            bail!(
                "invalid train config game.score_every = {}: must be 1 to 80 steps between scored steps",
                self.score_every
            );
        }
        Ok(())
    }
}

impl TrainConfig {
    /// A preset model with default training settings; the `tiny` preset trains at a peak
    /// learning rate of 3e-3 (measured against 1e-3 in docs/model.md), the others at the
    /// default 1e-3.
    pub fn preset(name: &str) -> anyhow::Result<Self> {
        let tiny = name == "tiny";
        let learning_rate = if tiny { TINY_LEARNING_RATE } else { OptimConfig::default().learning_rate };
        let average_fraction = if tiny { TINY_AVERAGE_FRACTION } else { OptimConfig::default().average_fraction };
        Ok(Self {
            model: ModelConfig::preset(name)?,
            game: None,
            loss: LossConfig::default(),
            optim: OptimConfig { learning_rate, average_fraction, ..OptimConfig::default() },
            seed: 0,
        })
    }

    /// Checks every value, naming the first that is wrong.
    pub fn check(&self) -> anyhow::Result<()> {
        self.model.check()?;
        let o = &self.optim;
        let positive = |name: &str, v: f64| -> anyhow::Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("invalid train config optim.{name} = {v}: must be a positive number");
            }
            Ok(())
        };
        positive("learning_rate", o.learning_rate)?;
        positive("decay_factor", o.decay_factor)?;
        if !(o.weight_decay.is_finite() && o.weight_decay >= 0.0) {
            bail!("invalid train config optim.weight_decay = {}: must be >= 0", o.weight_decay);
        }
        if !(0.0..=1.0).contains(&o.average_fraction) {
            bail!(
                "invalid train config optim.average_fraction = {}: must be a share of the steps in [0, 1] (0: no weight average)",
                o.average_fraction
            );
        }
        if !(o.grad_clip.is_finite() && o.grad_clip >= 0.0) {
            bail!("invalid train config optim.grad_clip = {}: must be >= 0 (0 disables clipping)", o.grad_clip);
        }
        for (name, v) in [
            ("batch_size", o.batch_size),
            ("micro_batch", o.micro_batch),
            ("steps", o.steps),
            ("log_every", o.log_every),
            ("checkpoint_every", o.checkpoint_every),
        ] {
            if v == 0 {
                bail!("invalid train config optim.{name} = 0: must be at least 1");
            }
        }
        for (name, v) in [("alpha", self.loss.alpha), ("beta", self.loss.beta), ("velocity", self.loss.velocity)] {
            if !(v.is_finite() && v >= 0.0) {
                bail!("invalid train config loss.{name} = {v}: must be a finite weight >= 0");
            }
        }
        if let Some(game) = &self.game {
            game.check()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_game(edit: impl FnOnce(&mut GameConfig)) -> TrainConfig {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        let mut game = GameConfig::new("utility");
        edit(&mut game);
        cfg.game = Some(game);
        cfg
    }

    #[test]
    fn the_game_settings_are_checked_and_named() {
        with_game(|_| {}).check().unwrap();
        with_game(|g| g.gamma = 0.0).check().unwrap();
        for (field, edit) in [
            ("game.gamma", Box::new(|g: &mut GameConfig| g.gamma = f64::NAN) as Box<dyn Fn(&mut GameConfig)>),
            ("game.gamma", Box::new(|g: &mut GameConfig| g.gamma = -1.0)),
            ("game.gamma", Box::new(|g: &mut GameConfig| g.gamma = f64::INFINITY)),
            ("game.bandwidth", Box::new(|g: &mut GameConfig| g.bandwidth = f32::NAN)),
            ("game.bandwidth", Box::new(|g: &mut GameConfig| g.bandwidth = 0.0)),
            ("game.bandwidth", Box::new(|g: &mut GameConfig| g.bandwidth = -3.0)),
            ("game.rho", Box::new(|g: &mut GameConfig| g.rho = f32::NAN)),
            ("game.rho", Box::new(|g: &mut GameConfig| g.rho = -1.0)),
            ("game.rho", Box::new(|g: &mut GameConfig| g.rho = 0.0)),
            ("game.min_mass", Box::new(|g: &mut GameConfig| g.min_mass = -0.1)),
            ("game.min_mass", Box::new(|g: &mut GameConfig| g.min_mass = 1.5)),
            ("game.min_mass", Box::new(|g: &mut GameConfig| g.min_mass = f32::NAN)),
            ("game.score_every", Box::new(|g: &mut GameConfig| g.score_every = 0)),
            ("game.score_every", Box::new(|g: &mut GameConfig| g.score_every = 81)),
        ] {
            let err = with_game(|g| edit(g)).check().unwrap_err().to_string();
            assert!(err.contains(&format!("{field} = ")), "{field}: {err}");
        }
    }

    #[test]
    fn a_game_config_without_optional_keys_gets_the_defaults() {
        let game: GameConfig = serde_json::from_str(r#"{"utility": "u"}"#).unwrap();
        // Every mode kept and eq. 14's rho: a config written before `min_mass` existed (and
        // before rho's default changed) reads as it trained.
        assert_eq!(game, GameConfig { min_mass: 0.0, rho: LITERAL_RHO, candidate_layers: 0, ..GameConfig::new("u") });
        assert_eq!((game.gamma, game.bandwidth, game.rho), (DEFAULT_GAMMA, DEFAULT_BANDWIDTH, LITERAL_RHO));
        assert_eq!(GameConfig::new("u").rho, DEFAULT_RHO);
        assert_eq!(GameConfig::new("u").min_mass, DEFAULT_MIN_MASS);
        assert_eq!((game.score_every, GameConfig::new("u").score_every), (1, 1));
        assert_eq!(GameConfig::new("u").candidate_layers, DEFAULT_CANDIDATE_LAYERS);
    }
}
