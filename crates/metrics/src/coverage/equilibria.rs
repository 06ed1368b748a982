//! How a scene's equilibria (Mean Shift's modes) map to its ground-truth outcomes, on the
//! built-in benchmark where the feasible outcomes are known: are the equilibria the
//! outcomes, all of them, and each once?

use serde::{Deserialize, Serialize};

/// The equilibria of one scene against its outcomes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EquilibriumOutcomes {
    /// Equilibria found.
    pub n_equilibria: usize,
    /// Outcomes counted (probability >= the minimum).
    pub n_outcomes: usize,
    /// Share of the equilibria that realise some counted outcome.
    pub precision: f32,
    /// Share of the counted outcomes that some equilibrium realises.
    pub recall: f32,
    /// Probability of the realised outcomes / probability of the counted outcomes.
    pub weighted_recall: f32,
    /// Equilibria per realised outcome (1 when each realised outcome is one equilibrium,
    /// below 1 when an equilibrium is consistent with several outcomes);
    /// `None` when no equilibrium realises any.
    pub duplicates: Option<f32>,
}

/// `feasible`: each ground-truth outcome's id and probability; `realised`: per
/// equilibrium, the ids of the outcomes it realises (none for a spurious one). `None`
/// when there is no equilibrium or no outcome reaches `min_probability`.
pub fn equilibrium_outcomes(
    feasible: &[(u32, f32)],
    realised: &[Vec<u32>],
    min_probability: f32,
) -> Option<EquilibriumOutcomes> {
    let counted: Vec<(u32, f32)> = feasible.iter().copied().filter(|&(_, p)| p >= min_probability).collect();
    if counted.is_empty() || realised.is_empty() {
        return None;
    }
    let is_counted = |id: &u32| counted.iter().any(|(c, _)| c == id);
    let matching = realised.iter().filter(|ids| ids.iter().any(is_counted)).count();
    let covered: Vec<(u32, f32)> =
        counted.iter().copied().filter(|(id, _)| realised.iter().any(|ids| ids.contains(id))).collect();
    let mass: f32 = counted.iter().map(|&(_, p)| p).sum();
    let covered_mass: f32 = covered.iter().map(|&(_, p)| p).sum();
    Some(EquilibriumOutcomes {
        n_equilibria: realised.len(),
        n_outcomes: counted.len(),
        precision: matching as f32 / realised.len() as f32,
        recall: covered.len() as f32 / counted.len() as f32,
        weighted_recall: if mass > 0.0 { covered_mass / mass } else { 0.0 },
        duplicates: (!covered.is_empty()).then(|| matching as f32 / covered.len() as f32),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matching_by_hand() {
        // Outcomes 0 (0.6), 1 (0.35), 2 (0.05), 3 (0.01, too rare to count).
        let feasible = [(0, 0.6), (1, 0.35), (2, 0.05), (3, 0.01)];
        // Equilibria: two realise 0, one realises 1, one realises only the rare 3, one none.
        let realised = [vec![0], vec![0], vec![1], vec![3], vec![]];
        let m = equilibrium_outcomes(&feasible, &realised, 0.05).unwrap();
        assert_eq!((m.n_equilibria, m.n_outcomes), (5, 3));
        // 3 of 5 equilibria realise a counted outcome; 2 of 3 outcomes are realised.
        assert!((m.precision - 0.6).abs() < 1e-6);
        assert!((m.recall - 2.0 / 3.0).abs() < 1e-6);
        assert!((m.weighted_recall - 0.95).abs() < 1e-6);
        // 3 matching equilibria over 2 realised outcomes.
        assert!((m.duplicates.unwrap() - 1.5).abs() < 1e-6);
        // One equilibrium consistent with two outcomes counts once for precision and
        // realises both.
        let both = equilibrium_outcomes(&feasible, &[vec![0, 1]], 0.05).unwrap();
        assert_eq!((both.precision, both.duplicates), (1.0, Some(0.5)));
        assert!((both.recall - 2.0 / 3.0).abs() < 1e-6);
        let none = equilibrium_outcomes(&feasible, &[vec![], vec![3]], 0.05).unwrap();
        assert_eq!((none.precision, none.recall, none.duplicates), (0.0, 0.0, None));
        assert!(equilibrium_outcomes(&feasible, &[], 0.05).is_none());
        assert!(equilibrium_outcomes(&[(0, 0.01)], &[vec![0]], 0.05).is_none());
    }
}
