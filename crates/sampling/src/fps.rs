//! Farthest point sampling over the top-k samples by weight.

use crate::error::{Error, Result};
use crate::samples::{JointSamples, Selection};

/// Chooses `n_select` of the `top_k` highest-weight samples, spread out: first the
/// highest-weight sample, then repeatedly the candidate farthest (in endpoint distance)
/// from everything chosen so far.
///
/// Ties: weights tie by lower index; equal farthest distances go to the higher weight,
/// then the lower index. With fewer than `n_select` candidates, all are returned.
pub fn fps(samples: &JointSamples, top_k: usize, n_select: usize) -> Result<Selection> {
    if top_k == 0 {
        return Err(Error::Param { name: "top_k", value: top_k.to_string(), reason: "must be at least 1" });
    }
    let candidates: Vec<usize> = samples.by_weight().into_iter().take(top_k).collect();
    let n = n_select.min(candidates.len());
    let mut chosen = Vec::with_capacity(n);
    if n == 0 {
        return Ok(Selection::from_indices(samples, chosen));
    }
    // min_distance[c]: distance from candidate c to the nearest chosen sample.
    let mut min_distance = vec![f32::INFINITY; candidates.len()];
    let mut taken = vec![false; candidates.len()];
    let mut next = 0; // candidates are in weight order, so position 0 is the heaviest
    for _ in 0..n {
        taken[next] = true;
        chosen.push(candidates[next]);
        for (c, &k) in candidates.iter().enumerate() {
            if !taken[c] {
                min_distance[c] = min_distance[c].min(samples.endpoint_distance(candidates[next], k));
            }
        }
        // Earlier positions have higher weight (then lower index), so a strict `>` keeps them on ties.
        let mut best: Option<usize> = None;
        for c in (0..candidates.len()).filter(|&c| !taken[c]) {
            if best.is_none_or(|b| min_distance[c] > min_distance[b]) {
                best = Some(c);
            }
        }
        match best {
            Some(b) => next = b,
            None => break,
        }
    }
    Ok(Selection::from_indices(samples, chosen))
}
