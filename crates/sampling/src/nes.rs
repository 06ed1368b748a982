//! Non-Equilibrium Suppression: one sample per local Nash equilibrium first.

use crate::error::{Error, Result};
use crate::nms::{check_threshold, fill_by_weight, suppress_into};
use crate::samples::{JointSamples, Selection};

/// Chooses `n_select` samples: greedily by weight, taking a sample only if its LNE label
/// (`labels[k]`, the index of its nearest equilibrium) is not taken yet, until every label
/// is taken or `n_select` are chosen; then the rest by NMS with `threshold` (m) against
/// everything chosen; then by weight if still short.
///
/// Ties in weight go to the lower index, so each label is represented by its
/// highest-weight sample.
pub fn nes(samples: &JointSamples, labels: &[usize], threshold: f32, n_select: usize) -> Result<Selection> {
    check_threshold(threshold)?;
    if labels.len() != samples.n_samples() {
        return Err(Error::Shape {
            what: "labels",
            expected: samples.n_samples(),
            got: labels.len(),
            shape: format!("[{} samples]", samples.n_samples()),
        });
    }
    let order = samples.by_weight();
    let mut chosen = Vec::with_capacity(n_select.min(samples.n_samples()));
    let mut taken_labels: Vec<usize> = Vec::new();
    for &k in &order {
        if chosen.len() >= n_select {
            break;
        }
        if !taken_labels.contains(&labels[k]) {
            taken_labels.push(labels[k]);
            chosen.push(k);
        }
    }
    suppress_into(samples, &order, threshold, n_select, &mut chosen);
    fill_by_weight(samples, n_select, &mut chosen);
    Ok(Selection::from_indices(samples, chosen))
}
