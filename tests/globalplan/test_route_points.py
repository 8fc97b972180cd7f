"""Structured route points in the ego frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan import route_points_ego

EAST, NORTH = 0.0, math.pi / 2


def test_points_closed_form_straight_then_left(town_router):
    route = town_router.route((20.0, 0.0), (100.0, 150.0), EAST)  # east to node 2 at x = 100, then north
    pts = route_points_ego(route, Pose2(90.0, 0.0, EAST), n_each=10, spacing_m=2.0)
    assert pts.shape == (20, 6) and pts.dtype == np.float32
    prev, nxt = pts[:10], pts[10:]
    np.testing.assert_allclose(prev[:, 0], np.arange(-20, 0, 2), atol=0.02)  # oldest first, behind the ego
    np.testing.assert_allclose(prev[:, 1], 0.0, atol=0.02)
    np.testing.assert_allclose(nxt[:6, 0], np.arange(0, 12, 2), atol=0.02)  # up to the corner 10 m ahead
    np.testing.assert_allclose(nxt[6:, 0], 10.0, atol=0.02)  # then left (ego +y) up Centre Avenue
    np.testing.assert_allclose(nxt[6:, 1], [2, 4, 6, 8], atol=0.02)
    assert np.all(pts[:, 2] == 1)
    # crossing node 10 at x = 50 is 40 m behind: outside; the signal at (100, 100) is 100 m ahead: outside
    assert not pts[:, 3:].any()


def test_flags_and_validity_near_route_ends(town_router):
    route = town_router.route((20.0, 0.0), (100.0, 150.0), EAST)
    pts = route_points_ego(route, Pose2(30.0, 0.0, EAST), n_each=25, spacing_m=2.0)
    prev = pts[:25]
    assert prev[:20, 2].sum() == 0 and np.all(prev[20:, 2] == 1)  # 10 m of route behind → 5 valid points
    assert not prev[:20, :2].any()  # invalid rows are zeros
    crossing_rows = np.flatnonzero(pts[:, 3])
    assert crossing_rows.tolist() == [25 + 10]  # crossing at x = 50: 20 m ahead, exactly one point
    pose = Pose2(100.0, 60.0, NORTH)
    pts = route_points_ego(route, pose, n_each=25, spacing_m=2.0)
    assert np.flatnonzero(pts[:, 4]).tolist() == [25 + 20]  # signal at (100, 100): 40 m ahead
    assert np.all(pts[:, 2] == 1)  # 120 m of route behind, 90 m ahead: all valid
    pts = route_points_ego(route, Pose2(100.0, 140.0, NORTH), n_each=25, spacing_m=2.0)
    assert pts[25:, 2].tolist() == [1.0] * 6 + [0.0] * 19  # the route ends 10 m ahead
    np.testing.assert_allclose(pts[25:31, 0], np.arange(0, 12, 2), atol=0.02)
    assert np.flatnonzero(pts[:, 4]).tolist() == [25 - 20]  # the signal, now 40 m behind


@pytest.mark.parametrize("yaw", [0.3, -2.0, 3.0])
def test_points_invariant_to_frame(town_router, yaw):
    route = town_router.route((20.0, 0.0), (100.0, 150.0), EAST)
    a = route_points_ego(route, Pose2(70.0, 0.0, EAST), 25, 2.0)
    b = route_points_ego(route, Pose2(70.0, 0.0, yaw), 25, 2.0)
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])  # ego_b → ego_a rotation
    np.testing.assert_allclose(b[:, :2] @ rot.T * b[:, 2:3], a[:, :2] * a[:, 2:3], atol=1e-4)
