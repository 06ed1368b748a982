//! The sizes of an ablation study: how much data, how long each model trains.

use anyhow::bail;
use nashformer_train::config::{DEFAULT_BANDWIDTH, DEFAULT_GAMMA, DEFAULT_MIN_MASS, DEFAULT_RHO};
use serde::{Deserialize, Serialize};

/// Everything the study's stages are sized by; saved as `DIR/plan.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// What the plan is called in the report (`demo`, `demo --quick`, `ablation`).
    pub name: String,
    /// The predictor preset (`tiny`, `small`, `paper`).
    pub preset: String,
    /// Joint motion queries K (the preset's value is replaced).
    pub n_queries: usize,
    /// Generated scenes per split.
    pub train_scenes: u64,
    /// Validation scenes (scored during training).
    pub val_scenes: u64,
    /// Held-out test scenes (the report's numbers).
    pub test_scenes: u64,
    /// Seed of the data (splits use seed, seed + 1, seed + 2) and of both predictors.
    pub seed: u64,
    /// Utility-model optimiser steps.
    pub utility_steps: usize,
    /// Predictor optimiser steps (the same for both predictors).
    pub predictor_steps: usize,
    /// The game-aware predictor's steps with the coverage loss: it branches from the base
    /// predictor's run at step `predictor_steps - game_steps` (the same weights, optimizer
    /// state and data order up to there) and both continue to `predictor_steps`, the base
    /// without the coverage loss and the game-aware one with it; the paper's two stages (a
    /// base predictor first, then the coverage loss) with the same steps for both. `None`
    /// (plans written before it) trains the game-aware predictor from scratch.
    #[serde(default)]
    pub game_steps: Option<usize>,
    /// Scenes per predictor step.
    pub batch_size: usize,
    /// Peak learning rate of the predictors.
    pub learning_rate: f64,
    /// Weight of the coverage loss in the game-aware predictor (the paper's 10).
    pub gamma: f64,
    /// Mean Shift bandwidth (m), for the coverage loss and the equilibrium labels.
    pub bandwidth: f32,
    /// Temperature of the target histogram `q* = softmax(rho A_m)` over the equilibria's
    /// cumulative advantages.
    pub rho: f32,
    /// How the advantages enter `q*` (per-scene standardized by default).
    pub scale: nashformer_game::AdvantageScale,
    /// The least share of a predictor's probability an equilibrium must hold, in the
    /// coverage loss and the equilibrium labels (`GameConfig::min_mass`). A plan without
    /// it (written before it existed) reads 0: every mode Mean Shift finds.
    #[serde(default)]
    pub min_mass: f32,
    /// Validate every this many steps.
    pub validate_every: usize,
    /// Test scenes drawn with their chosen modes.
    pub n_pictures: usize,
    /// Predictors of each kind, trained from seeds `seed`, `seed + 1`, ... on the same data
    /// and utility model; the report gives each cell's mean and standard deviation over
    /// them, and a claim needs a difference beyond both spreads. A plan without it reads 1.
    #[serde(default = "one")]
    pub seeds: usize,
}

fn one() -> usize {
    1
}

impl Plan {
    /// `nashformer demo`: about 9 to 11 minutes on 2 CPU cores (9 min 10 s measured, docs/results.md); `--seeds 3` about three times that.
    pub fn demo() -> Self {
        Self {
            name: "demo".into(),
            preset: "tiny".into(),
            n_queries: 32,
            train_scenes: 8000,
            val_scenes: 150,
            test_scenes: 300,
            seed: 0,
            utility_steps: 300,
            predictor_steps: 11000,
            game_steps: Some(500),
            batch_size: 8,
            learning_rate: 3e-3,
            gamma: DEFAULT_GAMMA,
            bandwidth: DEFAULT_BANDWIDTH,
            rho: DEFAULT_RHO,
            scale: nashformer_game::AdvantageScale::Standardized,
            min_mass: DEFAULT_MIN_MASS,
            validate_every: 1000,
            n_pictures: 3,
            seeds: 1,
        }
    }

    /// `nashformer demo --quick`: under a minute on 2 CPU cores (23 s measured), for smoke tests.
    pub fn quick() -> Self {
        Self {
            name: "demo --quick".into(),
            train_scenes: 500,
            val_scenes: 50,
            test_scenes: 100,
            utility_steps: 100,
            predictor_steps: 250,
            game_steps: Some(50),
            validate_every: 125,
            ..Self::demo()
        }
    }

    /// `nashformer experiment ablation --preset NAME`: the same study, longer and larger.
    pub fn ablation(preset: &str) -> anyhow::Result<Self> {
        nashformer_model::ModelConfig::preset(preset)?;
        let n_queries = match preset {
            "paper" => 100,
            _ => 64,
        };
        Ok(Self {
            name: "ablation".into(),
            preset: preset.into(),
            n_queries,
            train_scenes: 8000,
            val_scenes: 300,
            test_scenes: 1000,
            utility_steps: 600,
            predictor_steps: 4000,
            game_steps: Some(1000),
            // 3e-3 is measured for `tiny` only (docs/model.md); the larger presets keep 1e-3.
            learning_rate: 1e-3,
            validate_every: 500,
            n_pictures: 4,
            ..Self::demo()
        })
    }

    /// The step at which the game-aware predictor branches from the base predictor's run
    /// (`predictor_steps - game_steps`), or `None` when it is trained from scratch.
    pub fn branch_step(&self) -> Option<usize> {
        self.game_steps.map(|g| self.predictor_steps.saturating_sub(g))
    }

    /// Checks the sizes, naming the first that is wrong.
    pub fn check(&self) -> anyhow::Result<()> {
        for (field, v) in [
            ("n_queries", self.n_queries as u64),
            ("train_scenes", self.train_scenes),
            ("val_scenes", self.val_scenes),
            ("test_scenes", self.test_scenes),
            ("utility_steps", self.utility_steps as u64),
            ("predictor_steps", self.predictor_steps as u64),
            ("batch_size", self.batch_size as u64),
            ("seeds", self.seeds as u64),
        ] {
            if v == 0 {
                bail!("plan: {field} must be at least 1");
            }
        }
        if let Some(g) = self.game_steps {
            if g == 0 || g >= self.predictor_steps {
                bail!(
                    "plan: game_steps = {g} must be at least 1 and below predictor_steps = {} (the steps before it are shared)",
                    self.predictor_steps
                );
            }
        }
        if self.n_queries < 6 {
            bail!("plan: n_queries = {} but the study chooses 6 joint modes", self.n_queries);
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            bail!("plan: learning_rate = {} must be positive", self.learning_rate);
        }
        if !(self.gamma > 0.0 && self.gamma.is_finite()) {
            bail!("plan: gamma = {} must be positive (the game-aware model needs the coverage loss)", self.gamma);
        }
        if !(self.bandwidth > 0.0 && self.bandwidth.is_finite()) {
            bail!("plan: bandwidth = {} must be positive", self.bandwidth);
        }
        if !(0.0..=1.0).contains(&self.min_mass) {
            bail!("plan: min_mass = {} must be a share of probability in [0, 1]", self.min_mass);
        }
        if !(self.rho > 0.0 && self.rho.is_finite()) {
            bail!("plan: rho = {} must be positive", self.rho);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_check_and_rules_name_the_field() {
        Plan::demo().check().unwrap();
        Plan::quick().check().unwrap();
        Plan::ablation("small").unwrap().check().unwrap();
        assert!(Plan::ablation("huge").is_err());
        let bad = Plan { test_scenes: 0, ..Plan::quick() };
        assert!(bad.check().unwrap_err().to_string().contains("test_scenes"));
        let few = Plan { n_queries: 4, ..Plan::quick() };
        assert!(few.check().unwrap_err().to_string().contains("n_queries"));
        let all_game = Plan { game_steps: Some(250), ..Plan::quick() };
        assert!(all_game.check().unwrap_err().to_string().contains("game_steps"));
        let no_game = Plan { gamma: 0.0, ..Plan::quick() };
        assert!(no_game.check().unwrap_err().to_string().contains("gamma"));
        for m in [-0.1, 1.5, f32::NAN] {
            let pruned = Plan { min_mass: m, ..Plan::quick() };
            assert!(pruned.check().unwrap_err().to_string().contains("min_mass"), "{m}");
        }
    }

    #[test]
    fn a_plan_written_before_min_mass_keeps_every_equilibrium() {
        let mut json = serde_json::to_value(Plan::demo()).unwrap();
        json.as_object_mut().unwrap().remove("min_mass");
        let old: Plan = serde_json::from_value(json).unwrap();
        assert_eq!(old, Plan { min_mass: 0.0, ..Plan::demo() });
        assert_eq!(Plan::demo().min_mass, DEFAULT_MIN_MASS);
    }
}
