"""TridentNet: shapes, gradients reach every parameter, batched decoding, covariances valid, overfitting."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet, bounded_logits
from tridentnet.model.loss import LossConfig, tridentnet_loss

TINY = dict(
    conv_channels=(8, 8, 8, 8),
    image_feature_dim=32,
    fusion_hidden=32,
    map_code_dim=32,
    decoder_hidden=32,
    route_points_hidden=32,
    future_hidden=8,
)


def random_batch(B: int, H: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    # coarse random patterns (20 px cells), so that samples differ after area averaging
    sem = torch.randint(0, 6, (B, 20, 20), generator=g, dtype=torch.uint8).repeat_interleave(20, 1)
    plan = torch.randint(0, 3, (B, 20, 20), generator=g, dtype=torch.uint8).repeat_interleave(10, 1)
    return {
        "semantic": sem.repeat_interleave(20, 2),
        "plan": plan.repeat_interleave(10, 2),
        "route_points": torch.randn(B, 50, 6, generator=g),
        "waypoints": torch.cumsum(torch.rand(B, H, 2, generator=g) * torch.tensor([3.0, 1.0]), dim=1),
    }


@pytest.mark.parametrize("plan_encoder", ["raster", "route_points", "none"])
def test_output_shapes(plan_encoder):
    cfg = ModelConfig(num_modes=5, horizon=7, plan_encoder=plan_encoder, **TINY)
    model = TridentNet(cfg)
    batch = random_batch(3, 7)
    out = model(batch)
    assert out["prior_logits"].shape == (3, 5) and out["posterior_logits"].shape == (3, 5)
    assert out["modes_xy"].shape == (3, 5, 7, 2) and out["modes_sigma"].shape == (3, 5, 7, 2)
    assert out["modes_rho"].shape == (3, 5, 7)
    pred = model.predict(batch)
    assert pred["best_xy_m"].shape == (3, 7, 2) and pred["best_cov_m2"].shape == (3, 7, 2, 2)
    assert pred["modes_cov_m2"].shape == (3, 5, 7, 2, 2) and pred["mode_probs"].shape == (3, 5)
    torch.testing.assert_close(pred["mode_probs"].sum(-1), torch.ones(3))
    # the best mode is argmax p(z|m), its trajectory is that mode's
    b = pred["mode_probs"].argmax(-1)
    torch.testing.assert_close(pred["best_xy_m"], pred["modes_xy_m"][torch.arange(3), b])
    assert "posterior_probs" not in pred
    # the recognition model's mode probabilities for analysis: q(z|m,y) from the same pass, prior outputs unchanged
    post = model.predict(batch, with_posterior=True)
    torch.testing.assert_close(post["posterior_probs"], torch.softmax(out["posterior_logits"], -1).detach())
    for key in ("modes_xy_m", "modes_cov_m2", "mode_probs", "best_xy_m"):
        torch.testing.assert_close(post[key], pred[key])
    # covariances are symmetric positive definite
    eig = torch.linalg.eigvalsh(pred["modes_cov_m2"])
    assert (eig > 0).all()
    assert (out["modes_sigma"] >= cfg.sigma_min_m).all() and (out["modes_rho"].abs() < cfg.rho_max).all()


def test_default_model_shapes_and_reference_size():
    out = TridentNet(ModelConfig())(random_batch(2, 10))
    assert out["modes_xy"].shape == (2, 12, 10, 2)
    ref = TridentNet(
        ModelConfig(semantic_input_px=200, plan_input_px=200, image_feature_dim=1024, drop_background=False)
    )
    assert ref.semantic_encoder.flat_dim == 7744
    assert ref.semantic_encoder.fc.weight.shape == (1024, 7744)


def test_batched_decoding_equals_per_sample():
    model = TridentNet(ModelConfig(num_modes=4, horizon=5, **TINY)).eval()
    batch = random_batch(4, 5, seed=3)
    whole = model.predict(batch)
    for i in range(4):
        one = model.predict({k: v[i : i + 1] for k, v in batch.items()})
        torch.testing.assert_close(one["modes_xy_m"][0], whole["modes_xy_m"][i], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("plan_encoder", ["raster", "route_points"])
def test_every_parameter_receives_a_gradient(plan_encoder):
    model = TridentNet(ModelConfig(num_modes=4, horizon=6, plan_encoder=plan_encoder, **TINY))
    batch = random_batch(4, 6)
    loss, _ = tridentnet_loss(model(batch), batch["waypoints"], LossConfig(free_bits=0.0), kl_weight=1.0)
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_logits_mean_centred_and_bounded_with_gradient():
    raw = torch.tensor([[6.0, 0.0, -4.0, 1.0]], requires_grad=True)
    out = bounded_logits(raw, 2.5)
    assert out.abs().max() < 2.5
    out.sum().backward()
    assert (raw.grad.abs() > 0).all()  # no zero-gradient clamp


def _overfit_ade(steps: int, rho_max: float) -> tuple[float, float]:
    """(ADE before, ADE after) of z* = argmax p(z|m) when training the full loss on one batch of 8 samples."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: faster for this tiny model, and the same float path everywhere
    try:
        return _overfit_ade_run(steps, rho_max)
    finally:
        torch.set_num_threads(threads)


def _overfit_ade_run(steps: int, rho_max: float) -> tuple[float, float]:
    torch.manual_seed(0)
    # small images and the route-points encoder keep this fast; the image path is covered by the tests above
    cfg = ModelConfig(
        num_modes=3,
        horizon=4,
        semantic_size_px=100,
        semantic_input_px=50,
        plan_encoder="route_points",
        rho_max=rho_max,
        **TINY,
    )
    model = TridentNet(cfg)
    batch = random_batch(8, 4, seed=1)
    batch["semantic"] = batch["semantic"][:, ::4, ::4].contiguous()
    ade0 = (model.predict(batch)["best_xy_m"] - batch["waypoints"]).norm(dim=-1).mean()
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    lcfg = LossConfig(kl_anneal_steps=0)  # NLL + β·KL (free bits) + MSE of z* − MI, the defaults
    for _ in range(steps):
        loss, _ = tridentnet_loss(model(batch), batch["waypoints"], lcfg, 1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return float(ade0), float((model.predict(batch)["best_xy_m"] - batch["waypoints"]).norm(dim=-1).mean())


@pytest.mark.slow
def test_overfits_one_batch_to_near_zero_without_correlation():
    # With ρ held at ~0 the full loss memorises the batch: measured 0.019 m after 1,500 steps from 4.05 m
    # (0.054 m after 1,000); with the default ρ 1,000 steps end at 0.17 m (see docs/model-and-training.md).
    ade0, ade = _overfit_ade(1500, rho_max=1e-3)
    assert ade < 0.05 and ade0 > 2.0, (ade0, ade)


@pytest.mark.slow
def test_overfits_one_batch_with_default_correlation_plateaus():
    # With the default ρ = 0.95·tanh the NLL is lowered more cheaply by a needle-thin ellipse along the residual
    # (−½·log(1 − ρ²) ≤ 1.16 nats per step) than by removing it: measured 0.30 m after 300 steps, 0.17 m after
    # 1,000 (pure MSE: 0.016 m). See docs/model-and-training.md "Overfitting one batch".
    ade0, ade = _overfit_ade(300, rho_max=0.95)
    assert ade < 0.4 and ade < 0.1 * ade0, (ade0, ade)


def test_config_validation_messages():
    with pytest.raises(Exception, match="semantic_input_px: 30 must divide"):
        ModelConfig(semantic_input_px=30)
    with pytest.raises(Exception, match="rho_max"):
        dataclasses.replace(ModelConfig(), rho_max=1.0)


@pytest.mark.parametrize("position_mode", ["delta", "absolute"])
def test_inference_decoder_equals_the_training_decoder(position_mode):
    """decode_inference regroups decode's ops (hoisted input projection, one stacked matmul per step): the same
    function of the same parameters, equal within float32 rounding, on weights moved away from their init."""
    cfg = ModelConfig(num_modes=5, horizon=8, position_mode=position_mode, **TINY)
    torch.manual_seed(4)
    model = TridentNet(cfg).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn_like(p))
    map_code = torch.randn(3, cfg.map_code_dim)
    with torch.inference_mode():
        ref, fast = model.decode(map_code), model.decode_inference(map_code)
    assert ref[0].abs().max() > 1.0  # the positions move: a real trajectory, not zeros
    for r, f in zip(ref, fast, strict=True):
        assert r.shape == f.shape
        torch.testing.assert_close(f, r, rtol=1e-5, atol=1e-5)
    batch = random_batch(3, 8, seed=5)
    with torch.inference_mode():
        pred, out = model.predict(batch), model(batch)
    torch.testing.assert_close(pred["modes_xy_m"], out["modes_xy"], rtol=1e-5, atol=1e-5)


def test_autocast_runs_only_the_image_encoders_in_bfloat16():
    """Under CPU bfloat16 autocast (``train.amp``) the convolutions and their FCs run in bfloat16 and everything
    from the fusion on in float32: the outputs are float32, the decoder is the training loop's own autograd node
    (not its autocast fallback), and the outputs match float32's within bfloat16's rounding of the features."""
    cfg = ModelConfig(num_modes=4, horizon=6, **TINY)
    torch.manual_seed(3)
    model = TridentNet(cfg)
    batch = random_batch(4, 6, seed=2)
    seen: dict[str, torch.dtype] = {}
    hooks = [
        model.semantic_encoder.register_forward_hook(lambda m, i, o: seen.__setitem__("semantic", o.dtype)),
        model.fusion.register_forward_hook(lambda m, i, o: seen.__setitem__("fusion", o.dtype)),
    ]
    ref = model(batch)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(batch)
    for h in hooks:
        h.remove()
    assert seen == {"semantic": torch.bfloat16, "fusion": torch.float32}
    for key, value in out.items():
        assert value.dtype == torch.float32, key
        torch.testing.assert_close(value, ref[key], rtol=0.05, atol=0.05)
    node, names = out["modes_sigma"].grad_fn, set()
    stack = [node]
    while stack:  # the autograd graph's node names, down to the leaves
        n = stack.pop()
        if n is None or type(n).__name__ in names:
            continue
        names.add(type(n).__name__)
        stack += [nxt for nxt, _ in n.next_functions]
    assert "GRUDecoderLoopBackward" in names
    loss, _ = tridentnet_loss(out, batch["waypoints"], LossConfig(), 1.0)
    loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters() if p.requires_grad)
