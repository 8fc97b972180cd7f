"""The reference's interpolation rule: closed-form straight line and circle, the spacing rule, too-short futures."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from tridentnet.data.waypoints import DriveFuture, select_spaced, waypoints_ego

_spec = importlib.util.spec_from_file_location("wp_paths", Path(__file__).with_name("paths.py"))
paths = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paths)


@pytest.mark.parametrize("horizon, spacing", [(10, 3.0), (15, 2.0), (4, 1.7)])
def test_straight_line_at_any_heading(horizon, spacing):
    yaw = math.radians(40.0)
    xy, yaws = paths.path_from_segments([("line", 80.0)], start=(5.0, -2.0, yaw), step_m=0.5)
    wp = waypoints_ego(xy, yaws, 0, horizon, spacing)
    # straight ahead; each the first 0.2 m step at or beyond S from the last: S rounded up to 0.2 m
    step = math.ceil(spacing / 0.2 - 1e-9) * 0.2
    expected = np.column_stack([step * np.arange(1, horizon + 1), np.zeros(horizon)])
    np.testing.assert_allclose(wp, expected, atol=1e-6)


def test_circle_closed_form():
    r, spacing, horizon = 20.0, 3.0, 10
    xy, yaws = paths.path_from_segments([("arc", r, 300.0)], start=(3.0, 4.0, 1.0), step_m=0.05)
    wp = waypoints_ego(xy, yaws, 0, horizon, spacing)
    # chord 2R sin(Δs / 2R) ≥ S first at the arc step Δs*, a multiple of 0.2 m; every waypoint is Δs* on
    dstar = math.ceil(2 * r * math.asin(spacing / (2 * r)) / 0.2 - 1e-6) * 0.2
    theta = np.arange(1, horizon + 1) * dstar / r
    expected = np.column_stack([r * np.sin(theta), r * (1 - np.cos(theta))])  # left turn: +y
    np.testing.assert_allclose(wp, expected, atol=2e-3)


def reference_walk(points, horizon, spacing):
    """Independent plain-Python greedy walk (with the rule's 1e-9 m float tolerance)."""
    kept, last = [], points[0]
    for p in points[1:]:
        if math.dist(p, last) >= spacing - 1e-9:
            kept.append(p)
            last = p
            if len(kept) == horizon:
                return np.array(kept)
    return None


def test_spacing_rule_on_random_paths():
    rng = np.random.default_rng(3)
    for _ in range(20):
        segs = []
        for _ in range(6):
            if rng.random() < 0.4:
                segs.append(("line", float(rng.uniform(2, 15))))
            else:
                segs.append(("arc", float(rng.uniform(4, 60)), float(rng.uniform(-120, 120))))
        xy, yaw = paths.path_from_segments(segs, start=(0, 0, float(rng.uniform(-3, 3))), step_m=0.7)
        future = DriveFuture(xy, yaw)
        for i in range(0, len(xy), 17):
            out = future.waypoints(i, 10, 3.0)
            _, dense, _ = future.densified(i)
            ref = reference_walk(dense, 10, 3.0)
            if out is None:
                assert ref is None
                continue
            wp, kept = out
            np.testing.assert_allclose(dense[kept], ref, atol=1e-12)
            chain = np.vstack([[0.0, 0.0], wp])
            gaps = np.hypot(*np.diff(chain, axis=0).T)
            assert np.all(gaps >= 3.0 - 2e-9) and np.all(gaps <= 3.0 + 0.2 + 1e-9)
            assert np.all(np.diff(kept) > 0)
            # the densified points are 0.2 m apart along the path, within 60 m
            s_rel, _, _ = future.densified(i)
            assert s_rel[-1] <= 60.0 + 1e-9
            np.testing.assert_allclose(np.diff(s_rel), 0.2, atol=1e-9)


def test_too_short_future_gives_none():
    xy, yaw = paths.path_from_segments([("line", 25.0)], step_m=0.5)
    assert waypoints_ego(xy, yaw, 0, 10, 3.0) is None  # needs 30 m
    assert waypoints_ego(xy, yaw, 0, 8, 3.0) is not None  # 24 m
    assert select_spaced(np.zeros((5, 2)), 1, 1.0) is None  # a stopped vehicle


def test_lookahead_limits_the_future():
    xy, yaw = paths.path_from_segments([("line", 200.0)], step_m=1.0)
    assert waypoints_ego(xy, yaw, 0, 20, 3.0) is not None  # 60 m exactly, within the 60 m look-ahead
    assert waypoints_ego(xy, yaw, 0, 21, 3.0) is None
    assert waypoints_ego(xy, yaw, 0, 21, 3.0, lookahead_m=80.0) is not None


def test_stops_in_the_log_do_not_matter():
    """Repeated poses (the vehicle waiting) leave the waypoints unchanged."""
    xy, yaw = paths.path_from_segments([("line", 10.0), ("arc", 12.0, 90.0), ("line", 30.0)], step_m=0.5)
    with_stop_xy = np.vstack([xy[:30], np.repeat(xy[30:31], 25, axis=0), xy[31:]])
    with_stop_yaw = np.concatenate([yaw[:30], np.repeat(yaw[30:31], 25), yaw[31:]])
    np.testing.assert_allclose(
        waypoints_ego(with_stop_xy, with_stop_yaw, 0, 10, 3.0), waypoints_ego(xy, yaw, 0, 10, 3.0), atol=1e-9
    )
