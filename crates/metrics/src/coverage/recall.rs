//! Recall of the ground-truth interaction outcomes (on the built-in benchmark, where the
//! feasible outcomes and their probabilities are known).

use serde::{Deserialize, Serialize};

/// By default, outcomes with probability below this are not counted (they are too rare
/// to demand): 0.05.
pub const DEFAULT_MIN_OUTCOME_PROBABILITY: f32 = 0.05;

/// Outcome recall of one scene.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutcomeRecall {
    /// Covered outcomes / counted outcomes.
    pub recall: f32,
    /// Probability of the covered outcomes / probability of the counted outcomes.
    pub weighted_recall: f32,
    /// Outcomes counted (probability >= the minimum).
    pub n_outcomes: usize,
}

/// `feasible`: each ground-truth outcome's id and probability; `predicted`: the outcome
/// id each chosen sample realises (`None` for a sample that realises none). An outcome is
/// covered when some chosen sample realises it. `None` when no outcome reaches `min_probability`.
pub fn outcome_recall(
    feasible: &[(u32, f32)],
    predicted: &[Option<u32>],
    min_probability: f32,
) -> Option<OutcomeRecall> {
    let counted: Vec<(u32, f32)> = feasible.iter().copied().filter(|&(_, p)| p >= min_probability).collect();
    if counted.is_empty() {
        return None;
    }
    let covered = |id: u32| predicted.contains(&Some(id));
    let n_covered = counted.iter().filter(|&&(id, _)| covered(id)).count();
    let mass: f32 = counted.iter().map(|&(_, p)| p).sum();
    let covered_mass: f32 = counted.iter().filter(|&&(id, _)| covered(id)).map(|&(_, p)| p).sum();
    Some(OutcomeRecall {
        recall: n_covered as f32 / counted.len() as f32,
        weighted_recall: if mass > 0.0 { covered_mass / mass } else { 0.0 },
        n_outcomes: counted.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recall_by_hand() {
        // Outcomes 0 (0.7), 1 (0.27), 2 (0.03, too rare); samples realise 0 twice.
        let feasible = [(0, 0.7), (1, 0.27), (2, 0.03)];
        let r = outcome_recall(&feasible, &[Some(0), Some(0), None], 0.05).unwrap();
        assert_eq!(r.n_outcomes, 2);
        assert!((r.recall - 0.5).abs() < 1e-6);
        assert!((r.weighted_recall - 0.7 / 0.97).abs() < 1e-6);
        let all = outcome_recall(&feasible, &[Some(1), Some(0), Some(2)], 0.05).unwrap();
        assert_eq!((all.recall, all.weighted_recall), (1.0, 1.0));
        assert!(outcome_recall(&[(0, 0.01)], &[Some(0)], 0.05).is_none());
    }
}
