//! The interactive target pair of a scenario (DESIGN 3.2).

use crate::error::{Error, Result};
use crate::scenario::Scenario;

/// The two target agents to predict jointly, as indices into `scenario.tracks`.
///
/// The pair is `objects_of_interest` (two track ids, both valid at the current step);
/// when the scenario has no such pair, the first two `tracks_to_predict` that are valid
/// at the current step are used.
pub fn target_pair(scenario: &Scenario) -> Result<[usize; 2]> {
    let now = scenario.current_time_index;
    let valid_now = |index: usize| scenario.tracks[index].states.get(now).is_some_and(|s| s.valid);
    let interest: Vec<usize> = scenario
        .objects_of_interest
        .iter()
        .filter_map(|&id| scenario.track_index_of(id))
        .filter(|&i| valid_now(i))
        .collect();
    if let [a, b, ..] = interest[..] {
        if a != b {
            return Ok([a, b]);
        }
    }
    let mut predict = scenario.tracks_to_predict.iter().map(|r| r.track_index).filter(|&i| valid_now(i));
    let first = predict.next();
    let second = predict.find(|&i| Some(i) != first);
    match (first, second) {
        (Some(a), Some(b)) => Ok([a, b]),
        _ => Err(Error::NoTargetPair {
            scenario_id: scenario.id.clone(),
            reason: format!(
                "objects_of_interest {:?} and tracks_to_predict {:?} hold fewer than two distinct tracks valid at step {now}",
                scenario.objects_of_interest,
                scenario.tracks_to_predict.iter().map(|r| r.track_index).collect::<Vec<_>>()
            ),
        }),
    }
}
