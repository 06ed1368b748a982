//! Mean Shift against an independent reference, its properties, and its parameter rules.

use nashformer_game::*;

/// 2-D points as one-agent, one-step trajectories.
fn flat(points: &[[f32; 2]]) -> Vec<f32> {
    points.iter().flatten().copied().collect()
}

/// With equal scores the kernel is flat. Expected converged points: scikit-learn 1.9.1's
/// `sklearn.cluster._mean_shift._mean_shift_single_seed` (flat-kernel Mean Shift, the
/// seed climbing to the mean of the points within the bandwidth) run on these points with
/// bandwidth 2.5, printed to 6 decimals by `scripts/mean_shift_reference.py`.
#[test]
fn flat_kernel_matches_scikit_learn() {
    let points = [
        [0.0, 0.0],
        [1.2, 0.3],
        [2.6, -0.2],
        [3.5, 0.4],
        [5.5, 0.1],
        [6.1, -0.3],
        [7.9, 0.2],
        [2.0, 3.1],
        [3.1, 3.9],
        [0.4, 4.4],
        [12.0, 1.0],
        [13.3, 1.6],
        [14.1, 0.2],
        [-4.0, -4.0],
    ];
    let expected = [
        [1.825, 0.125],
        [1.825, 0.125],
        [1.825, 0.125],
        [3.2, 0.15],
        [5.75, 0.1],
        [6.5, 0.0],
        [6.5, 0.0],
        [1.833333, 3.8],
        [1.833333, 3.8],
        [1.833333, 3.8],
        [13.133333, 0.933333],
        [13.133333, 0.933333],
        [13.133333, 0.933333],
        [-4.0, -4.0],
    ];
    let fit = MeanShift::params(2.5).check().unwrap().fit(&flat(&points), &[0.0; 14], 1, 1).unwrap();
    for (i, (got, want)) in fit.converged.chunks(2).zip(&expected).enumerate() {
        assert!((got[0] - want[0]).abs() < 1e-3 && (got[1] - want[1]).abs() < 1e-3, "seed {i}: {got:?} vs {want:?}");
    }
}

/// Well-separated clusters: the modes equal scikit-learn's `MeanShift(bandwidth=2.5)`
/// cluster centres (0.36, 0.3), (10.125, 0.275), (4, 9.166667) and three singletons,
/// with the same partition of the points.
#[test]
fn flat_kernel_modes_match_scikit_learn() {
    let points = [
        [0.0, 0.0],
        [0.8, 0.3],
        [-0.5, 0.9],
        [0.4, -0.7],
        [1.1, 1.0],
        [10.0, 0.0],
        [10.9, 0.5],
        [9.4, -0.6],
        [10.2, 1.2],
        [4.0, 9.0],
        [4.7, 9.9],
        [3.3, 8.6],
        [20.0, 20.0],
        [6.1, 4.4],
        [2.9, 4.7],
    ];
    let centres = [[0.36, 0.3], [10.125, 0.275], [4.0, 9.166667], [20.0, 20.0], [6.1, 4.4], [2.9, 4.7]];
    let sklearn_labels = [0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 3, 4, 5];
    let fit = MeanShift::params(2.5).check().unwrap().fit(&flat(&points), &[0.0; 15], 1, 1).unwrap();
    assert_eq!(fit.modes.len(), 6);
    for c in centres {
        assert!(
            fit.modes.iter().any(|m| (m.endpoint[0] - c[0]).abs() < 1e-3 && (m.endpoint[1] - c[1]).abs() < 1e-3),
            "{c:?}"
        );
    }
    for i in 0..15 {
        for j in 0..15 {
            assert_eq!(fit.labels[i] == fit.labels[j], sklearn_labels[i] == sklearn_labels[j], "points {i} and {j}");
        }
    }
}

#[test]
fn scores_pull_modes_toward_higher_advantage() {
    // (0, 0) and (2, 0) within one bandwidth: equal scores put the mode at (1, 0); making
    // the second ln 3 better weighs it 3:1, and the mode moves to (1.5, 0).
    let traj = flat(&[[0.0, 0.0], [2.0, 0.0]]);
    let ms = MeanShift::params(5.0).check().unwrap();
    let even = ms.fit(&traj, &[0.0, 0.0], 1, 1).unwrap();
    assert_eq!(even.modes.len(), 1);
    assert!((even.modes[0].endpoint[0] - 1.0).abs() < 1e-5);
    let skewed = ms.fit(&traj, &[0.0, 3f32.ln()], 1, 1).unwrap();
    assert!((skewed.modes[0].endpoint[0] - 1.5).abs() < 1e-4, "{:?}", skewed.modes[0].endpoint);
    assert!((skewed.modes[0].score - 3f32.ln()).abs() < 1e-6, "the mode's score is its best member's");
    // The full trajectory is formed from the final weights: 3:1 of the two.
    assert!((skewed.modes[0].trajectory[0] - 1.5).abs() < 1e-4);
}

/// Deterministic pseudo-random numbers in [0, 1).
fn lcg(state: &mut u64) -> f32 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

/// Two agents, 4 steps, clustered endpoints, random scores.
fn random_case(seed: u64, k: usize) -> (Vec<f32>, Vec<f32>) {
    let mut s = seed;
    let centres = [[0.0, 0.0, 30.0, 5.0], [15.0, 10.0, 20.0, -8.0], [-10.0, 25.0, 0.0, 0.0]];
    let mut traj = Vec::new();
    for c in 0..k {
        let centre = centres[c % 3];
        for a in 0..2 {
            let end = [centre[2 * a] + 8.0 * (lcg(&mut s) - 0.5), centre[2 * a + 1] + 8.0 * (lcg(&mut s) - 0.5)];
            for t in 1..=4 {
                let f = t as f32 / 4.0;
                traj.extend_from_slice(&[f * end[0], f * end[1]]);
            }
        }
    }
    let scores = (0..k).map(|_| 3.0 * lcg(&mut s)).collect();
    (traj, scores)
}

#[test]
fn modes_stay_near_their_members_and_ignore_input_order() {
    let ms = MeanShift::params(10.0).check().unwrap();
    for case in 0..30 {
        let k = 12 + case % 20;
        let (traj, scores) = random_case(case as u64 + 1, k);
        let fit = ms.fit(&traj, &scores, 2, 4).unwrap();
        let end = |c: usize| -> Vec<f32> {
            (0..2)
                .flat_map(|a| {
                    let i = ((c * 2 + a) * 4 + 3) * 2;
                    [traj[i], traj[i + 1]]
                })
                .collect()
        };
        for m in &fit.modes {
            let nearest = m.members.iter().map(|&c| distance(&m.endpoint, &end(c), 2)).fold(f32::INFINITY, f32::min);
            assert!(nearest < 10.0, "case {case}: a mode {nearest} m from all its members");
        }
        // Reverse the input order: the same modes, members mapped through the permutation.
        let len = 2 * 4 * 2;
        let rev_traj: Vec<f32> = (0..k).rev().flat_map(|c| traj[c * len..(c + 1) * len].to_vec()).collect();
        let rev_scores: Vec<f32> = scores.iter().rev().copied().collect();
        let rev = ms.fit(&rev_traj, &rev_scores, 2, 4).unwrap();
        assert_eq!(rev.modes.len(), fit.modes.len(), "case {case}");
        for (a, b) in fit.modes.iter().zip(&rev.modes) {
            assert!(a.endpoint.iter().zip(&b.endpoint).all(|(x, y)| (x - y).abs() < 1e-3), "case {case}");
            let mut mapped: Vec<usize> = b.members.iter().map(|&c| k - 1 - c).collect();
            mapped.sort_unstable();
            assert_eq!(a.members, mapped, "case {case}");
        }
    }
}

#[test]
fn each_parameter_rule() {
    let bad = |p: MeanShiftParams, name: &str| {
        let err = p.check().unwrap_err();
        assert!(matches!(err, Error::Param { name: n, .. } if n == name), "{err}");
    };
    bad(MeanShift::params(0.0), "bandwidth");
    bad(MeanShift::params(-1.0), "bandwidth");
    bad(MeanShift::params(f32::NAN), "bandwidth");
    bad(MeanShift::params(10.0).tol(0.0), "tol");
    bad(MeanShift::params(10.0).max_iters(0), "max_iters");
    bad(MeanShift::params(10.0).merge_radius(-1.0), "merge_radius");
    let ms = MeanShift::params(10.0).check().unwrap();
    assert!(matches!(ms.fit(&[], &[], 1, 1), Err(Error::Empty(_))));
    assert!(matches!(ms.fit(&[0.0, 0.0, 1.0], &[0.0, 0.0], 1, 1), Err(Error::Shape { .. })));
    assert!(matches!(ms.fit(&[0.0, f32::NAN], &[0.0], 1, 1), Err(Error::NotFinite { what: "trajectories", .. })));
    assert!(matches!(ms.fit(&[0.0, 0.0], &[f32::INFINITY], 1, 1), Err(Error::NotFinite { what: "scores", .. })));
}

#[test]
fn labels_and_histograms() {
    let traj = flat(&[[0.0, 0.0], [1.0, 0.0], [30.0, 0.0]]);
    let fit = MeanShift::params(5.0).check().unwrap().fit(&traj, &[0.0, 0.0, 2.0], 1, 1).unwrap();
    // Mode 0 is the best-scoring (30, 0); mode 1 near (0.5, 0).
    let others = flat(&[[29.0, 1.0], [0.2, 0.0], [14.0, 0.0]]);
    assert_eq!(nearest_modes(&fit.modes, &others, 1, 1).unwrap(), vec![0, 1, 1]);
    // q* = softmax(rho A): scores 2 and 0 with rho 1 -> e^2 / (e^2 + 1) = 0.880797.
    let q_star = target_histogram(&[2.0, 0.0], 1.0);
    assert!((q_star[0] - 0.880_797).abs() < 1e-5);
    assert_eq!(target_histogram(&[2.0, 0.0], 0.0), vec![0.5, 0.5]);
    assert_eq!(predicted_histogram(&[0, 1, 1], &[0.2, 0.3, 0.5], 2), vec![0.2, 0.8]);
}

#[test]
fn standardized_advantages_are_scale_free() {
    use nashformer_game::AdvantageScale;
    // Scores 1, 2, 3: mean 2, population std sqrt(2/3) = 0.816497 -> z = -1.224745, 0, 1.224745.
    let z = AdvantageScale::Standardized.apply(&[1.0, 2.0, 3.0]);
    for (got, want) in z.iter().zip([-1.224_745, 0.0, 1.224_745]) {
        assert!((got - want).abs() < 1e-5, "{z:?}");
    }
    // The same spread a million times larger gives the same target; raw scores go one-hot.
    let big = [-1.0e6, -0.9e6, -0.8e6];
    let small = [1.0, 2.0, 3.0];
    let q_big = target_histogram(&AdvantageScale::Standardized.apply(&big), 1.0);
    let q_small = target_histogram(&AdvantageScale::Standardized.apply(&small), 1.0);
    for (a, b) in q_big.iter().zip(&q_small) {
        assert!((a - b).abs() < 1e-5);
    }
    // softmax(z) with z = +-1.224745, 0: e^1.224745 = 3.4034, 1, e^-1.224745 = 0.2938 -> 3.4034 / 4.6972 = 0.7245.
    assert!((q_small[2] - 0.724_5).abs() < 1e-3, "{q_small:?}");
    assert_eq!(target_histogram(&AdvantageScale::Raw.apply(&big), 1.0), vec![0.0, 0.0, 1.0]);
    assert_eq!(AdvantageScale::Standardized.apply(&[5.0, 5.0]), vec![0.0, 0.0]);
}

/// Checks a fit against its own labels, computed here: each mode's members are the seeds
/// labelled with it, in seed order, and its score is their best score.
fn assert_modes_follow_labels(fit: &nashformer_game::MeanShiftResult, scores: &[f32]) {
    for (m, mode) in fit.modes.iter().enumerate() {
        let members: Vec<usize> = (0..scores.len()).filter(|&s| fit.labels[s] == m).collect();
        assert_eq!(mode.members, members, "mode {m}");
        let best = members.iter().map(|&s| scores[s]).fold(f32::NEG_INFINITY, f32::max);
        assert_eq!(mode.score, best, "mode {m}");
    }
}

#[test]
fn fast_path_matches_the_reference() {
    let ms = MeanShift::params(10.0).check().unwrap();
    for case in 0..40 {
        let k = 8 + case % 40;
        let (traj, scores) = random_case(100 + case as u64, k);
        let fast = ms.fit(&traj, &scores, 2, 4).unwrap();
        let slow = reference_fit(&ms, &traj, &scores, 2, 4).unwrap();
        assert_eq!(fast.labels, slow.labels, "case {case}");
        assert_eq!(fast.modes.len(), slow.modes.len());
        assert_modes_follow_labels(&fast, &scores);
        // Every seed is evaluated at least once; merged walkers save the rest.
        assert!(fast.window_evaluations >= k && fast.window_evaluations <= slow.window_evaluations, "case {case}");
        for (a, b) in fast.modes.iter().zip(&slow.modes) {
            assert_eq!(a.members, b.members);
            assert!(a.endpoint.iter().zip(&b.endpoint).all(|(x, y)| (x - y).abs() < 1e-3), "case {case}");
            assert!(a.trajectory.iter().zip(&b.trajectory).all(|(x, y)| (x - y).abs() < 1e-3));
        }
        // Many scenes at once give the same as one at a time.
        let many = ms.fit_many(&[(&traj, &scores), (&traj, &scores)], 2, 4);
        assert_eq!(many[1].as_ref().unwrap().labels, fast.labels);
    }
}

/// `n_agents` agents, 3 steps, clustered endpoints (clusters 12 m apart, 8 m wide) and
/// random scores; some candidates repeated exactly.
fn agents_case(seed: u64, k: usize, n_agents: usize) -> (Vec<f32>, Vec<f32>) {
    let mut s = seed;
    let len = n_agents * 3 * 2;
    let mut traj: Vec<f32> = Vec::with_capacity(k * len);
    for c in 0..k {
        if c % 7 == 6 {
            let copy = traj[(c - 3) * len..(c - 2) * len].to_vec();
            traj.extend(copy);
            continue;
        }
        let cluster = (c % 3) as f32;
        for a in 0..n_agents {
            let end = [12.0 * cluster + 8.0 * (lcg(&mut s) - 0.5), 3.0 * a as f32 + 8.0 * (lcg(&mut s) - 0.5)];
            for t in 1..=3 {
                let f = t as f32 / 3.0;
                traj.extend_from_slice(&[f * end[0], f * end[1]]);
            }
        }
    }
    let scores = (0..k).map(|_| 3.0 * lcg(&mut s)).collect();
    (traj, scores)
}

/// One, two and three agents exercise the three window tests (squared distance, the
/// two-agent test without square roots, the sum of square roots), and K from 3 to 70
/// both the blocks of 16 walkers and the one-at-a-time tail.
#[test]
fn fast_path_matches_the_reference_for_one_to_three_agents() {
    let ms = MeanShift::params(6.0).check().unwrap();
    for n_agents in 1..=3 {
        for case in 0..24 {
            let k = 3 + case * 3;
            let (traj, scores) = agents_case(7 * case as u64 + n_agents as u64, k, n_agents);
            let fast = ms.fit(&traj, &scores, n_agents, 3).unwrap();
            let slow = reference_fit(&ms, &traj, &scores, n_agents, 3).unwrap();
            assert_eq!(fast.labels, slow.labels, "{n_agents} agents, case {case}");
            for (a, b) in fast.modes.iter().zip(&slow.modes) {
                assert!(a.endpoint.iter().zip(&b.endpoint).all(|(x, y)| (x - y).abs() < 1e-3), "case {case}");
                assert_eq!(a.members, b.members);
            }
            for (a, b) in fast.converged.iter().zip(&slow.converged) {
                assert!((a - b).abs() < 1e-3, "{n_agents} agents, case {case}: {a} vs {b}");
            }
        }
    }
}

/// The dispatched fit (AVX-512 or AVX2 where the CPU has them) and the baseline build
/// do the same arithmetic in the same order: bitwise the same result.
#[test]
fn every_instruction_set_gives_the_same_bits() {
    let ms = MeanShift::params(6.0).check().unwrap();
    for n_agents in 1..=3 {
        for case in 0..12 {
            let (traj, scores) = agents_case(100 + case as u64, 5 + case * 6, n_agents);
            let dispatched = ms.fit(&traj, &scores, n_agents, 3).unwrap();
            let baseline = ms.fit_baseline(&traj, &scores, n_agents, 3).unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&dispatched.converged), bits(&baseline.converged), "{n_agents} agents, case {case}");
            assert_eq!(dispatched.labels, baseline.labels);
            for (a, b) in dispatched.modes.iter().zip(&baseline.modes) {
                assert_eq!(bits(&a.trajectory), bits(&b.trajectory));
                assert_eq!(a.score.to_bits(), b.score.to_bits());
            }
        }
    }
}

/// Where the input lies in memory changes which values the vector loops take at a time,
/// never the order of any sum: bitwise the same result.
#[test]
fn the_input_s_place_in_memory_does_not_change_the_bits() {
    let ms = MeanShift::params(6.0).check().unwrap();
    // T = 8 steps of 2 agents: 32 values per candidate, a multiple of a cache line.
    let (traj, scores) = {
        let mut s = 9;
        let k = 40;
        let mut t = Vec::new();
        for c in 0..k {
            let cluster = (c % 3) as f32;
            for _ in 0..2 {
                let end = [12.0 * cluster + 8.0 * (lcg(&mut s) - 0.5), 8.0 * (lcg(&mut s) - 0.5)];
                for step in 1..=8 {
                    let f = step as f32 / 8.0;
                    t.extend_from_slice(&[f * end[0], f * end[1] + lcg(&mut s)]);
                }
            }
        }
        (t, (0..k).map(|_| lcg(&mut s)).collect::<Vec<f32>>())
    };
    let first = ms.fit(&traj, &scores, 2, 8).unwrap();
    for shift in 1..16 {
        let mut buffer = vec![0f32; shift];
        buffer.extend_from_slice(&traj);
        let moved = ms.fit(&buffer[shift..], &scores, 2, 8).unwrap();
        for (a, b) in first.modes.iter().zip(&moved.modes) {
            assert!(a.trajectory.iter().zip(&b.trajectory).all(|(x, y)| x.to_bits() == y.to_bits()), "shift {shift}");
        }
        assert_eq!(first.labels, moved.labels);
    }
}

#[test]
fn identical_candidates_share_a_mode_even_with_no_merge_radius() {
    // Two copies of (0, 0) and two of (30, 0): merge radius 0 merges nothing, but
    // bit-identical converged points are one mode.
    let traj = flat(&[[0.0, 0.0], [30.0, 0.0], [0.0, 0.0], [30.0, 0.0]]);
    let fit =
        MeanShift::params(5.0).merge_radius(0.0).check().unwrap().fit(&traj, &[0.0, 1.0, 0.5, 0.0], 1, 1).unwrap();
    assert_eq!(fit.modes.len(), 2);
    assert_eq!(fit.labels, vec![1, 0, 1, 0]);
    assert_eq!(fit.modes[0].members, vec![1, 3]);
    assert_eq!(fit.modes[0].score, 1.0);
}

#[test]
fn a_bad_value_is_named_wherever_it_is() {
    let ms = MeanShift::params(10.0).check().unwrap();
    // 37 candidates of 2 agents x 5 steps: 740 values, not a whole number of vectors.
    let (k, len) = (37, 2 * 5 * 2);
    // Shifting the input in memory moves the vector boundaries through every position.
    for shift in 0..16 {
        for index in [0, 3, 17, 64 * 5 + 3, 700, k * len - 1] {
            let mut buffer: Vec<f32> = (0..k * len + 16).map(|i| (i % 13) as f32).collect();
            buffer[shift + index] = if index % 2 == 0 { f32::NAN } else { f32::NEG_INFINITY };
            let err = ms.fit(&buffer[shift..shift + k * len], &vec![0.0; k], 2, 5).unwrap_err();
            assert!(matches!(err, Error::NotFinite { what: "trajectories", index: i, .. } if i == index), "{err}");
        }
    }
    // Huge finite values whose weighted sums overflow are an error, not infinite modes.
    let traj = vec![3.0e38f32; k * len];
    let err = ms.fit(&traj, &vec![0.0; k], 2, 5).unwrap_err();
    assert!(matches!(err, Error::Magnitude { what: "trajectories", largest, .. } if largest == 3.0e38), "{err}");
    // So are values whose sums fit but whose mean f32 cannot place within the bandwidth
    // of them (at 1e36 its spacing is 7e28 m): the windows would lose their points.
    let err = ms.fit(&vec![1.0e36f32; k * len], &vec![0.0; k], 2, 5).unwrap_err();
    assert!(matches!(err, Error::Magnitude { .. }), "{err}");
    // 1e5 m from the origin (beyond any real map), the same candidates are one mode there.
    let traj = vec![1.0e5f32; k * len];
    let fit = ms.fit(&traj, &vec![0.0; k], 2, 5).unwrap();
    assert_eq!((fit.modes.len(), &fit.labels), (1, &vec![0; k]));
    assert_eq!(fit.modes[0].members, (0..k).collect::<Vec<_>>());
    let near = |v: &[f32]| v.iter().all(|&x| (x - 1.0e5).abs() < 0.05);
    assert!(near(&fit.modes[0].endpoint) && near(&fit.modes[0].trajectory), "{:?}", fit.modes[0].trajectory);
}

/// 35 candidates step as two blocks of 16 walkers and a half-width block of three; the
/// last three are copies of the first three, so the same point is moved once by each
/// width and must land on the same bits (otherwise walkers that should merge would not).
#[test]
fn a_point_moves_to_the_same_bits_whichever_block_moves_it() {
    for n_agents in 1..=3 {
        let (mut traj, mut scores) = agents_case(77 + n_agents as u64, 32, n_agents);
        let len = n_agents * 3 * 2;
        for c in 0..3 {
            traj.extend_from_within(c * len..(c + 1) * len);
            scores.push(scores[c]);
        }
        let dim = 2 * n_agents;
        let fit = MeanShift::params(6.0).check().unwrap().fit(&traj, &scores, n_agents, 3).unwrap();
        for c in 0..3 {
            let bits = |s: usize| fit.converged[s * dim..(s + 1) * dim].iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(c), bits(32 + c), "{n_agents} agents, candidate {c}");
            assert_eq!(fit.labels[c], fit.labels[32 + c]);
        }
    }
}

/// 30 pairs of candidates 1 m apart, pairs 50 m apart, bandwidth 5 m: both walkers of a
/// pair see the same window, so after the first step they stand on the same bits and
/// merge; 30 distinct moving points are more than the set of walkers compares one by
/// one (16), so its hash table takes the rest. The second step evaluates one window per
/// pair.
#[test]
fn many_distinct_walkers_still_merge() {
    let mut points = Vec::new();
    for p in 0..30 {
        let (x, y) = (50.0 * (p % 6) as f32, 50.0 * (p / 6) as f32);
        points.push([x, y]);
        points.push([x + 1.0, y]);
    }
    let traj: Vec<f32> = points.iter().flatten().copied().collect();
    let scores: Vec<f32> = (0..60).map(|i| (i % 7) as f32 * 0.1).collect();
    let ms = MeanShift::params(5.0).check().unwrap();
    let fit = ms.fit(&traj, &scores, 1, 1).unwrap();
    let reference = reference_fit(&ms, &traj, &scores, 1, 1).unwrap();
    assert_eq!(fit.modes.len(), 30);
    assert_eq!(fit.labels, reference.labels);
    // Past 16 distinct points and modes: the seed-by-seed sizes, scores and members.
    assert_modes_follow_labels(&fit, &scores);
    assert_eq!(fit.window_evaluations, 60 + 30);
    for pair in 0..30 {
        assert_eq!(fit.labels[2 * pair], fit.labels[2 * pair + 1]);
        assert_eq!(fit.converged[4 * pair..4 * pair + 2], fit.converged[4 * pair + 2..4 * pair + 4]);
    }
}

/// Scores hundreds of nats below the scene's best (raw cumulative advantages) underflow
/// every weight of their window against that best; the mode there is still its window's
/// mean weighted relative to the window's own best, by hand: one agent, one step, x = 0
/// (score 0) alone, and x = 20, 21 (scores -1000, -1001) together at b = 5, so the second
/// mode is at (20 + 21 e^-1) / (1 + e^-1). (Weighted against the scene's best, that
/// window's weights are all 0 and its mode came out at 0.)
#[test]
fn windows_far_below_the_best_score_keep_their_mode() {
    let ms = MeanShift::params(5.0).check().unwrap();
    let traj = [0.0f32, 0.0, 20.0, 0.0, 21.0, 0.0];
    let scores = [0.0f32, -1000.0, -1001.0];
    let fit = ms.fit(&traj, &scores, 1, 1).unwrap();
    let e = (-1.0f64).exp();
    let want = (20.0 + 21.0 * e) / (1.0 + e);
    assert_eq!(fit.labels, vec![0, 1, 1]);
    assert_eq!((fit.modes[0].trajectory[0], fit.modes[0].score), (0.0, 0.0));
    assert!((f64::from(fit.modes[1].trajectory[0]) - want).abs() < 1e-4, "{:?}", fit.modes[1]);
    assert!((f64::from(fit.modes[1].endpoint[0]) - want).abs() < 1e-4 && fit.modes[1].trajectory[1] == 0.0);
    assert_eq!((fit.modes[1].members.clone(), fit.modes[1].score), (vec![1, 2], -1000.0));
    assert_eq!(fit, reference_fit(&ms, &traj, &scores, 1, 1).unwrap());
}
