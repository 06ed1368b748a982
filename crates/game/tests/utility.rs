//! The utility model on real WOMD scenarios: the IRL loss falls during training, and
//! held-out logged actions are more likely than perturbed ones.

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use nashformer_game::features::{logged_pairs, STATE_DIM};
use nashformer_game::{UtilityConfig, UtilityModel};
use nashformer_scene::read_scenarios;
use nashformer_scene::testdata::shared_file;

fn tensors(cfg: &UtilityConfig, states: &[f32], actions: &[f32], perturb: [f32; 2]) -> (Tensor, Tensor) {
    let n = actions.len() / 2;
    let clamped: Vec<f32> = actions.chunks(2).flat_map(|u| cfg.clamp([u[0] + perturb[0], u[1] + perturb[1]])).collect();
    (
        Tensor::from_slice(states, (n, STATE_DIM), &Device::Cpu).unwrap(),
        Tensor::from_vec(clamped, (n, 2), &Device::Cpu).unwrap(),
    )
}

#[test]
fn logged_actions_beat_perturbed_ones_on_held_out_scenes() {
    let Some(path) = shared_file("utility model", "womd/real_extra.tfrecord") else { return };
    let scenarios = read_scenarios(&path).unwrap();
    let (train_scenes, held_out) = scenarios.split_at(scenarios.len() - 6);
    let (mut states, mut actions) = (Vec::new(), Vec::new());
    for s in train_scenes.iter().step_by(3) {
        let (x, u) = logged_pairs(s, 0.1);
        states.extend(x);
        actions.extend(u);
    }
    let (mut test_states, mut test_actions) = (Vec::new(), Vec::new());
    for s in held_out {
        let (x, u) = logged_pairs(s, 0.1);
        test_states.extend(x);
        test_actions.extend(u);
    }
    let n = actions.len() / 2;
    assert!(n > 10_000, "{n} training pairs");
    let cfg = UtilityConfig::default();
    let map = VarMap::new();
    let model = UtilityModel::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let mut opt = AdamW::new(map.all_vars(), ParamsAdamW { lr: 3e-3, ..Default::default() }).unwrap();
    let (all_x, all_u) = tensors(&cfg, &states, &actions, [0.0, 0.0]);
    let batch = 2048;
    let mut losses = Vec::new();
    for step in 0..150 {
        let start = (step * batch) % (n - batch);
        let (x, u) = (all_x.narrow(0, start, batch).unwrap(), all_u.narrow(0, start, batch).unwrap());
        let loss = model.irl_loss(&x, &u).unwrap();
        losses.push(loss.to_scalar::<f32>().unwrap());
        opt.backward_step(&loss).unwrap();
    }
    let early: f32 = losses[..10].iter().sum::<f32>() / 10.0;
    let late: f32 = losses[140..].iter().sum::<f32>() / 10.0;
    assert!(late < early - 0.5, "IRL loss {early} -> {late}");
    let mean_ll = |perturb: [f32; 2]| {
        let (x, u) = tensors(&cfg, &test_states, &test_actions, perturb);
        model.advantage(&x, &u).unwrap().mean_all().unwrap().to_scalar::<f32>().unwrap()
    };
    let logged = mean_ll([0.0, 0.0]);
    for perturb in [[1.5, 0.0], [-1.5, 0.0], [0.0, 0.15], [0.0, -0.15]] {
        let other = mean_ll(perturb);
        eprintln!(
            "held-out log-likelihood: logged {logged:.3}, perturbed by {perturb:?} {other:.3}, margin {:.3}",
            logged - other
        );
        assert!(logged > other + 0.3, "perturbed by {perturb:?}: {other} vs logged {logged}");
    }
}
