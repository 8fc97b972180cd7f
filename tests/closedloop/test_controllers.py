"""Pure pursuit and LQR converging onto a straight line and a circle (closed-form references)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.closedloop.controllers import LQRTracker, PurePursuit, interp_rows, make_tracker, project_onto_path
from tridentnet.closedloop.vehicle import VehicleState, step


def _drive(path_fn, state: VehicleState, n: int, v_ref: float = 5.0) -> list[VehicleState]:
    pp = PurePursuit()
    out = []
    for _ in range(n):
        path = path_fn(state)
        a, d = pp.command(state, path, np.full(len(path), v_ref))
        state = step(state, a, d, 0.1)
        out.append(state)
    return out


def test_pure_pursuit_converges_onto_a_straight_line():
    def line(s):
        x = float(s.x_m) + np.arange(0.0, 31.0, 3.0)
        return np.stack([x, np.full_like(x, 2.0)], -1)

    states = _drive(line, VehicleState.at(0.0, 0.0, 0.3, 5.0), 200)
    assert abs(float(states[-1].y_m) - 2.0) < 0.01
    assert abs(float(states[-1].yaw_rad)) < 0.01
    assert abs(float(states[-1].speed_mps) - 5.0) < 0.01


def test_pure_pursuit_converges_onto_a_circle():
    radius = 20.0

    def circle(s):
        phi0 = math.atan2(float(s.y_m), float(s.x_m))
        phi = phi0 + np.arange(0.0, 31.0, 3.0) / radius
        return np.stack([radius * np.cos(phi), radius * np.sin(phi)], -1)

    # start 1.5 m outside the circle, heading along it (counter-clockwise)
    states = _drive(circle, VehicleState.at(radius + 1.5, 0.0, math.pi / 2, 4.0), 300, v_ref=4.0)
    r = [math.hypot(float(s.x_m), float(s.y_m)) for s in states[-50:]]
    # pure pursuit settles slightly inside a circle: a chord to the lookahead point; the offset is small
    assert max(abs(v - radius) for v in r) < 0.25
    assert abs(float(states[-1].steer_rad) - math.atan(3.089 / radius)) < 0.02


def test_projection_and_row_interpolation():
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    s, d = project_onto_path(np.array([12.0, 4.0]), path)
    assert np.isclose(s, 14.0) and np.isclose(d, 2.0)
    xp = np.array([[0.0, 1.0, 2.0], [0.0, 2.0, 4.0]])
    assert np.allclose(interp_rows(np.array([0.5, 3.0]), xp, np.array([[0.0, 10.0, 20.0], [0.0, 1.0, 2.0]])), [5, 1.5])


# ---- LQR ------------------------------------------------------------------------------------------------------
def _line_ahead(s: VehicleState) -> np.ndarray:
    """The line y = 0 from 10 m behind to 30 m ahead of the vehicle, nodes 1 m apart."""
    x = float(s.x_m) + np.arange(-10.0, 31.0, 1.0)
    return np.stack([x, np.zeros_like(x)], -1)


def _drive_with(tracker, path_fn, state: VehicleState, n: int, v_ref: float) -> list[VehicleState]:
    out = []
    for _ in range(n):
        path = path_fn(state)
        a, d = tracker.command(state, path, np.full(len(path), v_ref))
        state = step(state, a, d, 0.1)
        out.append(state)
    return out


def test_lqr_gains_solve_the_discrete_riccati_equation_and_match_the_scalar_speed_loop():
    lqr = LQRTracker()
    v, dt, wb = 5.0, 0.1, lqr.wheelbase_m
    k = lqr.lateral_gain(v)
    a = np.array([[1.0, v * dt, 0.0], [0.0, 1.0, v * dt / wb], [0.0, 0.0, 1.0]])
    b = np.array([[0.0], [0.0], [dt]])
    # The closed loop A − B K is stable (spectral radius < 1) and every gain pushes back against its error.
    assert np.max(np.abs(np.linalg.eigvals(a - b @ k[None, :]))) < 1.0
    assert np.all(k > 0)
    # Scalar Riccati for v' = v + dt·a, q = 10, r = 1: P = (q dt² + sqrt(q² dt⁴ + 4 q r dt²)) / (2 dt²).
    q, r = 10.0, 1.0
    p = (q * dt**2 + math.sqrt(q**2 * dt**4 + 4 * q * r * dt**2)) / (2 * dt**2)
    assert math.isclose(lqr.speed_gain_per_s, dt * p / (r + dt**2 * p), rel_tol=1e-9)


def test_lqr_on_a_straight_line_with_zero_error_stays_exactly_on_it():
    states = _drive_with(LQRTracker(), _line_ahead, VehicleState.at(0.0, 0.0, 0.0, 5.0), 100, 5.0)
    assert max(abs(float(s.y_m)) for s in states) < 1e-12
    assert max(abs(float(s.steer_rad)) for s in states) < 1e-12
    assert abs(float(states[-1].x_m) - 50.0) < 0.01  # 100 steps of 0.1 s at 5 m/s


def test_lqr_lateral_offset_decays_monotonically_without_overshoot():
    states = _drive_with(LQRTracker(), _line_ahead, VehicleState.at(0.0, 1.0, 0.0, 5.0), 300, 5.0)
    y = np.array([float(s.y_m) for s in states])
    assert np.all(np.diff(y) <= 1e-9)  # never moves away from the line
    assert y.min() > -0.01  # overshoot below 1 cm
    assert abs(y[-1]) < 1e-3 and abs(float(states[-1].yaw_rad)) < 1e-3
    assert y[40] < 0.05  # 4 s (20 m) to come within 5 cm


def test_lqr_steady_state_steer_on_an_arc_is_atan_wheelbase_times_curvature():
    radius = 20.0

    def circle(s):
        phi0 = math.atan2(float(s.y_m), float(s.x_m))
        phi = phi0 + np.arange(-5.0, 31.0, 1.0) / radius
        return np.stack([radius * np.cos(phi), radius * np.sin(phi)], -1)

    # start 1 m outside the circle, heading along it (counter-clockwise)
    states = _drive_with(LQRTracker(), circle, VehicleState.at(radius + 1.0, 0.0, math.pi / 2, 4.0), 400, 4.0)
    r = np.array([math.hypot(float(s.x_m), float(s.y_m)) for s in states[-50:]])
    assert np.max(np.abs(r - radius)) < 0.01
    steer = np.array([float(s.steer_rad) for s in states[-50:]])
    assert np.max(np.abs(steer - math.atan(3.089 / radius))) < 1e-3


def test_lqr_is_vectorised_like_a_loop_of_single_commands():
    lqr = LQRTracker()
    xs = np.array([0.0, 1.0, 2.0])
    batch = VehicleState(xs, np.array([0.5, -0.3, 0.0]), np.array([0.1, 0.0, -0.2]), np.array([2.0, 5.0, 8.0]),
                         np.zeros(3), np.array([0.0, 0.05, -0.05]))  # fmt: skip
    path = np.stack([np.linspace(-5, 40, 16), 0.01 * np.linspace(-5, 40, 16) ** 2], -1)
    a, d = lqr.command(batch, np.broadcast_to(path, (3, 16, 2)), np.full((3, 16), 6.0))
    for i in range(3):
        one = VehicleState.at(*(float(f[i]) for f in batch.fields()))
        a1, d1 = lqr.command(one, path, np.full(16, 6.0))
        assert np.isclose(a[i], a1) and np.isclose(d[i], d1)


def test_make_tracker_names():
    assert isinstance(make_tracker("pure_pursuit"), PurePursuit)
    assert isinstance(make_tracker("lqr"), LQRTracker)
    with pytest.raises(ValueError, match="unknown tracker"):
        make_tracker("mpc")
