"""The simulated vehicle: a kinematic bicycle about the rear axle with first-order actuator lags.

State (local frame: x east, y north, metres; yaw CCW from east, radians): rear-axle position, yaw, speed
(m/s, never negative: no reversing), the actual longitudinal acceleration (m/s²) and the actual steering angle
(rad). Commands are a desired acceleration and a desired steering angle; the actuators follow them with
first-order lags (``ȧ = (a_cmd − a)/τ_a``, ``δ̇ = (δ_cmd − δ)/τ_δ``), as nuPlan's two-stage controller's
bicycle does. Kinematics::

    ẋ = v cos ψ,   ẏ = v sin ψ,   ψ̇ = v tan δ / L

Each step of ``dt_s`` is split into ``substeps`` sub-steps; within one the lags are integrated exactly
(exponential), then the pose moves along the arc of constant curvature ``tan δ / L`` by the distance
``v Δt + a Δt²/2`` (exact for constant speed and steering, so a constant-steer circle closes on itself).
Every function takes states with any leading batch shape (best-of-modes rolls out all modes at once).

Defaults are nuPlan's Chrysler Pacifica (motional/nuplan-devkit ``get_pacifica_parameters``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class VehicleParams:
    """Geometry and actuator limits of the simulated vehicle (nuPlan's Pacifica by default).

    Attributes:
        wheelbase_m: rear axle to front axle, metres.
        width_m: overall width, metres.
        front_length_m: rear axle to the front bumper, metres.
        rear_length_m: rear axle to the rear bumper, metres.
        max_steer_rad: steering-angle limit (both sides), radians.
        accel_time_constant_s: first-order lag of the longitudinal acceleration, seconds.
        steer_time_constant_s: first-order lag of the steering angle, seconds.
        max_accel_mps2: largest commanded acceleration, m/s².
        max_decel_mps2: largest commanded deceleration (positive), m/s².
    """

    wheelbase_m: float = 3.089
    width_m: float = 2.297
    front_length_m: float = 4.049
    rear_length_m: float = 1.127
    max_steer_rad: float = math.pi / 3.0
    accel_time_constant_s: float = 0.2
    steer_time_constant_s: float = 0.05
    max_accel_mps2: float = 3.0
    max_decel_mps2: float = 6.0


#: The default vehicle (nuPlan's Pacifica).
PACIFICA = VehicleParams()


@dataclass(frozen=True)
class VehicleState:
    """Vehicle states, each field an array of the same (...) batch shape (a scalar state has shape ()).

    Attributes:
        x_m, y_m: rear-axle position, local metres.
        yaw_rad: heading, radians CCW from east (unwrapped).
        speed_mps: forward speed, m/s (≥ 0).
        accel_mps2: actual longitudinal acceleration, m/s².
        steer_rad: actual steering angle, radians (positive: left).
    """

    x_m: FloatArray
    y_m: FloatArray
    yaw_rad: FloatArray
    speed_mps: FloatArray
    accel_mps2: FloatArray
    steer_rad: FloatArray

    @classmethod
    def at(
        cls, x_m: float, y_m: float, yaw_rad: float, speed_mps: float = 0.0, accel_mps2: float = 0.0, steer_rad=0.0
    ) -> VehicleState:
        """A single (scalar-shaped) state."""
        f = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
        return cls(f(x_m), f(y_m), f(yaw_rad), f(speed_mps), f(accel_mps2), f(steer_rad))

    def broadcast(self, shape: tuple[int, ...]) -> VehicleState:
        """The same state repeated to batch ``shape`` (copies)."""
        b = lambda v: np.broadcast_to(v, shape).copy()  # noqa: E731
        return VehicleState(*(b(v) for v in self.fields()))

    def fields(self) -> tuple[FloatArray, ...]:
        return (self.x_m, self.y_m, self.yaw_rad, self.speed_mps, self.accel_mps2, self.steer_rad)

    @property
    def xy_m(self) -> FloatArray:
        """Rear-axle positions (..., 2), local metres."""
        return np.stack([self.x_m, self.y_m], axis=-1)


def step(
    state: VehicleState,
    accel_cmd_mps2: npt.ArrayLike,
    steer_cmd_rad: npt.ArrayLike,
    dt_s: float,
    params: VehicleParams = PACIFICA,
    substeps: int = 10,
) -> VehicleState:
    """Advance the bicycle by ``dt_s`` under constant commands (clipped to the actuator limits).

    Args:
        state: current state, batch shape (...).
        accel_cmd_mps2: desired longitudinal acceleration, m/s², broadcastable to (...).
        steer_cmd_rad: desired steering angle, radians, broadcastable to (...).
        dt_s: step length, seconds.
        params: the vehicle.
        substeps: sub-steps per step (≥ 1).

    Returns:
        The state after ``dt_s``.
    """
    if state.x_m.ndim == 0 and np.ndim(accel_cmd_mps2) == 0 and np.ndim(steer_cmd_rad) == 0:
        return _step_scalar(state, float(accel_cmd_mps2), float(steer_cmd_rad), dt_s, params, substeps)
    a_cmd = np.clip(np.asarray(accel_cmd_mps2, dtype=np.float64), -params.max_decel_mps2, params.max_accel_mps2)
    d_cmd = np.clip(np.asarray(steer_cmd_rad, dtype=np.float64), -params.max_steer_rad, params.max_steer_rad)
    h = dt_s / max(int(substeps), 1)
    ka = 1.0 - math.exp(-h / params.accel_time_constant_s) if params.accel_time_constant_s > 0 else 1.0
    kd = 1.0 - math.exp(-h / params.steer_time_constant_s) if params.steer_time_constant_s > 0 else 1.0
    x, y, yaw, v, a, d = (np.array(f, dtype=np.float64) for f in np.broadcast_arrays(*state.fields(), a_cmd, d_cmd)[:6])
    for _ in range(max(int(substeps), 1)):
        a = a + (a_cmd - a) * ka
        d = d + (d_cmd - d) * kd
        # Distance this sub-step with constant acceleration a, stopping at v = 0 (no reversing).
        t_stop = np.where(a < 0.0, v / np.maximum(-a, 1e-12), np.inf)
        tau = np.minimum(h, t_stop)
        ds = v * tau + 0.5 * a * tau * tau
        v = np.maximum(v + a * tau, 0.0)
        kappa = np.tan(d) / params.wheelbase_m
        dpsi = kappa * ds
        # Exact arc: chord length 2 sin(dψ/2)/κ along the mean heading; → ds as κ → 0.
        small = np.abs(dpsi) < 1e-9
        chord = np.where(small, ds, 2.0 * np.sin(0.5 * dpsi) / np.where(small, 1.0, kappa))
        mid = yaw + 0.5 * dpsi
        x = x + chord * np.cos(mid)
        y = y + chord * np.sin(mid)
        yaw = yaw + dpsi
    return VehicleState(x, y, yaw, v, a, d)


def _step_scalar(
    state: VehicleState, a_cmd: float, d_cmd: float, dt_s: float, params: VehicleParams, substeps: int
) -> VehicleState:
    """:func:`step` for one vehicle in plain floats (the same arithmetic, ~50× faster than 0-d arrays)."""
    a_cmd = min(max(a_cmd, -params.max_decel_mps2), params.max_accel_mps2)
    d_cmd = min(max(d_cmd, -params.max_steer_rad), params.max_steer_rad)
    n = max(int(substeps), 1)
    h = dt_s / n
    ka = 1.0 - math.exp(-h / params.accel_time_constant_s) if params.accel_time_constant_s > 0 else 1.0
    kd = 1.0 - math.exp(-h / params.steer_time_constant_s) if params.steer_time_constant_s > 0 else 1.0
    x, y, yaw, v, a, d = (float(f) for f in state.fields())
    for _ in range(n):
        a += (a_cmd - a) * ka
        d += (d_cmd - d) * kd
        tau = min(h, v / -a) if a < 0.0 else h
        ds = v * tau + 0.5 * a * tau * tau
        v = max(v + a * tau, 0.0)
        kappa = math.tan(d) / params.wheelbase_m
        dpsi = kappa * ds
        chord = ds if abs(dpsi) < 1e-9 else 2.0 * math.sin(0.5 * dpsi) / kappa
        mid = yaw + 0.5 * dpsi
        x += chord * math.cos(mid)
        y += chord * math.sin(mid)
        yaw += dpsi
    return VehicleState.at(x, y, yaw, v, a, d)


def footprint_corners_local_m(
    xy_m: npt.ArrayLike, yaw_rad: npt.ArrayLike, params: VehicleParams = PACIFICA
) -> FloatArray:
    """The four corners of the vehicle's rectangle for rear-axle poses.

    Args:
        xy_m: (..., 2) rear-axle positions, local metres.
        yaw_rad: (...) headings, radians.
        params: the vehicle.

    Returns:
        (..., 4, 2) corners, local metres, in the order front-left, front-right, rear-right, rear-left.
    """
    p = np.asarray(xy_m, dtype=np.float64)
    psi = np.asarray(yaw_rad, dtype=np.float64)
    hw = 0.5 * params.width_m
    body = np.array(
        [
            [params.front_length_m, hw],
            [params.front_length_m, -hw],
            [-params.rear_length_m, -hw],
            [-params.rear_length_m, hw],
        ]
    )
    c, s = np.cos(psi)[..., None], np.sin(psi)[..., None]
    x = p[..., None, 0] + c * body[:, 0] - s * body[:, 1]
    y = p[..., None, 1] + s * body[:, 0] + c * body[:, 1]
    return np.stack([x, y], axis=-1)
