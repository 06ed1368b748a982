//! What weights a candidate inside Mean Shift's window: eq. 12's Boltzmann weights of the
//! raw cumulative advantages, of the scene's standardised ones, or none (flat).

use serde::{Deserialize, Serialize};

use super::{lexicographic, MeanShift, MeanShiftResult};
use crate::error::Result;

/// The weight of candidate k inside a window: `exp(s_k - max s)` of these scores `s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelWeights {
    /// The raw cumulative advantages (eq. 12 as written). On a learned predictor's
    /// samples they differ by 1e4 to 1e5, so the weights are one-hot and each mode's
    /// trajectory is its best member's (docs/game.md). This is the default.
    #[default]
    Advantages,
    /// The scene's advantages standardised, `(A_k - mean) / std` over its K candidates
    /// (all 0 when they are equal): the best candidate weighs a few times more than an
    /// average one, not infinitely more.
    Standardized,
    /// Every candidate weighs 1: plain flat-kernel Mean Shift; the advantages only rank
    /// the modes.
    Flat,
}

impl KernelWeights {
    /// The scores that go into the kernel for these raw advantages.
    pub fn kernel_scores(self, advantages: &[f32]) -> Vec<f32> {
        match self {
            KernelWeights::Advantages => advantages.to_vec(),
            KernelWeights::Flat => vec![0.0; advantages.len()],
            KernelWeights::Standardized => crate::AdvantageScale::Standardized.apply(advantages),
        }
    }
}

impl MeanShift {
    /// [`MeanShift::fit`] with the window weighted by `weights`; whatever the weights, each
    /// mode's score is its best member's raw advantage and the modes are ordered by it
    /// (ties by endpoint), as `fit` orders them.
    ///
    /// # Shapes
    /// - `trajectories`: `[K, n_agents, n_steps, 2]` flattened; `advantages`: `[K]`
    pub fn fit_weighted(
        &self,
        trajectories: &[f32],
        advantages: &[f32],
        weights: KernelWeights,
        n_agents: usize,
        n_steps: usize,
    ) -> Result<MeanShiftResult> {
        if weights == KernelWeights::Advantages {
            return self.fit(trajectories, advantages, n_agents, n_steps);
        }
        let mut fit = self.fit(trajectories, &weights.kernel_scores(advantages), n_agents, n_steps)?;
        for mode in &mut fit.modes {
            mode.score = mode.members.iter().map(|&k| advantages[k]).fold(f32::NEG_INFINITY, f32::max);
        }
        let mut order: Vec<usize> = (0..fit.modes.len()).collect();
        order.sort_by(|&a, &b| {
            let (ma, mb) = (&fit.modes[a], &fit.modes[b]);
            mb.score.total_cmp(&ma.score).then_with(|| lexicographic(&ma.endpoint, &mb.endpoint))
        });
        let mut rank = vec![0usize; order.len()];
        for (new, &old) in order.iter().enumerate() {
            rank[old] = new;
        }
        let mut modes: Vec<Option<_>> = std::mem::take(&mut fit.modes).into_iter().map(Some).collect();
        fit.modes = order.iter().map(|&old| modes[old].take().expect("each mode once")).collect();
        for label in &mut fit.labels {
            *label = rank[*label];
        }
        Ok(fit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two one-agent, one-step clusters, 20 m apart: around (0, 0) candidates at x = 0, 1, 2
    /// (advantages 0, -1000, -1000) and around (20, 0) at x = 20, 22 (advantages -5, -5000).
    fn scene() -> (Vec<f32>, Vec<f32>) {
        (vec![0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 20.0, 0.0, 22.0, 0.0], vec![0.0, -1000.0, -1000.0, -5.0, -5000.0])
    }

    #[test]
    fn each_weighting_against_hand_computed_modes() {
        let ms = MeanShift::params(5.0).check().unwrap();
        let (paths, adv) = scene();
        // Raw advantages: the weights are one-hot, each mode is its best member (x = 0, x = 20).
        let raw = ms.fit_weighted(&paths, &adv, KernelWeights::Advantages, 1, 1).unwrap();
        let xs: Vec<f32> = raw.modes.iter().map(|m| m.trajectory[0]).collect();
        assert_eq!(xs, vec![0.0, 20.0]);
        // Flat: the plain means of the clusters, (0 + 1 + 2) / 3 = 1 and (20 + 22) / 2 = 21,
        // still ranked by the best raw advantage in each (0 before -5).
        let flat = ms.fit_weighted(&paths, &adv, KernelWeights::Flat, 1, 1).unwrap();
        let xs: Vec<f32> = flat.modes.iter().map(|m| m.trajectory[0]).collect();
        assert!((xs[0] - 1.0).abs() < 1e-5 && (xs[1] - 21.0).abs() < 1e-5, "{xs:?}");
        assert_eq!(flat.modes.iter().map(|m| m.score).collect::<Vec<_>>(), vec![0.0, -5.0]);
        assert_eq!(flat.labels, vec![0, 0, 0, 1, 1]);
        // Standardised: z = (A - mean) / std over the five, by hand; each cluster's mean
        // weighted by exp(z - max z).
        let mean = adv.iter().map(|&a| f64::from(a)).sum::<f64>() / 5.0;
        let std = (adv.iter().map(|&a| (f64::from(a) - mean).powi(2)).sum::<f64>() / 5.0).sqrt();
        let w: Vec<f64> = adv.iter().map(|&a| ((f64::from(a) - mean) / std).exp()).collect();
        let centre = |idx: &[usize], x: &[f64]| {
            idx.iter().zip(x).map(|(&i, &x)| w[i] * x).sum::<f64>() / idx.iter().map(|&i| w[i]).sum::<f64>()
        };
        let want = [centre(&[0, 1, 2], &[0.0, 1.0, 2.0]), centre(&[3, 4], &[20.0, 22.0])];
        let std_fit = ms.fit_weighted(&paths, &adv, KernelWeights::Standardized, 1, 1).unwrap();
        for (m, w) in std_fit.modes.iter().zip(want) {
            assert!((f64::from(m.trajectory[0]) - w).abs() < 1e-4, "{} vs {w}", m.trajectory[0]);
        }
    }

    #[test]
    fn reweighting_reorders_modes_and_labels_by_the_raw_advantages() {
        // With flat weights the fit ranks modes by its own (all-zero) scores, by endpoint;
        // the raw advantages put the cluster at 20 first here.
        let ms = MeanShift::params(5.0).check().unwrap();
        let (paths, _) = scene();
        let adv = vec![-9.0, -9.0, -9.0, 3.0, 1.0];
        let fit = ms.fit_weighted(&paths, &adv, KernelWeights::Flat, 1, 1).unwrap();
        assert_eq!(fit.modes[0].score, 3.0);
        assert!((fit.modes[0].trajectory[0] - 21.0).abs() < 1e-5);
        assert_eq!(fit.labels, vec![1, 1, 1, 0, 0]);
        for (k, &label) in fit.labels.iter().enumerate() {
            assert!(fit.modes[label].members.contains(&k), "candidate {k} is a member of its mode");
        }
    }
}
