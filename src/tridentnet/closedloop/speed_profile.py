"""A speed profile for a spatial path: TridentNet's waypoints are S metres apart and carry no timing.

For a path (the vehicle's position followed by the plan's waypoints) with arc lengths s_i, the profile is the
classic forward/backward pass:

1. a limit at every node: ``v_i ≤ min(v_road, sqrt(a_lat,max / |κ_i|), cap_i)`` with κ_i the curvature of the
   circle through the node and its two neighbours (Menger curvature; 0 at the ends);
2. forward (acceleration): ``v_{i+1} ≤ sqrt(v_i² + 2 a_accel Δs_i)``, from ``v_0`` = the current speed;
3. backward (braking): ``v_i ≤ sqrt(v_{i+1}² + 2 a_brake Δs_i)``, from the end speed (free unless given).

The current speed is not capped by the curvature (the vehicle already has it); if it exceeds what the limits
ahead allow, the backward pass asks it to brake. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SpeedLimits:
    """Limits of the profile.

    Attributes:
        road_mps: the road's speed limit, m/s.
        lat_accel_mps2: largest lateral acceleration v²|κ|, m/s².
        accel_mps2: largest acceleration, m/s².
        brake_mps2: largest comfortable deceleration (positive), m/s².
    """

    road_mps: float = 8.0
    lat_accel_mps2: float = 2.0
    accel_mps2: float = 1.5
    brake_mps2: float = 2.0


#: The default limits.
DEFAULT_LIMITS = SpeedLimits()


def arc_lengths_m(path_xy_m: npt.ArrayLike) -> FloatArray:
    """Cumulative arc length (..., M) of polylines (..., M, 2), metres, starting at 0."""
    p = np.asarray(path_xy_m, dtype=np.float64)
    seg = np.linalg.norm(np.diff(p, axis=-2), axis=-1)
    return np.concatenate([np.zeros(p.shape[:-2] + (1,)), np.cumsum(seg, axis=-1)], axis=-1)


def menger_curvature_per_m(path_xy_m: npt.ArrayLike) -> FloatArray:
    """Unsigned curvature (..., M) at each node of polylines (..., M, 2): 1/radius of the circle through it and
    its two neighbours, 1/m; 0 at both ends and where two of the three points coincide."""
    p = np.asarray(path_xy_m, dtype=np.float64)
    k = np.zeros(p.shape[:-1])
    if p.shape[-2] < 3:
        return k
    a, b, c = p[..., :-2, :], p[..., 1:-1, :], p[..., 2:, :]
    ab, bc, ca = b - a, c - b, a - c
    cross = np.abs(ab[..., 0] * bc[..., 1] - ab[..., 1] * bc[..., 0])
    den = np.linalg.norm(ab, axis=-1) * np.linalg.norm(bc, axis=-1) * np.linalg.norm(ca, axis=-1)
    k[..., 1:-1] = np.where(den > 1e-12, 2.0 * cross / np.maximum(den, 1e-12), 0.0)
    return k


def speed_profile_mps(
    path_xy_m: npt.ArrayLike,
    v0_mps: npt.ArrayLike,
    limits: SpeedLimits = DEFAULT_LIMITS,
    cap_mps: npt.ArrayLike | None = None,
    v_end_mps: float | None = None,
) -> FloatArray:
    """Target speeds (..., M) at the nodes of paths (..., M, 2) that start at the vehicle.

    Args:
        path_xy_m: (..., M, 2) the vehicle's position then the waypoints, metres (any frame).
        v0_mps: (...) the current speed, m/s.
        limits: road, lateral, acceleration and braking limits.
        cap_mps: optional (..., M) extra per-node caps, m/s (e.g. a stop).
        v_end_mps: speed required at the last node (None: free).

    Returns:
        (..., M) speeds, m/s; element 0 is the speed to have now: ``v0_mps``, or less where the limits ahead
        cannot be met by braking from it at ``brake_mps2``.
    """
    p = np.asarray(path_xy_m, dtype=np.float64)
    s = arc_lengths_m(p)
    ds = np.diff(s, axis=-1)
    kappa = menger_curvature_per_m(p)
    with np.errstate(divide="ignore"):
        v_lim = np.minimum(limits.road_mps, np.sqrt(limits.lat_accel_mps2 / np.maximum(kappa, 1e-9)))
    if cap_mps is not None:
        v_lim = np.minimum(v_lim, np.asarray(cap_mps, dtype=np.float64))
    v = np.array(np.broadcast_to(v_lim, p.shape[:-1]), dtype=np.float64)
    v[..., 0] = np.asarray(v0_mps, dtype=np.float64)
    if v_end_mps is not None:
        v[..., -1] = np.minimum(v[..., -1], v_end_mps)
    m = v.shape[-1]
    if v.ndim == 1:  # one path: the same passes in plain floats (much faster than 0-d numpy steps)
        vl, dl = v.tolist(), ds.tolist()
        a2, b2 = 2.0 * limits.accel_mps2, 2.0 * limits.brake_mps2
        for i in range(m - 1):
            vl[i + 1] = min(vl[i + 1], (vl[i] * vl[i] + a2 * dl[i]) ** 0.5)
        for i in range(m - 2, -1, -1):
            vl[i] = min(vl[i], (vl[i + 1] * vl[i + 1] + b2 * dl[i]) ** 0.5)
        return np.asarray(vl)
    for i in range(m - 1):
        v[..., i + 1] = np.minimum(v[..., i + 1], np.sqrt(v[..., i] ** 2 + 2.0 * limits.accel_mps2 * ds[..., i]))
    for i in range(m - 2, -1, -1):
        v[..., i] = np.minimum(v[..., i], np.sqrt(v[..., i + 1] ** 2 + 2.0 * limits.brake_mps2 * ds[..., i]))
    return v
