//! A linear layer whose backward pass is a few matrix products.
//!
//! candle-nn 0.9's `Linear` broadcasts its weight over every leading dimension of a
//! batched input (`[n, p, in]` multiplies `n` copies of the weight), so the backward pass
//! forms one weight gradient per copy and sums them with a strided reduction, and the bias
//! gradient is another such reduction. In a training step of the `tiny` preset those sums
//! took about a fifth of the time. Here the input is flattened to `[m, in]` and the bias
//! enters as the product of a column of ones with it, so both gradients are single
//! matrix products. On the CPU in f32 the layer is one fused node
//! ([`crate::fused::linear`]), whose backward pass forms the same products directly.

use candle_core::{DType, Module, Tensor};
use candle_nn::{Init, VarBuilder};

use crate::error::Result;

/// `y = x W^T + b` over the last dimension. Variables `weight` `[out, in]` and `bias`
/// `[out]` (candle-nn's names and initialisation, so its checkpoints load unchanged).
#[derive(Debug, Clone)]
pub struct Linear {
    weight: Tensor,
    bias: Tensor,
}

impl Linear {
    /// A layer from `in_dim` to `out_dim` features.
    pub fn new(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / (in_dim as f64).sqrt();
        Ok(Self {
            weight: vb.get_with_hints((out_dim, in_dim), "weight", candle_nn::init::DEFAULT_KAIMING_NORMAL)?,
            bias: vb.get_with_hints(out_dim, "bias", Init::Uniform { lo: -bound, up: bound })?,
        })
    }

    /// The weight, `[out, in]`.
    pub(crate) fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The bias, `[out]`.
    pub(crate) fn bias(&self) -> &Tensor {
        &self.bias
    }
}

impl Linear {
    /// [`Module::forward`] as candle's operations (any device and dtype).
    ///
    /// # Shapes
    /// - `x`: `[..., in]`; returns `[..., out]`
    pub fn forward_composed(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims();
        let in_dim = dims[dims.len() - 1];
        let rows = x.elem_count() / in_dim.max(1);
        let out_dim = self.weight.dim(0)?;
        let flat = x.reshape((rows, in_dim))?;
        let ones = Tensor::ones((rows, 1), DType::F32, x.device())?.to_dtype(x.dtype())?;
        let y = (flat.matmul(&self.weight.t()?)? + ones.matmul(&self.bias.unsqueeze(0)?)?)?;
        let mut out_dims = dims.to_vec();
        *out_dims.last_mut().expect("an input has at least one dimension") = out_dim;
        y.reshape(out_dims)
    }
}

impl Module for Linear {
    /// On the CPU in f32 one fused node ([`crate::fused::linear`]), elsewhere
    /// [`Linear::forward_composed`].
    ///
    /// # Shapes
    /// - `x`: `[..., in]`; returns `[..., out]`
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match crate::fused::fusable(&[x, &self.weight, &self.bias]) {
            true => crate::fused::linear::linear(x, &self.weight, &self.bias),
            false => self.forward_composed(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Var};
    use candle_nn::VarMap;

    use super::*;

    /// Against candle-nn's `Linear` on the same weights (a different summation order, so
    /// within f32 rounding): outputs and the weight, bias and input gradients of the sum of
    /// squares of a `[2, 3, 4]` input.
    #[test]
    fn matches_candle_s_linear_values_and_gradients() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let ours = Linear::new(4, 5, VarBuilder::from_varmap(&map, DType::F32, &dev)).unwrap();
        let (w, b) = (ours.weight.clone(), ours.bias.clone());
        let reference = candle_nn::Linear::new(w.clone(), Some(b.clone()));
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (2, 3, 4), &dev).unwrap()).unwrap();
        let grads_of = |y: Tensor| y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        let y_ours = ours.forward(x.as_tensor()).unwrap();
        let y_ref = reference.forward(x.as_tensor()).unwrap();
        assert_eq!(y_ours.dims(), &[2, 3, 5]);
        let close = |a: &Tensor, b: &Tensor, what: &str| {
            let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(diff < 1e-5, "{what}: max difference {diff}");
        };
        close(&y_ours, &y_ref, "output");
        let (g_ours, g_ref) = (grads_of(y_ours), grads_of(y_ref));
        for (t, what) in [(&w, "weight"), (&b, "bias"), (x.as_tensor(), "input")] {
            close(g_ours.get(t).unwrap(), g_ref.get(t).unwrap(), what);
        }
    }
}
