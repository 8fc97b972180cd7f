"""Vehicle dynamics shared by every drive generator: smooth paths, speed profiles, GPS/IMU-grade noise.

Everything here works in the local frame (x east, y north, metres; yaw CCW from east, radians). A drive is
made in three steps::

    path_xy_m = smooth_path(polyline_xy_m, min_radius_m=6.0)        # dense, tangent-continuous, 0.2 m apart
    t_s, xy_m, yaw_rad, speed_mps = drive_along_path(path_xy_m, rng, stops=[120.0])
    gps_xy_m, gps_yaw_rad = gps_noise(xy_m, yaw_rad, rng)

The speed profile is the classic forward/backward pass: the speed at arc length s is limited by the
curvature (``v² |κ| ≤ a_lat_max``), by ``v_max`` and by the longitudinal acceleration (``|dv/dt| ≤ a_lon_max``
in both directions), is zero at every stop and at both ends, and the vehicle waits ``stop_duration_s`` at each
stop. GPS error is a first-order Gauss–Markov process (exponentially correlated, time constant ``tau_s``): it
drifts slowly over tens of seconds, as the fused GPS/IMU pose of a real car does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.signal import lfilter

from tridentnet.geometry.polyline import arc_length_m

FloatArray = npt.NDArray[np.float64]

#: Turns sharper than this (radians) are treated as this when filleting (a reversal has no tangent arc).
_MAX_FILLET_TURN_RAD = np.deg2rad(170.0)


def resample_polyline(path_xy_m: npt.ArrayLike, spacing_m: float) -> FloatArray:
    """Points (K, 2) at equal arc-length spacing (the last one exactly at the end) along a polyline (M, 2)."""
    p = _dedupe(np.asarray(path_xy_m, dtype=np.float64))
    s = arc_length_m(p)
    if len(p) < 2 or s[-1] <= 0.0:
        return p[:1].copy()
    n = max(int(np.ceil(s[-1] / spacing_m)), 1)
    s_new = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(s_new, s, p[:, 0]), np.interp(s_new, s, p[:, 1])])


def heading_rad(path_xy_m: npt.ArrayLike) -> FloatArray:
    """Unwrapped tangent heading (M,) of a dense path (M, 2), radians CCW from east (central differences)."""
    p = np.asarray(path_xy_m, dtype=np.float64)
    if len(p) < 2:
        return np.zeros(len(p))
    d = np.gradient(p, axis=0)
    return np.unwrap(np.arctan2(d[:, 1], d[:, 0]))


def curvature_per_m(path_xy_m: npt.ArrayLike, window_m: float = 1.0) -> FloatArray:
    """Signed curvature κ (M,) in 1/m (positive = turning left) of a dense path (M, 2).

    Computed as the heading change over a window of about ``window_m`` centred on each point, which keeps
    the estimate stable on paths sampled every few decimetres.
    """
    p = np.asarray(path_xy_m, dtype=np.float64)
    m = len(p)
    if m < 3:
        return np.zeros(m)
    s = arc_length_m(p)
    psi = heading_rad(p)
    ds = max(float(np.median(np.diff(s))), 1e-6)
    k = max(int(round(0.5 * window_m / ds)), 1)
    lo = np.clip(np.arange(m) - k, 0, m - 1)
    hi = np.clip(np.arange(m) + k, 0, m - 1)
    span = s[hi] - s[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(span > 0, (psi[hi] - psi[lo]) / span, 0.0)
    return kappa


def smooth_path(
    points_xy_m: npt.ArrayLike, spacing_m: float = 0.2, min_radius_m: float = 6.0, max_cutback_share: float = 0.5
) -> FloatArray:
    """A polyline's corners rounded by tangent circular arcs, resampled densely.

    Each corner of turn angle θ is replaced by an arc of radius ``min_radius_m`` tangent to both segments
    (cut back ``R tan(θ/2)`` along each); where a segment is too short for that, the cut-back is limited to
    ``max_cutback_share`` of it (half: room for the corner at its other end) and the arc is correspondingly
    tighter. Dense inputs (already smooth curves) pass through unchanged up to resampling.

    Args:
        points_xy_m: (M, 2) polyline, local metres.
        spacing_m: spacing of the output points, metres.
        min_radius_m: corner radius, metres.
        max_cutback_share: the share of a segment one corner's arc may use (0.5; up to 1 for a single corner).

    Returns:
        (K, 2) dense path, local metres, first and last points equal to the input's.
    """
    p = _dedupe(np.asarray(points_xy_m, dtype=np.float64))
    if len(p) < 3:
        return resample_polyline(p, spacing_m)
    seg = np.diff(p, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    u = seg / seg_len[:, None]
    out: list[FloatArray] = [p[:1]]
    # How much of each segment's length is still free at its start (the previous corner may have used some).
    for i in range(1, len(p) - 1):
        u_in, u_out = u[i - 1], u[i]
        cross = u_in[0] * u_out[1] - u_in[1] * u_out[0]
        dot = float(np.clip(u_in @ u_out, -1.0, 1.0))
        theta = min(float(np.arccos(dot)), _MAX_FILLET_TURN_RAD)
        if theta < 1e-3:
            out.append(p[i : i + 1])
            continue
        d = min(min_radius_m * np.tan(theta / 2.0), max_cutback_share * seg_len[i - 1], max_cutback_share * seg_len[i])
        r = d / np.tan(theta / 2.0)
        a = p[i] - d * u_in
        left = 1.0 if cross > 0 else -1.0
        normal = np.array([-u_in[1], u_in[0]]) * left
        centre = a + r * normal
        phi0 = np.arctan2(a[1] - centre[1], a[0] - centre[0])
        n_arc = max(int(np.ceil(r * theta / (0.5 * spacing_m))), 2)
        phi = phi0 + left * np.linspace(0.0, theta, n_arc + 1)
        out.append(centre + r * np.column_stack([np.cos(phi), np.sin(phi)]))
    out.append(p[-1:])
    return resample_polyline(np.concatenate(out), spacing_m)


def speed_limits_mps(
    path_xy_m: FloatArray, v_max_mps: float, a_lat_max_mps2: float, window_m: float = 2.0
) -> FloatArray:
    """The curvature speed limit (M,) along a dense path: min(v_max, sqrt(a_lat / |κ|))."""
    kappa = np.abs(curvature_per_m(path_xy_m, window_m))
    with np.errstate(divide="ignore"):
        v = np.minimum(v_max_mps, np.sqrt(a_lat_max_mps2 / np.maximum(kappa, 1e-9)))
    return v


def drive_along_path(
    path_xy_m: np.ndarray,
    rng: np.random.Generator,
    hz: float = 10.0,
    v_max_mps: float = 8.0,
    a_lat_max_mps2: float = 2.0,
    a_lon_max_mps2: float = 1.5,
    stops: Sequence[float] = (),
    stop_duration_s: float = 3.0,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Drive a dense smooth path: a trajectory sampled at ``hz`` that starts and ends at rest.

    The driver's style is drawn from ``rng``: a cruise speed of 85–100 % of ``v_max_mps`` and a lateral
    comfort limit of 80–100 % of ``a_lat_max_mps2``; all limits hold exactly at the path nodes.

    Args:
        path_xy_m: (M, 2) dense smooth path (e.g. from :func:`smooth_path`), local metres.
        rng: random generator (driver style).
        hz: output rate, Hz.
        v_max_mps: speed limit, m/s.
        a_lat_max_mps2: lateral acceleration limit, m/s².
        a_lon_max_mps2: longitudinal acceleration / deceleration limit, m/s².
        stops: arc lengths (m, from the path's start) where the vehicle comes to a halt.
        stop_duration_s: how long it waits at each stop, seconds.

    Returns:
        ``t_s`` (N,) seconds from 0; ``xy_m`` (N, 2) local metres; ``yaw_rad`` (N,) CCW from east, unwrapped
        along the path; ``speed_mps`` (N,) m/s, 0 at the first and last sample.
    """
    p = _dedupe(np.asarray(path_xy_m, dtype=np.float64))
    if len(p) < 2:
        raise ValueError("drive_along_path needs a path with at least two distinct points")
    v_cruise = v_max_mps * float(rng.uniform(0.85, 1.0))
    a_lat = a_lat_max_mps2 * float(rng.uniform(0.8, 1.0))
    s = arc_length_m(p)
    v_lim = speed_limits_mps(p, v_cruise, a_lat)
    v_lim[0] = v_lim[-1] = 0.0
    stop_idx = sorted({int(np.clip(np.searchsorted(s, st), 1, len(s) - 2)) for st in stops if 0.0 < st < s[-1]})
    v_lim[stop_idx] = 0.0
    ds = np.diff(s)
    v = v_lim.copy()
    for i in range(len(v) - 1):  # forward pass: acceleration limit
        v[i + 1] = min(v[i + 1], np.sqrt(v[i] ** 2 + 2.0 * a_lon_max_mps2 * ds[i]))
    for i in range(len(v) - 2, -1, -1):  # backward pass: deceleration limit
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * a_lon_max_mps2 * ds[i]))
    # Constant acceleration between nodes: dt = 2 ds / (v_i + v_{i+1}).
    v_pair = v[:-1] + v[1:]
    dt = np.where(v_pair > 1e-9, 2.0 * ds / np.maximum(v_pair, 1e-9), 0.0)
    t_node = np.concatenate([[0.0], np.cumsum(dt)])
    # Waits: every node from a stop onwards is shifted by the stop's duration; the stop node is duplicated.
    shift = np.zeros(len(s))
    for i in stop_idx:
        shift[i:] += stop_duration_s
    t_arr = t_node + shift
    # (time, s, v) knots: every node at its (shifted) time; a stop node is its departure, and gets an extra
    # knot, its arrival, stop_duration_s earlier at the same place.
    knots_t, knots_s, knots_v = [t_arr.copy()], [s.copy()], [v.copy()]
    if stop_idx:
        idx = np.array(stop_idx, dtype=np.int64)
        knots_t.append(t_arr[idx] - stop_duration_s)
        knots_s.append(s[idx])
        knots_v.append(np.zeros(len(idx)))
    kt = np.concatenate(knots_t)
    ks = np.concatenate(knots_s)
    kv = np.concatenate(knots_v)
    order = np.lexsort((ks, kt))
    kt, ks, kv = kt[order], ks[order], kv[order]
    n = int(np.ceil(kt[-1] * hz)) + 1
    t_out = np.arange(n, dtype=np.float64) / hz
    # Position: constant acceleration within each knot interval gives s(t) exactly; integrate it.
    j = np.clip(np.searchsorted(kt, t_out, side="right") - 1, 0, len(kt) - 2)
    tau = np.clip(t_out - kt[j], 0.0, None)
    span = kt[j + 1] - kt[j]
    with np.errstate(divide="ignore", invalid="ignore"):
        acc = np.where(span > 1e-12, (kv[j + 1] - kv[j]) / np.maximum(span, 1e-12), 0.0)
    tau = np.minimum(tau, span)
    s_out = np.minimum(ks[j] + kv[j] * tau + 0.5 * acc * tau**2, s[-1])
    s_out = np.maximum.accumulate(s_out)
    v_out = np.clip(kv[j] + acc * tau, 0.0, None)
    v_out[t_out >= kt[-1]] = 0.0
    s_out[t_out >= kt[-1]] = s[-1]
    v_out[0] = 0.0
    xy = np.column_stack([np.interp(s_out, s, p[:, 0]), np.interp(s_out, s, p[:, 1])])
    yaw = np.interp(s_out, s, heading_rad(p))
    return t_out, xy, yaw, v_out


def gps_noise(
    xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    rng: np.random.Generator,
    hz: float = 10.0,
    sigma_m: float | None = None,
    tau_s: float = 30.0,
    yaw_sigma_rad: float = 0.03,
) -> tuple[FloatArray, FloatArray]:
    """GPS/IMU-grade poses: the precise ones plus slowly drifting first-order Gauss–Markov errors.

    The position error e follows ``e[k+1] = φ e[k] + sqrt(1 - φ²) σ w[k]`` per axis with ``φ = exp(-1/(hz τ))``
    and w standard normal, started from its stationary distribution; the heading error likewise. ``sigma_m``
    is the RMS of the 2-D error magnitude (each axis has σ = sigma_m / √2); None draws it from
    U(1.2, 2.5) m per drive, so that drives range over the 1–3 m of a real GPS/IMU fusion.

    Args:
        xy_m: (N, 2) precise positions, local metres.
        yaw_rad: (N,) precise yaw, radians.
        rng: random generator.
        hz: sample rate of the poses, Hz.
        sigma_m: RMS 2-D position error, metres (None: drawn).
        tau_s: correlation time of the errors, seconds.
        yaw_sigma_rad: standard deviation of the heading error, radians.

    Returns:
        ``gps_xy_m`` (N, 2) local metres and ``gps_yaw_rad`` (N,) radians.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    n = len(xy)
    if sigma_m is None:
        sigma_m = float(rng.uniform(1.2, 2.5))
    phi = float(np.exp(-1.0 / (hz * tau_s)))
    sig = np.array([sigma_m / np.sqrt(2.0), sigma_m / np.sqrt(2.0), yaw_sigma_rad])
    w = rng.standard_normal((n, 3))
    drive = w * (np.sqrt(1.0 - phi * phi) * sig)
    if n:
        drive[0] = sig * w[0]  # stationary start
    e = lfilter([1.0], [1.0, -phi], drive, axis=0)
    return xy + e[:, :2], yaw + e[:, 2]


def _dedupe(p: FloatArray, eps: float = 1e-9) -> FloatArray:
    """Drop consecutive duplicate points of a polyline (M, 2)."""
    if len(p) < 2:
        return p
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > eps])
    return p[keep]
