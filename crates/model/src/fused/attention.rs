//! Multi-head scaled dot-product attention with a constant additive bias as one node.
//!
//! For projected queries `q [b, nq, d]`, keys `k` and values `v` `[b, nk, d]` and `h`
//! heads of `dh = d / h` (head `j` the columns `j dh .. (j + 1) dh`, read in place):
//! `S = q_j k_j^T / sqrt(dh) + bias`, `P = softmax(S)` over the keys, `o_j = P v_j`, the
//! heads side by side in `[b, nq, d]`. The bias (masks, per-query map windows) is a
//! constant: it gets no gradient. The forward pass keeps `P` for the backward one:
//! `dv_j = P^T g_j`, `dP = g_j v_j^T`, `dS = P (dP - rowsum(dP P))`, `dq_j = dS k_j /
//! sqrt(dh)`, `dk_j = dS^T q_j / sqrt(dh)`.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use super::{error, matmul, strided, tensor, values, with_cpu};

const OP: &str = "attention";

/// The op of one forward pass (it keeps each batch element's probabilities).
struct AttentionOp {
    heads: usize,
    /// The bias broadcast to `[b, bias_heads, nq, nk]` (`bias_heads` 1 or `heads`).
    bias: Option<(Vec<f32>, usize)>,
    /// `P` of each batch element, `[heads, nq, nk]`.
    saved: Mutex<Option<Vec<CpuStorage>>>,
}

/// The sizes of a pass: batch, queries, keys, width, heads, head width.
#[derive(Debug, Clone, Copy)]
struct Sizes {
    b: usize,
    nq: usize,
    nk: usize,
    d: usize,
    h: usize,
    dh: usize,
}

impl Sizes {
    fn of(q: &Layout, k: &Layout, v: &Layout, heads: usize) -> candle_core::Result<Self> {
        let (b, nq, d) = q.shape().dims3()?;
        let (bk, nk, dk) = k.shape().dims3()?;
        if (bk, nk, dk) != v.shape().dims3()? || bk != b || dk != d || heads == 0 || d % heads != 0 {
            return Err(error(
                OP,
                format!("queries {:?}, keys {:?}, values {:?}, {heads} heads", q.dims(), k.dims(), v.dims()),
            ));
        }
        for (l, what) in [(q, "queries"), (k, "keys"), (v, "values")] {
            if !l.is_contiguous() {
                return Err(error(OP, format!("the {what} are not contiguous")));
            }
        }
        Ok(Self { b, nq, nk, d, h: heads, dh: d / heads })
    }

    /// Batch element `i`'s heads of a `[b, n, d]` input from `offset`: `[h, n, dh]`.
    fn heads(&self, n: usize, offset: usize, i: usize) -> Layout {
        strided(&[self.h, n, self.dh], &[self.dh, self.d, 1], offset + i * n * self.d)
    }

    /// The same read transposed: `[h, dh, n]`.
    fn heads_t(&self, n: usize, offset: usize, i: usize) -> Layout {
        strided(&[self.h, self.dh, n], &[self.dh, 1, self.d], offset + i * n * self.d)
    }

    /// `[h, rows, cols]` contiguous from 0.
    fn dense(&self, rows: usize, cols: usize) -> Layout {
        strided(&[self.h, rows, cols], &[rows * cols, cols, 1], 0)
    }

    /// The transpose of [`Sizes::dense`]`(cols, rows)`: `[h, rows, cols]`.
    fn dense_t(&self, rows: usize, cols: usize) -> Layout {
        strided(&[self.h, rows, cols], &[rows * cols, 1, rows], 0)
    }

    /// 1 / sqrt(dh).
    fn scale(&self) -> f32 {
        1.0 / (self.dh as f32).sqrt()
    }

    /// Writes `[h, n, dh]` heads into batch element `i` of a `[b, n, d]` buffer.
    fn merge(&self, heads: &[f32], n: usize, i: usize, out: &mut [f32]) {
        let (d, dh) = (self.d, self.dh);
        for (j, head) in heads.chunks_exact(n * dh).enumerate() {
            for (r, row) in head.chunks_exact(dh).enumerate() {
                out[(i * n + r) * d + j * dh..][..dh].copy_from_slice(row);
            }
        }
    }
}

impl AttentionOp {
    /// The probabilities of batch element `i` from its scores `[h, nq, nk]`, in place.
    fn softmax(&self, s: &mut [f32], z: Sizes, i: usize) {
        let scale = z.scale();
        for (r, row) in s.chunks_exact_mut(z.nk).enumerate() {
            if let Some((bias, bh)) = &self.bias {
                let (j, q) = (r / z.nq, r % z.nq);
                let at = ((i * bh + if *bh == 1 { 0 } else { j }) * z.nq + q) * z.nk;
                for (v, b) in row.iter_mut().zip(&bias[at..at + z.nk]) {
                    *v = *v * scale + b;
                }
            } else {
                row.iter_mut().for_each(|v| *v *= scale);
            }
            let max = row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
            let mut sum = 0f32;
            for v in row.iter_mut() {
                *v = (*v - max).exp();
                sum += *v;
            }
            row.iter_mut().for_each(|v| *v /= sum);
        }
    }

    /// The output `[b, nq, d]` and each batch element's probabilities.
    #[allow(clippy::too_many_arguments)]
    fn forward(
        &self,
        sq: &CpuStorage,
        lq: &Layout,
        sk: &CpuStorage,
        lk: &Layout,
        sv: &CpuStorage,
        lv: &Layout,
    ) -> candle_core::Result<(Vec<f32>, Vec<CpuStorage>, Sizes)> {
        let z = Sizes::of(lq, lk, lv, self.heads)?;
        let mut out = vec![0f32; z.b * z.nq * z.d];
        let mut probs = Vec::with_capacity(z.b);
        for i in 0..z.b {
            let (q, kt) = (z.heads(z.nq, lq.start_offset(), i), z.heads_t(z.nk, lk.start_offset(), i));
            let mut s = matmul(sq, &q, sk, &kt, (z.h, z.nq, z.nk, z.dh))?;
            self.softmax(&mut s, z, i);
            let p = CpuStorage::F32(s);
            let o =
                matmul(&p, &z.dense(z.nq, z.nk), sv, &z.heads(z.nk, lv.start_offset(), i), (z.h, z.nq, z.dh, z.nk))?;
            z.merge(&o, z.nq, i, &mut out);
            probs.push(p);
        }
        Ok((out, probs, z))
    }
}

impl CustomOp3 for AttentionOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(
        &self,
        sq: &CpuStorage,
        lq: &Layout,
        sk: &CpuStorage,
        lk: &Layout,
        sv: &CpuStorage,
        lv: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (out, probs, z) = self.forward(sq, lq, sk, lk, sv, lv)?;
        *self.saved.lock().map_err(|_| error(OP, "a poisoned lock"))? = Some(probs);
        Ok((CpuStorage::F32(out), Shape::from((z.b, z.nq, z.d))))
    }

    fn bwd(
        &self,
        q: &Tensor,
        k: &Tensor,
        v: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = grad.detach().contiguous()?;
        let saved = self.saved.lock().map_err(|_| error(OP, "a poisoned lock"))?.take();
        let (lq, lk, lv) = (q.layout(), k.layout(), v.layout());
        let z = Sizes::of(lq, lk, lv, self.heads)?;
        let (mut dq, mut dk, mut dv) =
            (vec![0f32; z.b * z.nq * z.d], vec![0f32; z.b * z.nk * z.d], vec![0f32; z.b * z.nk * z.d]);
        with_cpu(q, OP, |sq, _| {
            with_cpu(k, OP, |sk, _| {
                with_cpu(v, OP, |sv, _| {
                    let probs = match saved {
                        Some(p) => p,
                        None => self.forward(sq, lq, sk, lk, sv, lv)?.1,
                    };
                    with_cpu(&g, OP, |sg, lg| {
                        for (i, p) in probs.iter().enumerate() {
                            let gi = z.heads(z.nq, lg.start_offset(), i);
                            let dvi = matmul(p, &z.dense_t(z.nk, z.nq), sg, &gi, (z.h, z.nk, z.dh, z.nq))?;
                            z.merge(&dvi, z.nk, i, &mut dv);
                            let vt = z.heads_t(z.nk, lv.start_offset(), i);
                            let mut ds = matmul(sg, &gi, sv, &vt, (z.h, z.nq, z.nk, z.dh))?;
                            let scale = z.scale();
                            for (row, prow) in ds.chunks_exact_mut(z.nk).zip(values(p, OP)?.chunks_exact(z.nk)) {
                                let dot: f32 = row.iter().zip(prow).map(|(a, b)| a * b).sum();
                                for (x, pv) in row.iter_mut().zip(prow) {
                                    *x = pv * (*x - dot) * scale;
                                }
                            }
                            let ds = CpuStorage::F32(ds);
                            let ki = z.heads(z.nk, lk.start_offset(), i);
                            let dqi = matmul(&ds, &z.dense(z.nq, z.nk), sk, &ki, (z.h, z.nq, z.dh, z.nk))?;
                            z.merge(&dqi, z.nq, i, &mut dq);
                            let qi = z.heads(z.nq, lq.start_offset(), i);
                            let dki = matmul(&ds, &z.dense_t(z.nk, z.nq), sq, &qi, (z.h, z.nk, z.dh, z.nq))?;
                            z.merge(&dki, z.nk, i, &mut dk);
                        }
                        Ok(())
                    })
                })
            })
        })?;
        let dq = q.track_op().then(|| tensor(dq, q.dims())).transpose()?;
        let dk = k.track_op().then(|| tensor(dk, k.dims())).transpose()?;
        let dv = v.track_op().then(|| tensor(dv, v.dims())).transpose()?;
        Ok((dq, dk, dv))
    }
}

/// Attention of `q` `[b, nq, d]` over `k`, `v` `[b, nk, d]` with `heads` heads and a
/// constant `bias` broadcastable to `[b, heads, nq, nk]` (its gradient is not formed):
/// `[b, nq, d]` as one node. CPU and `f32` only (see [`super::fusable`]).
pub(crate) fn attention(
    q: &Tensor,
    k: &Tensor,
    v: &Tensor,
    bias: Option<&Tensor>,
    heads: usize,
) -> candle_core::Result<Tensor> {
    let (b, nq, _) = q.dims3()?;
    let nk = k.dim(1)?;
    let bias = match bias {
        None => None,
        Some(t) => {
            let bh = match t.rank() == 4 && t.dim(1)? == heads {
                true => heads,
                false => 1,
            };
            let dense = t.detach().broadcast_as((b, bh, nq, nk))?.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
            Some((dense, bh))
        }
    };
    let op = AttentionOp { heads, bias, saved: Mutex::new(None) };
    q.contiguous()?.apply_op3(&k.contiguous()?, &v.contiguous()?, op)
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Device, Var};
    use candle_nn::{VarBuilder, VarMap};

    use super::super::testing::{check_finite_differences, close, seeded};
    use super::*;
    use crate::layers::MultiHeadAttention;

    /// A bias masking keys and, per query, a window of them (as the decoder's map
    /// windows): `[2, 1, 3, 5]` of 0 and -1e9.
    fn bias() -> Tensor {
        let mut b = vec![0f32; 2 * 3 * 5];
        for (i, v) in b.iter_mut().enumerate() {
            let (batch, q, key) = (i / 15, (i / 5) % 3, i % 5);
            if key == 4 || (batch == 1 && key == q) {
                *v = -1e9;
            }
        }
        Tensor::from_vec(b, (2, 1, 3, 5), &Device::Cpu).unwrap()
    }

    /// The layer (projections and the fused core) against the composed one
    /// (`MultiHeadAttention::forward_composed`) on the same weights, with a per-query bias,
    /// a key-only bias and none: the output and the gradients of the weights, the queries
    /// and the memory.
    #[test]
    fn the_fused_attention_matches_the_composed_one() {
        let map = VarMap::new();
        let attn = MultiHeadAttention::new(8, 2, VarBuilder::from_varmap(&map, DType::F32, &Device::Cpu)).unwrap();
        let query = Var::from_tensor(&seeded(&[2, 3, 8], 1)).unwrap();
        let memory = Var::from_tensor(&(seeded(&[2, 5, 8], 2) * 2.0).unwrap()).unwrap();
        let r = seeded(&[2, 3, 8], 3);
        let keys_only = bias().narrow(2, 0, 1).unwrap();
        for b in [Some(bias()), Some(keys_only), None] {
            let fused = attn.forward(query.as_tensor(), memory.as_tensor(), b.as_ref()).unwrap();
            let composed =
                attn.forward_composed(query.as_tensor(), memory.as_tensor(), memory.as_tensor(), b.as_ref()).unwrap();
            assert_eq!(fused.dims(), &[2, 3, 8]);
            close(&fused, &composed, 1e-5, "output");
            let gf = (&fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
            let gc = (&composed * &r).unwrap().sum_all().unwrap().backward().unwrap();
            let vars = map.all_vars();
            assert_eq!(vars.len(), 8, "four projections");
            for t in vars.iter().map(|v| v.as_tensor()).chain([query.as_tensor(), memory.as_tensor()]) {
                close(gf.get(t).unwrap(), gc.get(t).unwrap(), 1e-5, &format!("gradient of a {:?} tensor", t.dims()));
            }
        }
    }

    /// The op's query, key and value gradients against central differences (steps of
    /// 1e-2), with a masking bias, three heads and different keys and values.
    #[test]
    fn the_gradients_match_finite_differences() {
        let vars = [seeded(&[2, 3, 6], 4), seeded(&[2, 5, 6], 5), seeded(&[2, 5, 6], 6)]
            .map(|t| Var::from_tensor(&(t * 1.5).unwrap()).unwrap());
        let r = seeded(&[2, 3, 6], 7);
        let b = bias();
        let loss = || {
            let y = attention(vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor(), Some(&b), 3).unwrap();
            (y.sqr().unwrap() * &r).unwrap().sum_all().unwrap()
        };
        check_finite_differences(&vars, &loss, 1e-2, 2e-3);
    }

    /// A second backward pass through the same graph (the first took the kept
    /// probabilities) recomputes them and gives the same gradients.
    #[test]
    fn a_second_backward_pass_gives_the_same_gradients() {
        let vars = [seeded(&[2, 3, 4], 11), seeded(&[2, 5, 4], 12), seeded(&[2, 5, 4], 13)]
            .map(|t| Var::from_tensor(&t).unwrap());
        let b = bias();
        let y = attention(vars[0].as_tensor(), vars[1].as_tensor(), vars[2].as_tensor(), Some(&b), 2).unwrap();
        let loss = y.sqr().unwrap().sum_all().unwrap();
        let (first, second) = (loss.backward().unwrap(), loss.backward().unwrap());
        for v in &vars {
            close(second.get(v.as_tensor()).unwrap(), first.get(v.as_tensor()).unwrap(), 0.0, "a gradient");
        }
    }

    /// A masked key gets no weight: its value changes nothing, its key no gradient.
    #[test]
    fn a_masked_key_is_ignored() {
        let (q, k) = (seeded(&[2, 3, 4], 8), Var::from_tensor(&seeded(&[2, 5, 4], 9)).unwrap());
        let v = seeded(&[2, 5, 4], 10);
        let mut moved = v.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        moved[4 * 4..5 * 4].fill(100.0);
        let moved = Tensor::from_vec(moved, (2, 5, 4), &Device::Cpu).unwrap();
        let b = bias();
        let y = attention(&q, k.as_tensor(), &v, Some(&b), 2).unwrap();
        let y_moved = attention(&q, k.as_tensor(), &moved, Some(&b), 2).unwrap();
        close(&y, &y_moved, 0.0, "output with the masked key's value moved");
        let grads = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        let dk = grads.get(k.as_tensor()).unwrap().get(0).unwrap().get(4).unwrap();
        assert_eq!(dk.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    }
}
