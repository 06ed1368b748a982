//! The realised-outcome classifier on the ground truth: the true future of a scene must
//! realise the drawn outcome's class, and rarely another order of the same routes.

use nashformer_sim::{generate_scene, outcome_classes, realised_classes, SimConfig};

#[test]
fn ground_truth_realises_the_drawn_outcome() {
    let (mut right, mut wrong_order, mut total) = (0, 0, 0);
    for index in 0..600 {
        let scene = generate_scene(&SimConfig::default(), 77, index).unwrap();
        let l = &scene.labels;
        let s = &scene.scenario;
        let track = |id: i32| s.tracks.iter().find(|t| t.id == id).unwrap();
        let future =
            |id: i32| -> Vec<f32> { track(id).states[11..].iter().flat_map(|st| [st.x as f32, st.y as f32]).collect() };
        let (fa, fb) = (future(l.target_ids[0]), future(l.target_ids[1]));
        let drawn = l.outcomes.iter().find(|o| o.name == l.outcome).unwrap();
        let classes = outcome_classes(l);
        assert!((classes.iter().map(|(_, p)| p).sum::<f64>() - 1.0).abs() < 1e-9);
        let want = classes
            .iter()
            .map(|(c, _)| c)
            .find(|c| {
                c.lanes[0] == drawn.lanes[&l.target_ids[0].to_string()]
                    && c.lanes[1] == drawn.lanes[&l.target_ids[1].to_string()]
                    && c.first == drawn.first.map(|id| usize::from(id == l.target_ids[1]))
            })
            .unwrap();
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
    assert!(right as f64 >= 0.9 * total as f64, "{right} of {total}");
    assert!(wrong_order as f64 <= 0.05 * total as f64, "{wrong_order} of {total}");
}
