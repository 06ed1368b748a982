//! Shapes of every block and of the whole forward pass on CPU; save / load gives the
//! same outputs.

use candle_core::{DType, Device, Module, Tensor};
use candle_nn::{VarBuilder, VarMap};
use nashformer_model::*;
use nashformer_scene::testdata::synthetic_crossing;
use nashformer_scene::{collate, tokenize, Padding};

fn tiny() -> ModelConfig {
    let mut cfg = ModelConfig::preset("tiny").unwrap();
    cfg.intention_points =
        (0..cfg.n_queries).map(|i| [5.0 * i as f32, 0.5 * i as f32, 40.0 - 2.0 * i as f32, 1.0]).collect();
    cfg
}

fn input(cfg: &ModelConfig, n: u32) -> ModelInput {
    let scenes: Vec<_> = (0..n).map(|i| tokenize(&synthetic_crossing(i), &cfg.tokenizer).unwrap()).collect();
    let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax).unwrap();
    ModelInput::from_batch(&batch, cfg, &Device::Cpu).unwrap()
}

#[test]
fn blocks_have_the_documented_shapes() {
    let dev = Device::Cpu;
    let map = VarMap::new();
    let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
    let mlp = Mlp::new(&[3, 8, 5], vb.pp("mlp")).unwrap();
    assert_eq!(mlp.forward(&Tensor::zeros((2, 7, 3), DType::F32, &dev).unwrap()).unwrap().dims(), &[2, 7, 5]);
    let mha = MultiHeadAttention::new(16, 4, vb.pp("mha")).unwrap();
    let q = Tensor::randn(0f32, 1.0, (2, 3, 16), &dev).unwrap();
    let m = Tensor::randn(0f32, 1.0, (2, 9, 16), &dev).unwrap();
    assert_eq!(mha.forward(&q, &m, None).unwrap().dims(), &[2, 3, 16]);
    let layer = TransformerLayer::new(16, 4, vb.pp("layer")).unwrap();
    assert_eq!(layer.forward(&m, None).unwrap().dims(), &[2, 9, 16]);
    let poly = PolylineEncoder::new(6, 12, 10, vb.pp("poly")).unwrap();
    let points = Tensor::randn(0f32, 1.0, (4, 20, 6), &dev).unwrap();
    let mut mask = vec![1f32; 4 * 20];
    mask[60..80].fill(0.0); // polyline 3 has no valid point
    let mask = Tensor::from_vec(mask, (4, 20), &dev).unwrap();
    let out = poly.forward(&points, &mask).unwrap();
    assert_eq!(out.dims(), &[4, 10]);
    assert_eq!(
        out.get(3).unwrap().abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(),
        0.0,
        "empty polylines encode to zero"
    );
    let xy = Tensor::zeros((2, 5, 2), DType::F32, &dev).unwrap();
    assert_eq!(position_embedding(&xy, 16).unwrap().dims(), &[2, 5, 16]);
}

#[test]
fn forward_shapes_for_dense_and_local_attention() {
    for attention in [Attention::Dense, Attention::Local { k: 8 }] {
        let mut cfg = tiny();
        cfg.attention = attention;
        cfg.dense_future = true;
        cfg.tokenizer.agent_futures = true;
        let map = VarMap::new();
        let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        let inp = input(&cfg, 3);
        let out = model.forward(&inp).unwrap();
        assert_eq!(out.layers.len(), cfg.decoder_layers + 1);
        for layer in &out.layers {
            assert_eq!(layer.trajectories.dims(), &[3, 2, cfg.n_queries, 80, TRAJECTORY_CHANNELS]);
            assert_eq!(layer.logits.dims(), &[3, cfg.n_queries]);
            let s = layer.trajectories.sum_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(s.is_finite());
        }
        let a = inp.agents.dim(1).unwrap();
        assert_eq!(out.dense_future.unwrap().dims(), &[3, 2, a, 80, 4]);
    }
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let cfg = tiny();
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let inp = input(&cfg, 2);
    let before =
        model.forward(&inp).unwrap().prediction().trajectories.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("w.safetensors");
    map.save(&path).unwrap();
    let mut loaded = VarMap::new();
    let model2 = NashFormer::new(&cfg, VarBuilder::from_varmap(&loaded, DType::F32, &Device::Cpu)).unwrap();
    loaded.load(&path).unwrap();
    let after =
        model2.forward(&inp).unwrap().prediction().trajectories.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(before == after, "bitwise equal after a save / load");
}

/// The batch's forward pass in slices on two threads equals the whole batch's, layer by
/// layer and with dense futures (each scene's outputs depend on that scene alone), and
/// one slice's outputs equal that slice's own forward pass: within float32 rounding (gemm
/// blocks a product by its rows, so fewer rows sum in another order), 1e-4 of each
/// tensor's largest magnitude (the weights are fresh random ones each run; per element,
/// differences reached 1.3e-4 of a small value).
#[test]
fn the_parallel_forward_pass_equals_the_whole_batch_s() {
    let mut cfg = tiny();
    cfg.dense_future = true;
    cfg.tokenizer.agent_futures = true;
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let inp = input(&cfg, 5);
    let whole = model.forward(&inp).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let parallel = pool.install(|| model.forward_parallel(&inp)).unwrap();
    let values = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let close = |a: &Tensor, b: &Tensor, what: &str| {
        assert_eq!(a.dims(), b.dims(), "{what}");
        let (a, b) = (values(a), values(b));
        let scale = b.iter().fold(1f32, |m, y| m.max(y.abs()));
        let worst = a.iter().zip(&b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(worst <= 1e-4 * scale, "{what}: differs by {worst} (largest magnitude {scale})");
    };
    assert_eq!(parallel.layers.len(), whole.layers.len());
    for (p, w) in parallel.layers.iter().zip(&whole.layers) {
        close(&p.trajectories, &w.trajectories, "trajectories");
        close(&p.logits, &w.logits, "logits");
        close(&p.anchors, &w.anchors, "anchors");
    }
    close(parallel.dense_future.as_ref().unwrap(), whole.dense_future.as_ref().unwrap(), "dense futures");
    let last_two = model.forward(&inp.scenes(3, 2).unwrap()).unwrap();
    close(&last_two.prediction().logits, &whole.prediction().logits.narrow(0, 3, 2).unwrap(), "a slice's logits");
}

#[test]
fn missing_intention_points_are_a_clear_error() {
    let cfg = ModelConfig::preset("tiny").unwrap();
    let map = VarMap::new();
    let err = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap_err();
    assert!(err.to_string().contains("intention-points"), "{err}");
    assert!(ModelConfig::preset("huge").is_err());
}

#[test]
fn predictions_do_not_change_when_the_scene_moves() {
    let mut cfg = tiny();
    cfg.attention = Attention::Local { k: 8 };
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let run = |scenes: Vec<nashformer_scene::Scenario>| -> Vec<f32> {
        let tokens: Vec<_> = scenes.iter().map(|s| tokenize(s, &cfg.tokenizer).unwrap()).collect();
        let batch = collate(&tokens, &cfg.tokenizer, Padding::BatchMax).unwrap();
        let out = model.forward(&ModelInput::from_batch(&batch, &cfg, &Device::Cpu).unwrap()).unwrap();
        let p = out.prediction();
        let mut v = p.trajectories.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        v.extend(p.logits.flatten_all().unwrap().to_vec1::<f32>().unwrap());
        v
    };
    let scenes: Vec<_> = (0..2).map(synthetic_crossing).collect();
    let base = run(scenes.clone());
    let shifted = run(scenes.iter().map(|s| nashformer_scene::testdata::moved(s, 2.1, -830.0, 4120.0)).collect());
    let worst = base.iter().zip(&shifted).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-3, "largest change {worst}");
}

/// `target_state` holds both targets' last observed velocity (in units of
/// `STATE_SPEED_UNIT`) and acceleration, read back from the agent channels of the batch.
#[test]
fn the_target_state_is_both_targets_kinematics() {
    use nashformer_scene::token::agent_channel as ac;
    let cfg = tiny();
    let scenes: Vec<_> = (0..2).map(|i| tokenize(&synthetic_crossing(i), &cfg.tokenizer).unwrap()).collect();
    let batch = collate(&scenes, &cfg.tokenizer, Padding::BatchMax).unwrap();
    let input = ModelInput::from_batch(&batch, &cfg, &Device::Cpu).unwrap();
    assert_eq!(input.target_state.dims(), &[4, 8]);
    let state = input.target_state.to_vec2::<f32>().unwrap();
    let (a, h, ca) = (batch.n_agents, batch.n_history, batch.agent_channels);
    let after = ac::TIME_ONE_HOT + h;
    for (view, row) in state.iter().enumerate() {
        for slot in 0..2 {
            let base = (view * a + slot) * h;
            let step = (0..h).rev().find(|&t| batch.agents_valid[base + t] == 1).unwrap();
            let ch = &batch.agents[(base + step) * ca..][..ca];
            let want = [
                ch[after + ac::after_time::VX] / STATE_SPEED_UNIT,
                ch[after + ac::after_time::VY] / STATE_SPEED_UNIT,
                ch[after + ac::after_time::AX],
                ch[after + ac::after_time::AY],
            ];
            assert_eq!(&row[slot * 4..slot * 4 + 4], &want, "view {view} slot {slot}");
        }
    }
    // The own agent moves (the crossing's targets drive), so the test is not all zeros.
    assert!(state.iter().all(|r| r[0] > 0.0), "{state:?}");
}

/// With `IntentionUnit::CurrentSpeed`, the first layer's anchors are the points times each
/// view's own agent's speed at the current step (at least `ANCHOR_MIN_SPEED`), read here
/// from the scenario's states rather than the tokens.
#[test]
fn current_speed_anchors_scale_with_each_agents_speed() {
    let mut cfg = tiny();
    cfg.intention_unit = IntentionUnit::CurrentSpeed;
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let scenes: Vec<_> = (0..2).map(synthetic_crossing).collect();
    let tokens: Vec<_> = scenes.iter().map(|s| tokenize(s, &cfg.tokenizer).unwrap()).collect();
    let batch = collate(&tokens, &cfg.tokenizer, Padding::BatchMax).unwrap();
    let input = ModelInput::from_batch(&batch, &cfg, &Device::Cpu).unwrap();
    let anchors = model.forward(&input).unwrap().layers[0].anchors.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let k = cfg.n_queries;
    for (b, (scene, t)) in scenes.iter().zip(&tokens).enumerate() {
        for slot in 0..2 {
            let state = scene.tracks[t.target_track_indices[slot]].states[scene.current_time_index];
            let scale = state.vx.hypot(state.vy).max(ANCHOR_MIN_SPEED);
            assert!(scale > ANCHOR_MIN_SPEED, "the scene's targets move");
            for m in 0..k {
                let p = cfg.intention_points[m];
                for c in 0..2 {
                    let got = anchors[((b * 2 + slot) * k + m) * 2 + c];
                    let want = p[2 * slot + c] * scale;
                    assert!(
                        (got - want).abs() <= 1e-4 * want.abs().max(1.0),
                        "scene {b} slot {slot} mode {m}: {got} vs {want}"
                    );
                }
            }
        }
        // The unit's endpoints are the metric ones over the same speeds.
        let metres = endpoint_pair(t, IntentionUnit::Metres).unwrap();
        let seconds = endpoint_pair(t, IntentionUnit::CurrentSpeed).unwrap();
        for slot in 0..2 {
            let state = scene.tracks[t.target_track_indices[slot]].states[scene.current_time_index];
            let scale = state.vx.hypot(state.vy);
            for c in 0..2 {
                let (m, s) = (metres[2 * slot + c], seconds[2 * slot + c] * scale);
                assert!((m - s).abs() <= 1e-4 * m.abs().max(1.0), "{m} vs {s}");
            }
        }
        // An anchor on the ground truth is 0 m from it in either unit.
        let exact = [seconds];
        assert!(nearest_anchor_distance(t, &exact, IntentionUnit::CurrentSpeed).unwrap() < 1e-3);
        assert!(nearest_anchor_distance(t, &[metres], IntentionUnit::Metres).unwrap() < 1e-3);
    }
}

/// `Mlp::with_norm` is `Linear -> LayerNorm -> ReLU -> Linear`, against the formula in
/// plain f64 with the layer's own weights (norm weight 1, bias 0 at initialisation, eps 1e-5).
#[test]
fn mlp_with_norm_matches_the_formula() {
    let map = VarMap::new();
    let mlp = Mlp::with_norm(&[3, 4, 2], VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let vars = map.data().lock().unwrap().clone();
    let get = |name: &str| -> Vec<f64> {
        let t = vars.get(name).unwrap_or_else(|| panic!("variable {name}")).as_tensor().clone();
        t.flatten_all().unwrap().to_dtype(DType::F64).unwrap().to_vec1::<f64>().unwrap()
    };
    assert!(vars.contains_key("norm0.weight") && vars.contains_key("norm0.bias"), "{:?}", vars.keys());
    let (w0, b0, w1, b1) = (get("0.weight"), get("0.bias"), get("1.weight"), get("1.bias"));
    let x = [0.5f64, -1.25, 2.0];
    let h: Vec<f64> = (0..4).map(|o| b0[o] + (0..3).map(|i| w0[o * 3 + i] * x[i]).sum::<f64>()).collect();
    let mean = h.iter().sum::<f64>() / 4.0;
    let var = h.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 4.0;
    let h: Vec<f64> = h.iter().map(|v| ((v - mean) / (var + 1e-5).sqrt()).max(0.0)).collect();
    let want: Vec<f64> = (0..2).map(|o| b1[o] + (0..4).map(|i| w1[o * 4 + i] * h[i]).sum::<f64>()).collect();
    let input = Tensor::new(&[[0.5f32, -1.25, 2.0]], &Device::Cpu).unwrap();
    let got = mlp.forward(&input).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for (g, w) in got.iter().zip(&want) {
        assert!((f64::from(*g) - w).abs() < 1e-5, "{got:?} vs {want:?}");
    }
    // The plain MLP has no norm.
    let plain_map = VarMap::new();
    Mlp::new(&[3, 4, 2], VarBuilder::from_varmap(&plain_map, DType::F32, &Device::Cpu)).unwrap();
    assert!(!plain_map.data().lock().unwrap().contains_key("norm0.weight"));
}

/// `polyline_norm` puts a norm into both polyline encoders, and training reaches it.
#[test]
fn polyline_norm_is_in_both_encoders_and_trained() {
    let mut cfg = tiny();
    cfg.polyline_norm = true;
    let map = VarMap::new();
    let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    let out = model.forward(&input(&cfg, 2)).unwrap();
    let loss = out.prediction().trajectories.sqr().unwrap().mean_all().unwrap();
    let grads = loss.backward().unwrap();
    let vars = map.data().lock().unwrap().clone();
    for encoder in ["agent_encoder", "map_encoder"] {
        for mlp in ["pre", "post"] {
            let name = vars.keys().find(|k| k.contains(encoder) && k.contains(&format!("{mlp}.norm0.weight")));
            let name = name.unwrap_or_else(|| panic!("{encoder}.{mlp}'s norm in {:?}", vars.keys()));
            let g = grads.get(vars[name].as_tensor()).expect("a gradient");
            assert!(g.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap() > 0.0, "{name}'s gradient");
        }
    }
}

/// The map's last channel (the lane speed limit) reaches the prediction only with
/// `map_speed_limit`: without it the map encoder reads the first 12 channels, as models
/// trained before the channel existed did, and a config without the key reads false.
#[test]
fn the_speed_limit_channel_is_read_only_with_map_speed_limit() {
    use nashformer_scene::token::map_channel as mc;
    for reads in [false, true] {
        let mut cfg = tiny();
        cfg.map_speed_limit = reads;
        let map = VarMap::new();
        let model = NashFormer::new(&cfg, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        let inp = input(&cfg, 2);
        let (v, s, p, c) = inp.map.dims4().unwrap();
        assert_eq!(c, mc::MAP_CHANNELS);
        let mut shift = vec![0f32; v * s * p * c];
        shift.iter_mut().skip(mc::SPEED_LIMIT).step_by(c).for_each(|x| *x = 7.0);
        let mut changed = inp.clone();
        changed.map = (&inp.map + Tensor::from_vec(shift, (v, s, p, c), &Device::Cpu).unwrap()).unwrap();
        let predict = |inp: &ModelInput| -> Vec<f32> {
            model.forward(inp).unwrap().prediction().trajectories.flatten_all().unwrap().to_vec1().unwrap()
        };
        assert_eq!(predict(&inp) != predict(&changed), reads, "map_speed_limit {reads}");
    }
    let mut json = serde_json::to_value(tiny()).unwrap();
    json.as_object_mut().unwrap().remove("map_speed_limit");
    let old: ModelConfig = serde_json::from_value(json).unwrap();
    assert!(!old.map_speed_limit);
}

#[test]
fn the_pair_features_enter_the_queries_only_through_their_embeddings() {
    let mut on = tiny();
    on.decoder.pair_features = true;
    let mut off = on.clone();
    off.decoder.pair_features = false;
    let map = VarMap::new();
    let with = NashFormer::new(&on, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    // One [8, d, d] embedding per decoder layer: two weights and two biases each.
    let embedding_vars =
        |map: &VarMap| map.data().lock().unwrap().keys().filter(|k| k.starts_with("pair_embedding.")).count();
    assert_eq!(embedding_vars(&map), 4 * (on.decoder_layers + 1));
    let inp = input(&on, 2);
    let predict = |model: &NashFormer| -> Vec<f32> {
        let out = model.forward(&inp).unwrap();
        out.layers.iter().flat_map(|l| l.trajectories.flatten_all().unwrap().to_vec1::<f32>().unwrap()).collect()
    };
    let fed = predict(&with);
    // Zero each embedding's output layer: the features then add exactly nothing, and the
    // model predicts what the same weights predict without the option.
    for (name, var) in map.data().lock().unwrap().iter() {
        if name.starts_with("pair_embedding.") && name.split('.').nth(2) == Some("1") {
            var.set(&var.zeros_like().unwrap()).unwrap();
        }
    }
    let silent = predict(&with);
    assert_ne!(fed, silent, "the pair features change the prediction");
    let without = NashFormer::new(&off, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
    assert_eq!(predict(&without), silent);
    let plain = VarMap::new();
    NashFormer::new(&off, VarBuilder::from_varmap(&plain, DType::F32, &Device::Cpu)).unwrap();
    assert_eq!(embedding_vars(&plain), 0);
    let mut json = serde_json::to_value(&on).unwrap();
    json["decoder"].as_object_mut().unwrap().remove("pair_features");
    let old: ModelConfig = serde_json::from_value(json).unwrap();
    assert!(!old.decoder.pair_features);
}
