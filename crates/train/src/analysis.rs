//! The game analysis of joint predictions from any model (what `nashformer analyze`
//! runs): Mean Shift modes, nearest-LNE labels, target and predicted histograms, NES.
//!
//! Input: `{"bandwidth"?, "rho"?, "n_select"?, "min_mass"?, "scenes": [{"id", "trajectories":
//! [K][I][T][2], "weights"?: [K], "scores"?: [K], "scenario_file"?, "scenario_id"?, "dt"?}]}`;
//! every bad value is an error naming the scene and the field. `min_mass` (0 by default,
//! every mode) keeps only the equilibria holding that share of the scene's `weights`
//! ([`nashformer_game::keep_heavy_modes`], as `train` and `eval` do with 0.05). A predictions file written
//! by `predict --samples` (JSON lines) is read as that input ([`read_input`]).

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{anyhow, bail, Context};
use nashformer_game::{keep_heavy_modes, predicted_histogram, target_histogram, MeanShift};
use nashformer_sampling::{nes, JointSamples};
use nashformer_scene::Scenario;
use serde_json::{json, Value};

use crate::config::{DEFAULT_BANDWIDTH, LITERAL_RHO};
use crate::evaluation::labels::scene_equilibria;
use crate::evaluation::BenchmarkLabels;

/// An analysis input from `path`: one JSON object as above, or a predictions file (JSON
/// lines from `predict --samples`), each line a scene: its K samples' trajectories,
/// probabilities as weights, scores where the run had a utility model, and its scenario.
pub fn read_input(path: &std::path::Path) -> anyhow::Result<Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut values = serde_json::Deserializer::from_str(&text).into_iter::<Value>();
    let first = values.next().transpose().with_context(|| format!("{}: not JSON", path.display()))?;
    let Some(first) = first else { bail!("{}: is empty", path.display()) };
    if first.get("scenes").is_some() {
        if values.next().is_some() {
            bail!("{}: holds more than one JSON value after the input object", path.display());
        }
        return Ok(first);
    }
    let mut scenes = Vec::new();
    for (line, record) in crate::predict::record::read_predictions(path)?.enumerate() {
        let record = record?;
        let Some(samples) = record.samples else {
            bail!(
                "{}: line {}: scenario {} has no samples: write them with `predict --samples`",
                path.display(),
                line + 1,
                record.scenario_id
            );
        };
        let mut scene = json!({
            "id": record.scenario_id,
            "trajectories": samples.trajectories,
            "weights": samples.probabilities,
            "scenario_id": record.scenario_id,
        });
        if let Some(scores) = samples.scores {
            scene["scores"] = json!(scores);
        }
        if let Some(file) = record.scenario_file {
            scene["scenario_file"] = json!(file);
        }
        scenes.push(scene);
    }
    Ok(json!({ "scenes": scenes }))
}

/// A scene's trajectories as a flat `[K, I, T, 2]` array with its sizes, checked for raggedness.
fn trajectories(scene: &str, value: &Value) -> anyhow::Result<(Vec<f32>, usize, usize, usize)> {
    let field = |path: String, why: &str| anyhow!("scene {scene:?}: {path}: {why}");
    let ks = value.as_array().ok_or_else(|| field("trajectories".into(), "must be an array [K][I][T][2]"))?;
    if ks.is_empty() {
        return Err(field("trajectories".into(), "is empty (K = 0)"));
    }
    let (mut n_agents, mut n_steps) = (None, None);
    let mut flat = Vec::new();
    for (k, agents) in ks.iter().enumerate() {
        let agents =
            agents.as_array().ok_or_else(|| field(format!("trajectories[{k}]"), "must be an array of agents"))?;
        if *n_agents.get_or_insert(agents.len()) != agents.len() || agents.is_empty() {
            return Err(field(
                format!("trajectories[{k}]"),
                &format!("has {} agents, expected {}", agents.len(), n_agents.unwrap_or(0)),
            ));
        }
        for (i, steps) in agents.iter().enumerate() {
            let steps = steps
                .as_array()
                .ok_or_else(|| field(format!("trajectories[{k}][{i}]"), "must be an array of steps"))?;
            if *n_steps.get_or_insert(steps.len()) != steps.len() || steps.is_empty() {
                return Err(field(
                    format!("trajectories[{k}][{i}]"),
                    &format!("has {} steps, expected {}", steps.len(), n_steps.unwrap_or(0)),
                ));
            }
            for (t, xy) in steps.iter().enumerate() {
                let path = || format!("trajectories[{k}][{i}][{t}]");
                let xy = xy.as_array().filter(|a| a.len() == 2).ok_or_else(|| field(path(), "must be [x, y]"))?;
                for v in xy {
                    let v = v.as_f64().ok_or_else(|| field(path(), "holds a non-number"))? as f32;
                    if !v.is_finite() {
                        return Err(field(path(), "is not a finite 32-bit number"));
                    }
                    flat.push(v);
                }
            }
        }
    }
    Ok((flat, ks.len(), n_agents.unwrap_or(0), n_steps.unwrap_or(0)))
}

fn numbers(scene: &str, name: &str, value: &Value, k: usize) -> anyhow::Result<Vec<f32>> {
    let items = value.as_array().ok_or_else(|| anyhow!("scene {scene:?}: {name}: must be an array of {k} numbers"))?;
    if items.len() != k {
        bail!("scene {scene:?}: {name}: has {} values for {k} trajectories", items.len());
    }
    items
        .iter()
        .enumerate()
        .map(|(i, v)| match v.as_f64().map(|x| x as f32) {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(anyhow!("scene {scene:?}: {name}[{i}]: must be a finite 32-bit number")),
        })
        .collect()
}

/// Scores from the utility model: the scene names its scenario (`scenario_file`,
/// `scenario_id`) and its trajectories are both targets' world positions at the `T` steps
/// after the current one, `dt` (0.1 by default) s apart.
fn score_with_utility(
    model: &nashformer_game::UtilityModel,
    id: &str,
    named: Option<&(Scenario, f32)>,
    flat: &[f32],
    n_agents: usize,
    n_steps: usize,
) -> anyhow::Result<Vec<f32>> {
    if n_agents != 2 {
        bail!("scene {id:?}: trajectories: scoring needs the 2 target agents, got {n_agents}");
    }
    let (scenario, dt) =
        named.ok_or_else(|| anyhow!("scene {id:?}: scenario_file and scenario_id: needed to score with --utility"))?;
    let pair = nashformer_scene::target_pair(scenario)?;
    let candidates = nashformer_game::joint_candidates(flat, n_steps);
    Ok(nashformer_game::cumulative_advantages(model, scenario, pair, &candidates, *dt, &candle_core::Device::Cpu)?)
}

/// The scenario a scene names (`scenario_file`, `scenario_id`) and its step `dt` (0.1 s by
/// default); `None` when it names none.
fn scene_scenario(id: &str, scene: &Value) -> anyhow::Result<Option<(Scenario, f32)>> {
    let (Some(file), Some(wanted)) =
        (scene.get("scenario_file").and_then(Value::as_str), scene.get("scenario_id").and_then(Value::as_str))
    else {
        return Ok(None);
    };
    let dt = scene.get("dt").and_then(Value::as_f64).unwrap_or(0.1) as f32;
    let scenario = nashformer_scene::ScenarioReader::open(file, nashformer_scene::ReadOptions::default())?
        .find(|s| s.as_ref().map_or(true, |s| s.id == wanted))
        .transpose()?
        .ok_or_else(|| anyhow!("scene {id:?}: {file}: no scenario {wanted:?}"))?;
    Ok(Some((scenario, dt)))
}

/// The benchmark labels beside a scene's `scenario_file` (read once per file), if any.
fn labels_beside<'a>(
    cache: &'a mut HashMap<String, BenchmarkLabels>,
    scene: &Value,
) -> anyhow::Result<Option<&'a BenchmarkLabels>> {
    let Some(file) = scene.get("scenario_file").and_then(Value::as_str) else { return Ok(None) };
    if !cache.contains_key(file) {
        cache.insert(file.to_string(), BenchmarkLabels::find(&[PathBuf::from(file)])?);
    }
    Ok(cache.get(file).filter(|l| !l.is_empty()))
}

/// `[I * T * 2]` as `[I][T][2]`.
fn nested(flat: &[f32], n_steps: usize) -> Vec<Vec<[f32; 2]>> {
    flat.chunks(n_steps * 2).map(|agent| agent.chunks(2).map(|p| [p[0], p[1]]).collect()).collect()
}

/// The keys an input may have, at the top and per scene.
const INPUT_KEYS: [&str; 5] = ["bandwidth", "rho", "n_select", "min_mass", "scenes"];
const SCENE_KEYS: [&str; 7] = ["id", "trajectories", "weights", "scores", "scenario_file", "scenario_id", "dt"];

/// Levenshtein distance of two short keys.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1).min(row[j] + 1).min(diagonal + usize::from(ca != cb));
            diagonal = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

/// An error for the first key of `object` that is not in `known`, naming the nearest known
/// key (`where_` says where the object is).
fn reject_unknown_keys(object: &Value, known: &[&str], where_: &str) -> anyhow::Result<()> {
    let Some(map) = object.as_object() else { return Ok(()) };
    if let Some(key) = map.keys().find(|k| !known.contains(&k.as_str())) {
        let nearest = known.iter().min_by_key(|k| edit_distance(key, k)).expect("known keys");
        bail!("{where_}: unknown key {key:?} (did you mean {nearest:?}? the keys are {})", known.join(", "));
    }
    Ok(())
}

/// The most joint samples `n_select` may ask for (more than any model emits).
const MAX_SELECT: f64 = 1e6;

/// The input's settings (`bandwidth` overrides its bandwidth), checked; its keys checked too.
struct Settings {
    bandwidth: f32,
    rho: f32,
    n_select: usize,
    /// Keep only the equilibria holding this share of the scene's weights (0: every mode).
    min_mass: f32,
}

/// The input's [`Settings`].
fn settings(input: &Value, source: &str, bandwidth: Option<f32>) -> anyhow::Result<Settings> {
    reject_unknown_keys(input, &INPUT_KEYS, source)?;
    let number = |key: &str, default: f64| -> anyhow::Result<f64> {
        match input.get(key) {
            None | Some(Value::Null) => Ok(default),
            Some(v) => v.as_f64().ok_or_else(|| anyhow!("{source}: {key} must be a number")),
        }
    };
    let bandwidth =
        bandwidth.map_or_else(|| number("bandwidth", f64::from(DEFAULT_BANDWIDTH)), |b| Ok(f64::from(b)))? as f32;
    let rho = number("rho", f64::from(LITERAL_RHO))?;
    if !(rho as f32).is_finite() {
        bail!("{source}: rho must be a finite number");
    }
    let n_select = number("n_select", 6.0)?;
    if !(n_select >= 1.0 && n_select.fract() == 0.0 && n_select <= MAX_SELECT) {
        bail!("{source}: n_select must be a whole number from 1 to {MAX_SELECT}");
    }
    let min_mass = number("min_mass", 0.0)?;
    if !(0.0..=1.0).contains(&min_mass) {
        bail!("{source}: min_mass must be a share of the weights in [0, 1]");
    }
    Ok(Settings { bandwidth, rho: rho as f32, n_select: n_select as usize, min_mass: min_mass as f32 })
}

/// The analysis of a parsed input (`source` names it in errors); `bandwidth` overrides the
/// input's; `utility` scores scenes that come without scores.
pub fn analyze(
    input: &Value,
    source: &str,
    bandwidth: Option<f32>,
    utility: Option<&nashformer_game::UtilityModel>,
) -> anyhow::Result<Value> {
    let Settings { bandwidth, rho, n_select, min_mass } = settings(input, source, bandwidth)?;
    let mean_shift = MeanShift::params(bandwidth).check().with_context(|| format!("{source}: bandwidth"))?;
    let scenes =
        input.get("scenes").and_then(Value::as_array).ok_or_else(|| anyhow!("{source}: needs a \"scenes\" array"))?;
    let mut out = Vec::with_capacity(scenes.len());
    let mut labels_by_file = HashMap::new();
    for (s, scene) in scenes.iter().enumerate() {
        let id = scene.get("id").and_then(Value::as_str).map_or_else(|| format!("#{s}"), str::to_string);
        reject_unknown_keys(scene, &SCENE_KEYS, &format!("{source}: scene {id:?}"))?;
        let (flat, k, n_agents, n_steps) = trajectories(&id, scene.get("trajectories").unwrap_or(&Value::Null))?;
        // The named scenario, read once: for scoring, and for matching the equilibria to
        // the benchmark's outcomes where its labels lie beside it.
        let labels = labels_beside(&mut labels_by_file, scene)?.filter(|_| n_agents == 2);
        let needs_scenario = labels.is_some() || (scene.get("scores").is_none() && utility.is_some());
        let named = if needs_scenario { scene_scenario(&id, scene)? } else { None };
        let scores = match (scene.get("scores"), utility) {
            (Some(v), _) => numbers(&id, "scores", v, k)?,
            (None, Some(model)) => score_with_utility(model, &id, named.as_ref(), &flat, n_agents, n_steps)?,
            (None, None) => bail!("scene {id:?}: scores: missing; give them, or --utility DIR with the scene's scenario_file and scenario_id"),
        };
        let weights = scene.get("weights").map(|v| numbers(&id, "weights", v, k)).transpose()?;
        if let Some(w) = &weights {
            if w.iter().any(|&x| x < 0.0) {
                bail!("scene {id:?}: weights: must be >= 0");
            }
        }
        let mut fit = mean_shift.fit(&flat, &scores, n_agents, n_steps).with_context(|| format!("scene {id:?}"))?;
        if min_mass > 0.0 {
            let w = weights.as_ref().ok_or_else(|| {
                anyhow!("scene {id:?}: weights: needed with min_mass > 0 (the samples' probabilities)")
            })?;
            fit = keep_heavy_modes(fit, w, min_mass, &flat, n_agents, n_steps)
                .with_context(|| format!("scene {id:?}: min_mass"))?;
        }
        let m = fit.modes.len();
        let mode_scores: Vec<f32> = fit.modes.iter().map(|mode| mode.score).collect();
        let selection_weights = weights.clone().unwrap_or_else(|| vec![1.0 / k as f32; k]);
        let samples =
            JointSamples::new(&flat, &selection_weights, n_agents, n_steps).with_context(|| format!("scene {id:?}"))?;
        let chosen = nes(&samples, &fit.labels, bandwidth, n_select)?;
        let mut entry = json!({
            "id": id,
            "modes": fit.modes.iter().map(|mode| json!({ "trajectory": nested(&mode.trajectory, n_steps), "members": mode.members, "score": mode.score })).collect::<Vec<_>>(),
            "labels": fit.labels,
            "scores": scores,
            "target_histogram": target_histogram(&mode_scores, rho),
            "nes": chosen.indices,
        });
        if let Some(w) = &weights {
            entry["predicted_histogram"] = json!(predicted_histogram(&fit.labels, w, m));
        }
        if let (Some((scenario, dt)), Some(labels)) = (&named, labels) {
            let matched =
                labels.get(&scenario.id).and_then(|l| scene_equilibria(l, scenario, &fit.modes, n_steps, *dt));
            if let Some(m) = matched {
                entry["equilibrium_outcomes"] = json!(m);
            }
        }
        out.push(entry);
    }
    Ok(json!({ "scenes": out }))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use serde_json::{json, Value};

    use super::analyze;

    /// Any JSON value, with the input format's keys more likely than others.
    fn any_json() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::from),
            any::<f64>().prop_map(Value::from),
            (-1.0e3f64..1.0e3).prop_map(Value::from),
            any::<i64>().prop_map(Value::from),
            "[a-z_]{0,6}".prop_map(Value::from),
        ];
        leaf.prop_recursive(5, 96, 6, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
                prop::collection::btree_map(
                    "(scenes|id|trajectories|weights|scores|bandwidth|rho|n_select|min_mass|x)",
                    inner,
                    0..5
                )
                .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    /// A number as a predictor might (or should not) write it.
    fn number() -> impl Strategy<Value = Value> {
        prop_oneof![
            60 => (-60.0f64..60.0).prop_map(Value::from),
            1 => any::<f64>().prop_map(Value::from),
            1 => Just(json!(1e300)),
            1 => Just(json!(-0.0)),
            1 => Just(json!("1.0")),
        ]
    }

    /// A well-formed input of K x I x T samples (sizes from 0), then one field replaced.
    fn near_valid() -> impl Strategy<Value = Value> {
        (0usize..5, 0usize..3, 0usize..4).prop_flat_map(|(k, i, t)| {
            let coordinate = prop_oneof![300 => (-60.0f64..60.0).prop_map(Value::from), 1 => number()];
            let traj = prop::collection::vec(
                prop::collection::vec(prop::collection::vec(prop::collection::vec(coordinate, 2), t), i),
                k,
            );
            let per_k = || prop::collection::vec(number(), k);
            let weights =
                prop::collection::vec(prop_oneof![9 => (0.0f64..1.0).prop_map(Value::from), 1 => number()], k);
            let bandwidth = prop_oneof![4 => (0.5f64..20.0).prop_map(Value::from), 1 => number()];
            let rho = prop_oneof![4 => (0.0f64..3.0).prop_map(Value::from), 1 => number()];
            let n_select = prop_oneof![4 => (1u64..10).prop_map(Value::from), 1 => number()];
            (traj, per_k(), weights, bandwidth, rho, n_select, any::<u8>(), any_json()).prop_map(
                |(traj, scores, weights, bandwidth, rho, n_select, which, junk)| {
                    let mut scene = json!({ "id": "s", "trajectories": traj, "scores": scores, "weights": weights });
                    let mut input = json!({ "bandwidth": bandwidth, "rho": rho, "n_select": n_select, "scenes": [] });
                    match which % 16 {
                        0 => scene["trajectories"] = junk,
                        1 => scene["scores"] = junk,
                        2 => scene["weights"] = junk,
                        3 => input["n_select"] = junk,
                        4 => input["bandwidth"] = json!(10.0),
                        _ => {}
                    }
                    input["scenes"] = json!([scene]);
                    input
                },
            )
        })
    }

    /// What any successful analysis must satisfy.
    fn check_output(input: &Value, out: &Value) {
        let scenes = out["scenes"].as_array().unwrap();
        assert_eq!(scenes.len(), input["scenes"].as_array().unwrap().len());
        for (scene_in, scene) in input["scenes"].as_array().unwrap().iter().zip(scenes) {
            let k = scene_in["trajectories"].as_array().unwrap().len();
            let labels = scene["labels"].as_array().unwrap();
            let modes = scene["modes"].as_array().unwrap();
            assert_eq!(labels.len(), k);
            assert!(labels.iter().all(|l| (l.as_u64().unwrap() as usize) < modes.len()));
            let q: f64 = scene["target_histogram"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).sum();
            assert!((q - 1.0).abs() < 1e-3, "target histogram sums to {q}");
            let nes: Vec<u64> = scene["nes"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
            assert!(nes.iter().all(|&i| (i as usize) < k));
            let mut distinct = nes.clone();
            distinct.dedup();
            assert_eq!(distinct.len(), nes.len());
        }
    }

    #[test]
    fn unknown_keys_are_named_with_the_nearest_valid_one() {
        let scene = json!({ "id": "a", "trajectories": [[[[0.0, 0.0]]]], "scores": [0.0] });
        analyze(&json!({ "scenes": [scene.clone()] }), "in.json", None, None).unwrap();
        let err = analyze(&json!({ "bandwith": 3, "scenes": [scene.clone()] }), "in.json", None, None).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("\"bandwith\"") && msg.contains("did you mean \"bandwidth\""), "{msg}");
        let mut typo = scene;
        typo["weigths"] = json!([1.0]);
        let msg = analyze(&json!({ "scenes": [typo] }), "in.json", None, None).unwrap_err().to_string();
        assert!(msg.contains("scene \"a\"") && msg.contains("did you mean \"weights\""), "{msg}");
    }

    #[test]
    fn min_mass_keeps_the_equilibria_that_hold_the_weights() {
        // Three clusters of one-step joint samples (x = 0, 20, 50; two agents alike), weights
        // 0.6, 0.3 and 0.1 of the total: a threshold of 0.2 keeps the first two, and the lone
        // sample at x = 50 joins the nearer (x = 20) one.
        let xs = [0.0, 0.5, -0.5, 20.0, 20.5, 50.0];
        let scene = |weights: Option<Vec<f64>>| {
            let mut s = json!({
                "id": "c",
                "trajectories": xs.iter().map(|&x| json!([[[x, 0.0]], [[x, 0.0]]])).collect::<Vec<_>>(),
                "scores": vec![0.0; 6],
            });
            if let Some(w) = weights {
                s["weights"] = json!(w);
            }
            s
        };
        let w = Some(vec![0.2, 0.2, 0.2, 0.15, 0.15, 0.1]);
        let all = analyze(&json!({ "bandwidth": 2.0, "scenes": [scene(w.clone())] }), "in.json", None, None).unwrap();
        assert_eq!(all["scenes"][0]["modes"].as_array().unwrap().len(), 3);
        let input = json!({ "bandwidth": 2.0, "min_mass": 0.2, "scenes": [scene(w.clone())] });
        let kept = analyze(&input, "in.json", None, None).unwrap();
        check_output(&input, &kept);
        let scene_out = &kept["scenes"][0];
        assert_eq!(scene_out["modes"].as_array().unwrap().len(), 2);
        assert_eq!(scene_out["labels"][5], scene_out["labels"][3], "{scene_out}");
        assert_ne!(scene_out["labels"][0], scene_out["labels"][3], "{scene_out}");
        let err = analyze(&json!({ "min_mass": 0.2, "scenes": [scene(None)] }), "in.json", None, None).unwrap_err();
        assert!(err.to_string().contains("weights: needed with min_mass"), "{err}");
        let err = analyze(&json!({ "min_mass": 1.5, "scenes": [scene(w)] }), "in.json", None, None).unwrap_err();
        assert!(err.to_string().contains("min_mass"), "{err}");
    }

    #[test]
    fn numbers_beyond_f32_are_named() {
        // 1e300 is a finite JSON number but infinite as f32: it must not reach Mean Shift.
        let input = json!({ "scenes": [{ "id": "a", "trajectories": [[[[0.0, 1e300]]]], "scores": [0.0] }] });
        let err = format!("{:#}", analyze(&input, "in.json", None, None).unwrap_err());
        assert!(err.contains("trajectories[0][0][0]") && err.contains("finite"), "{err}");
        let input = json!({ "scenes": [{ "id": "a", "trajectories": [[[[0.0, 1.0]]]], "scores": [-1e300] }] });
        let err = format!("{:#}", analyze(&input, "in.json", None, None).unwrap_err());
        assert!(err.contains("scores[0]"), "{err}");
        let input = json!({ "n_select": 1e300, "scenes": [] });
        assert!(format!("{:#}", analyze(&input, "in.json", None, None).unwrap_err()).contains("n_select"));
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2048, ..ProptestConfig::default() })]

        #[test]
        fn arbitrary_json_is_an_error_or_an_analysis(input in any_json()) {
            if let Ok(out) = analyze(&input, "input.json", None, None) {
                check_output(&input, &out);
            }
        }

        #[test]
        fn near_valid_inputs_are_an_error_or_a_consistent_analysis(input in near_valid()) {
            match analyze(&input, "input.json", None, None) {
                Ok(out) => check_output(&input, &out),
                Err(e) => prop_assert!(format!("{e:#}").contains("input.json") || format!("{e:#}").contains("scene \"s\""), "{e:#}"),
            }
        }
    }
}
