//! Model inputs as tensors, from a tokenized [`Batch`].

use candle_core::{Device, Tensor};
use nashformer_scene::token::{agent_channel as ac, map_channel as mc};
use nashformer_scene::Batch;

use crate::config::{Attention, ModelConfig};
use crate::error::{Error, Result};
use crate::layers::{mask_tensor, NEG};

/// The tensors the model reads. `V = 2 B` views (scene `b`'s views are `2b` and `2b + 1`),
/// `A` agent slots, `H` history steps, `S` map segments, `P` points, `N = A + S` tokens.
#[derive(Debug, Clone)]
pub struct ModelInput {
    /// Scenes in the batch, `B`.
    pub batch_size: usize,
    /// Agent histories, `[V, A, H, C_a]`.
    pub agents: Tensor,
    /// Observed steps, `[V, A, H]` (0/1).
    pub agents_valid: Tensor,
    /// Map points, `[V, S, P, C_m]`.
    pub map: Tensor,
    /// Real map points, `[V, S, P]` (0/1).
    pub map_valid: Tensor,
    /// Tokens that exist (agents with any observed step, segments with any point), `[V, N]`.
    pub token_mask: Tensor,
    /// Token positions (agents: last observed position; segments: centroid), `[V, N, 2]`.
    pub token_xy: Tensor,
    /// k-nearest-neighbour attention bias, `[V, 1, N, N]`, for local attention.
    pub local_bias: Option<Tensor>,
    /// The other target's current x, y, sin and cos of heading in each view's frame, `[V, 4]`.
    pub other_pose: Tensor,
    /// Both targets' velocity (in units of 10 m/s) and acceleration (m/s^2) at their last
    /// observed step in each view's frame: own vx, vy, ax, ay, then the other's, `[V, 8]`.
    pub target_state: Tensor,
}

/// Velocities enter [`ModelInput::target_state`] in units of this many m/s.
pub const STATE_SPEED_UNIT: f32 = 10.0;

impl ModelInput {
    /// Scenes `start .. start + n` of the batch (views `2 start .. 2 (start + n)`), as
    /// views of these tensors (nothing copied).
    pub fn scenes(&self, start: usize, n: usize) -> Result<Self> {
        let views = |t: &Tensor| t.narrow(0, 2 * start, 2 * n);
        Ok(Self {
            batch_size: n,
            agents: views(&self.agents)?,
            agents_valid: views(&self.agents_valid)?,
            map: views(&self.map)?,
            map_valid: views(&self.map_valid)?,
            token_mask: views(&self.token_mask)?,
            token_xy: views(&self.token_xy)?,
            local_bias: self.local_bias.as_ref().map(views).transpose()?,
            other_pose: views(&self.other_pose)?,
            target_state: views(&self.target_state)?,
        })
    }

    /// Converts a batch made with the config's tokenizer.
    pub fn from_batch(batch: &Batch, cfg: &ModelConfig, device: &Device) -> Result<Self> {
        let (v, a, h, ca) = (batch.batch_size * 2, batch.n_agents, batch.n_history, batch.agent_channels);
        let (s, p) = (batch.n_segments, batch.points_per_segment);
        if h != cfg.tokenizer.n_history || ca != cfg.tokenizer.agent_channels() || p != cfg.tokenizer.points_per_segment
        {
            return Err(Error::Input {
                what: "batch".into(),
                expected: format!(
                    "history {}, {} agent channels, {} points per segment",
                    cfg.tokenizer.n_history,
                    cfg.tokenizer.agent_channels(),
                    cfg.tokenizer.points_per_segment
                ),
                got: format!("history {h}, {ca} agent channels, {p} points per segment"),
            });
        }
        let n = a + s;
        let mut token_xy = vec![0f32; v * n * 2];
        let mut token_mask = vec![0u8; v * n];
        let mut other_pose = vec![0f32; v * 4];
        let mut target_state = vec![0f32; v * 8];
        let after = ac::TIME_ONE_HOT + h;
        for view in 0..v {
            for slot in 0..a {
                let base = (view * a + slot) * h;
                if let Some(step) = (0..h).rev().find(|&t| batch.agents_valid[base + t] == 1) {
                    let row = &batch.agents[(base + step) * ca..][..ca];
                    token_xy[(view * n + slot) * 2] = row[ac::X];
                    token_xy[(view * n + slot) * 2 + 1] = row[ac::Y];
                    token_mask[view * n + slot] = 1;
                    if slot < 2 {
                        let kinematics =
                            [ac::after_time::VX, ac::after_time::VY, ac::after_time::AX, ac::after_time::AY];
                        for (c, k) in kinematics.into_iter().enumerate() {
                            let unit = if c < 2 { STATE_SPEED_UNIT } else { 1.0 };
                            target_state[view * 8 + slot * 4 + c] = row[after + k] / unit;
                        }
                    }
                    if slot == 1 {
                        other_pose[view * 4..view * 4 + 4].copy_from_slice(&[
                            row[ac::X],
                            row[ac::Y],
                            row[after + ac::after_time::SIN_HEADING],
                            row[after + ac::after_time::COS_HEADING],
                        ]);
                    }
                }
            }
            for seg in 0..s {
                let base = (view * s + seg) * p;
                let valid: Vec<usize> = (0..p).filter(|&q| batch.map_valid[base + q] == 1).collect();
                if valid.is_empty() {
                    continue;
                }
                let (mut cx, mut cy) = (0.0, 0.0);
                for &q in &valid {
                    cx += batch.map[(base + q) * mc::MAP_CHANNELS + mc::X];
                    cy += batch.map[(base + q) * mc::MAP_CHANNELS + mc::Y];
                }
                let t = view * n + a + seg;
                token_xy[t * 2] = cx / valid.len() as f32;
                token_xy[t * 2 + 1] = cy / valid.len() as f32;
                token_mask[t] = 1;
            }
        }
        let local_bias = match cfg.attention {
            Attention::Dense => None,
            Attention::Local { k } => {
                Some(Tensor::from_vec(knn_bias(&token_xy, &token_mask, v, n, k), (v, 1, n, n), device)?)
            }
        };
        Ok(Self {
            batch_size: batch.batch_size,
            agents: Tensor::from_slice(&batch.agents, (v, a, h, ca), device)?,
            agents_valid: mask_tensor(&batch.agents_valid, &[v, a, h], device)?,
            map: Tensor::from_slice(&batch.map, (v, s, p, mc::MAP_CHANNELS), device)?,
            map_valid: mask_tensor(&batch.map_valid, &[v, s, p], device)?,
            token_mask: mask_tensor(&token_mask, &[v, n], device)?,
            token_xy: Tensor::from_vec(token_xy, (v, n, 2), device)?,
            local_bias,
            other_pose: Tensor::from_vec(other_pose, (v, 4), device)?,
            target_state: Tensor::from_vec(target_state, (v, 8), device)?,
        })
    }
}

/// For every token, 0 for its `k` nearest existing tokens (itself included) and a large
/// negative elsewhere; ties by token order. `[v, n, n]` flattened.
fn knn_bias(xy: &[f32], mask: &[u8], v: usize, n: usize, k: usize) -> Vec<f32> {
    let mut bias = vec![NEG as f32; v * n * n];
    let mut order: Vec<(f32, usize)> = Vec::with_capacity(n);
    for view in 0..v {
        for i in 0..n {
            let row = &mut bias[(view * n + i) * n..][..n];
            if mask[view * n + i] == 0 {
                row[i] = 0.0;
                continue;
            }
            order.clear();
            let (xi, yi) = (xy[(view * n + i) * 2], xy[(view * n + i) * 2 + 1]);
            for j in (0..n).filter(|&j| mask[view * n + j] == 1) {
                let (xj, yj) = (xy[(view * n + j) * 2], xy[(view * n + j) * 2 + 1]);
                order.push(((xi - xj).powi(2) + (yi - yj).powi(2), j));
            }
            order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for &(_, j) in order.iter().take(k) {
                row[j] = 0.0;
            }
        }
    }
    bias
}
