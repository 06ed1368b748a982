//! Non-maximum suppression on endpoint distance.

use crate::error::{Error, Result};
use crate::samples::{JointSamples, Selection};

pub(crate) fn check_threshold(threshold: f32) -> Result<()> {
    if !(threshold.is_finite() && threshold >= 0.0) {
        return Err(Error::Param {
            name: "threshold",
            value: threshold.to_string(),
            reason: "must be a finite distance >= 0 m",
        });
    }
    Ok(())
}

/// Chooses `n_select` samples greedily by weight, skipping any sample closer than
/// `threshold` (m, endpoint distance, strictly less) to one already chosen. When fewer
/// than `n_select` survive, the rest are filled with the highest-weight samples left.
///
/// Ties in weight go to the lower index.
pub fn nms(samples: &JointSamples, threshold: f32, n_select: usize) -> Result<Selection> {
    check_threshold(threshold)?;
    let mut chosen = Vec::with_capacity(n_select.min(samples.n_samples()));
    suppress_into(samples, &samples.by_weight(), threshold, n_select, &mut chosen);
    fill_by_weight(samples, n_select, &mut chosen);
    Ok(Selection::from_indices(samples, chosen))
}

/// Appends from `order` every sample not within `threshold` of one in `chosen`, until
/// `chosen` holds `n_select`.
pub(crate) fn suppress_into(
    samples: &JointSamples,
    order: &[usize],
    threshold: f32,
    n_select: usize,
    chosen: &mut Vec<usize>,
) {
    for &k in order {
        if chosen.len() >= n_select {
            return;
        }
        if chosen.contains(&k) {
            continue;
        }
        if chosen.iter().all(|&c| samples.endpoint_distance(c, k) >= threshold) {
            chosen.push(k);
        }
    }
}

/// Tops `chosen` up to `n_select` (or K) with the highest-weight samples not yet in it.
pub(crate) fn fill_by_weight(samples: &JointSamples, n_select: usize, chosen: &mut Vec<usize>) {
    for k in samples.by_weight() {
        if chosen.len() >= n_select {
            return;
        }
        if !chosen.contains(&k) {
            chosen.push(k);
        }
    }
}
