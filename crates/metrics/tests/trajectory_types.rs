//! Trajectory-type classification on clear examples of every type, unchanged when the
//! whole track is rotated and moved. Expected types follow from the toolkit's rules
//! (stationary: max speed < 2 m/s and displacement < 3 m; straight: |heading change| <
//! 30 deg, |lateral| < 2.5 m; U-turn: ends behind its start).

use nashformer_metrics::womd::{classify_track, TrackState, TrajectoryType};

/// A track valid only at steps 10 and 90: the start at the origin heading +x at `speed0`,
/// the end at `end` (start frame) with heading `end_heading` at `speed1`.
fn track(end: [f32; 2], end_heading: f32, speed0: f32, speed1: f32) -> Vec<TrackState> {
    let mut states = vec![TrackState::default(); 91];
    states[10] = TrackState { x: 0.0, y: 0.0, length: 4.5, width: 2.0, heading: 0.0, vx: speed0, vy: 0.0, valid: true };
    let (s, c) = end_heading.sin_cos();
    states[90] = TrackState {
        x: end[0],
        y: end[1],
        length: 4.5,
        width: 2.0,
        heading: end_heading,
        vx: speed1 * c,
        vy: speed1 * s,
        valid: true,
    };
    states
}

fn moved(states: &[TrackState], theta: f32, dx: f32, dy: f32) -> Vec<TrackState> {
    let (s, c) = theta.sin_cos();
    states
        .iter()
        .map(|st| TrackState {
            x: c * st.x - s * st.y + dx,
            y: s * st.x + c * st.y + dy,
            heading: st.heading + theta,
            vx: c * st.vx - s * st.vy,
            vy: s * st.vx + c * st.vy,
            ..*st
        })
        .collect()
}

#[test]
fn every_type_on_a_clear_example() {
    use std::f32::consts::{FRAC_PI_2, PI};
    use TrajectoryType as T;
    let cases = [
        (track([1.0, 0.5], 0.2, 0.5, 0.3), T::Stationary),
        (track([60.0, 0.5], 0.05, 8.0, 8.0), T::Straight),
        (track([60.0, 4.0], 0.05, 8.0, 8.0), T::StraightLeft),
        (track([60.0, -4.0], -0.05, 8.0, 8.0), T::StraightRight),
        (track([20.0, 25.0], FRAC_PI_2, 8.0, 8.0), T::LeftTurn),
        (track([20.0, -25.0], -FRAC_PI_2, 8.0, 8.0), T::RightTurn),
        (track([-6.0, 9.0], PI - 0.01, 6.0, 6.0), T::LeftUTurn),
        (track([-6.0, -9.0], -PI + 0.01, 6.0, 6.0), T::RightUTurn),
        // Slow but far: not stationary. Fast but near: not stationary either.
        (track([10.0, 0.0], 0.0, 1.0, 1.0), T::Straight),
        (track([2.0, 0.0], 0.0, 3.0, 0.0), T::Straight),
    ];
    for (i, (states, want)) in cases.iter().enumerate() {
        assert_eq!(classify_track(states, 10), Some(*want), "case {i}");
        for theta in [0.4, 2.0, -2.8, 3.1] {
            assert_eq!(
                classify_track(&moved(states, theta, 500.0, -1200.0), 10),
                Some(*want),
                "case {i} rotated {theta}"
            );
        }
    }
    assert_eq!(T::RightUTurn.bucket(), T::RightTurn);
}

#[test]
fn missing_start_or_end_gives_no_type() {
    let mut states = track([60.0, 0.0], 0.0, 8.0, 8.0);
    states[90].valid = false;
    assert_eq!(classify_track(&states, 10), None);
    let mut states = track([60.0, 0.0], 0.0, 8.0, 8.0);
    states[10].valid = false;
    assert_eq!(classify_track(&states, 10), None);
    // The end is the last valid state after the current one.
    let mut states = track([60.0, 0.0], 0.0, 8.0, 8.0);
    states[50] = TrackState {
        x: 20.0,
        y: 25.0,
        heading: std::f32::consts::FRAC_PI_2,
        vx: 0.0,
        vy: 8.0,
        valid: true,
        ..states[90]
    };
    states[90].valid = false;
    assert_eq!(classify_track(&states, 10), Some(TrajectoryType::LeftTurn));
}
