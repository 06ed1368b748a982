//! Equilibria kept by the predictor's own probability mass.
//!
//! Mean Shift with a flat window makes every isolated cluster of candidates a mode,
//! however improbable its members: among a learned predictor's K samples, those anchored
//! at intention points the scene's roads do not reach form equilibria of their own. The
//! paper's target histogram covers "the top M game-theoretic modes"; which ones is left
//! open. [`keep_heavy_modes`] keeps the modes whose members carry at least a given share
//! of the predictor's probability and relabels the rest to their nearest kept mode.

use crate::error::{Error, Result};
use crate::labels::nearest_modes;
use crate::mean_shift::{check_inputs, MeanShiftResult};

/// The modes of `result` whose members hold at least `min_mass` of the candidates'
/// `weights` (as a share of their sum; e.g. the predictor's probabilities), the heaviest
/// always kept, in `result`'s order (by score). Every candidate is relabelled to its
/// nearest kept mode (endpoint distance, as [`nearest_modes`]), and each kept mode's
/// members are the candidates so labelled; a mode keeps its trajectory, endpoints and
/// score (its best converged member's). With `min_mass` 0 every mode is kept.
///
/// # Shapes
/// - `trajectories`: the `[K, I, T, 2]` candidates `result` was fitted on; `weights`: `[K]`.
pub fn keep_heavy_modes(
    result: MeanShiftResult,
    weights: &[f32],
    min_mass: f32,
    trajectories: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> Result<MeanShiftResult> {
    if !(0.0..=1.0).contains(&min_mass) {
        return Err(Error::Param { name: "min_mass", value: min_mass.to_string(), reason: "must be in [0, 1]" });
    }
    check_inputs(trajectories, weights, n_agents, n_steps)?;
    if weights.len() != result.labels.len() {
        return Err(Error::Shape {
            what: "weights",
            expected: result.labels.len(),
            got: weights.len(),
            shape: "[K], one per candidate".into(),
        });
    }
    if let Some(index) = weights.iter().position(|&w| w < 0.0) {
        return Err(Error::Param {
            name: "weights",
            value: format!("{} at {index}", weights[index]),
            reason: "must be >= 0",
        });
    }
    let total: f32 = weights.iter().sum();
    let mut mass = vec![0.0f32; result.modes.len()];
    for (&label, &w) in result.labels.iter().zip(weights) {
        mass[label] += w;
    }
    let heaviest = (0..mass.len()).max_by(|&a, &b| mass[a].total_cmp(&mass[b]).then(b.cmp(&a)));
    let kept: Vec<usize> = (0..result.modes.len())
        .filter(|&m| Some(m) == heaviest || (total > 0.0 && mass[m] / total >= min_mass))
        .collect();
    if kept.len() == result.modes.len() {
        return Ok(result);
    }
    let MeanShiftResult { modes, converged, window_evaluations, .. } = result;
    let mut modes: Vec<_> = modes.into_iter().enumerate().filter(|(m, _)| kept.contains(m)).map(|(_, m)| m).collect();
    let labels = nearest_modes(&modes, trajectories, n_agents, n_steps)?;
    for (m, mode) in modes.iter_mut().enumerate() {
        mode.members = (0..labels.len()).filter(|&k| labels[k] == m).collect();
    }
    Ok(MeanShiftResult { modes, labels, converged, window_evaluations })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MeanShift;

    /// K joint candidates of one agent and one step: `[K, 1, 1, 2]` at the given points.
    fn points(p: &[[f32; 2]]) -> Vec<f32> {
        p.iter().flatten().copied().collect()
    }

    #[test]
    fn light_modes_are_dropped_and_their_members_join_the_nearest_kept_mode() {
        // Three clusters far apart (a 2 m window): at x = 0 (3 candidates), x = 20 (2) and
        // x = 50 (1).
        let c = points(&[[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0], [20.0, 0.0], [20.5, 0.0], [50.0, 0.0]]);
        let fit = MeanShift::params(2.0).check().unwrap().fit(&c, &[0.0; 6], 1, 1).unwrap();
        assert_eq!(fit.modes.len(), 3);
        // Masses 0.6, 0.3 and 0.1 of the total 1.
        let w = [0.2, 0.2, 0.2, 0.15, 0.15, 0.1];
        let kept = keep_heavy_modes(fit.clone(), &w, 0.2, &c, 1, 1).unwrap();
        assert_eq!(kept.modes.len(), 2);
        // The x = 50 candidate is nearer the x = 20 mode (30 m) than the x = 0 one (50 m).
        let at = |k: usize| kept.modes[kept.labels[k]].endpoint[0];
        assert_eq!([at(0), at(3), at(5)], [0.0, 20.25, 20.25], "{kept:?}");
        let twenty = kept.labels[3];
        assert_eq!(kept.modes[twenty].members, vec![3, 4, 5]);
        // Nothing below the threshold: unchanged; a threshold above every mass keeps the heaviest.
        assert_eq!(keep_heavy_modes(fit.clone(), &w, 0.05, &c, 1, 1).unwrap(), fit);
        let one = keep_heavy_modes(fit.clone(), &w, 0.9, &c, 1, 1).unwrap();
        assert_eq!(one.modes.len(), 1);
        assert_eq!(one.modes[0].endpoint[0], 0.0);
        assert_eq!(one.labels, vec![0; 6]);
    }

    #[test]
    fn bad_weights_and_thresholds_are_named() {
        let c = points(&[[0.0, 0.0], [10.0, 0.0]]);
        let fit = MeanShift::params(2.0).check().unwrap().fit(&c, &[0.0; 2], 1, 1).unwrap();
        let err = |w: &[f32], m: f32| keep_heavy_modes(fit.clone(), w, m, &c, 1, 1).unwrap_err().to_string();
        assert!(err(&[0.5, 0.5], 1.5).contains("min_mass"));
        assert!(err(&[0.5, -0.5], 0.1).contains("weights"));
        assert!(err(&[0.5, f32::NAN], 0.1).contains("not finite"));
        assert!(err(&[1.0], 0.1).contains("shape mismatch"));
    }
}
