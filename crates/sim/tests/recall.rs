//! The realised-outcome classifier on the ground truth: the true future of a scene must
//! realise the drawn outcome's class, and rarely another order of the same routes; and
//! so must the future of every other outcome the scene could have had.

use nashformer_scene::Scenario;
use nashformer_sim::{
    generate_scene, generate_scene_as, outcome_classes, realised_classes, GeneratedScene, OutcomeClass, SceneLabels,
    SimConfig,
};

/// Each target's future positions, `[T, 2]` flat.
fn futures(scene: &GeneratedScene) -> [Vec<f32>; 2] {
    scene.target_futures().map(|f| f.into_iter().flatten().collect())
}

/// The class of the labels' outcome `name`.
fn class_of(l: &SceneLabels, name: &str) -> OutcomeClass {
    let o = l.outcomes.iter().find(|o| o.name == name).unwrap();
    outcome_classes(l)
        .into_iter()
        .map(|(c, _)| c)
        .find(|c| {
            c.lanes[0] == o.lanes[&l.target_ids[0].to_string()]
                && c.lanes[1] == o.lanes[&l.target_ids[1].to_string()]
                && c.first == o.first.map(|id| usize::from(id == l.target_ids[1]))
        })
        .unwrap()
}

#[test]
fn every_outcome_a_scene_could_have_had_realises_its_class() {
    let cfg = SimConfig::default();
    let (mut right, mut total) = (0, 0);
    for index in 0..120 {
        let scene = generate_scene(&cfg, 78, index).unwrap();
        let l = &scene.labels;
        let now = scene.scenario.current_time_index;
        // Positions only: another route's path rounds its shared approach differently.
        let history = |s: &Scenario, id: i32| -> Vec<[f64; 2]> {
            s.tracks.iter().find(|t| t.id == id).unwrap().states[..=now].iter().map(|st| [st.x, st.y]).collect()
        };
        for o in &l.outcomes {
            // Every recorded outcome is one the scene can hold, on the same map and history.
            let other = generate_scene_as(&cfg, 78, index, &o.name).unwrap();
            assert_eq!(other.labels.outcome, o.name);
            assert_eq!((&other.labels.outcomes, other.labels.target_ids), (&l.outcomes, l.target_ids));
            assert_eq!(other.scenario.map_features, scene.scenario.map_features);
            for id in l.target_ids {
                let apart = history(&other.scenario, id)
                    .iter()
                    .zip(history(&scene.scenario, id))
                    .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
                    .fold(0.0, f64::max);
                assert!(apart < 1e-6, "scene {index}, {}: histories {apart} m apart", o.name);
            }
            if o.probability < 0.05 {
                // Not counted by outcome recall (DEFAULT_MIN_OUTCOME_PROBABILITY).
                continue;
            }
            let [a, b] = futures(&other);
            total += 1;
            let ok = realised_classes(l, &scene.scenario, [&a, &b], 0.1).contains(&class_of(l, &o.name));
            right += usize::from(ok);
        }
    }
    // Measured: 407 of 408 with the order read along the routes; with the post-hoc yield
    // labeler's order instead, 350 (the one left: two left turns into one exit lane, both
    // reaching the merge after 8 s).
    eprintln!("{right} of {total} counted outcomes realise their class");
    assert!(right as f64 >= 0.99 * total as f64, "{right} of {total}");
    let unknown = generate_scene_as(&cfg, 78, 0, "no_such_outcome").unwrap_err();
    assert!(unknown.to_string().contains("no_such_outcome"), "{unknown}");
}

#[test]
fn ground_truth_realises_the_drawn_outcome() {
    let (mut right, mut wrong_order, mut total) = (0, 0, 0);
    for index in 0..600 {
        let scene = generate_scene(&SimConfig::default(), 77, index).unwrap();
        let l = &scene.labels;
        let s = &scene.scenario;
        let [fa, fb] = futures(&scene);
        let classes = outcome_classes(l);
        assert!((classes.iter().map(|(_, p)| p).sum::<f64>() - 1.0).abs() < 1e-9);
        let want = &class_of(l, &l.outcome);
        let got = realised_classes(l, s, [&fa, &fb], 0.1);
        total += 1;
        if got.contains(want) {
            right += 1;
        } else if std::env::var("SHOW").is_ok() {
            eprintln!("{:?} {} want {:?} got {:?}", l.layout, l.outcome, want, got);
        }
        if got.iter().any(|c| c.lanes == want.lanes && c.first != want.first) {
            wrong_order += 1;
        }
    }
    eprintln!("ground truth realises the drawn class in {right} of {total} scenes; another order of its routes in {wrong_order}");
    // Measured: 599 of 600 and 1 (the yield labeler's order alone: 562 and 0).
    assert!(right as f64 >= 0.99 * total as f64, "{right} of {total}");
    assert!(wrong_order as f64 <= 0.01 * total as f64, "{wrong_order} of {total}");
}
