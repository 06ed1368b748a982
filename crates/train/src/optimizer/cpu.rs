//! AdamW's update, the gradient norm and the weight average on the CPU in one pass over
//! each variable's values, with no intermediate tensors.
//!
//! Composed from candle's operations, one variable's AdamW update is twelve graph-free
//! ops, each a fresh buffer and a pass over memory; over the 223 variables of `tiny`
//! that is some 2,700 ops for a step whose arithmetic is a few million flops (3.9 ms of a
//! 42 ms training step on 2 cores, docs/model.md). Here each variable is one loop over
//! its weights, gradient and moments (the moments held as plain vectors), the variables
//! spread over rayon's threads. Every factor is the composed path's: candle multiplies a
//! tensor by a number as `x * (number as f32)` and divides it as `x * ((1 / number) as
//! f32)`, and so do these loops, in the same order, so that both paths give the same bits
//! (tested against each other).

use std::cell::RefCell;

use candle_core::{CpuStorage, DType, InplaceOp2, Layout, Tensor};
use nashformer_game::with_values;

/// An error of the fused optimizer.
fn error(what: impl std::fmt::Display) -> candle_core::Error {
    candle_core::Error::Msg(format!("AdamW on the CPU: {what}"))
}

/// Whether `t` is an `f32` tensor on the CPU, where these loops run.
pub(super) fn runs_here(t: &Tensor) -> bool {
    t.device().is_cpu() && t.dtype() == DType::F32
}

/// The sum of the squares of `g`'s values, accumulated in f64.
pub(super) fn squared_sum(g: &Tensor) -> candle_core::Result<f64> {
    with_values(g, |v| v.iter().map(|&x| f64::from(x) * f64::from(x)).sum())
}

/// The factors of one step, as the composed path turns them into `f32`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Factors {
    /// The gradients' clipping scale.
    pub scale: f32,
    /// `beta1` and `1 - beta1`.
    pub beta1: (f32, f32),
    /// `beta2` and `1 - beta2`.
    pub beta2: (f32, f32),
    /// `1 / (1 - beta1^t)` and `1 / (1 - beta2^t)`, the bias corrections.
    pub corrections: (f32, f32),
    /// Added to the square root of the second moment.
    pub eps: f32,
    /// `1 - lr weight_decay`, the weights' decoupled decay.
    pub decay: f32,
    /// The learning rate.
    pub lr: f32,
}

/// One variable's update in place: its weights (the op's first tensor) from its gradient
/// (the second), its moments updated on the way.
struct Update<'a> {
    factors: Factors,
    first: RefCell<&'a mut [f32]>,
    second: RefCell<&'a mut [f32]>,
}

impl InplaceOp2 for Update<'_> {
    fn name(&self) -> &'static str {
        "adamw-cpu"
    }

    fn cpu_fwd(&self, s1: &mut CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> candle_core::Result<()> {
        let (CpuStorage::F32(w), CpuStorage::F32(g)) = (s1, s2) else { return Err(error("a tensor is not f32")) };
        let ((w0, w1), (g0, g1)) = match (l1.contiguous_offsets(), l2.contiguous_offsets()) {
            (Some(w), Some(g)) => (w, g),
            _ => return Err(error("the weights or the gradient are not contiguous")),
        };
        let (w, g) = (&mut w[w0..w1], &g[g0..g1]);
        let (mut first, mut second) = (self.first.borrow_mut(), self.second.borrow_mut());
        if g.len() != w.len() || first.len() != w.len() || second.len() != w.len() {
            return Err(error(format!(
                "{} weights against {} gradients and moments of {} and {}",
                w.len(),
                g.len(),
                first.len(),
                second.len()
            )));
        }
        let Factors { scale, beta1, beta2, corrections, eps, decay, lr } = self.factors;
        for (((w, &g), m), v) in w.iter_mut().zip(g).zip(first.iter_mut()).zip(second.iter_mut()) {
            let g = g * scale;
            *m = *m * beta1.0 + g * beta1.1;
            *v = *v * beta2.0 + g * g * beta2.1;
            let update = (*m * corrections.0) / ((*v * corrections.1).sqrt() + eps);
            *w = *w * decay - update * lr;
        }
        Ok(())
    }
}

/// Updates `weights` in place from `grad` and the moments `first` and `second` (both as
/// long as the weights).
pub(super) fn update(
    weights: &Tensor,
    grad: &Tensor,
    first: &mut [f32],
    second: &mut [f32],
    factors: Factors,
) -> candle_core::Result<()> {
    let grad = grad.contiguous()?;
    let op = Update { factors, first: RefCell::new(first), second: RefCell::new(second) };
    weights.inplace_op2(&grad, &op)
}

/// `average decay + weights (1 - decay)`, a fresh tensor of the weights' shape (the old
/// average may be shared with a caller of [`super::AdamW::average`], so it is not
/// written in place).
pub(super) fn blend(average: &Tensor, weights: &Tensor, decay: f64) -> candle_core::Result<Tensor> {
    if average.elem_count() != weights.elem_count() {
        return Err(error(format!(
            "an average of {} values for {} weights",
            average.elem_count(),
            weights.elem_count()
        )));
    }
    let (keep, take) = (decay as f32, (1.0 - decay) as f32);
    let values = with_values(average, |a| {
        with_values(weights, |w| a.iter().zip(w).map(|(&a, &w)| a * keep + w * take).collect::<Vec<f32>>())
    })??;
    Tensor::from_vec(values, weights.shape(), weights.device())
}
