//! Post-hoc interaction labelers and coverage on constructed joint trajectories
//! (1 s steps; every expectation follows from the geometry in the comment).

use nashformer_metrics::coverage::*;

/// Positions `start + t * velocity` for t = 0..n (dt = 1 s), as `[n, 2]`.
fn line(start: [f32; 2], velocity: [f32; 2], n: usize) -> Vec<f32> {
    (0..n).flat_map(|t| [start[0] + velocity[0] * t as f32, start[1] + velocity[1] * t as f32]).collect()
}

#[test]
fn yield_at_a_crossing() {
    let cfg = InteractionConfig::default();
    // A drives east through the origin at t = 4; B drives north through it at t = 6:
    // A passes first, so B yields.
    let a = line([-40.0, 0.0], [10.0, 0.0], 9);
    let b = line([0.0, -60.0], [0.0, 10.0], 9);
    assert_eq!(yield_label(&a, &b, 1.0, &cfg), YieldLabel::SecondYields);
    // B reaches the origin at t = 2 instead: A yields.
    let b_early = line([0.0, -20.0], [0.0, 10.0], 9);
    assert_eq!(yield_label(&a, &b_early, 1.0, &cfg), YieldLabel::FirstYields);
    // Parallel lanes 3.5 m apart never conflict.
    let c = line([-40.0, 3.5], [10.0, 0.0], 9);
    assert_eq!(yield_label(&a, &c, 1.0, &cfg), YieldLabel::NoConflict);
    // Same lane, same direction from the start: a follow, not a conflict.
    let d = line([-55.0, 0.0], [10.0, 0.0], 9);
    assert_eq!(yield_label(&a, &d, 1.0, &cfg), YieldLabel::NoConflict);
    // A merge: E comes in at an angle and joins A's lane at x = 0 at t = 6, after A
    // (there at t = 4): E yields.
    let mut e = line([-30.0, -15.0], [5.0, 2.5], 7);
    e.extend(line([10.0, 0.0], [10.0, 0.0], 2));
    assert_eq!(yield_label(&a, &e, 1.0, &cfg), YieldLabel::SecondYields);
}

#[test]
fn follow_in_a_lane() {
    let cfg = InteractionConfig::default();
    // B drives 15 m behind A in the same lane for 9 s: B follows A.
    let a = line([0.0, 0.0], [10.0, 0.0], 9);
    let b = line([-15.0, 0.0], [10.0, 0.0], 9);
    assert_eq!(follow_label(&a, &b, 1.0, &cfg), FollowLabel::SecondFollows);
    assert_eq!(follow_label(&b, &a, 1.0, &cfg), FollowLabel::FirstFollows);
    // Opposite directions on the same line: nobody follows.
    let c = line([80.0, 0.0], [-10.0, 0.0], 9);
    assert_eq!(follow_label(&a, &c, 1.0, &cfg), FollowLabel::None);
    // A crossing path: nobody follows.
    let d = line([0.0, -40.0], [0.0, 10.0], 9);
    assert_eq!(follow_label(&a, &d, 1.0, &cfg), FollowLabel::None);
}

#[test]
fn time_to_collision_bins() {
    let cfg = InteractionConfig::default();
    // Head-on, 50 m apart, closing at 20 m/s; collision when 2 m apart: TTC (50 - 2) / 20 = 2.4 s at t = 0.
    let a = line([0.0, 0.0], [10.0, 0.0], 2);
    let b = line([50.0, 0.0], [-10.0, 0.0], 2);
    assert!((min_ttc(&a, &b, 1.0, &cfg).unwrap() - 2.4).abs() < 1e-4);
    assert_eq!(ttc_bin(&a, &b, 1.0, &cfg), 1, "1.5 <= 2.4 < 3.0");
    // Moving apart: never on a collision course -> last bin.
    let c = line([50.0, 0.0], [10.0, 0.0], 5);
    assert_eq!(min_ttc(&a, &c, 1.0, &cfg), None);
    assert_eq!(ttc_bin(&a, &c, 1.0, &cfg), 3);
    // Already touching: 0 s.
    let d = line([1.0, 0.0], [10.0, 0.0], 2);
    assert_eq!(min_ttc(&a, &d, 1.0, &cfg), Some(0.0));
}

#[test]
fn coverage_of_a_selection() {
    let cfg = InteractionConfig::default();
    // Two samples: in the first A passes first (B yields), in the second B passes first.
    let a = line([-40.0, 0.0], [10.0, 0.0], 9);
    let b_late = line([0.0, -60.0], [0.0, 10.0], 9);
    let b_early = line([0.0, -20.0], [0.0, 10.0], 9);
    let mut trajectories = Vec::new();
    for b in [&b_late, &b_early] {
        trajectories.extend_from_slice(&a);
        trajectories.extend_from_slice(b);
    }
    let c = coverage(&trajectories, &[0.5, 0.5], &[0, 1], 9, 1.0, &cfg).unwrap();
    assert_eq!(c.n_modes, 2);
    assert!((c.h_util - 2f32.ln()).abs() < 1e-6);
    assert!((c.h_yield - 2f32.ln()).abs() < 1e-6);
    assert_eq!(c.h_follow, 0.0);
    assert!(coverage(&trajectories, &[0.5], &[0], 9, 1.0, &cfg).is_err());
}
