//! `y = x W^T + b` over the last dimension as one node.
//!
//! Forward: one product of the input's rows `[m, in]` with the weight read transposed in
//! place, then the bias added row by row. Backward, for the output gradient `g [m, out]`:
//! `dx = g W`, `dW = g^T x`, `db` the column sums of `g`; `dx` only when the input needs a
//! gradient (the first layer over the data does not).

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use super::{column_sums, contiguous, error, matmul, strided, tensor, with_cpu};

const OP: &str = "linear";

/// The op (it keeps nothing between the passes).
struct LinearOp;

/// The input's rows and width, the weight's output width.
fn sizes(x: &Layout, w: &Layout) -> candle_core::Result<(usize, usize, usize)> {
    let in_dim = *x.dims().last().ok_or_else(|| error(OP, "the input has no dimension"))?;
    let (out_dim, w_in) = w.shape().dims2()?;
    if w_in != in_dim {
        return Err(error(OP, format!("the input is {in_dim} wide and the weight takes {w_in}")));
    }
    Ok((x.shape().elem_count() / in_dim.max(1), in_dim, out_dim))
}

impl CustomOp3 for LinearOp {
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
        let (rows, in_dim, out_dim) = sizes(lx, lw)?;
        contiguous(sx, lx, OP, "inputs")?;
        contiguous(sw, lw, OP, "weights")?;
        let bias = contiguous(sb, lb, OP, "biases")?;
        let x = strided(&[1, rows, in_dim], &[rows * in_dim, in_dim, 1], lx.start_offset());
        let wt = strided(&[1, in_dim, out_dim], &[in_dim * out_dim, 1, in_dim], lw.start_offset());
        let mut y = matmul(sx, &x, sw, &wt, (1, rows, out_dim, in_dim))?;
        for row in y.chunks_exact_mut(out_dim) {
            for (v, b) in row.iter_mut().zip(bias) {
                *v += b;
            }
        }
        let mut dims = lx.dims().to_vec();
        *dims.last_mut().expect("sizes checked a dimension") = out_dim;
        Ok((CpuStorage::F32(y), Shape::from(dims)))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (rows, in_dim, out_dim) = sizes(x.layout(), w.layout())?;
        let g = grad.detach().contiguous()?;
        with_cpu(&g, OP, |sg, lg| {
            let g2 = strided(&[1, rows, out_dim], &[rows * out_dim, out_dim, 1], lg.start_offset());
            let gt = strided(&[1, out_dim, rows], &[rows * out_dim, 1, out_dim], lg.start_offset());
            let dx = match x.track_op() {
                true => {
                    let dx = with_cpu(w, OP, |sw, lw| {
                        let w2 = strided(&[1, out_dim, in_dim], &[out_dim * in_dim, in_dim, 1], lw.start_offset());
                        matmul(sg, &g2, sw, &w2, (1, rows, in_dim, out_dim))
                    })?;
                    Some(tensor(dx, x.dims())?)
                }
                false => None,
            };
            let dw = match w.track_op() {
                true => {
                    let dw = with_cpu(x, OP, |sx, lx| {
                        let x2 = strided(&[1, rows, in_dim], &[rows * in_dim, in_dim, 1], lx.start_offset());
                        matmul(sg, &gt, sx, &x2, (1, out_dim, in_dim, rows))
                    })?;
                    Some(tensor(dw, &[out_dim, in_dim])?)
                }
                false => None,
            };
            let db = match b.track_op() {
                true => Some(tensor(column_sums(contiguous(sg, lg, OP, "gradients")?, out_dim), &[out_dim])?),
                false => None,
            };
            Ok((dx, dw, db))
        })
    }
}

/// `x W^T + b` as one node: `x` `[..., in]`, `w` `[out, in]`, `b` `[out]`; returns
/// `[..., out]`. CPU and `f32` only (see [`super::fusable`]).
pub(crate) fn linear(x: &Tensor, w: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op3(&w.contiguous()?, &b.contiguous()?, LinearOp)
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Module, Var};
    use candle_nn::{VarBuilder, VarMap};

    use super::super::testing::{check_finite_differences, close, seeded};
    use super::*;
    use crate::linear::Linear;

    /// Against the composed layer (`Linear::forward_composed`) on the same weights: the
    /// output and the input, weight and bias gradients of a weighted sum of a `[2, 3, 5]`
    /// input's output.
    #[test]
    fn the_fused_layer_matches_the_composed_one() {
        let map = VarMap::new();
        let layer = Linear::new(5, 7, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        let x = Var::from_tensor(&seeded(&[2, 3, 5], 1)).unwrap();
        let r = seeded(&[2, 3, 7], 2);
        let fused = layer.forward(x.as_tensor()).unwrap();
        let composed = layer.forward_composed(x.as_tensor()).unwrap();
        assert_eq!(fused.dims(), &[2, 3, 7]);
        close(&fused, &composed, 1e-6, "output");
        let gf = (&fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let gc = (&composed * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let vars = map.all_vars();
        for t in vars.iter().map(|v| v.as_tensor()).chain([x.as_tensor()]) {
            close(gf.get(t).unwrap(), gc.get(t).unwrap(), 1e-6, &format!("gradient of a {:?} tensor", t.dims()));
        }
    }

    /// The input, weight and bias gradients against central differences (steps of 1e-2).
    #[test]
    fn the_gradients_match_finite_differences() {
        let (x, w, b) = (seeded(&[4, 3], 3), seeded(&[2, 3], 4), seeded(&[2], 5));
        let vars = [Var::from_tensor(&x).unwrap(), Var::from_tensor(&w).unwrap(), Var::from_tensor(&b).unwrap()];
        let r = seeded(&[4, 2], 6);
        let loss = || {
            let y = linear(vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor()).unwrap();
            (y.sqr().unwrap() * &r).unwrap().sum_all().unwrap()
        };
        check_finite_differences(&vars, &loss, 1e-2, 1e-3);
    }

    /// A constant input gets no gradient (and the weights still do).
    #[test]
    fn data_gets_no_gradient() {
        let (w, b) = (Var::from_tensor(&seeded(&[2, 3], 7)).unwrap(), Var::from_tensor(&seeded(&[2], 8)).unwrap());
        let x = seeded(&[4, 3], 9);
        let grads = linear(&x, w.as_tensor(), b.as_tensor()).unwrap().sum_all().unwrap().backward().unwrap();
        assert!(grads.get(&x).is_none());
        assert!(grads.get(w.as_tensor()).is_some() && grads.get(b.as_tensor()).is_some());
    }
}
