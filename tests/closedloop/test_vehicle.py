"""The kinematic bicycle on closed-form cases."""

from __future__ import annotations

import math

import numpy as np

from tridentnet.closedloop.vehicle import PACIFICA, VehicleState, footprint_corners_local_m, step


def test_straight_line_at_constant_speed_covers_v_times_t():
    s = VehicleState.at(1.0, 2.0, math.pi / 6, speed_mps=5.0)
    for _ in range(30):
        s = step(s, 0.0, 0.0, 0.1)
    assert np.isclose(float(s.x_m), 1.0 + 15.0 * math.cos(math.pi / 6), atol=1e-9)
    assert np.isclose(float(s.y_m), 2.0 + 15.0 * math.sin(math.pi / 6), atol=1e-9)
    assert np.isclose(float(s.yaw_rad), math.pi / 6) and np.isclose(float(s.speed_mps), 5.0)


def test_constant_steer_drives_a_circle_of_radius_wheelbase_over_tan_delta():
    delta = 0.3
    radius = PACIFICA.wheelbase_m / math.tan(delta)
    s = VehicleState.at(0.0, 0.0, 0.0, speed_mps=4.0, steer_rad=delta)
    xy = []
    for _ in range(200):
        s = step(s, 0.0, delta, 0.1)
        xy.append((float(s.x_m), float(s.y_m)))
    r = np.hypot(np.array(xy)[:, 0], np.array(xy)[:, 1] - radius)  # centre (0, R): left turn from yaw 0
    assert np.allclose(r, radius, atol=1e-9)
    # heading grows by distance / R
    assert np.isclose(float(s.yaw_rad), 4.0 * 20.0 / radius, atol=1e-9)


def test_acceleration_lag_is_first_order_with_tau_0p2s():
    s = VehicleState.at(0.0, 0.0, 0.0, speed_mps=10.0)
    accel = []
    for _ in range(10):  # 1 s
        s = step(s, 1.0, 0.0, 0.1)
        accel.append(float(s.accel_mps2))
    t = 0.1 * np.arange(1, 11)
    assert np.allclose(accel, 1.0 - np.exp(-t / 0.2), atol=1e-12)
    # speed is the integral of the lagged acceleration: t - τ(1 - e^{-t/τ}) (sub-step quadrature, ~1e-3)
    assert np.isclose(float(s.speed_mps) - 10.0, 1.0 - 0.2 * (1.0 - math.exp(-5.0)), atol=5e-3)


def test_steering_lag_time_constant_and_limit():
    s = VehicleState.at(0.0, 0.0, 0.0, speed_mps=0.0)
    s = step(s, 0.0, 0.2, 0.05)
    assert np.isclose(float(s.steer_rad), 0.2 * (1.0 - math.exp(-1.0)), atol=1e-12)  # one τ = 0.05 s
    for _ in range(20):
        s = step(s, 0.0, 5.0, 0.1)
    assert np.isclose(float(s.steer_rad), math.pi / 3, atol=1e-9)  # clipped at the max steer


def test_braking_stops_at_zero_without_reversing():
    s = VehicleState.at(0.0, 0.0, 0.0, speed_mps=2.0, accel_mps2=-6.0)
    for _ in range(30):
        s = step(s, -6.0, 0.0, 0.1)
    assert float(s.speed_mps) == 0.0
    assert 0.0 < float(s.x_m) < 2.0**2 / (2 * 5.0)  # no further than braking at ≥ 5 m/s² allows


def test_batched_step_equals_scalar_steps():
    states = [VehicleState.at(0.0, 0.0, 0.1 * i, 3.0 + i, 0.0, 0.05 * i) for i in range(3)]
    batch = VehicleState(
        *(
            np.array([getattr(s, f) for s in states])
            for f in ("x_m", "y_m", "yaw_rad", "speed_mps", "accel_mps2", "steer_rad")
        )
    )
    cmds_a, cmds_d = np.array([0.5, -1.0, 0.0]), np.array([0.1, -0.2, 0.3])
    out = step(batch, cmds_a, cmds_d, 0.1)
    for i, s in enumerate(states):
        one = step(s, float(cmds_a[i]), float(cmds_d[i]), 0.1)
        for a, b in zip(one.fields(), out.fields(), strict=True):
            assert np.isclose(float(a), float(b[i]), atol=1e-12)


def test_footprint_corners_of_the_pacifica():
    c = footprint_corners_local_m(np.array([10.0, 0.0]), math.pi / 2)
    # heading north: front-left is at (x - w/2, y + front)
    hw = PACIFICA.width_m / 2
    assert np.allclose(c, [[10 - hw, 4.049], [10 + hw, 4.049], [10 + hw, -1.127], [10 - hw, -1.127]])
