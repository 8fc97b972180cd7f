"""The terms that keep modes apart, against closed forms: Trajectron++'s MI on the prior or the posterior, the
best-of-K (winner-takes-all) error, the MSE-only control (nll_weight 0), and a single-mode model."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from tridentnet.config import ConfigError
from tridentnet.model.loss import LossConfig, mutual_information, tridentnet_loss


def _out(prior: torch.Tensor, post: torch.Tensor, modes_xy: torch.Tensor) -> dict[str, torch.Tensor]:
    b, k, h, _ = modes_xy.shape
    return {
        "prior_logits": prior,
        "posterior_logits": post,
        "modes_xy": modes_xy,
        "modes_sigma": torch.ones(b, k, h, 2),
        "modes_rho": torch.zeros(b, k, h),
    }


def test_mutual_information_is_log_k_for_one_hots_and_zero_for_identical_rows():
    k = 4
    one_hot = torch.full((k, k), -1e4).fill_diagonal_(0.0).log_softmax(-1)  # sample i certain of mode i
    mi, h = mutual_information(one_hot)
    assert mi.item() == pytest.approx(math.log(k), abs=1e-5) and h.item() == pytest.approx(math.log(k), abs=1e-5)
    same = torch.tensor([[0.1, 0.2, 0.3, 0.4]]).log().expand(5, 4)
    mi, h = mutual_information(same)
    assert mi.item() == pytest.approx(0.0, abs=1e-6)
    assert h.item() == pytest.approx(-sum(p * math.log(p) for p in (0.1, 0.2, 0.3, 0.4)), abs=1e-6)


def test_mi_on_selects_prior_posterior_or_both():
    prior = torch.tensor([[5.0, -5.0], [-5.0, 5.0]])  # the prior separates the two samples
    post = torch.zeros(2, 2)  # the posterior does not
    modes = torch.zeros(2, 2, 3, 2)
    y = torch.zeros(2, 3, 2)
    base = {"kl_weight": 0.0, "free_bits": 0.0, "mse_weight": 0.0, "mi_weight": 1.0}
    mi = {
        on: tridentnet_loss(_out(prior, post, modes), y, LossConfig(**base, mi_on=on), 0.0)[1]["mi"].item()
        for on in ("posterior", "prior", "both")
    }
    p = torch.softmax(prior, -1)
    h_cond = float(-(p * p.log()).sum(-1).mean())
    assert mi["posterior"] == pytest.approx(0.0, abs=1e-6)
    assert mi["prior"] == pytest.approx(math.log(2) - h_cond, abs=1e-5)
    assert mi["both"] == pytest.approx(mi["prior"], abs=1e-5)


def test_winner_takes_all_term_is_the_nearest_modes_mean_squared_error():
    y = torch.zeros(1, 2, 2)
    modes = torch.tensor([[[[3.0, 0.0], [3.0, 0.0]], [[0.0, 1.0], [0.0, 2.0]]]])  # (1, K=2, H=2, 2)
    cfg0 = LossConfig(kl_weight=0.0, free_bits=0.0, mi_weight=0.0, mse_weight=0.0)
    out = _out(torch.tensor([[1.0, 0.0]]), torch.zeros(1, 2), modes)
    total0, terms = tridentnet_loss(out, y, cfg0, 0.0)
    assert terms["wta"].item() == pytest.approx((1.0 + 4.0) / 2)  # mode 2: squared errors 1 and 4; mode 1: 9, 9
    total1, _ = tridentnet_loss(out, y, LossConfig(**{**cfg0.__dict__, "wta_weight": 2.0}), 0.0)
    assert (total1 - total0).item() == pytest.approx(2.0 * 2.5)


def test_mse_only_control_is_the_most_likely_modes_squared_error():
    y = torch.zeros(1, 2, 2)
    modes = torch.tensor([[[[3.0, 0.0], [3.0, 0.0]], [[0.0, 1.0], [0.0, 2.0]]]])
    cfg = LossConfig(nll_weight=0.0, kl_weight=0.0, free_bits=0.0, mi_weight=0.0, mse_weight=1.0)
    total, _ = tridentnet_loss(_out(torch.tensor([[1.0, 0.0]]), torch.zeros(1, 2), modes), y, cfg, 0.0)
    assert total.item() == pytest.approx(9.0)  # z* = mode 1 by the prior


def test_single_mode_model_runs_and_bad_mi_on_is_refused():
    from tridentnet.model.config import ModelConfig
    from tridentnet.model.cvae import TridentNet

    net = TridentNet(ModelConfig(num_modes=1, semantic_input_px=50, plan_input_px=50, image_feature_dim=16))
    batch = {
        "semantic": torch.zeros(2, 400, 400, dtype=torch.uint8),
        "plan": torch.zeros(2, 200, 200, dtype=torch.uint8),
        "waypoints": torch.zeros(2, 10, 2),
    }
    out = net(batch)
    loss, terms = tridentnet_loss(out, batch["waypoints"], LossConfig(), 1.0)
    assert torch.isfinite(loss) and terms["kl"].item() == pytest.approx(0.0, abs=1e-6)
    assert net.predict(batch)["mode_probs"].tolist() == [[1.0], [1.0]]
    with pytest.raises(ConfigError, match="mi_on"):
        LossConfig(mi_on="joint")


def test_prior_mixture_nll_closed_form_and_its_gradient_is_p_minus_responsibility():
    # two modes, H = 2, unit covariances: mode 0 at the truth, mode 1 offset 1 m in x at both steps
    modes = torch.zeros(1, 2, 2, 2)
    modes[0, 1, :, 0] = 1.0
    y = torch.zeros(1, 2, 2)
    prior = torch.tensor([[0.3, -0.2]], requires_grad=True)
    cfg0 = LossConfig(mi_weight=0.0, mse_weight=0.0, nll_weight=0.0, free_bits=0.0)
    out = _out(prior, torch.zeros(1, 2), modes)
    total0, terms0 = tridentnet_loss(out, y, cfg0, 0.0)
    assert "prior_nll" not in terms0  # off by default: neither computed nor logged
    total, terms = tridentnet_loss(out, y, LossConfig(**{**cfg0.__dict__, "prior_nll_weight": 2.0}), 0.0)
    p = torch.softmax(prior.detach(), -1)[0]
    ll = torch.tensor([2 * -math.log(2 * math.pi), 2 * -math.log(2 * math.pi) - 0.5 * 2])  # Σ_t log N per mode
    expected = -torch.logsumexp(p.log() + ll, 0).item() / 2
    assert terms["prior_nll"].item() == pytest.approx(expected, rel=1e-6)
    assert (total - total0).item() == pytest.approx(2.0 * expected, rel=1e-6)
    total.backward()
    r = p * ll.exp() / (p * ll.exp()).sum()  # each mode's share of the truth's likelihood
    assert prior.grad[0].tolist() == pytest.approx((2.0 * (p - r) / 2).tolist(), abs=1e-6)
    with pytest.raises(ConfigError, match="prior_nll_weight"):
        LossConfig(prior_nll_weight=-1.0)


def test_mse_can_leave_out_the_samples_whose_route_was_hidden():
    g = torch.Generator().manual_seed(3)
    b, k, h = 4, 3, 5
    out = _out(torch.randn(b, k, generator=g), torch.randn(b, k, generator=g), torch.randn(b, k, h, 2, generator=g))
    y = torch.randn(b, h, 2, generator=g)
    best = out["prior_logits"].argmax(-1)
    sq = ((out["modes_xy"][torch.arange(b), best] - y) ** 2).sum(-1).mean(-1)  # (B,) per sample
    hidden = torch.tensor([True, False, True, False])
    _, default = tridentnet_loss(out, y, LossConfig(), 1.0, route_hidden=hidden)
    assert default["mse"].item() == pytest.approx(sq.mean().item(), rel=1e-6)  # the default keeps every sample
    _, shown = tridentnet_loss(out, y, LossConfig(mse_route_hidden=False), 1.0, route_hidden=hidden)
    assert shown["mse"].item() == pytest.approx(sq[~hidden].mean().item(), rel=1e-6)
    assert shown["nll"].item() == pytest.approx(default["nll"].item())  # only the MSE changes
    _, none = tridentnet_loss(out, y, LossConfig(mse_route_hidden=False), 1.0, route_hidden=torch.ones(b, dtype=bool))
    assert none["mse"].item() == 0.0  # every route hidden: no MSE at all


def test_mse_on_the_prior_where_the_route_was_shown_and_the_posterior_where_hidden():
    """``mse_mode="prior_where_shown"``: z* = argmax p(z|m) for the samples with the route shown, argmax q(z|m,y)
    for those with it hidden; the two pickers disagree on every sample here, so each sample's term is known."""
    b, k, h = 4, 3, 2
    prior = torch.tensor([[5.0, 0, 0]] * b)  # the prior picks mode 0
    post = torch.tensor([[0, 0, 5.0]] * b)  # the posterior mode 2
    modes = torch.zeros(b, k, h, 2)
    modes[:, 0] = 1.0  # mode 0: every coordinate 1 m off the truth (squared error 2 per waypoint)
    modes[:, 2] = 3.0  # mode 2: 3 m (18 per waypoint)
    y = torch.zeros(b, h, 2)
    out = _out(prior, post, modes)
    hidden = torch.tensor([True, False, False, True])
    cfg = LossConfig(mse_mode="prior_where_shown")
    _, terms = tridentnet_loss(out, y, cfg, 1.0, route_hidden=hidden)
    assert terms["mse"].item() == pytest.approx((18 + 2 + 2 + 18) / 4)
    _, terms = tridentnet_loss(out, y, cfg, 1.0)  # no route hidden: the prior's z* throughout
    assert terms["mse"].item() == pytest.approx(2.0)
    _, masked = tridentnet_loss(out, y, replace(cfg, mse_route_hidden=False), 1.0, route_hidden=hidden)
    assert masked["mse"].item() == pytest.approx(2.0)  # the hidden samples left out altogether
    with pytest.raises(ConfigError, match="mse_mode"):
        LossConfig(mse_mode="likely")
