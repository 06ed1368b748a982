//! The evaluation path checked with predictions whose answer is known: the ground truth
//! itself, put into the model's output tensors (each view's own agent's future in its own
//! frame, `[B, 2, K, F, C]`) and taken through the same frames, 2 Hz sampling, selection
//! and WOMD metrics as a trained model's output (`evaluation::Scorer`, what `eval` runs).

use candle_core::{Device, Tensor};
use nashformer_model::ModelConfig;
use nashformer_sampling::Sampler;
use nashformer_scene::{collate, tokenize, Batch, Padding, Scenario};
use nashformer_sim::{generate_scene, SimConfig};
use nashformer_train::evaluation::{EvalReport, EvalSettings, Scorer};
use nashformer_train::game::GameMeans;

/// Modes per scene.
const K: usize = 6;

fn scenes(n: u64) -> (Vec<Scenario>, Batch) {
    let cfg = ModelConfig::preset("tiny").unwrap();
    let scenarios: Vec<Scenario> =
        (0..n).map(|i| generate_scene(&SimConfig::default(), 11, i).unwrap().scenario).collect();
    let tokens: Vec<_> = scenarios.iter().map(|s| tokenize(s, &cfg.tokenizer).unwrap()).collect();
    let batch = collate(&tokens, &cfg.tokenizer, Padding::BatchMax).unwrap();
    (scenarios, batch)
}

/// `[B, 2, K, F, 2]` trajectories: mode k of view a is `path(scene, a, k, t)`, in view a's frame.
fn trajectories(batch: &Batch, path: impl Fn(usize, usize, usize, usize) -> [f32; 2]) -> Tensor {
    let (b, f) = (batch.batch_size, batch.n_future);
    let mut v = Vec::with_capacity(b * 2 * K * f * 2);
    for scene in 0..b {
        for a in 0..2 {
            for k in 0..K {
                for t in 0..f {
                    v.extend(path(scene, a, k, t));
                }
            }
        }
    }
    Tensor::from_vec(v, (b, 2, K, f, 2), &Device::Cpu).unwrap()
}

/// Target `who`'s future (0: the view's own, 1: the other) at step t, in view `a`'s frame.
fn truth(batch: &Batch, scene: usize, a: usize, who: usize, t: usize) -> [f32; 2] {
    let f = batch.n_future;
    let i = (((scene * 2 + a) * 2 + who) * f + t) * 4;
    [batch.future[i], batch.future[i + 1]]
}

fn score(scenarios: &[Scenario], batch: &Batch, traj: &Tensor) -> EvalReport {
    let settings = EvalSettings {
        samplers: vec![Sampler::Nms { threshold: 2.5 }],
        batch_size: scenarios.len(),
        game: None,
        labels: None,
        keep: Vec::new(),
        device: Device::Cpu,
        lane_snap: None,
    };
    // Mode 0 the most probable, the same logits in every scene.
    let logits: Vec<f32> = (0..scenarios.len()).flat_map(|_| (0..K).map(|k| -(k as f32))).collect();
    let logits = Tensor::from_vec(logits, (scenarios.len(), K), &Device::Cpu).unwrap();
    let mut scorer = Scorer::new(&settings).unwrap();
    let pairs: Vec<(&Scenario, [usize; 2])> =
        scenarios.iter().zip(&batch.target_track_indices).map(|(s, p)| (s, *p)).collect();
    let indices: Vec<usize> = (0..scenarios.len()).collect();
    scorer.add_batch(batch, traj, &logits, &pairs, &indices).unwrap();
    scorer.finish(scenarios.len(), &GameMeans::default()).0
}

#[test]
fn the_ground_truth_scores_perfectly_and_a_known_offset_scores_its_length() {
    let (scenarios, batch) = scenes(10);
    // Mode 0 is the truth; the others are 40 m off sideways (distinct, and all misses).
    let perfect = trajectories(&batch, |s, a, k, t| {
        let p = truth(&batch, s, a, 0, t);
        [p[0], p[1] + 40.0 * k as f32]
    });
    let r = &score(&scenarios, &batch, &perfect).samplers[0];
    assert!(r.womd.min_ade.unwrap() < 1e-4, "{:?}", r.womd);
    assert!(r.womd.min_fde.unwrap() < 1e-4, "{:?}", r.womd);
    assert_eq!(r.womd.miss_rate, Some(0.0));
    // The true mode is each scene's most confident and every other mode misses: every
    // bucket's precision is 1 at every recall.
    assert_eq!(r.womd.map, Some(1.0));
    for row in &r.womd_breakdown.breakdown {
        if let Some(ade) = row.values.min_ade {
            assert!(ade < 1e-4, "{row:?}");
        }
    }

    // Every mode moved by (3, 4) m in each target's own frame: a displacement of exactly
    // 5 m at every step (a rotation keeps lengths), so minADE = minFDE = 5 at every horizon.
    let offset = trajectories(&batch, |s, a, _, t| {
        let p = truth(&batch, s, a, 0, t);
        [p[0] + 3.0, p[1] + 4.0]
    });
    let r = &score(&scenarios, &batch, &offset).samplers[0];
    for row in &r.womd_breakdown.breakdown {
        if let (Some(ade), Some(fde)) = (row.values.min_ade, row.values.min_fde) {
            assert!((ade - 5.0).abs() < 1e-3 && (fde - 5.0).abs() < 1e-3, "{row:?}");
        }
    }
}

#[test]
fn swapped_agents_and_shifted_steps_are_caught() {
    let (scenarios, batch) = scenes(10);
    // Each view given the *other* target's future (in its own frame): the pair swapped.
    let swapped = trajectories(&batch, |s, a, _, t| truth(&batch, s, a, 1, t));
    let r = &score(&scenarios, &batch, &swapped).samplers[0];
    assert!(r.womd.min_ade.unwrap() > 2.0, "swapping the agents must cost metres: {:?}", r.womd);
    assert_eq!(r.womd.miss_rate, Some(1.0));
    // The truth one step late (each point the next step's): the 2 Hz sampling would have to
    // be off by one to score it 0.
    let f = batch.n_future;
    let late = trajectories(&batch, |s, a, _, t| truth(&batch, s, a, 0, (t + 1).min(f - 1)));
    let r = &score(&scenarios, &batch, &late).samplers[0];
    let ade = r.womd.min_ade.unwrap();
    assert!(ade > 0.2, "a step off is a step's distance off: {ade}");
}
