"""Trackers: a path with target speeds in, acceleration and steering commands out.

:class:`PurePursuit` (the default) is Autoware's simple pure pursuit: the vehicle's projection onto the path,
a lookahead point ``ℓ = k·v + ℓ0`` further along it (capped inside the plan: never beyond its last waypoint),
the steering that puts the rear axle on the circle through that point, ``δ = atan2(2 L sin α, ℓ)`` with α
the point's bearing from the heading and ℓ its distance, and a proportional speed loop
``a = k_v (v_ref − v)`` on the profile's speed a short preview ahead (the preview makes up for the 0.2 s
acceleration lag).

:class:`LQRTracker` is nuPlan's two-stage tracker in its infinite-horizon form: a lateral LQR on the
kinematic-bicycle error state (lateral error, heading error, steering angle about the curvature feed-forward
``δ_ff = atan(L κ)``), input the steering rate, with the discrete-time Riccati equation solved once per speed
bin (:func:`scipy.linalg.solve_discrete_are`), and a longitudinal LQR on the speed error (input the
acceleration). Both are vectorised over any leading batch shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from tridentnet.closedloop.speed_profile import arc_lengths_m
from tridentnet.closedloop.vehicle import PACIFICA, VehicleParams, VehicleState

FloatArray = npt.NDArray[np.float64]


def interp_rows(q: npt.ArrayLike, xp: npt.ArrayLike, fp: npt.ArrayLike) -> FloatArray:
    """Row-wise ``np.interp``: q (...,) queries on rows xp (..., M) increasing, fp (..., M[, C]); clamped."""
    q = np.asarray(q, dtype=np.float64)
    xp = np.asarray(xp, dtype=np.float64)
    fp = np.asarray(fp, dtype=np.float64)
    if xp.ndim == 1:  # one row: numpy's own interp
        if fp.ndim == 1:
            return np.interp(q, xp, fp)
        return np.stack([np.interp(q, xp, fp[:, c]) for c in range(fp.shape[1])], axis=-1)
    m = xp.shape[-1]
    j = np.clip(np.sum(xp <= q[..., None], axis=-1) - 1, 0, max(m - 2, 0))
    x0 = np.take_along_axis(xp, j[..., None], -1)[..., 0]
    x1 = np.take_along_axis(xp, np.minimum(j + 1, m - 1)[..., None], -1)[..., 0]
    w = np.clip((q - x0) / np.maximum(x1 - x0, 1e-12), 0.0, 1.0)
    if fp.ndim == xp.ndim:
        f0 = np.take_along_axis(fp, j[..., None], -1)[..., 0]
        f1 = np.take_along_axis(fp, np.minimum(j + 1, m - 1)[..., None], -1)[..., 0]
        return f0 + w * (f1 - f0)
    jj = j[..., None, None]
    f0 = np.take_along_axis(fp, jj, -2)[..., 0, :]
    f1 = np.take_along_axis(fp, np.minimum(jj + 1, m - 1), -2)[..., 0, :]
    return f0 + w[..., None] * (f1 - f0)


def project_onto_path(xy_m: npt.ArrayLike, path_xy_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Nearest point of polylines (..., M, 2) to points (..., 2): (arc length (...), distance (...)), metres."""
    p = np.asarray(xy_m, dtype=np.float64)[..., None, :]
    path = np.asarray(path_xy_m, dtype=np.float64)
    a, b = path[..., :-1, :], path[..., 1:, :]
    ab = b - a
    l2 = np.sum(ab * ab, axis=-1)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(l2, 1e-12), 0.0, 1.0)
    foot = a + t[..., None] * ab
    d = np.linalg.norm(foot - p, axis=-1)
    j = np.argmin(d, axis=-1)
    s = arc_lengths_m(path)
    s_j = np.take_along_axis(s, j[..., None], -1)[..., 0]
    t_j = np.take_along_axis(t, j[..., None], -1)[..., 0]
    len_j = np.sqrt(np.take_along_axis(l2, j[..., None], -1)[..., 0])
    return s_j + t_j * len_j, np.take_along_axis(d, j[..., None], -1)[..., 0]


@dataclass(frozen=True)
class PurePursuit:
    """Pure-pursuit steering with a proportional speed loop.

    Attributes:
        lookahead_gain_s: ℓ grows by this many metres per m/s of speed, seconds.
        lookahead_offset_m: ℓ at standstill, metres.
        lookahead_min_m: smallest lookahead, metres (no closer than this even inside a short plan).
        speed_gain_per_s: k_v of the speed loop, 1/s.
        speed_preview_s: the speed reference is read this far ahead (at the current speed), seconds ...
        speed_preview_min_m: ... but at least this far, metres (so that a vehicle at rest reads a speed to start).
        stop_speed_mps: below this reference speed the vehicle is braked to a halt.
    """

    lookahead_gain_s: float = 0.5
    lookahead_offset_m: float = 2.0
    lookahead_min_m: float = 2.0
    speed_gain_per_s: float = 1.0
    speed_preview_s: float = 0.3
    speed_preview_min_m: float = 1.0
    stop_speed_mps: float = 0.05

    def command(
        self,
        state: VehicleState,
        path_xy_m: npt.ArrayLike,
        speed_mps: npt.ArrayLike,
        params: VehicleParams = PACIFICA,
    ) -> tuple[FloatArray, FloatArray]:
        """Commands to follow a path.

        Args:
            state: the vehicle, batch shape (...).
            path_xy_m: (..., M, 2) the path, local metres (M ≥ 2).
            speed_mps: (..., M) target speeds at its nodes, m/s.
            params: the vehicle (its wheelbase).

        Returns:
            ``(accel_cmd_mps2, steer_cmd_rad)``, each (...).
        """
        path = np.asarray(path_xy_m, dtype=np.float64)
        speed = np.asarray(speed_mps, dtype=np.float64)
        s = arc_lengths_m(path)
        s_total = s[..., -1]
        s_ego, _ = project_onto_path(state.xy_m, path)
        v = state.speed_mps
        ell = np.maximum(self.lookahead_gain_s * v + self.lookahead_offset_m, self.lookahead_min_m)
        s_target = np.minimum(s_ego + ell, s_total)
        target = interp_rows(s_target, s, path)
        # The target in the vehicle frame; if the plan ends too close (or behind), extend it along its last segment.
        tail = path[..., -1, :] - path[..., -2, :]
        tail = tail / np.maximum(np.linalg.norm(tail, axis=-1, keepdims=True), 1e-9)
        short = (s_target - s_ego) < self.lookahead_min_m
        extra = np.maximum(self.lookahead_min_m - (s_total - s_ego), 0.0)
        target = np.where(short[..., None], path[..., -1, :] + tail * extra[..., None], target)
        c, sn = np.cos(state.yaw_rad), np.sin(state.yaw_rad)
        dx, dy = target[..., 0] - state.x_m, target[..., 1] - state.y_m
        xe, ye = c * dx + sn * dy, -sn * dx + c * dy
        dist = np.maximum(np.hypot(xe, ye), 1e-6)
        alpha = np.arctan2(ye, xe)
        steer = np.arctan2(2.0 * params.wheelbase_m * np.sin(alpha), dist)
        preview = np.maximum(v * self.speed_preview_s, self.speed_preview_min_m)
        v_ref = interp_rows(np.minimum(s_ego + preview, s_total), s, speed)
        accel = self.speed_gain_per_s * (v_ref - v)
        accel = np.where(v_ref < self.stop_speed_mps, -np.maximum(v / 0.5, 1.0), accel)
        return accel, steer


def _path_heading_curvature(path: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unwrapped headings (..., M) and signed curvatures (..., M) at the nodes of polylines (..., M, 2).

    A node's heading is the mean of its two segments' (the end nodes take their one segment's); its curvature is
    the turn between its segments over the mean of their lengths (0 at the ends), radians per metre, positive
    turning left.
    """
    d = np.diff(path, axis=-2)
    seg_len = np.maximum(np.diff(s, axis=-1), 1e-9)
    seg_h = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=-1)
    turn = np.diff(seg_h, axis=-1)
    heading = np.concatenate([seg_h[..., :1], seg_h[..., :-1] + 0.5 * turn, seg_h[..., -1:]], axis=-1)
    kappa = np.zeros(path.shape[:-1])
    kappa[..., 1:-1] = turn / (0.5 * (seg_len[..., :-1] + seg_len[..., 1:]))
    return heading, kappa


@dataclass(frozen=True)
class LQRTracker:
    """nuPlan-style LQR tracking: lateral LQR with curvature feed-forward, longitudinal LQR on speed.

    Lateral model (discretised at ``dt_s``, linearised about the path; v the current speed, L the wheelbase)::

        e_lat' = e_lat + v·dt·e_head
        e_head' = e_head + (v·dt / L)·δ̃          δ̃ = δ − atan(L κ_ref)
        δ̃' = δ̃ + dt·u                           u: steering rate

    with e_lat the signed distance of the rear axle from the path (positive: left of it), e_head the heading minus
    the path's at the projection, κ_ref the path's curvature ``preview_s``·v ahead of the projection (the
    feed-forward that makes a constant-curvature arc a zero-error equilibrium). The gain K(v) solves the
    discrete-time algebraic Riccati equation for Q = diag(``q_lateral``), R = ``r_lateral`` (nuPlan's 1, 10, 0 and
    1), tabulated every ``speed_bin_mps`` up to ``max_speed_mps`` (at least ``min_gain_speed_mps``: at rest the
    lateral error cannot be steered) and interpolated. The command is ``δ_cmd = δ_ff + δ̃ + dt·u``, the steering
    after one step of the rate. Longitudinal: ``v' = v + dt·a``, Q = ``q_longitudinal``, R = ``r_longitudinal``
    (nuPlan's 10 and 1), a = −k (v − v_ref) with v_ref read from the profile ``speed_preview_s`` (at least
    ``speed_preview_min_m``) ahead, and below ``stop_speed_mps`` of reference the vehicle brakes to a halt, as pure
    pursuit does.

    Attributes:
        dt_s: the discretisation step (the simulation's), seconds.
        q_lateral: weights of (lateral error m², heading error rad², steering rad²).
        r_lateral: weight of the steering rate (rad/s)².
        q_longitudinal, r_longitudinal: weights of the speed error (m/s)² and acceleration (m/s²)².
        speed_bin_mps, max_speed_mps, min_gain_speed_mps: the gain table, m/s.
        preview_s: the feed-forward curvature is read this far ahead of the projection (at the current speed),
            seconds: the steering lag's delay.
        speed_preview_s, speed_preview_min_m, stop_speed_mps: the speed reference, as :class:`PurePursuit`'s.
        wheelbase_m: the wheelbase the gains are computed for (the vehicle's), metres.
    """

    dt_s: float = 0.1
    q_lateral: tuple[float, float, float] = (1.0, 10.0, 0.0)
    r_lateral: float = 1.0
    q_longitudinal: float = 10.0
    r_longitudinal: float = 1.0
    speed_bin_mps: float = 0.25
    max_speed_mps: float = 40.0
    min_gain_speed_mps: float = 0.5
    preview_s: float = 0.05
    speed_preview_s: float = 0.3
    speed_preview_min_m: float = 1.0
    stop_speed_mps: float = 0.05
    wheelbase_m: float = PACIFICA.wheelbase_m

    @cached_property
    def gain_table(self) -> tuple[FloatArray, FloatArray]:
        """(speeds (S,) m/s, lateral gains (S, 3)): K(v) of the lateral LQR at each speed bin."""
        from scipy.linalg import solve_discrete_are

        speeds = np.arange(0.0, self.max_speed_mps + 0.5 * self.speed_bin_mps, self.speed_bin_mps)
        q = np.diag(np.asarray(self.q_lateral, dtype=np.float64))
        r = np.array([[self.r_lateral]])
        b = np.array([[0.0], [0.0], [self.dt_s]])
        gains = np.zeros((len(speeds), 3))
        for i, v in enumerate(np.maximum(speeds, self.min_gain_speed_mps)):
            a = np.array([[1.0, v * self.dt_s, 0.0], [0.0, 1.0, v * self.dt_s / self.wheelbase_m], [0.0, 0.0, 1.0]])
            p = solve_discrete_are(a, b, q, r)
            gains[i] = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0]
        return speeds, gains

    @cached_property
    def speed_gain_per_s(self) -> float:
        """k of the longitudinal LQR (scalar Riccati equation), 1/s."""
        from scipy.linalg import solve_discrete_are

        a, b = np.array([[1.0]]), np.array([[self.dt_s]])
        q, r = np.array([[self.q_longitudinal]]), np.array([[self.r_longitudinal]])
        p = solve_discrete_are(a, b, q, r)
        return float(np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)[0, 0])

    def lateral_gain(self, speed_mps: npt.ArrayLike) -> FloatArray:
        """K(v) (..., 3) for speeds (...), interpolated in the table (clamped to its ends)."""
        speeds, gains = self.gain_table
        v = np.asarray(speed_mps, dtype=np.float64)
        return np.stack([np.interp(v, speeds, gains[:, j]) for j in range(3)], axis=-1)

    def errors(
        self, state: VehicleState, path_xy_m: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(lateral error m, heading error rad, reference curvature 1/m, the projection's arc length m), each (...).

        Args:
            state: the vehicle, batch shape (...).
            path_xy_m: (..., M, 2) the path, local metres (M ≥ 2).
        """
        path = np.asarray(path_xy_m, dtype=np.float64)
        s = arc_lengths_m(path)
        s_ego, _ = project_onto_path(state.xy_m, path)
        heading, kappa = _path_heading_curvature(path, s)
        foot = interp_rows(s_ego, s, path)
        # The tangent of the segment the foot lies on (the heading interpolated between nodes lags at a vertex).
        m = path.shape[-2]
        j = np.clip(np.sum(s <= s_ego[..., None], axis=-1) - 1, 0, m - 2)
        seg = (
            np.take_along_axis(path, np.minimum(j + 1, m - 1)[..., None, None], -2)[..., 0, :]
            - np.take_along_axis(path, j[..., None, None], -2)[..., 0, :]
        )
        seg_h = np.arctan2(seg[..., 1], seg[..., 0])
        rel = state.xy_m - foot
        e_lat = np.cos(seg_h) * rel[..., 1] - np.sin(seg_h) * rel[..., 0]
        h_ref = interp_rows(s_ego, s, heading)
        e_head = np.arctan2(np.sin(state.yaw_rad - h_ref), np.cos(state.yaw_rad - h_ref))
        k_ref = interp_rows(np.minimum(s_ego + self.preview_s * state.speed_mps, s[..., -1]), s, kappa)
        return e_lat, e_head, k_ref, s_ego

    def command(
        self,
        state: VehicleState,
        path_xy_m: npt.ArrayLike,
        speed_mps: npt.ArrayLike,
        params: VehicleParams = PACIFICA,
    ) -> tuple[FloatArray, FloatArray]:
        """Commands to follow a path (the same interface as :meth:`PurePursuit.command`).

        Args:
            state: the vehicle, batch shape (...).
            path_xy_m: (..., M, 2) the path, local metres (M ≥ 2).
            speed_mps: (..., M) target speeds at its nodes, m/s.
            params: the vehicle (its wheelbase; the gains are the tracker's ``wheelbase_m``'s).

        Returns:
            ``(accel_cmd_mps2, steer_cmd_rad)``, each (...).
        """
        path = np.asarray(path_xy_m, dtype=np.float64)
        speed = np.asarray(speed_mps, dtype=np.float64)
        e_lat, e_head, k_ref, s_ego = self.errors(state, path)
        v = state.speed_mps
        delta_ff = np.arctan(params.wheelbase_m * k_ref)
        delta_dev = state.steer_rad - delta_ff
        k = self.lateral_gain(v)
        rate = -(k[..., 0] * e_lat + k[..., 1] * e_head + k[..., 2] * delta_dev)
        steer = delta_ff + delta_dev + self.dt_s * rate
        s = arc_lengths_m(path)
        preview = np.maximum(v * self.speed_preview_s, self.speed_preview_min_m)
        v_ref = interp_rows(np.minimum(s_ego + preview, s[..., -1]), s, speed)
        accel = self.speed_gain_per_s * (v_ref - v)
        accel = np.where(v_ref < self.stop_speed_mps, -np.maximum(v / 0.5, 1.0), accel)
        return accel, steer


#: The trackers by name (``tridentnet drive --controller``).
TRACKERS = ("pure_pursuit", "lqr")


def make_tracker(name: str, dt_s: float = 0.1, params: VehicleParams = PACIFICA) -> PurePursuit | LQRTracker:
    """A tracker by name: "pure_pursuit" or "lqr" (its gains for ``dt_s`` and ``params``' wheelbase)."""
    if name == "pure_pursuit":
        return PurePursuit()
    if name == "lqr":
        return LQRTracker(dt_s=dt_s, wheelbase_m=params.wheelbase_m)
    raise ValueError(f"unknown tracker {name!r} (choose from {', '.join(TRACKERS)})")


#: The default tracker.
DEFAULT_TRACKER = PurePursuit()
