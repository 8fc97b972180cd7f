"""The structured global plan: route points around the ego at fixed spacing, in the ego frame, with node flags."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from tridentnet.batch import ROUTE_POINT_COLUMNS  # noqa: F401  (the columns of route_points_ego, defined once)
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan.osm_reader import CROSSING, SIGNAL, STOP
from tridentnet.globalplan.routing import Route


def route_points_ego(
    route: Route, pose: Pose2, n_each: int, spacing_m: float, progress_m: float | None = None
) -> npt.NDArray[np.float32]:
    """Route points behind and ahead of the ego, in the ego frame.

    With s0 the arc length of the pose's projection onto the route, the rows are the points at
    s0 - n_each·spacing, …, s0 - spacing (previous, oldest first) and then s0, s0 + spacing, …,
    s0 + (n_each - 1)·spacing (next). A point beyond either end of the route is all zeros (valid 0). A point's
    crossing / signal / stop flag is 1 when a route node with that tag lies within half a spacing of it.

    Args:
        route: the route (local frame).
        pose: ego pose in the local frame.
        n_each: points on each side.
        spacing_m: spacing along the route, metres.
        progress_m: the ego's arc length along the route if known; otherwise the nearest projection.

    Returns:
        (2 * n_each, 6) float32; columns x_m, y_m (ego frame: x forward, y left, metres), valid, crossing,
        signal, stop.
    """
    s0 = route.project(pose.xy)[0] if progress_m is None else float(progress_m)
    k = np.concatenate([np.arange(-n_each, 0), np.arange(0, n_each)]).astype(np.float64)
    s = s0 + k * spacing_m
    total = float(route.cumulative_m[-1])
    valid = (s >= -1e-9) & (s <= total + 1e-9)
    out = np.zeros((2 * n_each, 6), dtype=np.float32)
    xy_ego = pose.to_body(route.points_at(s))
    out[:, 0:2] = np.where(valid[:, None], xy_ego, 0.0)
    out[:, 2] = valid
    half = spacing_m / 2.0
    for col, bit in ((3, CROSSING), (4, SIGNAL), (5, STOP)):
        s_nodes = route.cumulative_m[(route.polyline_flags & bit) != 0]
        if len(s_nodes):
            lo = np.searchsorted(s_nodes, s - half, side="left")
            hi = np.searchsorted(s_nodes, s + half, side="right")
            out[:, col] = (hi > lo) & valid
    return out
