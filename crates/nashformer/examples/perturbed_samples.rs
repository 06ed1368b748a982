//! Writes an `analyze` input of joint samples around a scenario's logged future: each
//! target's true path with its progress scaled (0.6 to 1.2) and shifted sideways (-2.5
//! to 2.5 m), every combination for the pair. Stand-in samples for pictures and demos.
//!
//! `cargo run --release --example perturbed_samples -- FILE.tfrecord SCENARIO_ID OUT.json`

use nashformer::scene::{read_scenarios, target_pair};
use serde_json::json;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(args.len() == 4, "usage: perturbed_samples FILE.tfrecord SCENARIO_ID OUT.json");
    let scenario = read_scenarios(&args[1])?
        .into_iter()
        .find(|s| s.id == args[2])
        .ok_or_else(|| anyhow::anyhow!("no scenario {}", args[2]))?;
    let pair = target_pair(&scenario)?;
    let now = scenario.current_time_index;
    let variants = |i: usize| -> Vec<Vec<[f64; 2]>> {
        let states = &scenario.tracks[i].states;
        let mut out = Vec::new();
        for scale in [0.6, 0.8, 1.0, 1.2] {
            for lateral in [-2.5, 0.0, 2.5] {
                let path = (1..=80)
                    .map(|t| {
                        // Progress scaled along the logged path (by step index), then offset sideways.
                        let f = (t as f64 * scale).min(80.0);
                        let (lo, hi) = (now + f.floor() as usize, (now + f.ceil() as usize).min(states.len() - 1));
                        let w = f - f.floor();
                        let (a, b) = (states[lo.min(states.len() - 1)], states[hi]);
                        let (x, y) = (a.x + w * (b.x - a.x), a.y + w * (b.y - a.y));
                        let h = f64::from(a.heading);
                        let ramp = (t as f64 / 30.0).min(1.0);
                        [x - lateral * ramp * h.sin(), y + lateral * ramp * h.cos()]
                    })
                    .collect();
                out.push(path);
            }
        }
        out
    };
    let (a, b) = (variants(pair[0]), variants(pair[1]));
    let samples: Vec<_> = a.iter().flat_map(|pa| b.iter().map(move |pb| json!([pa, pb]))).collect();
    let input = json!({ "bandwidth": 10.0, "scenes": [{ "id": scenario.id, "trajectories": samples,
        "scenario_file": args[1], "scenario_id": scenario.id }] });
    std::fs::write(&args[3], input.to_string())?;
    Ok(())
}
