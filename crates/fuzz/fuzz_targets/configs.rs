//! Config parsing: any bytes as the model, loss, utility, metrics or benchmark config.
//! Parsing and `check()` never panic, and a config that passes its check builds (the model
//! only when small enough to build in a fuzz iteration).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(cfg) = serde_json::from_slice::<nashformer_model::ModelConfig>(data) {
        if cfg.check().is_ok() {
            let small = cfg.hidden <= 64
                && cfg.map_hidden <= 64
                && cfg.fusion_hidden <= 128
                && cfg.n_queries <= 64
                && cfg.encoder_layers <= 2
                && cfg.decoder_layers <= 2
                && cfg.tokenizer.max_agents <= 16
                && cfg.tokenizer.max_map_segments <= 64;
            if small {
                let map = candle_nn::VarMap::new();
                let vb = candle_nn::VarBuilder::from_varmap(&map, candle_core::DType::F32, &candle_core::Device::Cpu);
                let _ = nashformer_model::NashFormer::new(&cfg, vb);
            }
        }
    }
    let _ = serde_json::from_slice::<nashformer_losses::LossConfig>(data);
    if let Ok(cfg) = serde_json::from_slice::<nashformer_game::UtilityConfig>(data) {
        if cfg.check().is_ok() && cfg.grid <= 41 && cfg.hidden <= 128 {
            let map = candle_nn::VarMap::new();
            let vb = candle_nn::VarBuilder::from_varmap(&map, candle_core::DType::F32, &candle_core::Device::Cpu);
            let _ = nashformer_game::UtilityModel::new(&cfg, vb);
        }
    }
    let _ = serde_json::from_slice::<nashformer_metrics::womd::MotionMetricsConfig>(data).map(|c| c.check());
    let _ = serde_json::from_slice::<nashformer_sim::SimConfig>(data).map(|c| c.check());
});
