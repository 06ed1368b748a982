"""nashformer.torch.CoverageLoss in a PyTorch graph: its gradient against PyTorch's own
finite differences (torch.autograd.gradcheck, float64). Skipped where torch is absent."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch is not installed (pip install torch to run these)")

from nashformer.torch import CoverageLoss, coverage_loss  # noqa: E402


def inputs(seed=0):
    rng = np.random.default_rng(seed)
    labels = torch.tensor(np.stack([rng.permutation(np.arange(8) % m) for m in (2, 3)]))
    q_star = [torch.tensor(rng.dirichlet(np.ones(m))) for m in (2, 3)]
    logits = torch.tensor(rng.normal(0, 1, (2, 8)), dtype=torch.float64, requires_grad=True)
    return logits, labels, q_star


@pytest.mark.parametrize("variant", ["summed_probabilities", "summed_logits"])
def test_gradcheck(variant):
    logits, labels, q_star = inputs()
    assert torch.autograd.gradcheck(lambda z: CoverageLoss.apply(z, labels, q_star, variant), (logits,), eps=1e-6, atol=1e-6)


def test_in_a_training_step_the_loss_falls():
    logits, labels, q_star = inputs(1)
    z = torch.nn.Parameter(logits.detach().float())
    optimiser = torch.optim.SGD([z], lr=0.5)
    first = None
    for _ in range(30):
        optimiser.zero_grad()
        loss = coverage_loss(z, labels, q_star)
        loss.backward()
        optimiser.step()
        first = first if first is not None else loss.item()
    assert loss.dtype == torch.float32 and loss.item() < 0.5 * first
