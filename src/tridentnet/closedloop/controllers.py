"""Trackers: a path with target speeds in, acceleration and steering commands out.

:class:`PurePursuit` (the default) is Autoware's simple pure pursuit: the vehicle's projection onto the path,
a lookahead point ``ℓ = k·v + ℓ0`` further along it (capped inside the plan: never beyond its last waypoint),
the steering that puts the rear axle on the circle through that point, ``δ = atan2(2 L sin α, ℓ)`` with α
the point's bearing from the heading and ℓ its distance, and a proportional speed loop
``a = k_v (v_ref − v)`` on the profile's speed a short preview ahead (the preview makes up for the 0.2 s
acceleration lag). Vectorised over any leading batch shape. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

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


#: The default tracker.
DEFAULT_TRACKER = PurePursuit()
