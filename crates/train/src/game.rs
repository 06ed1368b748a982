//! The coverage loss in training (DESIGN 5.3): Mean Shift on the earlier decoder layers'
//! joint samples (detached, scored by the frozen utility model), nearest-LNE labels for
//! the final layer's samples, and `KL(q || q*)` on the final mode logits.

use candle_core::{Device, Tensor};
use nashformer_game::{
    coverage_loss, cumulative_advantages_every, keep_heavy_modes, nearest_modes, target_histogram, MeanShift,
    MeanShiftResult, PredictedHistogram, UtilityModel,
};
use nashformer_model::ModelOutput;
use nashformer_scene::{Batch, Scenario};
use rayon::prelude::*;

use crate::config::GameConfig;
use crate::evaluation::predictions::{probabilities, world_paths, JointPath};

/// The frozen utility model and the Mean Shift settings.
pub struct GameModule {
    utility: UtilityModel,
    mean_shift: MeanShift,
    /// The settings.
    pub cfg: GameConfig,
}

/// Scene-weighted means over batches of the coverage KL and of the equilibria per scene.
#[derive(Debug, Default, Clone, Copy)]
pub struct GameMeans {
    kl_sum: f64,
    equilibria_sum: f64,
    n_scenes: usize,
}

impl GameMeans {
    /// Adds a batch of `scenes`.
    pub fn add(
        &mut self,
        coverage: &GameModule,
        out: &ModelOutput,
        batch: &Batch,
        scenes: &[(&Scenario, [usize; 2])],
    ) -> anyhow::Result<()> {
        let (kl, equilibria) = coverage.loss_and_modes(out, batch, scenes)?;
        let n = scenes.len() as f64;
        self.kl_sum += f64::from(kl.to_scalar::<f32>()?) * n;
        self.equilibria_sum += equilibria * n;
        self.n_scenes += scenes.len();
        Ok(())
    }

    /// The mean KL(q || q*), if any scene was added.
    pub fn kl(&self) -> Option<f64> {
        (self.n_scenes > 0).then(|| self.kl_sum / self.n_scenes as f64)
    }

    /// The mean number of equilibria per scene, if any scene was added.
    pub fn equilibria(&self) -> Option<f64> {
        (self.n_scenes > 0).then(|| self.equilibria_sum / self.n_scenes as f64)
    }
}

/// The `[K, 2, T, 2]` values of K joint paths, flattened.
pub fn flatten(paths: &[JointPath]) -> Vec<f32> {
    paths.iter().flat_map(|p| p.iter().flat_map(|a| a.iter().flatten().copied())).collect()
}

impl GameModule {
    /// Loads the utility model named by the config onto the CPU, whatever device the
    /// predictor is on: it scores each scene's detached candidates on CPU tensors, scenes
    /// in parallel; only the KL is built on the logits' device.
    pub fn load(cfg: &GameConfig) -> anyhow::Result<Self> {
        let (utility, _) = crate::utility::load_utility(&cfg.utility, &Device::Cpu)?;
        Ok(Self { utility, mean_shift: MeanShift::params(cfg.bandwidth).check()?, cfg: cfg.clone() })
    }

    /// The equilibria of K joint candidates of one scene (world frame, every future step):
    /// their cumulative advantages under the utility model (from every `score_every`-th
    /// step), then Mean Shift, then (with `min_mass` > 0) only the modes holding that share
    /// of the candidates' `probabilities` (`[K]`, the predictor's).
    pub fn equilibria(
        &self,
        scenario: &Scenario,
        pair: [usize; 2],
        candidates: &[JointPath],
        probabilities: &[f32],
    ) -> anyhow::Result<MeanShiftResult> {
        Ok(self.scored_equilibria(scenario, pair, candidates, probabilities)?.1)
    }

    /// [`GameModule::equilibria`] with the candidates' cumulative advantages, `[K]`, first.
    pub fn scored_equilibria(
        &self,
        scenario: &Scenario,
        pair: [usize; 2],
        candidates: &[JointPath],
        probabilities: &[f32],
    ) -> anyhow::Result<(Vec<f32>, MeanShiftResult)> {
        let every = self.cfg.score_every;
        let scores = cumulative_advantages_every(&self.utility, scenario, pair, candidates, 0.1, every, &Device::Cpu)?;
        let n_steps = candidates.first().map_or(0, |c| c[0].len());
        let flat = flatten(candidates);
        let mut fit = self.mean_shift.fit_weighted(&flat, &scores, self.cfg.kernel, 2, n_steps)?;
        if self.cfg.min_mass > 0.0 {
            fit = keep_heavy_modes(fit, probabilities, self.cfg.min_mass, &flat, 2, n_steps)?;
        }
        Ok((scores, fit))
    }

    /// `L_cov` of a batch (mean over scenes).
    pub fn loss(&self, out: &ModelOutput, batch: &Batch, scenes: &[(&Scenario, [usize; 2])]) -> anyhow::Result<Tensor> {
        Ok(self.loss_and_modes(out, batch, scenes)?.0)
    }

    /// `L_cov` of a batch and the mean number of equilibria Mean Shift found per scene.
    pub fn loss_and_modes(
        &self,
        out: &ModelOutput,
        batch: &Batch,
        scenes: &[(&Scenario, [usize; 2])],
    ) -> anyhow::Result<(Tensor, f64)> {
        let mut n_modes = 0usize;
        let earlier = candidate_layers(&out.layers, self.cfg.candidate_layers);
        let final_layer = out.prediction();
        let per_layer: Vec<Vec<Vec<JointPath>>> =
            earlier.iter().map(|l| world_paths(batch, &l.trajectories)).collect::<anyhow::Result<_>>()?;
        // Each candidate's probability within its layer (the pruning reads them as shares
        // of their sum, so the layers weigh alike).
        let layer_probabilities: Vec<Vec<Vec<f32>>> =
            earlier.iter().map(|l| probabilities(&l.logits)).collect::<anyhow::Result<_>>()?;
        let finals = world_paths(batch, &final_layer.trajectories)?;
        let f = batch.n_future;
        // Scenes are independent: score them in parallel (results in scene order).
        let fits: Vec<(Vec<usize>, Vec<f32>, usize)> = scenes
            .par_iter()
            .enumerate()
            .map(|(s, (scenario, pair))| -> anyhow::Result<_> {
                let candidates: Vec<JointPath> = per_layer.iter().flat_map(|l| l[s].iter().cloned()).collect();
                let probabilities: Vec<f32> = layer_probabilities.iter().flat_map(|l| l[s].iter().copied()).collect();
                let fit = self.equilibria(scenario, *pair, &candidates, &probabilities)?;
                let mode_scores: Vec<f32> = fit.modes.iter().map(|m| m.score).collect();
                let labels = nearest_modes(&fit.modes, &flatten(&finals[s]), 2, f)?;
                Ok((labels, target_histogram(&self.cfg.scale.apply(&mode_scores), self.cfg.rho), fit.modes.len()))
            })
            .collect::<anyhow::Result<_>>()?;
        let (mut labels, mut targets) = (Vec::new(), Vec::new());
        for (l, t, m) in fits {
            labels.push(l);
            targets.push(t);
            n_modes += m;
        }
        let loss = coverage_loss(&final_layer.logits, &labels, &targets, PredictedHistogram::SummedProbabilities)?;
        Ok((loss, n_modes as f64 / scenes.len().max(1) as f64))
    }
}

/// The layers whose outputs are Mean Shift's candidates: the last `n` of those before the
/// final one (every one of them for `n = 0` or more than there are), or the final layer
/// of a decoder that has no other.
pub fn candidate_layers<T>(layers: &[T], n: usize) -> &[T] {
    let earlier = layers.len().saturating_sub(1);
    if earlier == 0 {
        return layers;
    }
    let take = if n == 0 { earlier } else { n.min(earlier) };
    &layers[earlier - take..earlier]
}

#[cfg(test)]
mod tests {
    use super::candidate_layers;

    #[test]
    fn candidates_come_from_the_layers_before_the_final_one() {
        let layers = [0, 1, 2, 3];
        assert_eq!(candidate_layers(&layers, 1), &[2]);
        assert_eq!(candidate_layers(&layers, 2), &[1, 2]);
        assert_eq!(candidate_layers(&layers, 0), &[0, 1, 2]);
        assert_eq!(candidate_layers(&layers, 9), &[0, 1, 2]);
        // A decoder of one layer scores its final layer's outputs.
        assert_eq!(candidate_layers(&layers[..1], 1), &[0]);
        assert_eq!(candidate_layers(&layers[..2], 0), &[0]);
    }
}
