"""The crop's distance fields to its drivable area, on a drawn straight road (closed form within half a block)."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.scene.classes import LANE_MARKING, ROAD, SIDEWALK, VEGETATION
from tridentnet.scene.drivable_field import offroad_distance_m, signed_drivable_distance_m

S, RES, F = 400, 0.2, 200
BLOCK_M = RES * S / F


def band_crop(half_width_m: float) -> np.ndarray:
    """(S, S): road for |y| ≤ half_width_m along ego x (columns u ↔ y = (200 − u)·RES), a lane line on y = 0,
    sidewalk beyond."""
    y_of_col = (200 - np.arange(S)) * RES
    ids = np.full((S, S), SIDEWALK, np.uint8)
    ids[:, np.abs(y_of_col) <= half_width_m] = ROAD
    ids[:, 199:201] = LANE_MARKING
    return ids


def block_y_m() -> np.ndarray:
    """(F,) the lateral position y of each field column's centre, metres."""
    u_centre = (np.arange(F) + 0.5) * (S / F) - 0.5
    return (200 - u_centre) * RES


def test_signed_distance_is_the_distance_to_the_road_edge_both_sides():
    half = 4.0
    field = signed_drivable_distance_m(band_crop(half), RES)
    expected = np.abs(block_y_m()) - half  # < 0 inside, > 0 outside
    row = field[100]
    assert np.all(np.abs(row - expected) <= 0.5 * BLOCK_M + 0.11)
    assert np.allclose(field, field[100:101])  # the road is straight: every row alike
    assert row[np.argmin(np.abs(block_y_m()))] == pytest.approx(-half, abs=0.3)


def test_the_unsigned_field_is_the_positive_part_of_the_signed_one():
    ids = band_crop(3.0)
    ids[50:80, 190:210] = VEGETATION  # an island on the road
    signed = signed_drivable_distance_m(ids, RES)
    assert np.array_equal(offroad_distance_m(ids, RES, F), np.maximum(signed, 0.0))
    assert signed[32, 100] > 0.0  # inside the island (rows 50-80 → blocks 25-40)


def test_bad_crops_are_named():
    with pytest.raises(ValueError, match=r"\(h, w\) uint8"):
        signed_drivable_distance_m(np.zeros((4, S, S), np.uint8), RES)
    with pytest.raises(ValueError, match="uint8"):
        offroad_distance_m(np.zeros((S, S), np.float32), RES)
    with pytest.raises(ValueError, match="field_px"):
        offroad_distance_m(np.zeros((S, S), np.uint8), RES, field_px=0)
    with pytest.raises(ValueError, match="3 px blocks"):
        signed_drivable_distance_m(np.zeros((S, S), np.uint8), RES, block_px=3)


def test_a_window_reads_the_edges_inside_it_and_stays_finite_without_any():
    ids = band_crop(4.0)
    whole = signed_drivable_distance_m(ids, RES)
    window = signed_drivable_distance_m(ids[100:160, 150:250], RES)  # both edges inside: the same distances
    assert np.array_equal(window, whole[50:80, 75:125])
    all_road = signed_drivable_distance_m(np.full((40, 40), ROAD, np.uint8), RES)
    assert np.isfinite(all_road).all() and (all_road < -3.0).all()
