"""The logit bound: how sharp a bounded p(z) can be (closed form), the annealed bound, the bound in the model."""

from __future__ import annotations

import math

import pytest
import torch
from tests.model.test_model_cvae import TINY

from tridentnet.config import ConfigError
from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet, bounded_logits
from tridentnet.model.loss import LossConfig


def one_vs_rest(spread: float, k: int) -> torch.Tensor:
    """Raw logits (1, k): one at +spread, the other k − 1 at −spread / (k − 1) (already mean zero)."""
    raw = torch.full((1, k), -spread / (k - 1), dtype=torch.float64)
    raw[0, 0] = spread
    return raw


@pytest.mark.parametrize("bound", [2.5, 5.0])
def test_largest_probability_of_a_bounded_mode(bound):
    # the centring comes before the tanh, so with a large spread every logit saturates: +b against −b, and the
    # largest p(z) tends to 1 / (1 + (K − 1) e^(−2b)) — 0.931 for b = 2.5, K = 12 (not e^b / (e^b + 11 e^(−b/11)))
    k = 12
    p_top = torch.softmax(bounded_logits(one_vs_rest(1e4, k), bound), -1)[0, 0].item()
    assert p_top == pytest.approx(1.0 / (1.0 + (k - 1) * math.exp(-2.0 * bound)), abs=1e-6)
    # a moderate spread: the closed form of bound · tanh(x / bound) on both values
    x = 10.0
    top, rest = bound * math.tanh(x / bound), bound * math.tanh(-x / (k - 1) / bound)
    expected = math.exp(top) / (math.exp(top) + (k - 1) * math.exp(rest))
    assert torch.softmax(bounded_logits(one_vs_rest(x, k), bound), -1)[0, 0].item() == pytest.approx(expected)


def test_logit_bound_schedule():
    final = 5.0
    assert LossConfig().logit_bound_at(0, final) == final  # no annealing: the model's bound throughout
    cfg = LossConfig(logit_bound_start=0.05, logit_bound_crossover_steps=300, logit_bound_divisor=5.0)
    assert cfg.logit_bound_at(300, final) == pytest.approx((0.05 + final) / 2)
    sigmoid = 1.0 / (1.0 + math.exp(5.0))  # step 0: (0 − 300) / (300 / 5) = −5
    assert cfg.logit_bound_at(0, final) == pytest.approx(0.05 + (final - 0.05) * sigmoid)
    values = [cfg.logit_bound_at(s, final) for s in range(0, 2000, 50)]
    assert all(a < b for a, b in zip(values, values[1:], strict=False))
    assert 0.05 < values[0] < 0.1 and final - 1e-3 < values[-1] < final
    # a start above the final bound anneals downward
    down = LossConfig(logit_bound_start=8.0)
    assert down.logit_bound_at(0, 2.5) > down.logit_bound_at(300, 2.5) > down.logit_bound_at(900, 2.5) > 2.5


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(logit_bound_start=0.0),
        dict(logit_bound_start=-1.0),
        dict(logit_bound_crossover_steps=0),
        dict(logit_bound_divisor=0.0),
    ],
)
def test_bad_logit_bound_schedule_refused(kwargs):
    with pytest.raises(ConfigError):
        LossConfig(**kwargs)


def test_forward_uses_the_given_bound_and_predict_the_models():
    torch.manual_seed(0)
    model = TridentNet(ModelConfig(num_modes=6, horizon=5, logit_bound=2.5, **TINY)).eval()
    with torch.no_grad():  # raw logits large enough that the bounds below are reached
        model.prior.weight.mul_(50.0)
    g = torch.Generator().manual_seed(1)
    batch = {
        "semantic": torch.randint(0, 6, (3, 400, 400), generator=g, dtype=torch.uint8),
        "plan": torch.randint(0, 3, (3, 200, 200), generator=g, dtype=torch.uint8),
        "waypoints": torch.cumsum(torch.rand(3, 5, 2, generator=g), dim=1),
    }
    with torch.no_grad():
        raw = model.prior(model.encode_map(batch))
        centred = raw - raw.mean(-1, keepdim=True)
        for bound in (0.1, 1.0, None):
            out = model(batch, logit_bound=bound)
            b = 2.5 if bound is None else bound
            assert torch.allclose(out["prior_logits"], b * torch.tanh(centred / b), atol=1e-6)
            assert out["posterior_logits"].abs().max() < b
    assert centred.abs().max() > 2.5  # the bound mattered
    probs = model.predict(batch)["mode_probs"]  # inference: the model's own (final) bound
    assert torch.allclose(probs, torch.softmax(2.5 * torch.tanh(centred / 2.5), -1), atol=1e-6)
