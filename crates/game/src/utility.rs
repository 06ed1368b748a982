//! The utility (advantage) model (DESIGN 5.1, paper eqs. 5–9).
//!
//! `Q(x, u) = g(x) . h(u) + c(x)`: a state network `g`, `c` and an action network `h`.
//! The bilinear form makes the value `V(x) = ln sum_grid exp Q(x, u_g) + ln(cell area)`
//! over a fixed action grid one matrix product, so `A(x, u) = Q(x, u) - V(x)` is a proper
//! log density over actions (acceleration m/s^2, yaw rate rad/s), differentiable in x and u.
//! Trained with `L_IRL = -mean A(x, u)` over logged pairs (eq. 9).

use candle_core::{Module, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::features::STATE_DIM;

/// Sizes and the action grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UtilityConfig {
    /// Hidden width. By default, 64.
    pub hidden: usize,
    /// Acceleration range of the grid (m/s^2). By default, [-6, 4].
    pub accel_range: [f32; 2],
    /// Yaw-rate range of the grid (rad/s). By default, [-1, 1].
    pub yaw_rate_range: [f32; 2],
    /// Grid points per action dimension. By default, 21.
    pub grid: usize,
}

impl Default for UtilityConfig {
    fn default() -> Self {
        Self { hidden: 64, accel_range: [-6.0, 4.0], yaw_rate_range: [-1.0, 1.0], grid: 21 }
    }
}

impl UtilityConfig {
    /// Grid points `[G, 2]` and the log of a cell's area.
    fn grid_points(&self) -> (Vec<f32>, f32) {
        let g = self.grid.max(2);
        let step = |r: [f32; 2]| (r[1] - r[0]) / (g - 1) as f32;
        let (sa, sw) = (step(self.accel_range), step(self.yaw_rate_range));
        let mut pts = Vec::with_capacity(g * g * 2);
        for i in 0..g {
            for j in 0..g {
                pts.extend_from_slice(&[self.accel_range[0] + i as f32 * sa, self.yaw_rate_range[0] + j as f32 * sw]);
            }
        }
        (pts, (sa * sw).ln())
    }

    /// An action clamped into the grid's range.
    pub fn clamp(&self, u: [f32; 2]) -> [f32; 2] {
        [
            u[0].clamp(self.accel_range[0], self.accel_range[1]),
            u[1].clamp(self.yaw_rate_range[0], self.yaw_rate_range[1]),
        ]
    }
}

/// The utility model.
#[derive(Debug, Clone)]
pub struct UtilityModel {
    cfg: UtilityConfig,
    state: [Linear; 2],
    state_out: Linear,
    bias_out: Linear,
    action: [Linear; 2],
    grid: Tensor,
    log_cell: f64,
}

impl UtilityModel {
    /// Builds the model from `vb` (fresh weights or a checkpoint).
    pub fn new(cfg: &UtilityConfig, vb: VarBuilder) -> candle_core::Result<Self> {
        let h = cfg.hidden;
        let (grid, log_cell) = cfg.grid_points();
        let n = grid.len() / 2;
        Ok(Self {
            state: [linear(STATE_DIM, h, vb.pp("state.0"))?, linear(h, h, vb.pp("state.1"))?],
            state_out: linear(h, h, vb.pp("state_out"))?,
            bias_out: linear(h, 1, vb.pp("bias_out"))?,
            action: [linear(2, h, vb.pp("action.0"))?, linear(h, h, vb.pp("action.1"))?],
            grid: Tensor::from_vec(grid, (n, 2), vb.device())?,
            log_cell: f64::from(log_cell),
            cfg: cfg.clone(),
        })
    }

    /// The config.
    pub fn config(&self) -> &UtilityConfig {
        &self.cfg
    }

    fn state_net(&self, x: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let h = self.state[1].forward(&self.state[0].forward(x)?.relu()?)?.relu()?;
        Ok((self.state_out.forward(&h)?, self.bias_out.forward(&h)?.squeeze(D::Minus1)?))
    }

    fn action_net(&self, u: &Tensor) -> candle_core::Result<Tensor> {
        // Actions enter scaled to about unit range.
        let scale = Tensor::new(&[1.0f32 / 3.0, 2.0], u.device())?;
        let u = u.broadcast_mul(&scale)?;
        self.action[1].forward(&self.action[0].forward(&u)?.tanh()?)
    }

    /// `A(x, u) = Q(x, u) - V(x)`, the log density of action `u` in state `x`.
    ///
    /// # Shapes
    /// - `states`: `[N, STATE_DIM]`; `actions`: `[N, 2]` (inside the grid's range); returns `[N]`.
    pub fn advantage(&self, states: &Tensor, actions: &Tensor) -> candle_core::Result<Tensor> {
        let (g, c) = self.state_net(states)?;
        let q = ((&g * self.action_net(actions)?)?.sum(D::Minus1)? + &c)?;
        let q_grid = g.matmul(&self.action_net(&self.grid)?.t()?)?.broadcast_add(&c.unsqueeze(1)?)?;
        let max = q_grid.max_keepdim(D::Minus1)?.detach();
        let lse = (q_grid.broadcast_sub(&max)?.exp()?.sum_keepdim(D::Minus1)?.log()? + max)?.squeeze(D::Minus1)?;
        q - (lse + self.log_cell)?
    }

    /// The IRL loss: minus the mean log density of the logged actions (eq. 9).
    pub fn irl_loss(&self, states: &Tensor, actions: &Tensor) -> candle_core::Result<Tensor> {
        self.advantage(states, actions)?.mean_all()?.neg()
    }
}
