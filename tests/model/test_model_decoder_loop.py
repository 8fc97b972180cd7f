"""The training decoder's GRU loop as one autograd node: its hand-written backward against torch's own autograd."""

from __future__ import annotations

import pytest
import torch

from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet
from tridentnet.model.decoder_loop import GRUDecoderLoop
from tridentnet.model.loss import LossConfig, tridentnet_loss

from .test_model_cvae import TINY, random_batch


def _moved_model(cfg: ModelConfig, seed: int, dtype: torch.dtype = torch.float32) -> TridentNet:
    """A model whose weights are moved away from their initialisation (which zeroes the biases)."""
    torch.manual_seed(seed)
    model = TridentNet(cfg).to(dtype)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn_like(p))
    return model


@pytest.mark.parametrize("delta", [True, False])
@pytest.mark.parametrize("horizon", [1, 4])
def test_backward_passes_gradcheck(delta, horizon):
    """Finite differences in float64 agree with the hand-written backward for every input."""
    g = torch.Generator().manual_seed(horizon + 2 * delta)
    R, n = 3, 4
    shapes = [(R, 3 * n), (R, n), (3 * n + 5, n), (3 * n + 5,), (2, 3 * n)]
    args = [torch.randn(*s, generator=g, dtype=torch.float64, requires_grad=True) for s in shapes]
    assert torch.autograd.gradcheck(lambda *a: GRUDecoderLoop.apply(*a, horizon, delta), args)


@pytest.mark.parametrize("position_mode", ["delta", "absolute"])
def test_training_decoder_is_decode_with_the_same_gradients(position_mode):
    """decode_training: the values of decode (float32 rounding), bit for bit those of decode_inference, and in
    float64 the gradients torch's autograd takes through decode, for the map code and every decoder parameter."""
    cfg = ModelConfig(num_modes=5, horizon=6, position_mode=position_mode, **TINY)
    model = _moved_model(cfg, seed=3)
    map_code = torch.randn(4, cfg.map_code_dim)
    with torch.no_grad():
        ref, fast, inference = model.decode(map_code), model.decode_training(map_code), model.decode_inference(map_code)
    assert ref[0].abs().max() > 1.0
    for r, f, i in zip(ref, fast, inference, strict=True):
        torch.testing.assert_close(f, r, rtol=1e-5, atol=1e-5)
        assert torch.equal(f, i)

    model64 = model.double()
    code = map_code.double().requires_grad_()
    g = torch.Generator().manual_seed(9)
    weights = [torch.randn(*t.shape, generator=g, dtype=torch.float64) for t in ref]
    decoder_params = [p for name, p in model64.named_parameters() if name.startswith("decoder")]
    assert len(decoder_params) == 8  # decoder_init, the GRU's four, decoder_out

    def grads(decode):
        scalar = sum((t * w).sum() for t, w in zip(decode(code), weights, strict=True))
        return torch.autograd.grad(scalar, [code, *decoder_params])

    for want, got in zip(grads(model64.decode), grads(model64.decode_training), strict=True):
        assert want.abs().max() > 0
        torch.testing.assert_close(got, want, rtol=1e-10, atol=1e-12)


def test_a_training_step_takes_the_same_gradients_as_with_decode():
    """The whole loss through forward: every parameter's gradient as with the plain GRUCell loop (float32)."""
    cfg = ModelConfig(num_modes=4, horizon=5, **TINY)
    model = _moved_model(cfg, seed=5)
    batch = random_batch(3, 5, seed=6)
    loss_cfg = LossConfig(wta_weight=0.5, prior_nll_weight=0.5)

    def grads() -> list[torch.Tensor]:
        model.zero_grad(set_to_none=True)
        loss, _ = tridentnet_loss(model(batch), batch["waypoints"], loss_cfg, kl_weight=1.0)
        loss.backward()
        return [p.grad.clone() for p in model.parameters()]

    fast = grads()
    model.decode_training = model.decode  # the definition: the plain GRUCell loop
    ref = grads()
    for name_p, want, got in zip(model.named_parameters(), ref, fast, strict=True):
        assert want.abs().max() > 0, name_p[0]
        torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-5 * float(want.abs().max()), msg=name_p[0])


def test_under_autocast_the_training_decoder_falls_back_to_autograd():
    cfg = ModelConfig(num_modes=3, horizon=4, **TINY)
    model = _moved_model(cfg, seed=7)
    map_code = torch.randn(2, cfg.map_code_dim, requires_grad=True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        mu, _, _ = model.decode_training(map_code)
        assert mu.grad_fn is not None and "GRUDecoderLoop" not in str(mu.grad_fn.next_functions)
        want, _, _ = model.decode_inference(map_code)
    torch.testing.assert_close(mu, want)
