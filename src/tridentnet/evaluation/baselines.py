"""Baselines evaluated beside the model on the same samples (pure numpy).

- **route following**: the OSM route as the vehicle sees it from its noisy GPS pose (the dataset's structured
  ``route_points``, previous and next rows joined, GPS ego frame, taken as the ego frame since that is all the
  vehicle knows), moved right by half a lane perpendicular to the route, entered at the ego's projection onto
  the nearest stretch that runs within 90° of the heading, then resampled every S metres by the ground truth's
  straight-line rule starting from the ego origin. A route that ends before H waypoints (the destination) is continued
  straight along its last segment; a sample without any valid route point falls back to constant heading.
- **constant heading**: straight ahead, waypoint i at (S·i, 0).
- **posterior best mode**: the model's mode with the largest posterior probability given the ground truth
  (an upper bound on what choosing among the K modes can reach); see :func:`select_modes`.
"""

from __future__ import annotations

import numpy as np

from tridentnet.data.waypoints import select_spaced
from tridentnet.errors import TridentnetError
from tridentnet.geometry.polyline import arc_length_m

#: Half of a 3.5 m lane: the default right-hand offset of route following from the OSM centre line.
DEFAULT_LANE_OFFSET_M = 1.75
#: Densification step of the ground truth's interpolation rule (reference: 0.2 m).
DEFAULT_STEP_M = 0.2
#: Route points: rows [0, 25) previous, [25, 50) next; columns x_m, y_m, valid, crossing, signal, stop.
N_PREVIOUS_ROUTE_POINTS = 25


def constant_heading(n_samples: int, horizon: int, spacing_m: float) -> np.ndarray:
    """Straight ahead every ``spacing_m``: (n_samples, H, 2) ego metres, waypoint i (1-based) at (S·i, 0)."""
    xy = np.zeros((horizon, 2))
    xy[:, 0] = spacing_m * np.arange(1, horizon + 1)
    return np.broadcast_to(xy, (n_samples, horizon, 2)).copy()


def densify_polyline(path_xy: np.ndarray, step_m: float = DEFAULT_STEP_M) -> np.ndarray:
    """Points every ``step_m`` of arc length along a polyline (M, 2), its last vertex included; (P, 2)."""
    path = np.asarray(path_xy, dtype=np.float64)
    s = arc_length_m(path)
    if s[-1] <= 0.0:
        return path[:1].copy()
    s_new = np.arange(0.0, s[-1], step_m)
    if s[-1] - s_new[-1] > 1e-9:
        s_new = np.append(s_new, s[-1])
    keep = np.concatenate([[True], np.diff(s) > 0.0])
    s_u, path_u = s[keep], path[keep]
    return np.stack([np.interp(s_new, s_u, path_u[:, 0]), np.interp(s_new, s_u, path_u[:, 1])], axis=1)


def resample_straight_line(
    path_xy: np.ndarray, start_xy: np.ndarray, spacing_m: float, n_points: int, step_m: float = DEFAULT_STEP_M
) -> np.ndarray:
    """The ground truth's interpolation rule (:func:`tridentnet.data.waypoints.select_spaced`) on a path.

    The path is densified every ``step_m``; walking it, a point is kept whenever it is at least ``spacing_m``
    (straight line) from the last kept one, which starts as ``start_xy``.

    Args:
        path_xy: (M, 2) polyline, metres, starting where the walk starts.
        start_xy: (2,) the first "last kept" point (the ego origin), metres.
        spacing_m: S, metres.
        n_points: H, the number of points to keep.
        step_m: densification step, metres.

    Returns:
        (H, 2) kept points, or (0, 2) if the path ends before H points are kept.
    """
    dense = np.concatenate([np.asarray(start_xy, dtype=np.float64)[None], densify_polyline(path_xy, step_m)])
    kept = select_spaced(dense, n_points, spacing_m)
    return np.zeros((0, 2)) if kept is None else dense[kept]


def offset_polyline_right(path_xy: np.ndarray, offset_m: float, max_miter: float = 2.0) -> np.ndarray:
    """Move a polyline (M ≥ 2, 2) ``offset_m`` to its right (negative: left), mitred at the vertices.

    Each segment moves along its right normal; interior vertices move along the bisector of their two
    segments' normals by offset / cos(half the turn), capped at ``max_miter`` · offset (sharp or U turns).
    """
    path = np.asarray(path_xy, dtype=np.float64)
    t = np.diff(path, axis=0)
    t = t / np.linalg.norm(t, axis=1, keepdims=True)
    n_seg = np.stack([t[:, 1], -t[:, 0]], axis=1)  # right normals, (M-1, 2)
    n_vert = np.empty_like(path)
    n_vert[0], n_vert[-1] = n_seg[0], n_seg[-1]
    if len(path) > 2:
        m = n_seg[:-1] + n_seg[1:]
        norm = np.linalg.norm(m, axis=1, keepdims=True)
        degenerate = norm[:, 0] < 1e-6
        m_hat = np.where(degenerate[:, None], n_seg[1:], m / np.maximum(norm, 1e-12))
        cos_half = np.sum(m_hat * n_seg[1:], axis=1, keepdims=True)
        scale = np.minimum(1.0 / np.maximum(cos_half, 1e-6), max_miter)
        n_vert[1:-1] = m_hat * scale
    return path + offset_m * n_vert


def _project_point(path: np.ndarray, point: np.ndarray, heading_xy: np.ndarray | None = None) -> tuple[int, np.ndarray]:
    """Nearest point of a polyline to ``point``: (segment index, the point (2,)).

    With ``heading_xy`` (2,), segments running within 90° of it are preferred (the nearest of those; the nearest
    of all only if none does), as the router snaps a pose with a heading: on an out-and-back route (a U-turn at a
    dead end) the vehicle is on the outbound leg, not on the return leg beside it.
    """
    a, b = path[:-1], path[1:]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    u = np.clip(np.sum((point - a) * ab, axis=1) / denom, 0.0, 1.0)
    proj = a + u[:, None] * ab
    dist = np.linalg.norm(proj - point, axis=1)
    if heading_xy is not None:
        agrees = ab @ np.asarray(heading_xy, dtype=np.float64) > 0.0
        if agrees.any():
            dist = np.where(agrees, dist, np.inf)
    j = int(np.argmin(dist))
    return j, proj[j]


def _route_polyline(route_points: np.ndarray) -> np.ndarray | None:
    """The route around the ego, (M, 2): its valid previous then next points, consecutive duplicates dropped."""
    pts = route_points[route_points[:, 2] > 0.5, :2].astype(np.float64)
    if len(pts) < 2:
        return None
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
    pts = pts[keep]
    return pts if len(pts) >= 2 else None


def route_following_one(
    route_points: np.ndarray,
    horizon: int,
    spacing_m: float,
    lane_offset_m: float = DEFAULT_LANE_OFFSET_M,
    step_m: float = DEFAULT_STEP_M,
) -> np.ndarray | None:
    """Route-following waypoints of one sample, (H, 2) ego metres, or None if it has no usable route.

    Args:
        route_points: (50, 6) structured route points (see ``route_points_ego``), GPS ego frame.
        horizon: H.
        spacing_m: S, metres.
        lane_offset_m: how far right of the route (OSM centre line) the vehicle drives, metres.
        step_m: densification step of the interpolation rule, metres.
    """
    path = _route_polyline(np.asarray(route_points, dtype=np.float64))
    if path is None:
        return None
    path = offset_polyline_right(path, lane_offset_m)
    origin = np.zeros(2)
    j, start = _project_point(path, origin, heading_xy=np.array([1.0, 0.0]))
    ahead = np.concatenate([start[None], path[j + 1 :]])
    tail = path[-1] - path[-2]
    tail /= np.linalg.norm(tail)
    ahead = np.concatenate([ahead, (ahead[-1] + tail * (horizon * spacing_m + 2.0 * spacing_m))[None]])
    out = resample_straight_line(ahead, origin, spacing_m, horizon, step_m)
    return out if len(out) == horizon else None


def route_following(
    route_points: np.ndarray,
    horizon: int,
    spacing_m: float,
    lane_offset_m: float = DEFAULT_LANE_OFFSET_M,
    step_m: float = DEFAULT_STEP_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Route following for a batch.

    Args:
        route_points: (N, 50, 6) structured route points, GPS ego frame.
        horizon, spacing_m, lane_offset_m, step_m: see :func:`route_following_one`.

    Returns:
        ``(xy, fell_back)``: (N, H, 2) ego metres, and (N,) bool, True where a sample had no usable route and
        got constant heading instead.
    """
    rp = np.asarray(route_points)
    if rp.ndim != 3 or rp.shape[-1] != 6:
        raise TridentnetError(f"route_points must have shape (N, 50, 6), got {rp.shape}")
    fallback = constant_heading(1, horizon, spacing_m)[0]
    out = np.empty((rp.shape[0], horizon, 2))
    fell_back = np.zeros(rp.shape[0], dtype=bool)
    for i in range(rp.shape[0]):
        xy = route_following_one(rp[i], horizon, spacing_m, lane_offset_m, step_m)
        if xy is None:
            xy, fell_back[i] = fallback, True
        out[i] = xy
    return out, fell_back


def select_modes(modes_xy: np.ndarray, probs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The most probable mode of each sample under ``probs``.

    Args:
        modes_xy: (N, K, H, 2) the K decoded modes, ego metres.
        probs: (N, K) any distribution over modes (the prior for the model, a posterior for the upper bound).

    Returns:
        ``(xy, index)``: (N, H, 2) and (N,) int.
    """
    k = np.argmax(np.asarray(probs), axis=1)
    return np.asarray(modes_xy)[np.arange(len(k)), k], k
