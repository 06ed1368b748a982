//! Ranking the joint templates on logged scenes (the scenario files' own futures, not
//! the benchmark's labels).
//!
//! For every fitting scene with a target pair, each agent's available template (route
//! class, profile) nearest to its logged future is found: the smallest mean displacement
//! over the valid 2 Hz prediction points (future steps 5, 10, ..., 80), the minADE rule;
//! the first of equals in type order (straight, left, right; keep, slow, stop). The
//! scene's joint template is the pair of both agents' nearest. Joint templates are ranked
//! by how many scenes they are the nearest for (ties in type order, agent 0 first), each
//! with its empirical frequency (its count over the scenes counted) as confidence.

use std::collections::BTreeMap;

use nashformer_scene::Scenario;

use super::candidates::AgentCandidates;
use super::routes::LaneGraph;
use super::templates::{AgentTemplate, JointTemplate, LaneTemplateParams, Templates};
use crate::error::{Error, Result};
use crate::prediction::{N_FUTURE_STEPS, PREDICTION_STRIDE};
use crate::start::target_starts;

/// Fits the templates on `scenarios`; scenes without a target pair or without a valid
/// logged 2 Hz future point of both targets are skipped and counted.
pub fn fit_templates(scenarios: &[Scenario], params: &LaneTemplateParams) -> Result<Templates> {
    params.check()?;
    let mut counts: BTreeMap<[AgentTemplate; 2], usize> = BTreeMap::new();
    let (mut n_no_pair, mut n_no_future) = (0, 0);
    for scenario in scenarios {
        let (pair, starts) = match target_starts(scenario) {
            Ok(found) => found,
            Err(Error::NoTargetPair { .. }) => {
                n_no_pair += 1;
                continue;
            }
            Err(e) => return Err(e),
        };
        let graph = LaneGraph::new(scenario);
        let nearest = [0, 1].map(|a| {
            let candidates = AgentCandidates::new(&graph, &starts[a], params);
            nearest_template(&candidates, &logged_future(scenario, pair[a]))
        });
        match nearest {
            [Some(first), Some(second)] => *counts.entry([first, second]).or_default() += 1,
            _ => n_no_future += 1,
        }
    }
    let n_counted: usize = counts.values().sum();
    if n_counted == 0 {
        return Err(Error::NothingToFit { n_scenarios: scenarios.len(), n_no_pair, n_no_future });
    }
    let mut ranked: Vec<([AgentTemplate; 2], usize)> = counts.into_iter().collect();
    // Stable: equal counts stay in type order.
    ranked.sort_by_key(|(_, count)| std::cmp::Reverse(*count));
    let templates = ranked
        .into_iter()
        .map(|(agents, count)| JointTemplate { agents, confidence: count as f64 / n_counted as f64 })
        .collect();
    Ok(Templates {
        params: params.clone(),
        n_fit_scenes: n_counted,
        n_skipped_scenes: n_no_pair + n_no_future,
        templates,
    })
}

/// The logged (x, y) of a track at the 2 Hz prediction points, `None` where invalid or
/// past the scenario's end.
fn logged_future(scenario: &Scenario, track_index: usize) -> Vec<Option<[f64; 2]>> {
    let now = scenario.current_time_index;
    let states = &scenario.tracks[track_index].states;
    (PREDICTION_STRIDE..=N_FUTURE_STEPS)
        .step_by(PREDICTION_STRIDE)
        .map(|k| states.get(now + k).filter(|s| s.valid).map(|s| [s.x, s.y]))
        .collect()
}

/// The available template with the smallest mean displacement over the valid logged
/// points (the first of equals); `None` when no point is valid.
fn nearest_template(candidates: &AgentCandidates, logged: &[Option<[f64; 2]>]) -> Option<AgentTemplate> {
    let mut best: Option<(f64, AgentTemplate)> = None;
    for template in candidates.available() {
        let Some(path) = candidates.trajectory(template) else { continue };
        let errors: Vec<f64> = logged
            .iter()
            .enumerate()
            .filter_map(|(i, truth)| {
                let p = path[(i + 1) * PREDICTION_STRIDE - 1];
                truth.map(|t| (p[0] - t[0]).hypot(p[1] - t[1]))
            })
            .collect();
        if errors.is_empty() {
            return None;
        }
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        if best.is_none_or(|(b, _)| mean < b) {
            best = Some((mean, template));
        }
    }
    best.map(|(_, t)| t)
}
