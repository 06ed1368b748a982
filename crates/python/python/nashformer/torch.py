"""The coverage loss as a PyTorch autograd function (needs torch; `import nashformer`
alone does not import it).

    from nashformer.torch import CoverageLoss
    loss = nll + lambda_cov * CoverageLoss.apply(logits, labels, q_star)

`logits` is `[B, K]` (any float dtype, any device: the value and gradient are computed
on the CPU in float64 by the Rust implementation and returned in `logits`' dtype and
device), `labels` `[B, K]` integer equilibrium indices, `q_star` a list of B target
histograms `[M_b]` (`nashformer.target_histogram`). Labels and targets get no gradient.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from ._native import coverage_loss as _coverage_loss


def _numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class CoverageLoss(torch.autograd.Function):
    """`L_cov = mean_b KL(q_b || q*_b)` (paper eq. 17) with its exact gradient."""

    @staticmethod
    def forward(ctx, logits: torch.Tensor, labels, q_star: Sequence, variant: str = "summed_probabilities"):
        value, grad = _coverage_loss(
            logits.detach().to("cpu", torch.float64).numpy(),
            _numpy(labels).astype(np.int64),
            [_numpy(q).astype(np.float32) for q in q_star],
            variant,
        )
        ctx.save_for_backward(torch.from_numpy(grad).to(device=logits.device, dtype=logits.dtype))
        return torch.tensor(value, dtype=logits.dtype, device=logits.device)

    @staticmethod
    def backward(ctx, grad_output: torch.Tensor):
        (grad,) = ctx.saved_tensors
        return grad_output * grad, None, None, None


def coverage_loss(logits: torch.Tensor, labels, q_star: Sequence, variant: str = "summed_probabilities") -> torch.Tensor:
    """`CoverageLoss.apply(logits, labels, q_star, variant)`."""
    return CoverageLoss.apply(logits, labels, q_star, variant)


__all__ = ["CoverageLoss", "coverage_loss"]
