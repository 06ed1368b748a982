//! Average precision over pooled (confidence, true positive) samples.

/// Samples of one bucket and how many ground-truth trajectories it holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PrSamples {
    /// `(confidence, is_true_positive)` of every scored prediction.
    pub samples: Vec<(f32, bool)>,
    /// Ground-truth trajectories (joint groups) in the bucket: the recall denominator.
    pub n_trajectories: usize,
}

impl PrSamples {
    /// Adds another accumulator's samples.
    pub fn merge(&mut self, other: &PrSamples) {
        self.samples.extend_from_slice(&other.samples);
        self.n_trajectories += other.n_trajectories;
    }

    /// Average precision: samples sorted by confidence, highest first, false positives
    /// before true positives on equal confidence; precision `TP_i / (i + 1)`, recall
    /// `TP_i / n_trajectories`; the area under the all-points interpolated precision
    /// envelope. 0 without samples.
    pub fn average_precision(&self) -> f32 {
        if self.samples.is_empty() || self.n_trajectories == 0 {
            return 0.0;
        }
        let mut sorted = self.samples.clone();
        sorted.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut tp = 0usize;
        let pr: Vec<(f32, f32)> = sorted
            .iter()
            .enumerate()
            .map(|(i, &(_, is_tp))| {
                tp += usize::from(is_tp);
                (tp as f32 / (i + 1) as f32, tp as f32 / self.n_trajectories as f32)
            })
            .collect();
        let mut highest = *pr.last().expect("non-empty");
        let mut ap = 0.0;
        for &(precision, recall) in pr.iter().rev().skip(1) {
            if precision > highest.0 {
                ap += highest.0 * (highest.1 - recall);
                highest = (precision, recall);
            }
        }
        ap + highest.0 * highest.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn average_precision_by_hand() {
        // TP at 0.9, FP at 0.8, TP at 0.7, two trajectories: precisions 1, 1/2, 2/3 at
        // recalls 1/2, 1/2, 1. Envelope: 1 up to recall 1/2, 2/3 up to 1 -> 1/2 + 1/3.
        let s = PrSamples { samples: vec![(0.9, true), (0.8, false), (0.7, true)], n_trajectories: 2 };
        assert!((s.average_precision() - 5.0 / 6.0).abs() < 1e-6);
        // A tie puts the false positive first: FP (precision 0, recall 0), then TP
        // (precision 1/2, recall 1/2); the envelope is 1/2 up to recall 1/2 -> AP 1/4.
        let tie = PrSamples { samples: vec![(0.5, true), (0.5, false)], n_trajectories: 2 };
        assert!((tie.average_precision() - 0.25).abs() < 1e-6);
        // Perfect: every trajectory's first prediction is a TP.
        let perfect = PrSamples { samples: vec![(0.9, true), (0.3, true)], n_trajectories: 2 };
        assert_eq!(perfect.average_precision(), 1.0);
        assert_eq!(PrSamples::default().average_precision(), 0.0);
    }
}
