//! The polyline encoder's two PointNet stages as one autograd node on the CPU.
//!
//! Composed from candle's operations, the stages are about fifteen graph nodes over every
//! point of every polyline (`[V S P, 64]` floats each: a quarter of a million per view pair
//! of the `tiny` preset's map), and candle's backward pass adds each node's first gradient
//! into a fresh zero buffer and forms the max-pools' gradients through equality masks. In
//! a `tiny` training step the encoders were about a third of the time. Here the stages run
//! as plain loops over the points around four matrix products each way, keeping only what
//! the backward pass reads (the ReLU outputs, the first stage's output and the max-pools'
//! winners), and the backward pass computes the weights' gradients alone (the points are
//! data).
//!
//! The computation, for `x [M = N P, C]` and the point mask:
//! `a2 = relu(x W1^T + b1) W2^T + b2`, `p1 = maxpool(a2)` over each polyline's valid
//! points, `a4 = relu([a2, p1] W3^T + b3) W4^T + b4`, `p2 = maxpool(a4)`, zero for
//! polylines without a valid point.
//!
//! Where a derivative is a choice, this op's differs from candle's composition: a
//! max-pool passes its gradient to the first point holding the maximum (as PyTorch's
//! `max(dim)`), where candle's `max` passes the whole gradient to every tied point. Exact
//! ties in float32 arise from rounding coincidences (4 in the first pool of a `tiny`
//! batch of 8 scenes, none in float64) and from repeated points; doubling the gradient
//! there moved a weight gradient of the map encoder 3e-3 (relative) away from the float64
//! value, the first point's rule 1e-4 (scripts/torch_reference.py, which follows this op).
//! ReLU's derivative at exactly 0 is 0 here and 1 in candle; such pre-activations do not
//! occur in practice.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, Device, Layout, Shape, Tensor};

use crate::fused::{column_sums, contiguous, error, with_cpu};

const OP: &str = "pointnet";

/// Marks a polyline without a valid point in the max-pools' winners.
const NONE: u32 = u32::MAX;

/// The widths of the stages: `c` input channels, `h` hidden (both stages' output too).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Widths {
    /// Input channels per point.
    pub c: usize,
    /// Hidden width.
    pub h: usize,
}

impl Widths {
    /// The sizes of the packed parameters in order: `W1 [h, c]`, `b1 [h]`, `W2 [h, h]`,
    /// `b2`, `W3 [h, 2h]`, `b3`, `W4 [h, h]`, `b4`.
    fn sizes(self) -> [usize; 8] {
        let (c, h) = (self.c, self.h);
        [h * c, h, h * h, h, 2 * h * h, h, h * h, h]
    }

    /// The packed parameters cut into the eight of [`Widths::sizes`].
    fn split(self, packed: &[f32]) -> [&[f32]; 8] {
        let mut rest = packed;
        self.sizes().map(|n| {
            let (head, tail) = rest.split_at(n);
            rest = tail;
            head
        })
    }

    /// Floats in the packed parameters.
    pub fn packed_len(self) -> usize {
        self.sizes().iter().sum()
    }
}

/// What the backward pass reads of a forward pass (the large ones as tensors, read in
/// place).
struct Saved {
    /// `relu(x W1^T + b1)`, `[M, h]`.
    z1: Tensor,
    /// The first stage's output, `[M, h]`.
    a2: Tensor,
    /// `relu([a2, p1] W3^T + b3)`, `[M, h]`.
    z3: Tensor,
    /// The first max-pool.
    pool1: Pool,
    /// The points holding the second max-pool's maxima (its values are the output).
    won2: Vec<u32>,
}

/// Runs `f` on the values of a contiguous CPU `f32` tensor, in place.
fn read<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> candle_core::Result<R> {
    with_cpu(t, OP, |s, l| Ok(f(contiguous(s, l, OP, "tensor values")?)))
}

/// A `[rows, cols]` tensor of `v` (moved, not copied).
fn matrix(v: Vec<f32>, rows: usize, cols: usize) -> candle_core::Result<Tensor> {
    Tensor::from_vec(v, (rows, cols), &Device::Cpu)
}

/// A `[rows, cols]` tensor of a copy of `v` (the small weight matrices).
fn small(v: &[f32], rows: usize, cols: usize) -> candle_core::Result<Tensor> {
    Tensor::from_slice(v, (rows, cols), &Device::Cpu)
}

/// `a b^T + bias` for `a [m, k]`, `b [n, k]`, each row's values then through `relu`
/// when asked: `[m, n]`.
fn affine(a: &Tensor, b: &Tensor, bias: &[f32], relu: bool) -> candle_core::Result<Tensor> {
    let y = a.matmul(&b.t()?)?;
    let (m, n) = y.dims2()?;
    let out = read(&y, |y| {
        let mut out = Vec::with_capacity(m * n);
        for row in y.chunks_exact(n) {
            out.extend(row.iter().zip(bias).map(|(v, b)| if relu { (v + b).max(0.0) } else { v + b }));
        }
        out
    })?;
    matrix(out, m, n)
}

/// A max-pool's result and the points that hold each maximum.
struct Pool {
    /// The maxima, `[N, h]` (zero for a polyline without a valid point).
    values: Vec<f32>,
    /// The first point holding each maximum, `[N, h]` ([`NONE`] without a valid point):
    /// the one its gradient goes to.
    won: Vec<u32>,
}

/// The max over each polyline's valid points of `x [N, P, h]`.
fn max_pool(x: &[f32], valid: &[bool], p: usize, h: usize) -> Pool {
    let n = valid.len() / p;
    let mut pool = Pool { values: vec![0f32; n * h], won: vec![NONE; n * h] };
    for line in 0..n {
        let best = &mut pool.values[line * h..(line + 1) * h];
        let who = &mut pool.won[line * h..(line + 1) * h];
        let row = |q: usize| &x[(line * p + q) * h..(line * p + q + 1) * h];
        for point in (0..p).filter(|&q| valid[line * p + q]) {
            for (c, &v) in row(point).iter().enumerate() {
                if who[c] == NONE || v > best[c] {
                    best[c] = v;
                    who[c] = point as u32;
                }
            }
        }
    }
    pool
}

/// `W3 [h, 2h]` cut into its columns on the points' features and on the pooled ones,
/// `[h, h]` each.
fn split_columns(w3: &[f32], h: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut a, mut b) = (Vec::with_capacity(h * h), Vec::with_capacity(h * h));
    for row in w3.chunks_exact(2 * h) {
        a.extend_from_slice(&row[..h]);
        b.extend_from_slice(&row[h..]);
    }
    (a, b)
}

/// Both stages forward on `x [M, C]`: the second max-pool `[N, h]` and what the
/// backward pass reads.
fn forward(x: &Tensor, valid: &[bool], packed: &[f32], p: usize, w: Widths) -> candle_core::Result<(Vec<f32>, Saved)> {
    let (c, h, m) = (w.c, w.h, valid.len());
    let n = m / p;
    let [w1, b1, w2, b2, w3, b3, w4, b4] = w.split(packed);
    let z1 = affine(x, &small(w1, h, c)?, b1, true)?;
    let a2 = affine(&z1, &small(w2, h, h)?, b2, false)?;
    let pool1 = read(&a2, |a2| max_pool(a2, valid, p, h))?;
    let p1 = &pool1.values;
    let (w3a, w3b) = split_columns(w3, h);
    // The pooled half of the concatenation enters once per polyline.
    let per_line = affine(&small(p1, n, h)?, &small(&w3b, h, h)?, b3, false)?.flatten_all()?.to_vec1::<f32>()?;
    let y3 = a2.matmul(&small(&w3a, h, h)?.t()?)?;
    let z3 = read(&y3, |y3| {
        let mut out = Vec::with_capacity(m * h);
        for (r, row) in y3.chunks_exact(h).enumerate() {
            let q = &per_line[(r / p) * h..(r / p + 1) * h];
            out.extend(row.iter().zip(q).map(|(v, q)| (v + q).max(0.0)));
        }
        out
    })?;
    let z3 = matrix(z3, m, h)?;
    let a4 = affine(&z3, &small(w4, h, h)?, b4, false)?;
    let pool2 = read(&a4, |a4| max_pool(a4, valid, p, h))?;
    Ok((pool2.values, Saved { z1, a2, z3, pool1, won2: pool2.won }))
}

/// `x` where `gate > 0`, else 0 (a ReLU's backward pass), `[m, h]` as `gate`.
fn gated(x: &Tensor, gate: &Tensor) -> candle_core::Result<Vec<f32>> {
    read(x, |x| read(gate, |g| x.iter().zip(g).map(|(v, g)| if *g > 0.0 { *v } else { 0.0 }).collect()))?
}

/// The gradient of the packed parameters from the output's `g [N, h]`.
fn backward(x: &Tensor, packed: &[f32], s: &Saved, g: &[f32], p: usize, w: Widths) -> candle_core::Result<Vec<f32>> {
    let (c, h) = (w.c, w.h);
    let m = s.a2.dim(0)?;
    let n = m / p;
    let [_, _, w2, _, w3, _, w4, _] = w.split(packed);
    let (w3a, w3b) = split_columns(w3, h);
    let flat = |t: Tensor| t.flatten_all()?.to_vec1::<f32>();
    // The second max-pool: each output goes to its winning point.
    let mut d4 = vec![0f32; m * h];
    scatter_winners(&mut d4, &s.won2, g, p, h);
    let db4 = column_sums(&d4, h);
    let d4 = matrix(d4, m, h)?;
    let dw4 = flat(d4.t()?.matmul(&s.z3)?)?;
    let d3 = matrix(gated(&d4.matmul(&small(w4, h, h)?)?, &s.z3)?, m, h)?;
    let dw3a = flat(d3.t()?.matmul(&s.a2)?)?;
    let line_sums = read(&d3, |d3| {
        let mut sums = vec![0f32; n * h];
        for (r, row) in d3.chunks_exact(h).enumerate() {
            for (o, v) in sums[(r / p) * h..(r / p + 1) * h].iter_mut().zip(row) {
                *o += v;
            }
        }
        sums
    })?;
    let sums = small(&line_sums, n, h)?;
    let dw3b = flat(sums.t()?.matmul(&small(&s.pool1.values, n, h)?)?)?;
    let db3 = column_sums(&line_sums, h);
    let dp1 = flat(sums.matmul(&small(&w3b, h, h)?)?)?;
    let mut d2 = flat(d3.matmul(&small(&w3a, h, h)?)?)?;
    scatter_winners(&mut d2, &s.pool1.won, &dp1, p, h);
    let db2 = column_sums(&d2, h);
    let d2 = matrix(d2, m, h)?;
    let dw2 = flat(d2.t()?.matmul(&s.z1)?)?;
    let d1 = gated(&d2.matmul(&small(w2, h, h)?)?, &s.z1)?;
    let db1 = column_sums(&d1, h);
    let d1 = matrix(d1, m, h)?;
    let dw1 = flat(d1.t()?.matmul(x)?)?;
    debug_assert_eq!(dw1.len(), h * c);
    let mut out = Vec::with_capacity(w.packed_len());
    out.extend_from_slice(&dw1);
    out.extend_from_slice(&db1);
    out.extend_from_slice(&dw2);
    out.extend_from_slice(&db2);
    for (ra, rb) in dw3a.chunks_exact(h).zip(dw3b.chunks_exact(h)) {
        out.extend_from_slice(ra);
        out.extend_from_slice(rb);
    }
    out.extend_from_slice(&db3);
    out.extend_from_slice(&dw4);
    out.extend_from_slice(&db4);
    Ok(out)
}

/// Adds each polyline's `g [N, h]` to the rows of `d [N, P, h]` that won its max-pool
/// (`won`, [`Pool::won`]).
fn scatter_winners(d: &mut [f32], won: &[u32], g: &[f32], p: usize, h: usize) {
    for (i, (&point, &v)) in won.iter().zip(g).enumerate() {
        if point != NONE {
            let (line, channel) = (i / h, i % h);
            d[(line * p + point as usize) * h + channel] += v;
        }
    }
}

/// The op of one forward pass (it keeps what its backward pass reads).
struct PointNetOp {
    widths: Widths,
    points_per_line: usize,
    saved: Mutex<Option<Saved>>,
}

impl CustomOp3 for PointNetOp {
    fn name(&self) -> &'static str {
        OP
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let valid: Vec<bool> = contiguous(s2, l2, OP, "mask")?.iter().map(|&v| v > 0.5).collect();
        let x = small(contiguous(s1, l1, OP, "points")?, valid.len(), self.widths.c)?;
        let packed = contiguous(s3, l3, OP, "parameters")?;
        let (out, saved) = forward(&x, &valid, packed, self.points_per_line, self.widths)?;
        *self.saved.lock().map_err(|_| error(OP, "a poisoned lock"))? = Some(saved);
        let n = valid.len() / self.points_per_line;
        Ok((CpuStorage::F32(out), Shape::from((n, self.widths.h))))
    }

    fn bwd(
        &self,
        points: &Tensor,
        mask: &Tensor,
        packed: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let x = points.detach().reshape((points.elem_count() / self.widths.c, self.widths.c))?.contiguous()?;
        let w = packed.flatten_all()?.to_vec1::<f32>()?;
        let g = grad.flatten_all()?.to_vec1::<f32>()?;
        let saved = self.saved.lock().map_err(|_| error(OP, "a poisoned lock"))?.take();
        let saved = match saved {
            Some(s) => s,
            None => {
                let valid: Vec<bool> = mask.flatten_all()?.to_vec1::<f32>()?.iter().map(|&v| v > 0.5).collect();
                forward(&x, &valid, &w, self.points_per_line, self.widths)?.1
            }
        };
        let dw = backward(&x, &w, &saved, &g, self.points_per_line, self.widths)?;
        Ok((None, None, Some(Tensor::from_vec(dw, w.len(), packed.device())?)))
    }
}

/// Both PointNet stages of points `[N, P, C]` with mask `[N, P]` (0 / 1) and the packed
/// parameters (`[Widths::packed_len]`, the order of [`Widths`]'s sizes): `[N, h]`. On the
/// CPU in f32 only; the points and the mask get no gradient.
pub(crate) fn pointnet(points: &Tensor, mask: &Tensor, packed: &Tensor, widths: Widths) -> candle_core::Result<Tensor> {
    let (_, p, _) = points.dims3()?;
    let op = PointNetOp { widths, points_per_line: p, saved: Mutex::new(None) };
    points.contiguous()?.apply_op3(&mask.contiguous()?, &packed.contiguous()?, op)
}

#[cfg(test)]
mod tests {
    use candle_core::{DType, Var};
    use candle_nn::{VarBuilder, VarMap};

    use super::*;
    use crate::fused::testing::seeded;
    use crate::layers::PolylineEncoder;

    /// Points `[5, 7, 6]` from a fixed seed; polyline 1 has only its first 3 points valid,
    /// polyline 3 none, the others all; when `closed`, polyline 0's last point repeats its
    /// first (a closed polygon: where that point holds a maximum, it ties). Returns the
    /// points and the mask.
    fn inputs(closed: bool) -> (Tensor, Tensor) {
        let dev = Device::Cpu;
        let mut values = seeded(&[5, 7, 6], 11).flatten_all().unwrap().to_vec1::<f32>().unwrap();
        if closed {
            values.copy_within(0..6, 36);
        }
        let points = Tensor::from_vec(values, (5, 7, 6), &dev).unwrap();
        let mut mask = vec![1f32; 35];
        for q in 3..7 {
            mask[7 + q] = 0.0;
        }
        for q in 0..7 {
            mask[21 + q] = 0.0;
        }
        (points, Tensor::from_vec(mask, (5, 7), &dev).unwrap())
    }

    /// The fused encoder against candle's composition of the same encoder (random weights,
    /// a padded and an empty polyline): outputs and every parameter's gradient of
    /// `sum(out * r)` for a fixed random `r`, within f32 rounding of the two summation
    /// orders.
    #[test]
    fn the_fused_encoder_matches_the_composed_one() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let encoder = PolylineEncoder::new(6, 16, 12, VarBuilder::from_varmap(&map, DType::F32, &dev)).unwrap();
        let (points, mask) = inputs(false);
        let fused = encoder.forward(&points, &mask).unwrap();
        let composed = encoder.forward_composed(&points, &mask).unwrap();
        assert_eq!(fused.dims(), &[5, 12]);
        let r = seeded(&[5, 12], 3);
        let diff = |a: &Tensor, b: &Tensor| -> (f32, f32) {
            let d = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            let s = b.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            (d, s)
        };
        let (d, s) = diff(&fused, &composed);
        assert!(d <= 1e-5 * s.max(1.0), "outputs differ by {d}");
        let empty = fused.get(3).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert_eq!(empty, 0.0, "a polyline without valid points encodes to zero");
        let g_fused = (&fused * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g_composed = (&composed * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let vars = map.all_vars();
        assert_eq!(vars.len(), 10, "four PointNet layers and the output layer");
        for var in &vars {
            let (a, b) = (g_fused.get(var.as_tensor()).unwrap(), g_composed.get(var.as_tensor()).unwrap());
            let (d, s) = diff(a, b);
            assert!(d <= 1e-5 * s.max(1.0), "gradient of a {:?} parameter differs by {d} (scale {s})", var.dims());
        }
    }

    /// A tie's gradient goes to the first point holding the maximum: polyline 0 closed and
    /// cut to its first and (repeated) last point, so that every channel of both pools
    /// ties, gives the output and every gradient of the same polyline with the repeated
    /// point masked out, to the bit.
    #[test]
    fn a_tie_passes_the_gradient_to_the_first_point() {
        let dev = Device::Cpu;
        let widths = Widths { c: 6, h: 8 };
        let (points, mask) = inputs(true);
        let mut two = mask.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        two[1..6].fill(0.0);
        let mut open = two.clone();
        open[6] = 0.0;
        let mask = Tensor::from_vec(two, (5, 7), &dev).unwrap();
        let open = Tensor::from_vec(open, (5, 7), &dev).unwrap();
        let packed = Var::from_tensor(&seeded(&[widths.packed_len()], 5)).unwrap();
        let r = seeded(&[5, 8], 9);
        let run = |mask: &Tensor| {
            let out = pointnet(&points, mask, packed.as_tensor(), widths).unwrap();
            let grads = (&out * &r).unwrap().sum_all().unwrap().backward().unwrap();
            (
                out.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                grads.get(packed.as_tensor()).unwrap().to_vec1::<f32>().unwrap(),
            )
        };
        // The repeated point holds a maximum of the first pool in some channel (a tie).
        let valid: Vec<bool> = mask.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|&v| v > 0.5).collect();
        let w = packed.as_tensor().to_vec1::<f32>().unwrap();
        let (_, saved) = forward(&points.reshape((35, 6)).unwrap(), &valid, &w, 7, widths).unwrap();
        let a2 = saved.a2.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let tied = (0..8).filter(|&c| a2[6 * 8 + c] == saved.pool1.values[c]).count();
        assert_eq!(tied, 8, "every channel ties at the repeated point");
        let (closed, open) = (run(&mask), run(&open));
        assert_eq!(closed.0, open.0, "outputs");
        assert_eq!(closed.1, open.1, "gradients");
        // The composed encoder doubles the tied points' share instead (the reason this test exists).
    }

    /// The op's gradient against central differences of its forward pass (steps of 1e-3,
    /// the loss summed in f64) on every 7th packed parameter, for `sum(out * r)`; the
    /// empty polyline's `r` is not 0, so a bias gradient that counted it would fail (the
    /// encoder's test multiplies it away).
    #[test]
    fn the_gradient_matches_finite_differences() {
        let widths = Widths { c: 6, h: 8 };
        // No ties: at a tie the forward pass's derivative is one point's, not their sum.
        let (points, mask) = inputs(false);
        let packed = Var::from_tensor(&seeded(&[widths.packed_len()], 5).affine(0.4, 0.0).unwrap()).unwrap();
        let r = seeded(&[5, 8], 9);
        let out = pointnet(&points, &mask, packed.as_tensor(), widths).unwrap();
        let grad = (&out * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let grad = grad.get(packed.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        let x = points.reshape((35, 6)).unwrap();
        let valid: Vec<bool> = mask.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|&v| v > 0.5).collect();
        let r = r.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let w0 = packed.as_tensor().to_vec1::<f32>().unwrap();
        let loss = |w: &[f32]| -> f64 {
            let (out, _) = forward(&x, &valid, w, 7, widths).unwrap();
            out.iter().zip(&r).map(|(o, r)| f64::from(*o) * f64::from(*r)).sum()
        };
        let eps = 1e-3f32;
        let mut worst = 0f64;
        for i in (0..w0.len()).step_by(7) {
            let (mut up, mut down) = (w0.clone(), w0.clone());
            up[i] += eps;
            down[i] -= eps;
            let numeric = (loss(&up) - loss(&down)) / (2.0 * f64::from(eps));
            let err = (numeric - f64::from(grad[i])).abs() / numeric.abs().max(1.0);
            worst = worst.max(err);
        }
        assert!(worst < 1e-2, "worst relative difference {worst}");
    }
}
