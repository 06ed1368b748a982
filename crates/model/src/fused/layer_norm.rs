//! Layer normalisation over the last dimension as one node.
//!
//! Forward, per row of `d` values: `m` the mean, `v` the biased variance, `r = 1 /
//! sqrt(v + eps)`, `y = (x - m) r w + b`. Backward, for the output gradient `g` and
//! `xhat = (x - m) r` (recomputed from the input): `dx = r (gw - mean(gw) - xhat
//! mean(gw xhat))`, `dw` the column sums of `g xhat`, `db` those of `g`.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use super::{column_sums, contiguous, error, tensor, with_cpu};

const OP: &str = "layer_norm";

/// The op with its `eps` (it keeps nothing between the passes).
struct LayerNormOp {
    eps: f32,
}

impl LayerNormOp {
    /// `(x - m) r` of one row, and `r`.
    fn normalise(&self, row: &[f32], out: &mut [f32]) -> f32 {
        let d = row.len() as f32;
        let mean = row.iter().sum::<f32>() / d;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d;
        let r = 1.0 / (var + self.eps).sqrt();
        for (o, v) in out.iter_mut().zip(row) {
            *o = (v - mean) * r;
        }
        r
    }
}

/// The row width, checked against the weight's and bias's.
fn width(x: &Layout, w: &Layout, b: &Layout) -> candle_core::Result<usize> {
    let d = *x.dims().last().ok_or_else(|| error(OP, "the input has no dimension"))?;
    if w.shape().elem_count() != d || b.shape().elem_count() != d || d == 0 {
        return Err(error(OP, format!("rows of {d} with a weight of {:?} and a bias of {:?}", w.dims(), b.dims())));
    }
    Ok(d)
}

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sw: &CpuStorage,
        lw: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let d = width(lx, lw, lb)?;
        let (x, w, b) =
            (contiguous(sx, lx, OP, "inputs")?, contiguous(sw, lw, OP, "weights")?, contiguous(sb, lb, OP, "biases")?);
        let mut y = vec![0f32; x.len()];
        for (row, out) in x.chunks_exact(d).zip(y.chunks_exact_mut(d)) {
            self.normalise(row, out);
            for ((o, w), b) in out.iter_mut().zip(w).zip(b) {
                *o = *o * w + b;
            }
        }
        Ok((CpuStorage::F32(y), lx.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = grad.detach().contiguous()?;
        let d = width(x.layout(), w.layout(), b.layout())?;
        let weight = w.detach().contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let (dx, gxhat, db) = with_cpu(&g, OP, |sg, lg| {
            let gv = contiguous(sg, lg, OP, "gradients")?;
            with_cpu(x, OP, |sx, lx| {
                let x = contiguous(sx, lx, OP, "inputs")?;
                let mut dx = vec![0f32; x.len()];
                let mut gxhat = vec![0f32; x.len()];
                let mut xhat = vec![0f32; d];
                for ((row, g), (dx, gx)) in
                    x.chunks_exact(d).zip(gv.chunks_exact(d)).zip(dx.chunks_exact_mut(d).zip(gxhat.chunks_exact_mut(d)))
                {
                    let r = self.normalise(row, &mut xhat);
                    let (mut mean_g, mut mean_gx) = (0f32, 0f32);
                    for i in 0..d {
                        let gw = g[i] * weight[i];
                        mean_g += gw;
                        mean_gx += gw * xhat[i];
                        gx[i] = g[i] * xhat[i];
                    }
                    mean_g /= d as f32;
                    mean_gx /= d as f32;
                    for i in 0..d {
                        dx[i] = r * (g[i] * weight[i] - mean_g - xhat[i] * mean_gx);
                    }
                }
                Ok((dx, gxhat, b.track_op().then(|| column_sums(gv, d))))
            })
        })?;
        let dx = x.track_op().then(|| tensor(dx, x.dims())).transpose()?;
        let dw = w.track_op().then(|| tensor(column_sums(&gxhat, d), w.dims())).transpose()?;
        let db = db.map(|v| tensor(v, b.dims())).transpose()?;
        Ok((dx, dw, db))
    }
}

/// Layer normalisation of `x` `[..., d]` with `weight` and `bias` `[d]` as one node;
/// returns `x`'s shape. CPU and `f32` only (see [`super::fusable`]).
pub(crate) fn layer_norm(x: &Tensor, weight: &Tensor, bias: &Tensor, eps: f64) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op3(&weight.contiguous()?, &bias.contiguous()?, LayerNormOp { eps: eps as f32 })
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Module, Var};
    use candle_nn::{VarBuilder, VarMap};

    use super::super::testing::{check_finite_differences, close, seeded};
    use super::*;
    use crate::norm::LayerNorm;

    /// Against the composed norm (`LayerNorm::forward_composed`) with weights and biases
    /// away from their initial values: the output and every gradient of a weighted sum.
    #[test]
    fn the_fused_norm_matches_the_composed_one() {
        let map = VarMap::new();
        let norm = LayerNorm::new(6, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        for (i, var) in map.all_vars().iter().enumerate() {
            var.set(&seeded(&[6], 10 + i as u64)).unwrap();
        }
        let x = Var::from_tensor(&(seeded(&[3, 4, 6], 1) * 3.0).unwrap()).unwrap();
        let r = seeded(&[3, 4, 6], 2);
        let fused = norm.forward(x.as_tensor()).unwrap();
        let composed = norm.forward_composed(x.as_tensor()).unwrap();
        close(&fused, &composed, 1e-5, "output");
        let gf = (&fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let gc = (&composed * &r).unwrap().sum_all().unwrap().backward().unwrap();
        for t in map.all_vars().iter().map(|v| v.as_tensor()).chain([x.as_tensor()]) {
            close(gf.get(t).unwrap(), gc.get(t).unwrap(), 1e-5, &format!("gradient of a {:?} tensor", t.dims()));
        }
    }

    /// The input, weight and bias gradients against central differences (steps of 1e-2).
    #[test]
    fn the_gradients_match_finite_differences() {
        let vars = [seeded(&[3, 5], 3), seeded(&[5], 4), seeded(&[5], 5)].map(|t| Var::from_tensor(&t).unwrap());
        let r = seeded(&[3, 5], 6);
        let loss = || {
            let y = layer_norm(vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor(), 1e-5).unwrap();
            (y.sqr().unwrap() * &r).unwrap().sum_all().unwrap()
        };
        check_finite_differences(&vars, &loss, 1e-2, 2e-3);
    }
}
