//! Layer normalisation that gradients flow through.
//!
//! candle-nn 0.9's `LayerNorm` runs a fused kernel on contiguous inputs, and that kernel
//! has no backward pass: backpropagation stops there without an error, so nothing before
//! a layer norm (the whole scene encoder of a pre-norm transformer, every norm's own
//! scale and shift) was ever trained. This one is one fused node with its own backward
//! pass on the CPU in f32 ([`crate::fused::layer_norm`]) and composed of differentiable
//! operations elsewhere.

use candle_core::{Module, Tensor, D};
use candle_nn::{Init, VarBuilder};

use crate::error::Result;

/// `(x - mean) / sqrt(var + eps) * weight + bias` over the last dimension (biased variance,
/// as PyTorch's `LayerNorm`). Variables `weight` (init 1) and `bias` (init 0), the names
/// candle-nn uses, so checkpoints written with its layer norm load unchanged.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    /// A layer norm over `dim` features with `eps = 1e-5`.
    pub fn new(dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints(dim, "weight", Init::Const(1.0))?,
            bias: vb.get_with_hints(dim, "bias", Init::Const(0.0))?,
            eps: 1e-5,
        })
    }
}

impl Module for LayerNorm {
    /// On the CPU in f32 one fused node ([`crate::fused::layer_norm`]), elsewhere
    /// [`LayerNorm::forward_composed`].
    ///
    /// # Shapes
    /// - `x`: `[..., dim]`; returns the same shape
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match crate::fused::fusable(&[x, &self.weight, &self.bias]) {
            true => crate::fused::layer_norm::layer_norm(x, &self.weight, &self.bias, self.eps),
            false => self.forward_composed(x),
        }
    }
}

impl LayerNorm {
    /// [`Module::forward`] as candle's differentiable operations (any device and dtype).
    ///
    /// # Shapes
    /// - `x`: `[..., dim]`; returns the same shape
    pub fn forward_composed(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let centred = x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?;
        let variance = centred.sqr()?.mean_keepdim(D::Minus1)?;
        let normed = centred.broadcast_div(&(variance + self.eps)?.sqrt()?)?;
        normed.broadcast_mul(&self.weight)?.broadcast_add(&self.bias)
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    use super::*;

    /// Values and gradients against the formula in f64, written out here: y_i = w_i (x_i -
    /// m) / s + b_i, and for L = sum_i c_i y_i the input gradient dL/dx_j = (1 / s) (g_j -
    /// mean(g) - xhat_j mean(g xhat)) with g = c w, xhat = (x - m) / s.
    #[test]
    fn values_and_gradients_follow_the_formula() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let norm = LayerNorm::new(5, VarBuilder::from_varmap(&map, DType::F32, &dev)).unwrap();
        let w = [0.5, 1.5, -1.0, 2.0, 1.0];
        let b = [0.1, -0.2, 0.3, 0.0, 0.5];
        {
            let data = map.data().lock().unwrap();
            data["weight"].set(&Tensor::new(&w.map(|v| v as f32), &dev).unwrap()).unwrap();
            data["bias"].set(&Tensor::new(&b.map(|v| v as f32), &dev).unwrap()).unwrap();
        }
        let xs = [3.0f64, -1.0, 0.5, 2.0, 7.0];
        let c = [1.0f64, -2.0, 0.5, 3.0, -1.0];
        let x = Var::new(&xs.map(|v| v as f32), &dev).unwrap();
        let y = norm.forward(x.as_tensor()).unwrap();
        let loss = (y.clone() * Tensor::new(&c.map(|v| v as f32), &dev).unwrap()).unwrap().sum_all().unwrap();
        let grads = loss.backward().unwrap();
        let gx = grads.get(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        let gw =
            grads.get(&map.data().lock().unwrap()["weight"].as_tensor().clone()).unwrap().to_vec1::<f32>().unwrap();
        let m = xs.iter().sum::<f64>() / 5.0;
        let s = (xs.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 5.0 + 1e-5).sqrt();
        let xhat: Vec<f64> = xs.iter().map(|v| (v - m) / s).collect();
        let g: Vec<f64> = (0..5).map(|i| c[i] * w[i]).collect();
        let mean_g = g.iter().sum::<f64>() / 5.0;
        let mean_gx = (0..5).map(|i| g[i] * xhat[i]).sum::<f64>() / 5.0;
        let y = y.to_vec1::<f32>().unwrap();
        for i in 0..5 {
            assert!((f64::from(y[i]) - (w[i] * xhat[i] + b[i])).abs() < 1e-5, "y[{i}]");
            let want = (g[i] - mean_g - xhat[i] * mean_gx) / s;
            assert!((f64::from(gx[i]) - want).abs() < 1e-5, "dL/dx[{i}] = {} != {want}", gx[i]);
            assert!((f64::from(gw[i]) - c[i] * xhat[i]).abs() < 1e-5, "dL/dw[{i}]");
        }
    }
}
