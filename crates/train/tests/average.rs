//! The weight average (`optim.average_fraction`): it leaves training as it was, and validation
//! during training and a loaded run both score the averaged weights.

use std::path::Path;

use candle_core::Device;
use nashformer_train::config::TrainConfig;
use nashformer_train::data::{tfrecord_files, Dataset};
use nashformer_train::predictor::{last_validation, validate, TrainRun};
use nashformer_train::{load_trained, train_predictor};

#[allow(dead_code)]
#[path = "../examples/tiny.rs"]
mod tiny;

#[test]
fn the_average_leaves_training_alone_and_is_what_gets_scored() {
    let dir = tempfile::tempdir().unwrap();
    let train = tiny::split(&dir.path().join("train"), 12, 4).unwrap();
    let val = tiny::split(&dir.path().join("val"), 6, 5).unwrap();
    let run = |average_fraction: f64, name: &str| {
        let mut cfg = TrainConfig::preset("tiny").unwrap();
        cfg.model.n_queries = 8;
        cfg.model.tokenizer.max_map_segments = 32;
        cfg.optim.average_fraction = average_fraction;
        (cfg.optim.steps, cfg.optim.batch_size, cfg.optim.warmup_steps) = (20, 4, 5);
        (cfg.optim.validate_every, cfg.optim.checkpoint_every) = (0, 1000);
        let mut job = TrainRun::new(cfg, vec![train.clone()], dir.path().join(name));
        job.val_files = vec![val.clone()];
        train_predictor(job).unwrap()
    };
    let (averaged, plain) = (run(0.2, "averaged"), run(0.0, "plain"));
    let read = |run: &Path, file: &str| std::fs::read(run.join("checkpoint").join(file)).ok();
    assert!(
        read(&averaged, "weights.safetensors") == read(&plain, "weights.safetensors"),
        "the average changed the trained weights"
    );
    assert!(read(&averaged, "average.safetensors").is_some() && read(&plain, "average.safetensors").is_none());
    // The logged validation is the average's: a loaded run (which loads the average)
    // scores the same on the same scenes, and differently from the plain weights.
    let (model, cfg, step) = load_trained(&averaged, &Device::Cpu).unwrap();
    assert_eq!(step, 20);
    let data = Dataset::load(&tfrecord_files(&[val]).unwrap(), &cfg.model).unwrap();
    let again = validate(&model, &data, cfg.optim.batch_size, &Device::Cpu, None).unwrap();
    let logged = last_validation(&averaged).unwrap().expect("a validation line");
    assert_eq!(again["min_ade"], logged["min_ade"], "{again} against the logged {logged}");
    assert_eq!(again["mode_entropy"], logged["mode_entropy"]);
    assert_ne!(
        logged["min_ade"],
        last_validation(&plain).unwrap().expect("a validation line")["min_ade"],
        "the average scored as the plain weights"
    );
}
