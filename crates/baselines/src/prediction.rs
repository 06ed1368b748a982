//! What every baseline returns: joint modes of the target pair at every future step.

/// Seconds between track steps (WOMD's 10 Hz).
pub const DT: f64 = 0.1;

/// Future steps predicted after the current one (8 s at 10 Hz).
pub const N_FUTURE_STEPS: usize = 80;

/// Future steps between two WOMD prediction points (2 Hz).
pub const PREDICTION_STRIDE: usize = 5;

/// The most joint modes a baseline returns (the challenge's maximum).
pub const MAX_MODES: usize = 6;

/// One joint mode of the target pair.
///
/// `trajectories[agent][k]` is the agent's world-frame (x, y) at future step `k + 1`,
/// that is track step `current_time_index + k + 1`, `t = (k + 1) * DT` seconds from now.
/// Agents are in [`nashformer_scene::target_pair`]'s order.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPrediction {
    /// The mode's confidence (>= 0; higher is more likely).
    pub confidence: f64,
    /// `[2][N_FUTURE_STEPS]` world-frame (x, y) in metres.
    pub trajectories: [Vec<[f64; 2]>; 2],
}

impl JointPrediction {
    /// The WOMD prediction points of both agents: future steps 5, 10, ..., 80 (track steps
    /// 15, 20, ..., 90 when the current step is 10), `[2][16]`.
    pub fn at_prediction_steps(&self) -> [Vec<[f64; 2]>; 2] {
        self.trajectories.clone().map(|t| prediction_points(&t))
    }
}

/// Every [`PREDICTION_STRIDE`]-th point of a full-rate future trajectory, starting with
/// future step 5 (index 4).
pub fn prediction_points(trajectory: &[[f64; 2]]) -> Vec<[f64; 2]> {
    trajectory.iter().skip(PREDICTION_STRIDE - 1).step_by(PREDICTION_STRIDE).copied().collect()
}

/// Seconds from now of future step `k + 1`, for `k` in `0..N_FUTURE_STEPS`.
pub(crate) fn future_times() -> impl Iterator<Item = f64> {
    (1..=N_FUTURE_STEPS).map(|k| k as f64 * DT)
}
