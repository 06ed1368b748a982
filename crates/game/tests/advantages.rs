//! Cumulative advantages (eq. 11) against a reference built in this test from the
//! documented definitions: each candidate's states from its positions (speed and heading
//! from the displacement to the next point, the last point keeping the previous heading),
//! the other agents at constant velocity, each step's features from
//! `features::state_features`, and the advantages from the utility model's tensor path
//! (`UtilityModel::advantage`, with gradients; the scoring under test runs in plain f32).
//! Scored from every k-th step, the sum is k times the reference's advantages at steps
//! 0, k, 2k, ...

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_game::features::{action, lane_index, state_features, Kinematic, STATE_DIM};
use nashformer_game::{cumulative_advantages, cumulative_advantages_every, UtilityConfig, UtilityModel};
use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::Scenario;

type Candidate = [Vec<[f32; 2]>; 2];

const DT: f32 = 0.1;

fn model() -> UtilityModel {
    let map = VarMap::new();
    UtilityModel::new(&UtilityConfig::default(), VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap()
}

fn state(s: &nashformer_scene::ObjectState) -> Kinematic {
    Kinematic { x: s.x as f32, y: s.y as f32, heading: s.heading, speed: s.speed() }
}

/// Both targets' logged futures, their progress scaled by `scale[i]` and shifted sideways
/// by `shift[i]` metres: distinct, plausible candidates.
fn candidate(scenario: &Scenario, scale: [f32; 2], shift: [f32; 2], n_steps: usize) -> Candidate {
    let now = scenario.current_time_index;
    [0, 1].map(|i| {
        let track = &scenario.tracks[i];
        let start = state(&track.states[now]);
        let (s, c) = start.heading.sin_cos();
        (1..=n_steps)
            .map(|t| {
                let p = &track.states[now + t];
                let (dx, dy) = (p.x as f32 - start.x, p.y as f32 - start.y);
                [start.x + dx * scale[i] - s * shift[i], start.y + dy * scale[i] + c * shift[i]]
            })
            .collect()
    })
}

/// The states along a path from `start`, as the docs define them.
fn states_along(start: Kinematic, path: &[[f32; 2]]) -> Vec<Kinematic> {
    let mut points = vec![[start.x, start.y]];
    points.extend_from_slice(path);
    let mut out = vec![start];
    let mut heading = start.heading;
    for t in 1..points.len() {
        let (a, b) = if t + 1 < points.len() { (points[t], points[t + 1]) } else { (points[t - 1], points[t]) };
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let d = dx.hypot(dy);
        if d > 0.05 {
            heading = dy.atan2(dx);
        }
        out.push(Kinematic { x: points[t][0], y: points[t][1], heading, speed: d / DT });
    }
    out
}

/// Each step's advantage summed over both targets, `[T]`, by the tensor path.
fn reference_steps(model: &UtilityModel, scenario: &Scenario, candidate: &Candidate) -> Vec<f32> {
    let now = scenario.current_time_index;
    let lanes = lane_index(scenario);
    let current = [0, 1].map(|i| state(&scenario.tracks[i].states[now]));
    let previous = [0, 1].map(|i| state(&scenario.tracks[i].states[now - 1]));
    let others: Vec<Kinematic> =
        scenario.tracks[2..].iter().filter(|t| t.states[now].valid).map(|t| state(&t.states[now])).collect();
    let states = [states_along(current[0], &candidate[0]), states_along(current[1], &candidate[1])];
    let n_steps = candidate[0].len().min(candidate[1].len());
    let (mut x, mut u) = (Vec::new(), Vec::new());
    for t in 0..n_steps {
        let rest: Vec<Kinematic> = others
            .iter()
            .map(|k| {
                let d = k.speed * DT * t as f32;
                Kinematic { x: k.x + d * k.heading.cos(), y: k.y + d * k.heading.sin(), ..*k }
            })
            .collect();
        for i in 0..2 {
            let prev = if t == 0 { previous[i] } else { states[i][t - 1] };
            state_features(&states[i][t], Some(&prev), Some(&states[1 - i][t]), &rest, &lanes, DT, &mut x);
            u.extend(model.config().clamp(action(&states[i][t], &states[i][t + 1], DT)));
        }
    }
    let n = u.len() / 2;
    let x = Tensor::from_vec(x, (n, STATE_DIM), &Device::Cpu).unwrap();
    let u = Tensor::from_vec(u, (n, 2), &Device::Cpu).unwrap();
    let a = model.advantage(&x, &u).unwrap().to_vec1::<f32>().unwrap();
    a.chunks(2).map(|pair| pair[0] + pair[1]).collect()
}

/// The two sides sum up to 160 advantages of a few nats each, in different orders and
/// with different roundings (plain f32 against candle's tensors): within 1e-4 of the sum
/// of their magnitudes.
fn assert_close(got: f32, want: f64, magnitude: f64, what: &str) {
    assert!((f64::from(got) - want).abs() <= 1e-4 * (1.0 + magnitude), "{what}: {got} vs {want}");
}

#[test]
fn every_kth_step_is_k_times_the_reference_at_those_steps() {
    let scenario = synthetic_crossing(1);
    assert_eq!([scenario.tracks[0].id, scenario.tracks[1].id], [1, 2], "the interactive pair");
    let model = model();
    let candidates: Vec<Candidate> = [([1.0, 1.0], [0.0, 0.0]), ([0.6, 1.1], [0.5, -1.0]), ([1.2, 0.3], [-2.0, 0.0])]
        .into_iter()
        .map(|(scale, shift)| candidate(&scenario, scale, shift, 80))
        .collect();
    let reference: Vec<Vec<f32>> = candidates.iter().map(|c| reference_steps(&model, &scenario, c)).collect();
    for every in [1, 2, 5, 7, 10, 80] {
        let got = cumulative_advantages_every(&model, &scenario, [0, 1], &candidates, DT, every, &Device::Cpu).unwrap();
        for (k, (g, steps)) in got.iter().zip(&reference).enumerate() {
            let scored = steps.iter().step_by(every).map(|&a| f64::from(a));
            let want: f64 = every as f64 * scored.clone().sum::<f64>();
            let magnitude: f64 = every as f64 * scored.map(f64::abs).sum::<f64>();
            assert_close(*g, want, magnitude, &format!("every {every}, candidate {k}"));
        }
    }
    // Every step is the full sum, and `cumulative_advantages` is `every = 1` exactly.
    let full = cumulative_advantages(&model, &scenario, [0, 1], &candidates, DT, &Device::Cpu).unwrap();
    let one = cumulative_advantages_every(&model, &scenario, [0, 1], &candidates, DT, 1, &Device::Cpu).unwrap();
    assert_eq!(full, one);
    // The candidates score differently: the test is not of a constant.
    assert!(full.windows(2).all(|w| (w[0] - w[1]).abs() > 1e-3), "{full:?}");
}

#[test]
fn candidates_of_different_lengths_are_each_scored_over_their_own_steps() {
    let scenario = synthetic_crossing(2);
    let model = model();
    let long = candidate(&scenario, [1.0, 0.9], [0.0, 0.5], 80);
    let short = candidate(&scenario, [0.8, 1.0], [1.0, 0.0], 33);
    for every in [1, 5] {
        let score = |c: &[Candidate]| {
            cumulative_advantages_every(&model, &scenario, [0, 1], c, DT, every, &Device::Cpu).unwrap()
        };
        let both = score(&[long.clone(), short.clone()]);
        let alone = [score(std::slice::from_ref(&long))[0], score(std::slice::from_ref(&short))[0]];
        // Scored in one batch or alone: the same rows, up to the matrix products' blocking.
        for (b, a) in both.iter().zip(&alone) {
            assert!((b - a).abs() <= 1e-5 * (1.0 + a.abs()), "every {every}: {both:?} vs {alone:?}");
        }
        assert!(alone[0] != alone[1]);
    }
}

#[test]
fn every_zero_is_an_error() {
    let scenario = synthetic_crossing(0);
    let c = candidate(&scenario, [1.0, 1.0], [0.0, 0.0], 10);
    let err = cumulative_advantages_every(&model(), &scenario, [0, 1], &[c], DT, 0, &Device::Cpu).unwrap_err();
    assert!(err.to_string().contains("every = 0: must be at least 1 step"), "{err}");
}
