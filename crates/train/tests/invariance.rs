//! What the model's outputs must not depend on: the other scenes of a batch (their padding),
//! the attention's neighbourhood when it holds every token, and where the scene lies in the
//! world (the world-frame predictions move with it).

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_model::{Attention, ModelConfig, ModelInput, NashFormer};
use nashformer_scene::testdata::moved;
use nashformer_scene::{collate, tokenize, Batch, Padding, Scenario};
use nashformer_sim::{generate_scene, SimConfig};
use nashformer_train::evaluation::predictions::world_paths;
use nashformer_train::init::deterministic_init;

fn config(attention: Attention) -> ModelConfig {
    let mut cfg = ModelConfig::preset("tiny").unwrap();
    cfg.attention = attention;
    cfg.intention_points =
        (0..cfg.n_queries).map(|i| [0.3 * i as f32, 0.1 * i as f32, 4.0 - 0.2 * i as f32, 0.2]).collect();
    cfg
}

fn scenes(n: u64) -> Vec<Scenario> {
    (0..n).map(|i| generate_scene(&SimConfig::default(), 17, i).unwrap().scenario).collect()
}

fn batch(cfg: &ModelConfig, scenes: &[Scenario]) -> Batch {
    let tokens: Vec<_> = scenes.iter().map(|s| tokenize(s, &cfg.tokenizer).unwrap()).collect();
    collate(&tokens, &cfg.tokenizer, Padding::BatchMax).unwrap()
}

/// The final layer's trajectories `[B, 2, K, F, C]` and logits `[B, K]`.
fn forward(model: &NashFormer, cfg: &ModelConfig, batch: &Batch) -> (Tensor, Tensor) {
    let out = model.forward(&ModelInput::from_batch(batch, cfg, &Device::Cpu).unwrap()).unwrap();
    let p = out.prediction();
    (p.trajectories.clone(), p.logits.clone())
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// The largest difference relative to max(1, |value|).
fn worst(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / x.abs().max(1.0)).fold(0.0, f32::max)
}

#[test]
fn a_scene_alone_and_batched_with_others_gives_the_same_outputs() {
    for (seed, attention) in [(1, Attention::Dense), (2, Attention::Dense), (3, Attention::Local { k: 8 })] {
        let cfg = config(attention);
        let map = VarMap::new();
        let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        deterministic_init(&map, seed).unwrap();
        let all = scenes(4);
        let alone = batch(&cfg, &all[1..2]);
        let together = batch(&cfg, &[all[0].clone(), all[1].clone(), all[2].clone(), all[3].clone()]);
        // The batch pads to its largest scene: scene 1's padding differs in the two.
        assert!(
            together.n_agents > alone.n_agents || together.n_segments > alone.n_segments,
            "the test needs scenes of different sizes ({} / {} agents, {} / {} segments)",
            alone.n_agents,
            together.n_agents,
            alone.n_segments,
            together.n_segments
        );
        let (t1, l1) = forward(&model, &cfg, &alone);
        let (t4, l4) = forward(&model, &cfg, &together);
        let d_traj = worst(&values(&t1), &values(&t4.narrow(0, 1, 1).unwrap()));
        let d_logit = worst(&values(&l1), &values(&l4.narrow(0, 1, 1).unwrap()));
        // The matrix products sum in another order for another batch shape. On these seeded
        // weights (the training runs' initialisation) the scene alone and in the batch of
        // four differ by 6.6e-7 of max(1, |value|) (seed 1); on candle's default random
        // weights, which were used here before, by up to 1.3e-3 (1 run of 40, outputs up to
        // ~70 m). A padding leak moves outputs by 1e-2 and more.
        let (t2, _) = forward(&model, &cfg, &batch(&cfg, &[all[1].clone(), all[1].clone()]));
        let floor = worst(&values(&t1), &values(&t2.narrow(0, 1, 1).unwrap()));
        assert!(
            d_traj < 1e-3 && d_logit < 1e-3,
            "{attention:?}: trajectories {d_traj}, logits {d_logit} (the same scene twice: {floor})"
        );
    }
}

#[test]
fn local_attention_over_every_token_equals_dense_attention() {
    let dense = config(Attention::Dense);
    let local = config(Attention::Local { k: 100_000 });
    let map = VarMap::new();
    let vb = VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu);
    let a = NashFormer::new(&dense, vb.clone()).unwrap();
    let n_vars = map.all_vars().len();
    let b = NashFormer::new(&local, vb).unwrap();
    assert_eq!(map.all_vars().len(), n_vars, "both models read the same weights");
    let input = batch(&dense, &scenes(3));
    let (ta, la) = forward(&a, &dense, &input);
    let (tb, lb) = forward(&b, &local, &input);
    let (dt, dl) = (worst(&values(&ta), &values(&tb)), worst(&values(&la), &values(&lb)));
    assert!(dt < 1e-5 && dl < 1e-5, "trajectories {dt}, logits {dl}");
}

#[test]
fn world_frame_predictions_move_with_the_scene() {
    let cfg = config(Attention::Local { k: 8 });
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let (theta, dx, dy) = (2.1_f64, -830.0, 4120.0);
    let here = scenes(2);
    let there: Vec<Scenario> = here.iter().map(|s| moved(s, theta, dx, dy)).collect();
    let paths = |scenes: &[Scenario]| {
        let b = batch(&cfg, scenes);
        let (t, _) = forward(&model, &cfg, &b);
        world_paths(&b, &t).unwrap()
    };
    let (a, b) = (paths(&here), paths(&there));
    let (sn, cs) = theta.sin_cos();
    let mut largest = 0f64;
    for (scene_a, scene_b) in a.iter().zip(&b) {
        for (mode_a, mode_b) in scene_a.iter().zip(scene_b) {
            for (agent_a, agent_b) in mode_a.iter().zip(mode_b) {
                for (p, q) in agent_a.iter().zip(agent_b) {
                    let (x, y) = (f64::from(p[0]), f64::from(p[1]));
                    let want = (cs * x - sn * y + dx, sn * x + cs * y + dy);
                    largest = largest.max((want.0 - f64::from(q[0])).hypot(want.1 - f64::from(q[1])));
                }
            }
        }
    }
    // f32 world coordinates near 4 km carry about 0.5 mm of rounding.
    assert!(largest < 0.01, "a predicted point is {largest} m from where the moved scene puts it");
    // And the predictions are not all at one place (the test would pass trivially).
    let spread = a[0][0][0].first().zip(a[0][0][0].last()).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]));
    assert!(spread.is_some_and(|d| d > 0.0), "the predicted path has no extent");
}
