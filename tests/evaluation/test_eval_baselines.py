"""Baselines on hand-made scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.evaluation import baselines as bl


def route_points_from_polyline(prev_xy: np.ndarray, next_xy: np.ndarray) -> np.ndarray:
    """A (50, 6) route-points array: 25 previous rows (oldest first) then 25 next rows; missing rows invalid."""
    rp = np.zeros((50, 6), dtype=np.float32)
    prev_xy, next_xy = np.asarray(prev_xy)[-25:], np.asarray(next_xy)[:25]
    rp[25 - len(prev_xy) : 25, :2] = prev_xy
    rp[25 - len(prev_xy) : 25, 2] = 1.0
    rp[25 : 25 + len(next_xy), :2] = next_xy
    rp[25 : 25 + len(next_xy), 2] = 1.0
    return rp


def polyline_points(vertices, spacing=2.0) -> np.ndarray:
    """Points every ``spacing`` metres of arc length along the polyline ``vertices`` (M, 2)."""
    return bl.densify_polyline(np.asarray(vertices, dtype=float), spacing)


def test_constant_heading():
    xy = bl.constant_heading(3, 10, 3.0)
    assert xy.shape == (3, 10, 2)
    np.testing.assert_array_equal(xy[2, :, 0], 3.0 * np.arange(1, 11))
    np.testing.assert_array_equal(xy[..., 1], 0.0)


def test_resampling_rule_on_a_straight_path_is_exact():
    path = np.array([[0.0, 0.0], [100.0, 0.0]])
    out = bl.resample_straight_line(path, np.zeros(2), 3.0, 10)
    np.testing.assert_allclose(out, np.column_stack([3.0 * np.arange(1, 11), np.zeros(10)]), atol=1e-9)
    assert bl.resample_straight_line(np.array([[0.0, 0.0], [20.0, 0.0]]), np.zeros(2), 3.0, 10).shape == (0, 2)


def test_resampling_rule_keeps_straight_line_not_arc_distance():
    # a half circle of radius 5 m: arc length 15.7 m, but the chord from the start grows only to 10 m
    t = np.linspace(0.0, math.pi, 400)
    path = np.column_stack([5.0 * np.sin(t), 5.0 - 5.0 * np.cos(t)])
    out = bl.resample_straight_line(path, np.zeros(2), 3.0, 3, step_m=0.01)
    chords = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], out]), axis=0), axis=1)
    np.testing.assert_allclose(chords, 3.0, atol=0.02)
    # closed form of the first point: the chord of angle θ is 10 sin(θ/2) = 3
    theta = 2 * math.asin(0.3)
    np.testing.assert_allclose(out[0], [5 * math.sin(theta), 5 - 5 * math.cos(theta)], atol=0.02)


def test_straight_route_gives_the_lane_offset_line():
    prev = np.column_stack([np.arange(-50.0, 0.0, 2.0), np.zeros(25)])
    nxt = np.column_stack([np.arange(0.0, 50.0, 2.0), np.zeros(25)])
    rp = route_points_from_polyline(prev, nxt)
    xy, fell_back = bl.route_following(rp[None], 10, 3.0, lane_offset_m=1.75)
    assert not fell_back[0]
    np.testing.assert_allclose(xy[0, :, 1], -1.75, atol=1e-9)  # right of the route = negative ego y
    # closed form of the rule: walk from the projection (0, -1.75) every 0.2 m; the first point is the first
    # grid point at least 3 m from the origin, then every 3 m along the line (3 is a multiple of 0.2)
    x1 = math.ceil(math.sqrt(3.0**2 - 1.75**2) / 0.2 - 1e-9) * 0.2
    np.testing.assert_allclose(xy[0, :, 0], x1 + 3.0 * np.arange(10), atol=1e-6)


def test_gps_offset_moves_route_following_with_it():
    nxt = np.column_stack([np.arange(0.0, 50.0, 2.0), np.full(25, 1.0)])  # route seen 1 m to the left
    rp = route_points_from_polyline(nxt[:1] - [2.0, 0.0], nxt)
    xy, _ = bl.route_following(rp[None], 10, 3.0, lane_offset_m=1.75)
    np.testing.assert_allclose(xy[0, :, 1], -0.75, atol=1e-6)


def test_offset_polyline_mitres_a_left_corner():
    path = np.array([[-10.0, 0.0], [10.0, 0.0], [10.0, 20.0]])
    off = bl.offset_polyline_right(path, 1.75)
    np.testing.assert_allclose(off, [[-10.0, -1.75], [11.75, -1.75], [11.75, 20.0]], atol=1e-12)


def test_l_shaped_route_follows_the_offset_corner():
    prev = polyline_points([[-50.0, 0.0], [-2.0, 0.0]])
    nxt = polyline_points([[0.0, 0.0], [10.0, 0.0], [10.0, 40.0]])
    rp = route_points_from_polyline(prev, nxt)
    xy = bl.route_following_one(rp, 10, 3.0, lane_offset_m=1.75)
    assert xy is not None and xy.shape == (10, 2)
    # every waypoint lies on the offset route: y = -1.75 up to x = 11.75, then x = 11.75 going north
    on_first = (np.abs(xy[:, 1] + 1.75) < 1e-6) & (xy[:, 0] <= 11.75 + 1e-6)
    on_second = (np.abs(xy[:, 0] - 11.75) < 1e-6) & (xy[:, 1] >= -1.75 - 1e-6)
    assert np.all(on_first | on_second)
    assert on_first[0] and on_second[-1] and not on_second[0]
    # the rule: each point at least S (and less than S + one 0.2 m step) from the previous one
    d = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], xy]), axis=0), axis=1)
    assert np.all(d >= 3.0 - 1e-9) and np.all(d < 3.0 + 0.2 + 1e-9)
    assert np.all(np.diff(xy[on_second, 1]) > 0)  # a left turn: going north


def test_route_that_ends_is_continued_straight():
    nxt = polyline_points([[0.0, 0.0], [10.0, 0.0]])  # the destination 10 m ahead
    rp = route_points_from_polyline(np.array([[-2.0, 0.0]]), nxt)
    xy = bl.route_following_one(rp, 10, 3.0, lane_offset_m=0.0)
    np.testing.assert_allclose(xy, np.column_stack([3.0 * np.arange(1, 11), np.zeros(10)]), atol=1e-6)


def test_no_route_falls_back_to_constant_heading():
    rp = np.zeros((2, 50, 6), dtype=np.float32)
    nxt = polyline_points([[0.0, 0.0], [60.0, 0.0]])
    rp[1] = route_points_from_polyline(np.array([[-2.0, 0.0]]), nxt)
    xy, fell_back = bl.route_following(rp, 10, 3.0, lane_offset_m=0.0)
    assert fell_back.tolist() == [True, False]
    np.testing.assert_allclose(xy[0], bl.constant_heading(1, 10, 3.0)[0])


def test_select_modes_by_any_distribution():
    modes = np.arange(2 * 3 * 4 * 2, dtype=float).reshape(2, 3, 4, 2)
    xy, k = bl.select_modes(modes, np.array([[0.1, 0.7, 0.2], [0.5, 0.2, 0.3]]))
    assert k.tolist() == [1, 0]
    np.testing.assert_array_equal(xy[0], modes[0, 1])
    np.testing.assert_array_equal(xy[1], modes[1, 0])


@pytest.mark.parametrize("offset", [0.0, 1.75, 3.0])
def test_offset_of_straight_route_is_perpendicular(offset):
    path = np.array([[0.0, 0.0], [30.0, 30.0]])
    off = bl.offset_polyline_right(path, offset)
    np.testing.assert_allclose(off - path, [[offset / math.sqrt(2), -offset / math.sqrt(2)]] * 2, atol=1e-12)
