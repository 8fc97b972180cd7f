"""The off-road loss term: footprint corners in closed form, the field on a drawn road, its gradient, training."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tridentnet.config import ConfigError
from tridentnet.model.loss import LossConfig, tridentnet_loss
from tridentnet.model.offroad import (
    CropGeometry,
    Footprint,
    footprint_corners_ego_m,
    offroad_distance_field,
    offroad_per_mode,
)
from tridentnet.scene.classes import LANE_MARKING, ROAD, SIDEWALK

S, RES = 400, 0.2
GEO = CropGeometry(S, RES, (200, 200))


def band_crop(half_width_m: float, batch: int = 1) -> np.ndarray:
    """Crops (batch, S, S): a straight road |y| ≤ half_width_m along ego x, a lane line at y = 0, sidewalk elsewhere."""
    ids = np.full((batch, S, S), SIDEWALK, np.uint8)
    cols = 200 - np.arange(S) + 0.0  # u → y = (200 − u) · RES
    road = np.abs(cols * RES) <= half_width_m
    ids[:, :, road] = ROAD
    ids[:, :, 199:201] = LANE_MARKING
    return ids


def straight_modes(y_m: list[float], H: int = 10) -> torch.Tensor:
    """(1, len(y_m), H, 2): modes straight ahead at 3 m spacing, each at its own lateral offset (ego metres)."""
    x = torch.arange(1, H + 1, dtype=torch.float32) * 3.0
    return torch.stack([torch.stack([x, torch.full_like(x, y)], -1) for y in y_m]).unsqueeze(0)


def test_footprint_corners_closed_form():
    fp = Footprint(front_m=4.0, rear_m=1.0, half_width_m=1.0)
    # heading along +x (chord from the origin), then a step along +y: heading left
    corners = footprint_corners_ego_m(torch.tensor([[2.0, 0.0], [2.0, 3.0]]), fp).numpy()
    np.testing.assert_allclose(corners[0], [[6, 1], [6, -1], [1, -1], [1, 1]], atol=1e-5)
    np.testing.assert_allclose(corners[1], [[1, 7], [3, 7], [3, 2], [1, 2]], atol=1e-5)


def test_field_is_the_distance_to_the_road():
    field = offroad_distance_field(band_crop(4.0), RES)[0, 0].numpy()
    assert field.shape == (200, 200)
    # block j (0.4 m) covers crop columns 2j, 2j + 1, centred at y = (199.5 − 2j) · 0.2 m; the road is |y| ≤ 4 m
    y_m = (199.5 - 2 * np.arange(200)) * RES
    expected = np.maximum(np.abs(y_m) - 4.0 - 0.1, 0.0)  # the edge lies half a crop pixel beyond the last road pixel
    near = np.abs(y_m) < 15.0  # OpenCV's 5 × 5 mask is exact near the road, approximate far from it
    # within half a block: the edge is quantised to the 0.4 m blocks
    np.testing.assert_allclose(field[100][near], expected[near], atol=0.21)
    assert np.abs(field[100][near] - expected[near]).mean() < 0.1
    assert (field[:, 91:110] == 0).all()  # the road: blocks 90 … 109 hold crop columns 180 … 219


def test_offroad_distance_of_modes_on_a_road():
    field = offroad_distance_field(band_crop(5.0), RES)
    modes = straight_modes([0.0, 7.0, -7.0])
    dist = offroad_per_mode(modes, field, GEO)[0].numpy()
    assert dist[0] == 0.0  # centred: every corner 3.85 m inside
    # off to a side: each corner's distance beyond the edge at |y| = 5.1 m (the last road pixel's far side),
    # within the field's 0.4 m blocks; from waypoint 2 on the corners lie at |y| = 7 ∓ 1.15 m
    corners_y = footprint_corners_ego_m(modes)[0, 1:, :, :, 1].abs()
    expected = (corners_y - 5.1).clamp(min=0).mean((-1, -2)).numpy()
    np.testing.assert_allclose(dist[1:], expected, atol=0.2)


def test_gradient_points_back_onto_the_road():
    field = offroad_distance_field(band_crop(5.0), RES)
    modes = straight_modes([5.0, -5.0]).requires_grad_()
    offroad_per_mode(modes, field, GEO).sum().backward()
    # waypoints 2 … 6 (their footprints lie inside the crop; the first also steers the chord from the origin)
    dy = modes.grad[0, :, 1:6, 1]
    assert (dy[0] > 0).all() and (dy[1] < 0).all()  # descent moves left-hand modes right and right-hand ones left
    # off the road the distance grows one metre per metre: two of four corners out, mean over H = 10 waypoints
    np.testing.assert_allclose(dy.abs().numpy(), 0.5 / 10, rtol=0.1)


def test_corners_outside_the_crop_read_zero():
    field = torch.ones(1, 1, 100, 100)
    far = straight_modes([0.0], H=10) + torch.tensor([60.0, 0.0])  # 63 … 90 m ahead: beyond the 40 m half-crop
    assert offroad_per_mode(far, field, GEO).item() == 0.0


def test_loss_adds_the_posterior_weighted_term():
    B, K, H = 2, 3, 4
    g = torch.Generator().manual_seed(0)
    out = {
        "prior_logits": torch.randn(B, K, generator=g),
        "posterior_logits": torch.randn(B, K, generator=g),
        "modes_xy": torch.randn(B, K, H, 2, generator=g),
        "modes_sigma": torch.ones(B, K, H, 2),
        "modes_rho": torch.zeros(B, K, H),
    }
    y = torch.randn(B, H, 2, generator=g)
    offroad = torch.rand(B, K, generator=g)
    base, _ = tridentnet_loss(out, y, LossConfig(), 1.0)
    total, terms = tridentnet_loss(out, y, LossConfig(offroad_weight=2.0), 1.0, offroad)
    q = torch.softmax(out["posterior_logits"], -1)
    expected = (q * offroad).sum(-1).mean()
    assert terms["offroad"].item() == pytest.approx(expected.item(), rel=1e-6)
    assert total.item() == pytest.approx(base.item() + 2.0 * expected.item(), rel=1e-6)
    with pytest.raises(ValueError, match="offroad"):
        tridentnet_loss(out, y, LossConfig(offroad_weight=1.0), 1.0)
    # the prior's weights, or every mode alike
    p = torch.softmax(out["prior_logits"], -1)
    for weighting, w in (("prior", p), ("uniform", torch.full_like(p, 1.0 / K))):
        _, terms = tridentnet_loss(out, y, LossConfig(offroad_weight=2.0, offroad_weighting=weighting), 1.0, offroad)
        assert terms["offroad"].item() == pytest.approx((w * offroad).sum(-1).mean().item(), rel=1e-6)
    with pytest.raises(ConfigError, match="offroad_weighting"):
        LossConfig(offroad_weighting="best")
