"""world.dynamics: smooth paths, speed profiles against closed forms, GPS noise statistics."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.world.dynamics import (
    arc_length_m,
    curvature_per_m,
    drive_along_path,
    gps_noise,
    resample_polyline,
    smooth_path,
)


def _corner(angle_deg: float, leg_m: float = 60.0) -> np.ndarray:
    a = np.deg2rad(angle_deg)
    return np.array([[-leg_m, 0.0], [0.0, 0.0], [leg_m * np.cos(a), leg_m * np.sin(a)]])


@pytest.mark.parametrize("turn_deg", [30.0, 90.0, 135.0])
def test_smooth_path_rounds_a_corner_with_the_requested_radius(turn_deg):
    r = 12.0
    p = smooth_path(_corner(turn_deg), spacing_m=0.2, min_radius_m=r)
    assert np.allclose(p[0], [-60.0, 0.0]) and np.allclose(
        p[-1], 60.0 * np.array([np.cos(np.deg2rad(turn_deg)), np.sin(np.deg2rad(turn_deg))])
    )
    assert np.allclose(np.diff(arc_length_m(p)), 0.2, rtol=2e-3)  # chords of the arcs are a hair shorter
    kappa = curvature_per_m(p)
    assert kappa.max() == pytest.approx(1.0 / r, rel=0.03)  # a left turn: positive curvature
    # the fillet replaces the corner: the path keeps R (1/cos(θ/2) - 1) off the corner point
    theta = np.deg2rad(turn_deg)
    assert np.hypot(*p.T).min() == pytest.approx(r * (1.0 / np.cos(theta / 2.0) - 1.0), abs=0.02)
    # the curve's length is the arc's: 2 R tan(θ/2) of straight cut replaced by R θ
    expected = 120.0 - 2 * r * np.tan(theta / 2) + r * theta
    assert arc_length_m(p)[-1] == pytest.approx(expected, abs=0.02)


@pytest.mark.parametrize(("share", "radius_m"), [(0.5, 5.0), (0.95, 9.0)])
def test_a_short_leg_limits_the_arc_to_its_cutback_share(share, radius_m):
    # A 90° corner with 10 m legs: R = 9 needs a 9 m cut-back; half a leg (5 m) allows R = 5, 95 % allows R = 9.
    p = smooth_path(_corner(90.0, leg_m=10.0), spacing_m=0.2, min_radius_m=9.0, max_cutback_share=share)
    assert curvature_per_m(p).max() == pytest.approx(1.0 / radius_m, rel=0.03)
    assert np.allclose(p[0], [-10.0, 0.0]) and np.allclose(p[-1], [0.0, 10.0], atol=1e-9)


def test_resample_polyline_spacing_and_ends():
    p = resample_polyline(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 5.0]]), 0.5)
    assert len(p) == 31 and np.allclose(p[-1], [10.0, 5.0])
    assert np.allclose(np.hypot(*np.diff(p, axis=0).T), 0.5)


def test_straight_drive_matches_the_trapezoid_closed_form():
    length, v_max, a = 200.0, 8.0, 1.5
    path = resample_polyline(np.array([[0.0, 0.0], [length, 0.0]]), 0.2)
    seed = 5
    t, xy, yaw, v = drive_along_path(path, np.random.default_rng(seed), v_max_mps=v_max, a_lon_max_mps2=a)
    v_cruise = v_max * np.random.default_rng(seed).uniform(0.85, 1.0)  # the driver's style, first draw
    # accelerate to v, cruise, brake: T = L / v + v / a
    assert t[-1] == pytest.approx(length / v_cruise + v_cruise / a, abs=0.15)
    assert v.max() == pytest.approx(v_cruise, abs=1e-6)
    assert v[0] == 0.0 and v[-1] == 0.0
    assert np.allclose(np.diff(t), 0.1)
    assert np.allclose(xy[-1], [length, 0.0]) and np.allclose(yaw, 0.0)
    # positions integrate the speeds (trapezoid rule, exact for piecewise-constant acceleration at knots)
    ds = np.hypot(*np.diff(xy, axis=0).T)
    assert np.allclose(ds, 0.5 * (v[1:] + v[:-1]) * 0.1, atol=0.02)


def test_curve_speed_and_acceleration_limits_and_stops():
    pts = np.array([[0.0, 0.0], [150.0, 0.0], [150.0, 150.0], [0.0, 150.0]])
    path = smooth_path(pts, 0.2, 20.0)
    s_path = arc_length_m(path)
    stop_at = 80.0
    t, xy, yaw, v = drive_along_path(
        path,
        np.random.default_rng(0),
        v_max_mps=8.0,
        a_lat_max_mps2=2.0,
        a_lon_max_mps2=1.5,
        stops=[stop_at],
        stop_duration_s=4.0,
    )
    assert v.max() <= 8.0 + 1e-9
    assert np.abs(np.diff(v) / np.diff(t)).max() <= 1.5 + 0.05
    # lateral acceleration v² κ at each pose, κ of the path at the pose's arc length
    s_pose = np.interp(np.arange(len(xy)), np.arange(len(xy)), arc_length_m(xy))
    kappa = np.interp(s_pose, s_path, np.abs(curvature_per_m(path)))
    assert (v**2 * kappa).max() <= 2.0 * 1.03
    # the turn (R = 20 m) is taken at no more than sqrt(a_lat R)
    in_turn = kappa > 0.9 / 20.0
    assert in_turn.any() and v[in_turn].max() <= np.sqrt(2.0 * 20.0) * 1.02
    # the stop: the vehicle stands still for ~4 s about 80 m along the path
    still = (v < 1e-6) & (s_pose > 1.0) & (s_pose < s_path[-1] - 1.0)
    assert 38 <= still.sum() <= 42
    assert np.allclose(s_pose[still], stop_at, atol=0.25)
    # the path is followed: every pose lies on it
    d = np.min(np.hypot(*(xy[:, None, :] - path[None, ::5, :]).transpose(2, 0, 1)), axis=1)
    assert d.max() < 0.6
    assert np.abs(np.diff(np.unwrap(yaw))).max() < 0.2


def test_gps_noise_is_1_to_3_m_and_slowly_drifting():
    n = 60_000  # 100 minutes at 10 Hz: many correlation times
    xy = np.zeros((n, 2))
    yaw = np.zeros(n)
    gxy, gyaw = gps_noise(xy, yaw, np.random.default_rng(1), sigma_m=2.0, tau_s=30.0)
    err = np.hypot(*gxy.T)
    assert np.sqrt(np.mean(err**2)) == pytest.approx(2.0, rel=0.15)
    # first-order Gauss–Markov: autocorrelation exp(-lag / tau)
    e = gxy[:, 0]
    for lag_s in (10.0, 30.0):
        k = int(lag_s * 10)
        rho = np.corrcoef(e[:-k], e[k:])[0, 1]
        assert rho == pytest.approx(np.exp(-lag_s / 30.0), abs=0.12)
    # slowly varying: a 0.1 s step changes the error by E|Δe|² = 2 σ² (1 - φ), φ = exp(-0.1 s / τ): ~16 cm
    step = np.hypot(*np.diff(gxy, axis=0).T)
    phi = np.exp(-0.1 / 30.0)
    assert np.sqrt(np.mean(step**2)) == pytest.approx(np.sqrt(2 * 2.0**2 * (1 - phi)), rel=0.05)
    assert np.std(gyaw) == pytest.approx(0.03, rel=0.2)


def test_gps_noise_default_magnitude_is_between_1_and_3_m():
    xy = np.zeros((36_000, 2))
    rms = []
    for seed in range(6):
        g, _ = gps_noise(xy, np.zeros(len(xy)), np.random.default_rng(seed))
        rms.append(np.sqrt(np.mean(np.sum(g**2, axis=1))))
    assert min(rms) >= 1.0 and max(rms) <= 3.0
