//! FPS, NMS and NES on hand-made and seeded random sample sets.

use nashformer_sampling::{fps, nes, nms, Error, JointSamples, Sampler};

/// Deterministic xorshift64* generator.
struct Rng(u64);

impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// K two-agent, three-step samples whose endpoints fall in a few clusters.
fn clustered(rng: &mut Rng, k: usize) -> (Vec<f32>, Vec<f32>) {
    let centres = [[0.0, 0.0], [12.0, 3.0], [-8.0, 15.0], [30.0, -10.0]];
    let mut traj = Vec::new();
    for s in 0..k {
        let c = centres[s % centres.len()];
        for agent in 0..2 {
            for t in 0..3 {
                let f = (t + 1) as f32 / 3.0;
                traj.push(f * (c[0] + agent as f32 * 5.0 + 6.0 * (rng.next_f32() - 0.5)));
                traj.push(f * (c[1] + 6.0 * (rng.next_f32() - 0.5)));
            }
        }
    }
    let weights = (0..k).map(|_| rng.next_f32()).collect();
    (traj, weights)
}

/// Points on the x axis: one agent, one step.
fn on_a_line(xs: &[f32]) -> Vec<f32> {
    xs.iter().flat_map(|&x| [x, 0.0]).collect()
}

#[test]
fn nms_never_keeps_close_samples_while_others_remain() {
    let mut rng = Rng(0x1234_5678);
    for case in 0..200 {
        let k = 8 + case % 57;
        let (traj, weights) = clustered(&mut rng, k);
        let samples = JointSamples::new(&traj, &weights, 2, 3).unwrap();
        for threshold in [2.5, 10.0] {
            let chosen = nms(&samples, threshold, 6).unwrap();
            assert_eq!(chosen.indices.len(), 6.min(k));
            // The prefix chosen before any close pair is the suppression phase ...
            let first_close = (1..chosen.indices.len()).find(|&j| {
                chosen.indices[..j].iter().any(|&c| samples.endpoint_distance(c, chosen.indices[j]) < threshold)
            });
            if let Some(j) = first_close {
                // ... and a close pair is allowed only when nothing unsuppressed remained.
                let prefix = &chosen.indices[..j];
                for s in (0..k).filter(|s| !prefix.contains(s)) {
                    assert!(
                        prefix.iter().any(|&c| samples.endpoint_distance(c, s) < threshold),
                        "case {case}: sample {s} was free but a close one was kept"
                    );
                }
            }
            // The first choice is always the heaviest sample.
            let heaviest = (0..k).max_by(|&a, &b| weights[a].total_cmp(&weights[b]).then(b.cmp(&a))).unwrap();
            assert_eq!(chosen.indices[0], heaviest);
            assert!((chosen.weights.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
    }
}

#[test]
fn nms_hand_example_and_fill() {
    // Endpoints at 0, 1, 2, 30 with weights falling: 0 suppresses 1 and 2 at 2.5 m.
    let traj = on_a_line(&[0.0, 1.0, 2.0, 30.0]);
    let weights = [0.4, 0.3, 0.2, 0.1];
    let samples = JointSamples::new(&traj, &weights, 1, 1).unwrap();
    assert_eq!(nms(&samples, 2.5, 2).unwrap().indices, vec![0, 3]);
    // Asking for 3 fills with the heaviest suppressed sample.
    assert_eq!(nms(&samples, 2.5, 3).unwrap().indices, vec![0, 3, 1]);
    // Exactly at the threshold is not "within" it.
    assert_eq!(nms(&samples, 2.0, 3).unwrap().indices, vec![0, 2, 3]);
    // Asking for more than there are gives all of them (and allocates for K, not n_select:
    // usize::MAX once aborted with a capacity overflow).
    assert_eq!(nms(&samples, 2.5, usize::MAX).unwrap().indices.len(), 4);
    assert_eq!(nes(&samples, &[0, 0, 1, 1], 2.5, usize::MAX).unwrap().indices.len(), 4);
    assert_eq!(fps(&samples, usize::MAX, usize::MAX).unwrap().indices.len(), 4);
}

#[test]
fn nes_covers_every_label_it_can() {
    let mut rng = Rng(0xdead_beef);
    for case in 0..200 {
        let k = 10 + case % 40;
        let (traj, weights) = clustered(&mut rng, k);
        let samples = JointSamples::new(&traj, &weights, 2, 3).unwrap();
        let n_labels = 1 + case % 9;
        let labels: Vec<usize> = (0..k).map(|s| (s + case) % n_labels).collect();
        let chosen = nes(&samples, &labels, 10.0, 6).unwrap();
        assert_eq!(chosen.indices.len(), 6.min(k));
        let mut distinct = chosen.indices.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), chosen.indices.len(), "case {case}: a sample chosen twice");
        let mut seen: Vec<usize> = chosen.indices.iter().map(|&s| labels[s]).collect();
        seen.sort_unstable();
        seen.dedup();
        assert_eq!(seen.len(), 6.min(n_labels), "case {case}");
        // Each label first appears with its heaviest member.
        for &label in &seen {
            let first = chosen.indices.iter().find(|&&s| labels[s] == label).unwrap();
            let best = (0..k)
                .filter(|&s| labels[s] == label)
                .max_by(|&a, &b| weights[a].total_cmp(&weights[b]).then(b.cmp(&a)))
                .unwrap();
            assert_eq!(*first, best, "case {case} label {label}");
        }
    }
}

#[test]
fn nes_then_nms_then_weight() {
    // Labels: samples 0-2 share label 0, sample 3 has label 1.
    let traj = on_a_line(&[0.0, 1.0, 20.0, 40.0, 41.0]);
    let weights = [0.3, 0.25, 0.2, 0.15, 0.1];
    let labels = [0, 0, 0, 1, 1];
    let samples = JointSamples::new(&traj, &weights, 1, 1).unwrap();
    // Labels first (0, 3), then NMS at 10 m adds 2 (20 m from both), then by weight 1.
    assert_eq!(nes(&samples, &labels, 10.0, 4).unwrap().indices, vec![0, 3, 2, 1]);
    let err = nes(&samples, &labels[..3], 10.0, 4).unwrap_err();
    assert!(matches!(err, Error::Shape { what: "labels", .. }));
}

/// The largest smallest pairwise distance over subsets of `n` of `pool` that contain `first`.
fn brute_force_spread(samples: &JointSamples, pool: &[usize], first: usize, n: usize) -> f32 {
    fn go(samples: &JointSamples, pool: &[usize], chosen: &mut Vec<usize>, n: usize, from: usize, best: &mut f32) {
        if chosen.len() == n {
            let mut spread = f32::INFINITY;
            for (i, &a) in chosen.iter().enumerate() {
                for &b in &chosen[i + 1..] {
                    spread = spread.min(samples.endpoint_distance(a, b));
                }
            }
            *best = best.max(spread);
            return;
        }
        for j in from..pool.len() {
            if !chosen.contains(&pool[j]) {
                chosen.push(pool[j]);
                go(samples, pool, chosen, n, j + 1, best);
                chosen.pop();
            }
        }
    }
    let mut best = 0.0;
    go(samples, pool, &mut vec![first], n, 0, &mut best);
    best
}

fn spread(samples: &JointSamples, indices: &[usize]) -> f32 {
    let mut s = f32::INFINITY;
    for (i, &a) in indices.iter().enumerate() {
        for &b in &indices[i + 1..] {
            s = s.min(samples.endpoint_distance(a, b));
        }
    }
    s
}

#[test]
fn fps_maximises_spread_on_small_cases() {
    // On a line: FPS picks 0, then 21, then 10 (the tie with 11 goes to the heavier).
    let traj = on_a_line(&[0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 20.0, 21.0]);
    let weights = [0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2];
    let samples = JointSamples::new(&traj, &weights, 1, 1).unwrap();
    let chosen = fps(&samples, 8, 3).unwrap();
    assert_eq!(chosen.indices, vec![0, 7, 4]);
    let pool: Vec<usize> = (0..8).collect();
    assert_eq!(spread(&samples, &chosen.indices), brute_force_spread(&samples, &pool, 0, 3));
    // top_k restricts the pool to the 4 heaviest: 0, 3, then 1 or 2 (tie -> 1, heavier).
    assert_eq!(fps(&samples, 4, 3).unwrap().indices, vec![0, 3, 1]);

    // Random small 2-agent cases: with 2 picks greedy FPS is optimal given the first.
    let mut rng = Rng(0xabcd);
    for _ in 0..100 {
        let (traj, weights) = clustered(&mut rng, 9);
        let samples = JointSamples::new(&traj, &weights, 2, 3).unwrap();
        let chosen = fps(&samples, 9, 2).unwrap();
        let pool: Vec<usize> = (0..9).collect();
        let best = brute_force_spread(&samples, &pool, chosen.indices[0], 2);
        assert!((spread(&samples, &chosen.indices) - best).abs() < 1e-6);
    }
}

#[test]
fn bad_inputs_are_named() {
    let traj = on_a_line(&[0.0, 1.0]);
    assert!(matches!(JointSamples::new(&traj, &[0.5], 1, 1), Err(Error::Shape { what: "trajectories", .. })));
    assert!(matches!(JointSamples::new(&traj, &[0.5, f32::NAN], 1, 1), Err(Error::BadWeight { index: 1, .. })));
    assert!(matches!(JointSamples::new(&traj, &[0.5, -1.0], 1, 1), Err(Error::BadWeight { index: 1, .. })));
    let bad = [0.0, f32::INFINITY, 1.0, 0.0];
    assert!(matches!(JointSamples::new(&bad, &[0.5, 0.5], 1, 1), Err(Error::BadCoordinate { index: 1, .. })));
    let samples = JointSamples::new(&traj, &[0.0, 0.0], 1, 1).unwrap();
    assert!(matches!(nms(&samples, -1.0, 2), Err(Error::Param { name: "threshold", .. })));
    assert!(matches!(fps(&samples, 0, 2), Err(Error::Param { name: "top_k", .. })));
    assert!(matches!(
        Sampler::Nes { threshold: 10.0 }.select(&samples, None, 2),
        Err(Error::Param { name: "labels", .. })
    ));
    // All-zero weights renormalise to uniform.
    assert_eq!(nms(&samples, 0.5, 2).unwrap().weights, vec![0.5, 0.5]);
}

#[test]
fn sampler_labels_and_serde() {
    assert_eq!(Sampler::Fps { top_k: 24 }.label(), "FPS top 24");
    assert_eq!(Sampler::Nms { threshold: 2.5 }.label(), "NMS 2.5");
    let json = serde_json::to_string(&Sampler::Nes { threshold: 10.0 }).unwrap();
    assert_eq!(json, r#"{"nes":{"threshold":10.0}}"#);
}
