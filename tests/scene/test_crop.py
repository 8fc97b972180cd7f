"""The ego-centric crop against closed-form pixel positions at several headings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.geometry.se2 import Pose2
from tridentnet.scene.crop import crop_ego_centric, crop_pixel_from_local
from tridentnet.scene.semantic_map import SemanticMap

RES = 0.2


def blank_map(x_min=-50.0, y_max=50.0, size=500, res=RES) -> SemanticMap:
    """North-up map: pixel (u, v) centred on local (x_min + u·res, y_max − v·res)."""
    return SemanticMap.north_up(np.zeros((size, size), np.uint8), x_min, y_max, res)


def put(smap: SemanticMap, xy_local: tuple[float, float], value: int) -> None:
    u = round((xy_local[0] - (-50.0)) / RES)
    v = round((50.0 - xy_local[1]) / RES)
    smap.class_ids[v, u] = value


def where(crop: np.ndarray, value: int) -> list[tuple[int, int]]:
    vs, us = np.nonzero(crop == value)
    return sorted(zip(us.tolist(), vs.tolist(), strict=True))


# Markers at local points; the ego at (2, -3). Expected crop pixels (u, v) written out by hand from the
# convention: ego +x (forward) is up (-v), ego +y (left) is left (-u), ego pixel (200, 200), 0.2 m/px.
EGO_XY = (2.0, -3.0)
MARKERS = {1: (2.0 + 4.0, -3.0), 2: (2.0, -3.0 + 6.0), 3: (2.0 - 10.0, -3.0 - 2.0)}  # east 4 m; north 6 m; …


@pytest.mark.parametrize(
    "yaw_deg, expected",
    [
        # facing east: east 4 m is forward → (200, 180); north 6 m is left → (170, 200);
        # west 10 m south 2 m is back 10 right 2 → (210, 250)
        (0.0, {1: (200, 180), 2: (170, 200), 3: (210, 250)}),
        # facing north: east 4 m is right → (220, 200); north 6 m forward → (200, 170);
        # west 10 left 10, south 2 back 2 → (150, 210)
        (90.0, {1: (220, 200), 2: (200, 170), 3: (150, 210)}),
        # facing south: east is left → (180, 200); north is back → (200, 230); west is right, south forward
        (-90.0, {1: (180, 200), 2: (200, 230), 3: (250, 190)}),
        # facing west: east is back → (200, 220); north is right → (230, 200); west forward, south left
        (180.0, {1: (200, 220), 2: (230, 200), 3: (190, 150)}),
    ],
)
def test_markers_land_at_closed_form_pixels(yaw_deg, expected):
    smap = blank_map()
    for value, xy in MARKERS.items():
        put(smap, xy, value)
    crop = crop_ego_centric(smap, Pose2(*EGO_XY, math.radians(yaw_deg)), (400, 400), RES)
    assert crop.shape == (400, 400) and crop.dtype == np.uint8
    for value, uv in expected.items():
        assert where(crop, value) == [uv], (yaw_deg, value)


def test_oblique_heading_and_other_size_and_resolution():
    """30°, a 300 × 240 (H × W) crop at 0.4 m/px with the ego off-centre: closed-form rotation."""
    yaw = math.radians(30.0)
    ego = Pose2(1.3, 0.7, yaw)
    h, w, res, ego_uv = 300, 240, 0.4, (100, 220)
    rng = np.random.default_rng(0)
    for _ in range(20):
        # a crop pixel, its local point in closed form, and a marker in the map pixel under that point
        u, v = int(rng.integers(5, w - 5)), int(rng.integers(5, h - 5))
        fwd, left = (ego_uv[1] - v) * res, (ego_uv[0] - u) * res
        x = ego.x + fwd * math.cos(yaw) - left * math.sin(yaw)
        y = ego.y + fwd * math.sin(yaw) + left * math.cos(yaw)
        smap = blank_map(size=1200, x_min=-120.0, y_max=120.0)
        mu, mv = round((x + 120.0) / RES), round((120.0 - y) / RES)
        smap.class_ids[mv, mu] = 5
        crop = crop_ego_centric(smap, ego, (h, w), res, ego_uv)
        assert crop.shape == (h, w)
        # the map pixel is 0.2 m wide and the crop pixels 0.4 m: it is sampled by at most the one crop pixel
        # whose centre falls inside it — exactly the chosen one, since its centre is the marker point.
        assert where(crop, 5) == [(u, v)]


def test_crop_pixel_from_local_matches_the_crop():
    yaw = math.radians(-123.0)
    ego = Pose2(-4.0, 6.0, yaw)
    m = crop_pixel_from_local(ego, RES, (200, 200))
    # ego origin → ego pixel; 1 m ahead → 5 px up
    np.testing.assert_allclose(m @ [ego.x, ego.y, 1.0], [200, 200, 1], atol=1e-9)
    ahead = ego.to_parent(np.array([1.0, 0.0]))
    np.testing.assert_allclose((m @ [*ahead, 1.0])[:2], [200, 195], atol=1e-9)
    # whole crop equals an independent nearest lookup at each crop pixel centre (except rounding ties)
    rng = np.random.default_rng(1)
    smap = SemanticMap.north_up(rng.integers(0, 6, (500, 500), dtype=np.uint8), -50.0, 50.0, RES)
    crop = crop_ego_centric(smap, ego, (400, 400), RES)
    vv, uu = np.mgrid[0:400, 0:400]
    uv1 = np.stack([uu, vv, np.ones_like(uu)], axis=-1).reshape(-1, 3).astype(np.float64)
    local = (uv1 @ np.linalg.inv(m).T)[:, :2]
    expected = smap.lookup(local).reshape(400, 400)
    assert np.mean(crop != expected) < 1e-3


def test_outside_the_map_is_unknown():
    smap = SemanticMap.north_up(np.full((100, 100), 4, np.uint8), 0.0, 20.0, RES)  # covers x 0..20, y 0..20
    # ego at the map's west edge facing north: its left half (image left) is off the map
    crop = crop_ego_centric(smap, Pose2(0.0, 10.0, math.pi / 2), (400, 400), RES)
    assert np.all(crop[:, :199] == 0)
    # right of the ego, within 10 m (50 px) north and south, the map
    assert np.all(crop[151:250, 201:300] == 4)
    assert np.all(crop[:, 301:] == 0)  # beyond x = 20 m
    # far away: all unknown, and fast (empty window)
    assert not np.any(crop_ego_centric(smap, Pose2(1e6, -1e6, 0.3), (400, 400), RES))


def test_large_map_window():
    """A map wider than OpenCV's 32,767 px coordinate limit crops correctly (window sampling)."""
    ids = np.zeros((50, 40_000), np.uint8)
    ids[25, 39_000] = 3
    smap = SemanticMap.north_up(ids, 0.0, 5.0, RES)  # pixel (39000, 25) is local (7800, 0)
    crop = crop_ego_centric(smap, Pose2(7800.0 - 2.0, 0.0, 0.0), (40, 40), RES)
    assert where(crop, 3) == [(20, 10)]  # 2 m ahead
