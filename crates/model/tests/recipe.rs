//! The decoder's recipe (DESIGN 4): anchors refined layer by layer, positions relative to
//! a reference path, and gradients reaching every layer.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use nashformer_model::*;
use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::{collate, tokenize, Padding};

const F: usize = 80;

/// Three decoder layers and intention points that differ per mode and agent, in metres
/// (the anchors the assertions below read; `tiny` itself uses current-speed units).
fn config(decoder: DecoderRecipe) -> ModelConfig {
    let mut cfg = ModelConfig::preset("tiny").unwrap();
    cfg.intention_unit = IntentionUnit::Metres;
    cfg.decoder_layers = 2;
    cfg.n_queries = 4;
    cfg.decoder = decoder;
    cfg.intention_points = (0..4).map(|i| [10.0 + 5.0 * i as f32, 1.0 - i as f32, 30.0, 2.0 * i as f32]).collect();
    cfg
}

fn input(cfg: &ModelConfig, n: u32) -> ModelInput {
    let scenes: Vec<_> = (0..n).map(|i| tokenize(&synthetic_crossing(i), &cfg.tokenizer).unwrap()).collect();
    let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax).unwrap();
    ModelInput::from_batch(&batch, cfg, &Device::Cpu).unwrap()
}

/// Makes layer `layer`'s trajectory head emit a constant: its last linear layer's weights
/// 0 and its bias `offset` on (mu_x, mu_y) at every step, 0 elsewhere.
fn constant_head(map: &VarMap, layer: usize, offset: [f32; 2]) {
    let data = map.data().lock().unwrap();
    let weight = &data[&format!("decoder.{layer}.trajectory_head.1.weight")];
    weight.set(&weight.zeros_like().unwrap()).unwrap();
    let mut bias = vec![0f32; F * TRAJECTORY_CHANNELS];
    for t in 0..F {
        bias[t * TRAJECTORY_CHANNELS] = offset[0];
        bias[t * TRAJECTORY_CHANNELS + 1] = offset[1];
    }
    data[&format!("decoder.{layer}.trajectory_head.1.bias")]
        .set(&Tensor::from_vec(bias, F * TRAJECTORY_CHANNELS, &Device::Cpu).unwrap())
        .unwrap();
}

/// Trajectories `[B, 2, K, F, 7]` as nested vectors `[B][2][K][F][7]`.
fn paths(t: &Tensor) -> Vec<Vec<Vec<Vec<Vec<f32>>>>> {
    let (b, _, k, f, c) = t.dims5().unwrap();
    let flat = t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let steps: Vec<Vec<f32>> = flat.chunks(c).map(<[f32]>::to_vec).collect();
    let modes: Vec<Vec<Vec<f32>>> = steps.chunks(f).map(<[Vec<f32>]>::to_vec).collect();
    let agents: Vec<Vec<Vec<Vec<f32>>>> = modes.chunks(k).map(<[Vec<Vec<f32>>]>::to_vec).collect();
    let scenes: Vec<_> = agents.chunks(2).map(<[_]>::to_vec).collect();
    assert_eq!(scenes.len(), b);
    scenes
}

#[test]
fn each_layer_is_anchored_at_the_previous_layer_s_endpoints() {
    let cfg = config(DecoderRecipe {
        refine_anchors: true,
        anchor_relative: true,
        map_along_path: 0,
        output_scale: 1.0,
        state_context: false,
        pair_features: false,
    });
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let offsets = [[1.0, 0.0], [0.0, 2.0], [-0.5, 0.25]];
    for (layer, offset) in offsets.iter().enumerate() {
        constant_head(&map, layer, *offset);
    }
    let inp = input(&cfg, 2);
    let out = model.forward(&inp).unwrap();
    assert_eq!(out.layers.len(), 3);
    // Each view's own agent's current speed, read from its history's last step.
    let (_, _, h, c) = inp.agents.dims4().unwrap();
    let agents = inp.agents.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let vx = nashformer_scene::token::agent_channel::TIME_ONE_HOT + h + 3;
    let a = inp.agents.dim(1).unwrap();
    let speed = |view: usize| {
        let row = &agents[((view * a) * h + h - 1) * c..][..c];
        row[vx].hypot(row[vx + 1])
    };
    // Expected: layer 0 follows the reference path to the intention point (tested on its
    // own in `reference`), plus its head's constant; each later layer starts from the
    // previous layer's path and adds its own constant.
    for b in 0..2 {
        for agent in 0..2 {
            for k in 0..4 {
                let point = cfg.intention_points[k];
                let anchor = [point[2 * agent], point[2 * agent + 1]];
                let reference = reference::reference_paths(&anchor, &[speed(b * 2 + agent)], F);
                let mut expected_anchor = anchor;
                for (layer, output) in out.layers.iter().enumerate() {
                    let anchors = output.anchors.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    let i = ((b * 2 + agent) * 4 + k) * 2;
                    for c in 0..2 {
                        assert!(
                            (anchors[i + c] - expected_anchor[c]).abs() < 1e-4,
                            "layer {layer} scene {b} agent {agent} mode {k}: anchor {} != {}",
                            anchors[i + c],
                            expected_anchor[c]
                        );
                    }
                    let traj = paths(&output.trajectories);
                    for t in 0..F {
                        for c in 0..2 {
                            let sum: f32 = offsets[..=layer].iter().map(|o| o[c]).sum();
                            let want = reference[t * 2 + c] + sum;
                            let got = traj[b][agent][k][t][c];
                            assert!((got - want).abs() < 1e-4, "layer {layer} step {t} channel {c}: {got} != {want}");
                        }
                    }
                    // The next layer's anchor is this layer's endpoint.
                    expected_anchor = [traj[b][agent][k][F - 1][0], traj[b][agent][k][F - 1][1]];
                }
            }
        }
    }
}

#[test]
fn the_original_recipe_keeps_the_anchors_and_emits_absolute_positions() {
    let cfg = config(DecoderRecipe::original());
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    for layer in 0..3 {
        constant_head(&map, layer, [3.0, -1.0]);
    }
    let out = model.forward(&input(&cfg, 1)).unwrap();
    for output in &out.layers {
        let anchors = output.anchors.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for agent in 0..2 {
            for k in 0..4 {
                let p = cfg.intention_points[k];
                assert_eq!(&anchors[(agent * 4 + k) * 2..][..2], &p[2 * agent..2 * agent + 2]);
            }
        }
        let traj = paths(&output.trajectories);
        assert_eq!(traj[0][1][2][40][0], 3.0);
        assert_eq!(traj[0][1][2][40][1], -1.0);
    }
}

#[test]
fn absolute_outputs_are_refined_at_their_endpoints() {
    let cfg = config(DecoderRecipe::default());
    assert!(cfg.decoder.refine_anchors && !cfg.decoder.anchor_relative);
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let offsets = [[4.0, 1.0], [-2.0, 0.5], [7.0, 7.0]];
    for (layer, offset) in offsets.iter().enumerate() {
        constant_head(&map, layer, *offset);
    }
    let out = model.forward(&input(&cfg, 1)).unwrap();
    // Each head emits its constant in metres; the next layer is anchored there.
    for (layer, output) in out.layers.iter().enumerate() {
        let anchors = output.anchors.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let traj = paths(&output.trajectories);
        for agent in 0..2 {
            for k in 0..4 {
                let want = match layer {
                    0 => [cfg.intention_points[k][2 * agent], cfg.intention_points[k][2 * agent + 1]],
                    _ => offsets[layer - 1],
                };
                assert_eq!(&anchors[(agent * 4 + k) * 2..][..2], &want, "layer {layer} agent {agent} mode {k}");
                assert_eq!(&traj[0][agent][k][F - 1][..2], &offsets[layer]);
            }
        }
    }
}

#[test]
fn gradients_reach_every_layer() {
    let relative = DecoderRecipe { anchor_relative: true, ..DecoderRecipe::default() };
    for decoder in [
        DecoderRecipe::original(),
        DecoderRecipe::default(),
        relative,
        DecoderRecipe { map_along_path: 8, ..DecoderRecipe::default() },
        DecoderRecipe { map_along_path: 8, ..relative },
    ] {
        let cfg = config(decoder);
        let map = VarMap::new();
        let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        let out = model.forward(&input(&cfg, 2)).unwrap();
        // A loss on every layer's output, as training has (each layer is supervised).
        let mut loss = Tensor::new(0f32, &Device::Cpu).unwrap();
        for layer in &out.layers {
            let part = (layer.trajectories.sqr().unwrap().mean_all().unwrap()
                + layer.logits.sqr().unwrap().mean_all().unwrap())
            .unwrap();
            loss = (loss + part).unwrap();
        }
        let grads = loss.backward().unwrap();
        let data = map.data().lock().unwrap();
        let vars: Vec<(&String, &Var)> = data.iter().collect();
        assert!(vars.iter().any(|(name, _)| name.starts_with("decoder.2.")));
        for (name, var) in vars {
            // A key bias adds the same q . b to every score of a query: softmax cancels
            // it, so its gradient is 0 by construction.
            if name.ends_with(".k.bias") {
                continue;
            }
            let grad = grads.get(var.as_tensor()).unwrap_or_else(|| panic!("{name} has no gradient"));
            let size = grad.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(size > 0.0 && size.is_finite(), "{name}: gradient magnitude {size}");
        }
    }
}

#[test]
fn the_output_scale_multiplies_positions_and_velocities_only() {
    let recipe = DecoderRecipe { output_scale: 10.0, ..DecoderRecipe::original() };
    let cfg = config(recipe);
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    // Every channel of the last layer's head emits 0.5: positions and velocities read 5 m
    // (m/s), the spread channels stay 0.5.
    let data = map.data().lock().unwrap();
    let weight = &data["decoder.1.trajectory_head.1.weight"];
    weight.set(&weight.zeros_like().unwrap()).unwrap();
    let bias = &data["decoder.1.trajectory_head.1.bias"];
    bias.set(&(bias.ones_like().unwrap() * 0.5).unwrap()).unwrap();
    drop(data);
    let out = model.forward(&input(&cfg, 1)).unwrap();
    let traj = paths(&out.layers[1].trajectories);
    assert_eq!(traj[0][0][1][17], vec![5.0, 5.0, 0.5, 0.5, 0.5, 5.0, 5.0]);
}

#[test]
fn configs_without_the_scales_read_raw_metres_and_bad_scales_are_named() {
    let mut value = serde_json::to_value(DecoderRecipe::default()).unwrap();
    value.as_object_mut().unwrap().remove("output_scale");
    let old: DecoderRecipe = serde_json::from_value(value).unwrap();
    assert_eq!(old.output_scale, 1.0);
    for bad in [0.0, -2.0, f32::NAN, f32::INFINITY] {
        let mut cfg = config(DecoderRecipe::default());
        cfg.decoder.output_scale = bad;
        let err = cfg.check().unwrap_err().to_string();
        assert!(err.contains("decoder.output_scale"), "{bad}: {err}");
        let mut cfg = config(DecoderRecipe::default());
        cfg.input_scale = bad;
        let err = cfg.check().unwrap_err().to_string();
        assert!(err.contains("input_scale"), "{bad}: {err}");
    }
    let mut value = serde_json::to_value(ModelConfig::preset("tiny").unwrap()).unwrap();
    value.as_object_mut().unwrap().remove("input_scale");
    assert_eq!(serde_json::from_value::<ModelConfig>(value).unwrap().input_scale, 1.0);
}
