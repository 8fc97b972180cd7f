"""Pure pursuit converging onto a straight line and a circle."""

from __future__ import annotations

import math

import numpy as np

from tridentnet.closedloop.controllers import PurePursuit, interp_rows, project_onto_path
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
