//! Semantic diversity of a weighted sample set (paper eq. 18).

/// `-sum_m q_m ln q_m` where `q_m` is the share of the total weight whose sample has
/// label `m`. Zero for a single label; `ln(M)` for `M` labels of equal weight. Samples
/// of zero total weight count equally.
pub fn label_entropy<L: PartialEq + Copy>(labels: &[L], weights: &[f32]) -> f32 {
    let total: f32 = weights.iter().sum();
    let uniform = total.is_nan() || total <= 0.0;
    let mut groups: Vec<(L, f32)> = Vec::new();
    for (&label, &w) in labels.iter().zip(weights) {
        let w = if uniform { 1.0 } else { w };
        match groups.iter_mut().find(|(l, _)| *l == label) {
            Some((_, sum)) => *sum += w,
            None => groups.push((label, w)),
        }
    }
    let total: f32 = groups.iter().map(|(_, w)| w).sum();
    if total <= 0.0 {
        return 0.0;
    }
    groups.iter().map(|&(_, w)| w / total).filter(|&q| q > 0.0).map(|q| -q * q.ln()).sum()
}

/// Number of distinct labels (N_modes when the labels are LNE indices).
pub fn distinct_labels<L: PartialEq + Copy>(labels: &[L]) -> usize {
    let mut seen: Vec<L> = Vec::new();
    for &l in labels {
        if !seen.contains(&l) {
            seen.push(l);
        }
    }
    seen.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entropy_by_hand() {
        // One label: no diversity.
        assert_eq!(label_entropy(&[3, 3, 3], &[0.2, 0.3, 0.5]), 0.0);
        // Two labels at 0.5 / 0.5: ln 2.
        assert!((label_entropy(&[0, 1, 1], &[0.5, 0.25, 0.25]) - 2f32.ln()).abs() < 1e-6);
        // 0.9 / 0.1: -(0.9 ln 0.9 + 0.1 ln 0.1) = 0.325083.
        assert!((label_entropy(&[0, 1], &[0.9, 0.1]) - 0.325_083).abs() < 1e-5);
        // Zero weights count equally: three labels -> ln 3.
        assert!((label_entropy(&[0, 1, 2], &[0.0, 0.0, 0.0]) - 3f32.ln()).abs() < 1e-6);
        assert_eq!(distinct_labels(&[4, 1, 4, 2]), 3);
    }
}
