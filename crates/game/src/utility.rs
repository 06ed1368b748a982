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

mod grid;
pub(crate) mod plain;

use plain::Activation;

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

    /// Checks every value, naming the first that is wrong: a config file from elsewhere
    /// must not ask for a grid or a width that cannot be allocated.
    pub fn check(&self) -> crate::error::Result<()> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(crate::error::Error::Config { field, value, reason })
        };
        if !(1..=4096).contains(&self.hidden) {
            return bad("hidden", self.hidden.to_string(), "must be 1 to 4096");
        }
        if !(2..=201).contains(&self.grid) {
            return bad("grid", self.grid.to_string(), "must be 2 to 201 points per dimension");
        }
        for (field, r) in [("accel_range", self.accel_range), ("yaw_rate_range", self.yaw_rate_range)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return bad(field, format!("{r:?}"), "must be finite with min < max");
            }
        }
        Ok(())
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

/// `act(x W^T + b)` of a linear layer `[N, in] -> [N, out]`: candle's matrix product (as
/// `Linear::forward` makes it), then the bias and the activation in plain loops.
fn layer_values(layer: &Linear, x: &Tensor, act: Activation) -> candle_core::Result<Tensor> {
    let y = x.matmul(&layer.weight().t()?)?;
    let bias = layer.bias().map(Tensor::to_vec1::<f32>).transpose()?;
    let width = y.dim(1)?;
    let values = plain::with_values(&y, |v| plain::bias_activation(v, width, bias.as_deref(), act))?;
    Tensor::from_vec(values, y.shape(), y.device())
}

impl UtilityModel {
    /// Builds the model from `vb` (fresh weights or a checkpoint); the config must pass
    /// [`UtilityConfig::check`].
    pub fn new(cfg: &UtilityConfig, vb: VarBuilder) -> candle_core::Result<Self> {
        cfg.check().map_err(|e| candle_core::Error::Msg(e.to_string()))?;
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

    /// The state network's last hidden layer `[N, hidden]`.
    fn state_hidden(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.state[1].forward(&self.state[0].forward(x)?.relu()?)?.relu()
    }

    fn state_net(&self, x: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let h = self.state_hidden(x)?;
        Ok((self.state_out.forward(&h)?, self.bias_out.forward(&h)?.squeeze(D::Minus1)?))
    }

    fn action_net(&self, u: &Tensor) -> candle_core::Result<Tensor> {
        self.action[1].forward(&self.action[0].forward(&Self::scaled(u)?)?.tanh()?)
    }

    /// [`action_net`](Self::action_net) as plain numbers after each matrix product (no
    /// gradient).
    fn action_values(&self, u: &Tensor) -> candle_core::Result<Tensor> {
        let hidden = layer_values(&self.action[0], &Self::scaled(u)?, Activation::Tanh)?;
        layer_values(&self.action[1], &hidden, Activation::Identity)
    }

    /// [`state_net`](Self::state_net)'s `g(x)` as plain numbers after each matrix product
    /// (no gradient).
    fn state_values(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let h = layer_values(&self.state[0], x, Activation::Relu)?;
        let h = layer_values(&self.state[1], &h, Activation::Relu)?;
        layer_values(&self.state_out, &h, Activation::Identity)
    }

    /// Actions enter scaled to about unit range.
    fn scaled(u: &Tensor) -> candle_core::Result<Tensor> {
        u.broadcast_mul(&Tensor::new(&[1.0f32 / 3.0, 2.0], u.device())?)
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

    /// [`advantage`](Self::advantage) as plain numbers, for scoring without gradients
    /// (the coverage loss's candidates, `analyze`). Equal up to float rounding: both
    /// subtract two f32 numbers as large as the batch's largest advantages, and agree to
    /// a few ulps of those (tested). The value's log-sum-exp runs row by row in f32
    /// instead of through four `[N, G]` tensors and the library `exp` (whose underflow
    /// path most grid cells of a trained model take), and the action network's `tanh` in
    /// f32 too. `c(x)` is left out: it is in `Q(x, u)` and in `V(x)` alike. Non-finite
    /// values can differ: a grid row reaching `+inf` gives `-inf` here and NaN there.
    ///
    /// # Shapes
    /// - `states`: `[N, STATE_DIM]`; `actions`: `[N, 2]`; returns `N` values.
    pub fn advantage_values(&self, states: &Tensor, actions: &Tensor) -> candle_core::Result<Vec<f32>> {
        let g = self.state_values(states)?;
        let a = self.action_values(actions)?;
        let width = g.dim(1)?;
        let q = plain::with_values(&g, |g| plain::with_values(&a, |a| plain::row_dots(g, a, width)))??;
        let grid_actions = self.action_values(&self.grid)?;
        let n_grid = grid_actions.dim(0)?;
        let grid = plain::with_values(&grid_actions, |h| grid::GridValues::new(h, n_grid, width))?;
        // The grid product and its log-sum-exp in one pass by tiles of rows (no `[N, G]`
        // values: 18 MB for a scene's 10,240 rows), on this thread.
        let mut value = vec![0f32; q.len()];
        plain::with_values(&g, |g| grid::grid_log_sum_exp(g, &grid, &mut value))?;
        let log_cell = self.log_cell as f32;
        Ok(q.iter().zip(&value).map(|(q, v)| q - (v + log_cell)).collect())
    }

    /// The IRL loss: minus the mean log density of the logged actions (eq. 9).
    pub fn irl_loss(&self, states: &Tensor, actions: &Tensor) -> candle_core::Result<Tensor> {
        self.advantage(states, actions)?.mean_all()?.neg()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plain-number advantage against the tensor one, on a fresh model and on the
    /// same model made sharp (its state output scaled by 40, so that most grid cells lie
    /// hundreds of nats below the best and their exponentials underflow, as in a trained
    /// model).
    #[test]
    fn advantage_values_match_the_tensor_advantage() {
        use candle_core::{DType, Device};
        use candle_nn::VarMap;
        let map = VarMap::new();
        let model =
            UtilityModel::new(&UtilityConfig::default(), VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu))
                .unwrap();
        let n = 300;
        let x: Vec<f32> = (0..n * STATE_DIM).map(|i| ((i * 7919 % 997) as f32 / 997.0 - 0.5) * 4.0).collect();
        let u: Vec<f32> = (0..n).flat_map(|i| [(i % 11) as f32 - 6.0, ((i % 7) as f32 - 3.0) / 3.0]).collect();
        let x = Tensor::from_vec(x, (n, STATE_DIM), &Device::Cpu).unwrap();
        let u = Tensor::from_vec(u, (n, 2), &Device::Cpu).unwrap();
        let compare = |sharp: bool| {
            let want = model.advantage(&x, &u).unwrap().to_vec1::<f32>().unwrap();
            let got = model.advantage_values(&x, &u).unwrap();
            assert_eq!(got.len(), n);
            let spread = want.iter().fold(0f32, |m, a| m.max(-a));
            // Both sides subtract two f32 numbers as large as the batch's largest
            // advantages (`q` and `V`), so they agree to a few ulps of those (2 measured:
            // 7.6e-6 at a spread of 63, 4.9e-4 at 2,600); the bound allows about 10.
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() <= 1e-6 * (1.0 + spread) + 1e-5 * w.abs(), "sharp {sharp}: {g} vs {w}");
            }
            spread
        };
        let mild = compare(false);
        for (name, var) in map.data().lock().unwrap().iter() {
            if name.starts_with("state_out") {
                var.set(&(var.as_tensor() * 40.0).unwrap()).unwrap();
            }
        }
        let sharp = compare(true);
        assert!(sharp > 100.0 && sharp > 10.0 * mild, "the sharp model's advantages reach {sharp} (mild {mild})");
    }

    #[test]
    fn config_rules_name_the_field() {
        UtilityConfig::default().check().unwrap();
        let err = |cfg: UtilityConfig| cfg.check().unwrap_err().to_string();
        // A 1e6 x 1e6 action grid would be asked for as a tensor of 2e12 numbers.
        assert!(err(UtilityConfig { grid: 1_000_000, ..Default::default() }).contains("grid"));
        assert!(err(UtilityConfig { grid: 1, ..Default::default() }).contains("grid"));
        assert!(err(UtilityConfig { hidden: 0, ..Default::default() }).contains("hidden"));
        assert!(err(UtilityConfig { accel_range: [4.0, -6.0], ..Default::default() }).contains("accel_range"));
        assert!(err(UtilityConfig { yaw_rate_range: [f32::NAN, 1.0], ..Default::default() }).contains("yaw_rate_range"));
    }
}
