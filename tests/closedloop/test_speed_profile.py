"""The speed profile: curvature, acceleration and braking limits."""

from __future__ import annotations

import numpy as np

from tridentnet.closedloop.speed_profile import SpeedLimits, menger_curvature_per_m, speed_profile_mps


def _circle(radius: float, n: int, step_m: float) -> np.ndarray:
    phi = step_m * np.arange(n) / radius
    return np.stack([radius * np.sin(phi), radius * (1 - np.cos(phi))], -1)


def test_menger_curvature_of_a_circle_is_one_over_radius():
    k = menger_curvature_per_m(_circle(12.0, 20, 3.0))
    assert np.allclose(k[1:-1], 1.0 / 12.0) and k[0] == 0.0 and k[-1] == 0.0


def test_on_a_circle_speed_is_capped_by_lateral_acceleration():
    lim = SpeedLimits(road_mps=20.0, lat_accel_mps2=2.0, accel_mps2=100.0, brake_mps2=100.0)
    v = speed_profile_mps(_circle(8.0, 12, 3.0), 4.0, lim)
    assert np.allclose(v[1:-1], np.sqrt(2.0 * 8.0))


def test_straight_road_speed_obeys_acceleration_and_the_road_limit():
    path = np.stack([np.arange(0.0, 61.0, 3.0), np.zeros(21)], -1)
    lim = SpeedLimits(road_mps=8.0, accel_mps2=1.5, brake_mps2=2.0)
    v = speed_profile_mps(path, 0.0, lim)
    assert v[0] == 0.0
    assert np.allclose(v, np.minimum(8.0, np.sqrt(2 * 1.5 * path[:, 0])))


def test_backward_pass_brakes_to_a_required_end_speed():
    path = np.stack([np.arange(0.0, 31.0, 3.0), np.zeros(11)], -1)
    lim = SpeedLimits(road_mps=10.0, accel_mps2=1.5, brake_mps2=2.0)
    v = speed_profile_mps(path, 8.0, lim, v_end_mps=0.0)
    assert v[-1] == 0.0
    assert np.allclose(
        v,
        np.minimum.reduce([np.full(11, 10.0), np.sqrt(64 + 3.0 * path[:, 0]), np.sqrt(2 * 2.0 * (30.0 - path[:, 0]))]),
    )
    assert np.all(np.diff(v**2) / np.diff(path[:, 0]) >= -2 * 2.0 - 1e-9)


def test_batched_profiles_equal_single_ones():
    paths = np.stack([_circle(r, 11, 3.0) for r in (6.0, 15.0, 1e6)])
    lim = SpeedLimits()
    vb = speed_profile_mps(paths, np.array([1.0, 3.0, 5.0]), lim)
    for i, v0 in enumerate((1.0, 3.0, 5.0)):
        assert np.allclose(vb[i], speed_profile_mps(paths[i], v0, lim))
