//! Which joint mode a scene's ground truth belongs to.

use candle_core::Tensor;
use serde::{Deserialize, Serialize};

/// How the positive joint mode is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositiveMode {
    /// The mode whose predicted endpoints are nearest the ground truth's, averaged over
    /// the two agents (the paper's wording), chosen per decoder layer. It lets one mode
    /// win every scene early in training and then keeps training only that one (mode
    /// collapse, docs/model.md).
    NearestPrediction,
    /// The mode whose intention point is nearest the ground-truth endpoints, the same for
    /// every decoder layer (MTR). This is the default.
    #[default]
    NearestIntention,
}

/// Index of the last observed step of each agent, `[B][2]` (0 when never observed).
fn last_valid(valid: &[f32], b: usize, f: usize) -> Vec<[usize; 2]> {
    (0..b).map(|s| [0, 1].map(|a| (0..f).rev().find(|&t| valid[(s * 2 + a) * f + t] > 0.5).unwrap_or(0))).collect()
}

/// The positive mode of every scene, `[B]` (no gradient flows through the choice).
///
/// # Shapes
/// - `trajectories`: `[B, 2, K, F, 7]`; `future`: `[B, 2, F, 4]`; `valid`: `[B, 2, F]`
/// - `anchors`: the first decoder layer's anchors, each view's own agent's intention
///   point in metres in its frame, `[B, 2, K, 2]` (read by [`PositiveMode::NearestIntention`])
pub fn positive_modes(
    trajectories: &Tensor,
    future: &Tensor,
    valid: &Tensor,
    anchors: &Tensor,
    mode: PositiveMode,
) -> candle_core::Result<Vec<u32>> {
    let (b, _, k, f, c) = trajectories.dims5()?;
    let f32s = |t: &Tensor| t.detach().flatten_all()?.to_dtype(candle_core::DType::F32)?.to_vec1::<f32>();
    let valid = f32s(valid)?;
    let future = f32s(future)?;
    let last = last_valid(&valid, b, f);
    let gt = |s: usize, a: usize| {
        let t = last[s][a];
        let i = ((s * 2 + a) * f + t) * 4;
        [future[i], future[i + 1]]
    };
    let mut out = Vec::with_capacity(b);
    match mode {
        PositiveMode::NearestPrediction => {
            let traj = f32s(trajectories)?;
            for (s, last_steps) in last.iter().enumerate() {
                let cost = |m: usize| -> f32 {
                    (0..2)
                        .map(|a| {
                            let i = ((((s * 2 + a) * k + m) * f) + last_steps[a]) * c;
                            let g = gt(s, a);
                            (traj[i] - g[0]).hypot(traj[i + 1] - g[1])
                        })
                        .sum::<f32>()
                        / 2.0
                };
                out.push((0..k).min_by(|&x, &y| cost(x).total_cmp(&cost(y))).unwrap_or(0) as u32);
            }
        }
        PositiveMode::NearestIntention => {
            let anchors = f32s(anchors)?;
            if anchors.len() != b * 2 * k * 2 {
                candle_core::bail!("anchors hold {} values, expected [B, 2, K, 2] = {}", anchors.len(), b * 4 * k);
            }
            for s in 0..b {
                let (g0, g1) = (gt(s, 0), gt(s, 1));
                let point = |a: usize, m: usize| {
                    let i = ((s * 2 + a) * k + m) * 2;
                    [anchors[i], anchors[i + 1]]
                };
                let cost = |m: usize| {
                    let (p0, p1) = (point(0, m), point(1, m));
                    ((p0[0] - g0[0]).hypot(p0[1] - g0[1]) + (p1[0] - g1[0]).hypot(p1[1] - g1[1])) / 2.0
                };
                out.push((0..k).min_by(|&x, &y| cost(x).total_cmp(&cost(y))).unwrap_or(0) as u32);
            }
        }
    }
    Ok(out)
}

/// The positive mode's trajectories, `[B, 2, F, 7]`.
pub fn gather_positive(trajectories: &Tensor, positive: &[u32]) -> candle_core::Result<Tensor> {
    let (b, _, _, f, c) = trajectories.dims5()?;
    let idx: Vec<u32> = positive.iter().flat_map(|&m| std::iter::repeat_n(m, 2 * f * c)).collect();
    let idx = Tensor::from_vec(idx, (b, 2, 1, f, c), trajectories.device())?;
    trajectories.contiguous()?.gather(&idx, 2)?.squeeze(2)
}
