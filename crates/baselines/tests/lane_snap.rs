//! Lane snapping against logged futures: vehicles drive on their lanes, so a logged future
//! snapped onto its nearest route should barely move, on the built-in benchmark (whose
//! vehicles follow lane centrelines plus a small wobble) and on real WOMD scenes (whose
//! drivers keep off the centreline by some decimetres, change lanes and cut corners).

use nashformer_baselines::{target_starts, LaneSnapper, SnapParams, N_FUTURE_STEPS};
use nashformer_scene::testdata::shared_file;
use nashformer_scene::{read_scenarios, ObjectType, Scenario};

/// A target's logged future at the 80 steps after the current one, when every one is valid.
fn logged_future(scenario: &Scenario, track: usize) -> Option<Vec<[f64; 2]>> {
    let now = scenario.current_time_index;
    let states = scenario.tracks[track].states.get(now + 1..now + 1 + N_FUTURE_STEPS)?;
    (states.len() == N_FUTURE_STEPS && states.iter().all(|s| s.valid))
        .then(|| states.iter().map(|s| [s.x, s.y]).collect())
}

/// Over the target vehicles of `scenarios` with a full logged future: how many there are,
/// the share snapped, and the mean distance (m) a snapped future's points moved.
fn measure(scenarios: &[Scenario]) -> (usize, f64, f64) {
    let params = SnapParams::default();
    let (mut n, mut snapped, mut moved) = (0usize, 0usize, 0.0);
    for scenario in scenarios {
        let Ok((pair, _)) = target_starts(scenario) else { continue };
        let snapper = LaneSnapper::new(scenario, &pair, &params).unwrap();
        for (agent, &track) in pair.iter().enumerate() {
            let Some(truth) = logged_future(scenario, track) else { continue };
            if scenario.tracks[track].object_type != ObjectType::Vehicle {
                assert!(snapper.snap(agent, &truth).is_none(), "only vehicles are snapped");
                continue;
            }
            n += 1;
            if let Some(s) = snapper.snap(agent, &truth) {
                assert!(s.deviation <= params.max_deviation);
                snapped += 1;
                let d: f64 = s.points.iter().zip(&truth).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).sum();
                moved += d / truth.len() as f64;
            }
        }
    }
    (n, snapped as f64 / n.max(1) as f64, moved / snapped.max(1) as f64)
}

#[test]
fn logged_futures_of_the_benchmark_barely_move() {
    let cfg = nashformer_sim::SimConfig::default();
    let scenarios: Vec<Scenario> =
        (0..60).map(|i| nashformer_sim::generate_scene(&cfg, 21, i).unwrap().scenario).collect();
    let (n, snapped, moved) = measure(&scenarios);
    // Measured (2026-12-24): all 120 snapped, moved 0.039 m on average (the wobble).
    assert_eq!(n, 120);
    assert!(snapped >= 0.95 && moved <= 0.1, "snapped {snapped}, moved {moved} m");
}

#[test]
fn logged_futures_of_real_scenes_barely_move() {
    let Some(path) = shared_file("logged_futures_of_real_scenes_barely_move", "womd/real_extra.tfrecord") else {
        return;
    };
    let (n, snapped, moved) = measure(&read_scenarios(&path).unwrap());
    // Measured (2026-12-24): 73 target vehicles with a full future, 0.685 of them within
    // 3 m of a lane route all along, moved 0.42 m on average.
    assert!(n >= 60, "{n} target vehicles with a full future");
    assert!(snapped >= 0.5 && moved <= 0.6, "snapped {snapped}, moved {moved} m");
}
