//! The library without the command line: the `tiny` example's training and evaluation on
//! a few scenes, and what it leaves in the run directory.

#[allow(dead_code)]
#[path = "../examples/tiny.rs"]
mod tiny;

#[test]
fn a_tiny_predictor_trains_and_evaluates_through_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let run = tiny::train_and_evaluate(dir.path(), 40, 12, 12).unwrap();
    assert_eq!(run.step, 12);
    assert_eq!(run.report.n_scenes, 12);
    let nms = &run.report.samplers[0];
    assert_eq!(nms.sampler, "NMS 2.5");
    let min_ade = nms.womd.min_ade.unwrap();
    assert!(min_ade.is_finite() && min_ade > 0.0, "minADE {min_ade}");
    // The baselines are scored on exactly the model's scenes.
    assert_eq!(run.baselines.len(), 3);
    assert!(run.baselines.iter().all(|b| b.n_scenes == 12), "{:?}", run.baselines.iter().map(|b| b.n_scenes));
    let eval: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&run.out).unwrap()).unwrap();
    assert_eq!(eval["checkpoint_step"], 12);
    let log = std::fs::read_to_string(dir.path().join("run/metrics.jsonl")).unwrap();
    assert!(log.lines().count() >= 2, "{log}");
    assert!(dir.path().join("run/checkpoint/weights.safetensors").is_file());
}
