"""The training loop's AdamW runs fused (one kernel per parameter group): equal to torch's per-parameter loop and
to the multi-tensor one within float32 rounding (not bit for bit)."""

from __future__ import annotations

import torch

from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet
from tridentnet.train.config import OptimConfig
from tridentnet.train.loop import make_optimizer


def _steps(kernel: dict, n: int = 5) -> list[torch.Tensor]:
    torch.manual_seed(0)
    model = TridentNet(ModelConfig())
    if kernel == {"loop": True}:
        opt = make_optimizer(model, OptimConfig(lr=2e-3, weight_decay=1e-4))
    else:
        opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=1e-4, **kernel)
    gen = torch.Generator().manual_seed(1)
    for _ in range(n):
        for p in model.parameters():
            p.grad = torch.randn(p.shape, generator=gen)
        opt.step()
    return [p.detach().clone() for p in model.parameters()]


def test_foreach_adamw_equals_the_per_parameter_loop_bit_for_bit():
    a, b = _steps({"foreach": True}), _steps({"foreach": False})
    assert len(a) == len(b) > 10
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not torch.equal(a[0], _steps({"foreach": True}, n=4)[0])  # the steps do move the weights


def test_the_loop_runs_fused_adamw_equal_to_foreach_within_rounding():
    torch.manual_seed(0)
    opt = make_optimizer(TridentNet(ModelConfig()), OptimConfig(lr=2e-3, weight_decay=1e-4))
    assert opt.defaults["fused"] is True and opt.defaults["lr"] == 2e-3 and opt.defaults["weight_decay"] == 1e-4
    torch.manual_seed(0)
    start = [p.detach().clone() for p in TridentNet(ModelConfig()).parameters()]  # as _steps starts
    fused, foreach = _steps({"loop": True}), _steps({"foreach": True})
    assert len(fused) == len(foreach) > 10
    for x, y, p0 in zip(fused, foreach, start, strict=True):
        torch.testing.assert_close(x, y, rtol=1e-6, atol=1e-7)
        assert not torch.equal(x, p0)  # the steps do move the weights
    assert _steps({"loop": True})[3].equal(fused[3])  # deterministic from run to run
