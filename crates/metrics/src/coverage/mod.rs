//! Coverage (semantic diversity) metrics of the chosen samples (paper eq. 18).

mod entropy;
mod equilibria;
mod interaction;
mod recall;

pub use entropy::{distinct_labels, label_entropy};
pub use equilibria::{equilibrium_outcomes, EquilibriumOutcomes};
pub use interaction::{follow_label, min_ttc, ttc_bin, yield_label, FollowLabel, InteractionConfig, YieldLabel};
pub use recall::{outcome_recall, OutcomeRecall, DEFAULT_MIN_OUTCOME_PROBABILITY};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Coverage of one scene's chosen samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// Distinct LNE labels among the chosen samples.
    pub n_modes: usize,
    /// Entropy of the weights over LNE labels.
    pub h_util: f32,
    /// Entropy of the weights over yield labels.
    pub h_yield: f32,
    /// Entropy of the weights over follow labels.
    pub h_follow: f32,
    /// Entropy of the weights over TTC bins.
    pub h_ttc: f32,
}

/// Coverage of S chosen joint samples of two agents.
///
/// # Shapes
/// - `trajectories`: `[S, 2, T, 2]`, every step valid, `dt` seconds apart.
/// - `weights`: `[S]`; `lne_labels`: `[S]` (each sample's nearest equilibrium).
pub fn coverage(
    trajectories: &[f32],
    weights: &[f32],
    lne_labels: &[usize],
    n_steps: usize,
    dt: f32,
    cfg: &InteractionConfig,
) -> Result<Coverage> {
    let s = weights.len();
    if trajectories.len() != s * 2 * n_steps * 2 || lne_labels.len() != s {
        return Err(Error::Shape {
            what: "coverage inputs".into(),
            expected: format!("trajectories [{s}, 2, {n_steps}, 2] = {} values and {s} labels", s * 4 * n_steps),
            got: format!("{} values and {} labels", trajectories.len(), lne_labels.len()),
        });
    }
    let agents = |k: usize| {
        let base = k * 4 * n_steps;
        (&trajectories[base..base + 2 * n_steps], &trajectories[base + 2 * n_steps..base + 4 * n_steps])
    };
    let yields: Vec<YieldLabel> = (0..s).map(|k| yield_label(agents(k).0, agents(k).1, dt, cfg)).collect();
    let follows: Vec<FollowLabel> = (0..s).map(|k| follow_label(agents(k).0, agents(k).1, dt, cfg)).collect();
    let ttcs: Vec<usize> = (0..s).map(|k| ttc_bin(agents(k).0, agents(k).1, dt, cfg)).collect();
    Ok(Coverage {
        n_modes: distinct_labels(lne_labels),
        h_util: label_entropy(lne_labels, weights),
        h_yield: label_entropy(&yields, weights),
        h_follow: label_entropy(&follows, weights),
        h_ttc: label_entropy(&ttcs, weights),
    })
}
