"""The training loop's AdamW runs multi-tensor (``foreach=True``): bit-identical to torch's per-parameter loop."""

from __future__ import annotations

import torch

from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet


def _steps(foreach: bool, n: int = 5) -> list[torch.Tensor]:
    torch.manual_seed(0)
    model = TridentNet(ModelConfig())
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=1e-4, foreach=foreach)
    gen = torch.Generator().manual_seed(1)
    for _ in range(n):
        for p in model.parameters():
            p.grad = torch.randn(p.shape, generator=gen)
        opt.step()
    return [p.detach().clone() for p in model.parameters()]


def test_foreach_adamw_equals_the_per_parameter_loop_bit_for_bit():
    a, b = _steps(foreach=True), _steps(foreach=False)
    assert len(a) == len(b) > 10
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not torch.equal(a[0], _steps(foreach=True, n=4)[0])  # the steps do move the weights
