//! The model's most frequent layers as single autograd nodes on the CPU in f32.
//!
//! candle's backward pass gives every graph node a fresh zero buffer for its gradient and
//! adds into it, and every broadcast in the forward pass becomes a strided reduction in
//! the backward one. Composed from candle's operations (counted in the composed code), a
//! linear layer is seven nodes, a layer norm about fifteen and an attention core (scores,
//! mask, softmax, weighted values, with the copies that split and merge the heads) about
//! two dozen; in a `tiny` training step the
//! gradients' zero-fill-and-add alone took a seventh of the time. Each op here is one
//! node: its forward pass runs candle's own matrix-product kernel on the inputs' storage
//! in place (through [`BackendStorage::matmul`], any strides gemm takes) with plain loops
//! around it, and its backward pass forms the inputs' gradients directly, only for the
//! inputs that need one.
//!
//! - [`linear`]: `x W^T + b` over the last dimension.
//! - [`layer_norm`]: layer normalisation over the last dimension.
//! - [`attention`]: multi-head scaled dot-product attention with a constant additive bias.
//!
//! Elsewhere (CUDA, other dtypes) the layers stay composed; each op is tested against its
//! composed form and against central differences of its own forward pass.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, DType, Layout, Shape, Storage, Tensor};

pub(crate) mod attention;
pub(crate) mod layer_norm;
pub(crate) mod linear;

/// Whether every tensor is `f32` on the CPU, where the fused ops run.
pub(crate) fn fusable(tensors: &[&Tensor]) -> bool {
    tensors.iter().all(|t| t.device().is_cpu() && t.dtype() == DType::F32)
}

/// An error of the op `op`.
pub(crate) fn error(op: &str, what: impl std::fmt::Display) -> candle_core::Error {
    candle_core::Error::Msg(format!("{op}: {what}"))
}

/// The whole `f32` buffer of a CPU storage (layouts index into it).
fn values<'a>(s: &'a CpuStorage, op: &str) -> candle_core::Result<&'a [f32]> {
    match s {
        CpuStorage::F32(v) => Ok(v),
        _ => Err(error(op, "an input is not f32")),
    }
}

/// The values of a contiguous layout of a CPU storage.
pub(crate) fn contiguous<'a>(s: &'a CpuStorage, l: &Layout, op: &str, what: &str) -> candle_core::Result<&'a [f32]> {
    let (start, end) = l.contiguous_offsets().ok_or_else(|| error(op, format!("the {what} are not contiguous")))?;
    Ok(&values(s, op)?[start..end])
}

/// A layout of `shape` with `stride` from `offset`.
fn strided(shape: &[usize], stride: &[usize], offset: usize) -> Layout {
    Layout::new(Shape::from(shape.to_vec()), stride.to_vec(), offset)
}

/// `batch` products of `[m, k]` by `[k, n]` matrices laid out by `la` and `lb` (rank 3,
/// the batch first, any strides gemm takes), through candle's CPU kernel: `[batch, m, n]`,
/// contiguous.
fn matmul(
    a: &CpuStorage,
    la: &Layout,
    b: &CpuStorage,
    lb: &Layout,
    (batch, m, n, k): (usize, usize, usize, usize),
) -> candle_core::Result<Vec<f32>> {
    match a.matmul(b, (batch, m, n, k), la, lb)? {
        CpuStorage::F32(v) => Ok(v),
        _ => Err(error("matmul", "the product is not f32")),
    }
}

/// Runs `f` on the CPU storage and layout of `t`.
pub(crate) fn with_cpu<R>(
    t: &Tensor,
    op: &str,
    f: impl FnOnce(&CpuStorage, &Layout) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(s) => f(s, layout),
        _ => Err(error(op, "an input is not on the CPU")),
    }
}

/// A CPU tensor of `values` in `shape` (moved, not copied).
fn tensor(values: Vec<f32>, shape: &[usize]) -> candle_core::Result<Tensor> {
    Tensor::from_vec(values, shape, &candle_core::Device::Cpu)
}

/// Column sums of the rows of `x` (`cols` wide).
pub(crate) fn column_sums(x: &[f32], cols: usize) -> Vec<f32> {
    let mut out = vec![0f32; cols];
    for row in x.chunks_exact(cols) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod testing {
    //! Shared checks of the fused ops' tests.

    use candle_core::{Device, Tensor, Var};

    /// A tensor of `shape` with values uniform in `[-1, 1)` from `seed`.
    pub fn seeded(shape: &[usize], seed: u64) -> Tensor {
        let mut rng = crate::rng::XorShift64(seed);
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| (2.0 * rng.uniform_f64() - 1.0) as f32).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }

    /// The largest absolute difference of two tensors and the larger of 1 and `b`'s largest
    /// magnitude.
    pub fn difference(a: &Tensor, b: &Tensor) -> (f32, f32) {
        assert_eq!(a.dims(), b.dims(), "shapes differ");
        let d = (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap();
        let s = b.abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap();
        (d, s.max(1.0))
    }

    /// Asserts `a` equals `b` within `tol` relative to `b`'s scale.
    pub fn close(a: &Tensor, b: &Tensor, tol: f32, what: &str) {
        let (d, s) = difference(a, b);
        assert!(d <= tol * s, "{what}: differs by {d} (scale {s})");
    }

    /// The gradient of `loss` at `vars` against central differences of `loss` itself
    /// (steps of `eps`, each variable's entries one at a time, in f64 from f32 losses),
    /// within `tol` relative to the gradient's largest magnitude.
    pub fn check_finite_differences(vars: &[Var], loss: &dyn Fn() -> Tensor, eps: f32, tol: f64) {
        let grads = loss().backward().unwrap();
        for (n, var) in vars.iter().enumerate() {
            let analytic: Vec<f32> = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1().unwrap();
            let base: Vec<f32> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
            let scale = analytic.iter().fold(1e-3f64, |m, g| m.max(f64::from(g.abs())));
            let at = |values: &[f32]| -> f64 {
                var.set(&Tensor::from_slice(values, var.dims(), &Device::Cpu).unwrap()).unwrap();
                f64::from(loss().to_scalar::<f32>().unwrap())
            };
            for i in 0..base.len() {
                let (mut up, mut down) = (base.clone(), base.clone());
                up[i] += eps;
                down[i] -= eps;
                let numeric = (at(&up) - at(&down)) / (2.0 * f64::from(eps));
                let err = (numeric - f64::from(analytic[i])).abs() / scale;
                assert!(
                    err < tol,
                    "input {n} entry {i}: analytic {} numeric {numeric} (relative error {err})",
                    analytic[i]
                );
            }
            at(&base);
        }
    }
}
