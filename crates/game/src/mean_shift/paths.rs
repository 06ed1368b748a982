//! Every vector path the dispatch can take gives the baseline's bits: AVX2 is checked
//! here explicitly (the dispatch takes AVX-512 where it can, so the public tests would
//! not reach it on such a machine).

use super::{Fit, MeanShift, MeanShiftResult};
use pulp::Simd;

/// `[K, I, T, 2]` clustered samples and `[K]` scores from a fixed LCG; every seventh
/// candidate repeats an earlier one exactly.
fn scene(seed: u64, k: usize, n_agents: usize, n_steps: usize, clusters: usize) -> (Vec<f32>, Vec<f32>) {
    let mut state = seed;
    let mut uniform = || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let len = n_agents * n_steps * 2;
    let mut traj = Vec::with_capacity(k * len);
    for c in 0..k {
        if c % 7 == 6 {
            let copy = traj[(c - 3) * len..(c - 2) * len].to_vec();
            traj.extend(copy);
            continue;
        }
        let cluster = (c % clusters) as f32;
        for a in 0..n_agents {
            let end = [15.0 * cluster + 6.0 * (uniform() - 0.5), 4.0 * a as f32 + 6.0 * (uniform() - 0.5)];
            for t in 1..=n_steps {
                let f = t as f32 / n_steps as f32;
                traj.extend_from_slice(&[f * end[0], f * end[1]]);
            }
        }
    }
    let scores = (0..k).map(|_| 4.0 * uniform()).collect();
    (traj, scores)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_same(a: &MeanShiftResult, b: &MeanShiftResult, case: &str) {
    assert_eq!(bits(&a.converged), bits(&b.converged), "{case}");
    assert_eq!(a.labels, b.labels, "{case}");
    assert_eq!(a.window_evaluations, b.window_evaluations, "{case}");
    assert_eq!(a.modes.len(), b.modes.len(), "{case}");
    for (x, y) in a.modes.iter().zip(&b.modes) {
        assert_eq!(bits(&x.trajectory), bits(&y.trajectory), "{case}");
        assert_eq!(x.members, y.members, "{case}");
        assert_eq!(x.score.to_bits(), y.score.to_bits(), "{case}");
    }
}

#[test]
fn avx2_gives_the_baseline_s_bits() {
    let Some(avx2) = pulp::x86::V3::try_new() else {
        eprintln!("skipped: this CPU has no AVX2");
        return;
    };
    let ms = MeanShift::params(6.0).check().unwrap();
    // Few and many modes (up to 40 clusters: past 16 distinct points and modes), one to
    // three agents, short and 80-step trajectories.
    for (case, &(k, n_agents, n_steps, clusters)) in
        [(5, 1, 3, 2), (37, 2, 3, 3), (100, 2, 80, 4), (120, 1, 80, 40), (64, 3, 7, 5), (90, 2, 3, 30)]
            .iter()
            .enumerate()
    {
        let (trajectories, scores) = scene(7 + case as u64, k, n_agents, n_steps, clusters);
        let fit = || Fit { ms: &ms, trajectories: &trajectories, scores: &scores, n_agents, n_steps };
        let vector = Simd::vectorize(avx2, fit()).unwrap();
        let baseline = fit().run(pulp::Scalar::new()).unwrap();
        assert_same(&vector, &baseline, &format!("case {case}: K = {k}, I = {n_agents}, T = {n_steps}"));
        assert!(clusters < 16 || vector.modes.len() > 16, "case {case} has {} modes", vector.modes.len());
    }
}
