"""Replanning as the vehicle moves: track progress along the current route cheaply, reroute when off it."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan.routing import Route, Router


class Replanner:
    """Keeps a route to a fixed goal up to date for a moving vehicle.

    Each :meth:`update` projects the pose onto the current route only within ``search_window_m`` of the last
    progress (a few vector operations); when the pose is farther than ``max_deviation_m`` from the route, a new
    route is computed from the pose (with its heading).

    Args:
        router: the router of the road graph.
        goal_xy_m: (2,) goal, local metres.
        max_deviation_m: distance from the route (metres) beyond which the route is recomputed.
        search_window_m: half-width (metres along the route) of the progress search window.

    Attributes:
        route: the current route (None before the first update).
        progress_m: the vehicle's arc length along ``route``.
        n_replans: how many routes have been computed.
        replanned: whether the last update computed a new route.
    """

    def __init__(
        self, router: Router, goal_xy_m: npt.ArrayLike, max_deviation_m: float = 15.0, search_window_m: float = 60.0
    ) -> None:
        if max_deviation_m <= 0 or search_window_m <= 0:
            raise TridentnetError(
                f"replanner: max deviation ({max_deviation_m}) and search window ({search_window_m}) must be positive"
            )
        self.router = router
        self.goal_xy_m = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
        self.max_deviation_m = float(max_deviation_m)
        self.search_window_m = float(search_window_m)
        self.route: Route | None = None
        self.progress_m = 0.0
        self.deviation_m = 0.0
        self.n_replans = 0
        self.replanned = False

    def _reroute(self, pose: Pose2) -> Route:
        self.route = self.router.route(pose.xy, self.goal_xy_m, pose.yaw)
        self.n_replans += 1
        self.replanned = True
        self.progress_m, self.deviation_m = self.route.project(pose.xy, 0.0, self.search_window_m)
        return self.route

    def update(self, pose: Pose2) -> Route:
        """Advance along the current route, or reroute from ``pose`` when it left the route.

        Args:
            pose: vehicle pose in the local frame.

        Returns:
            The current route; ``self.progress_m`` is the pose's arc length along it.
        """
        self.replanned = False
        if self.route is None:
            return self._reroute(pose)
        s, d = self.route.project(pose.xy, self.progress_m, self.search_window_m)
        if d > self.max_deviation_m:
            return self._reroute(pose)
        self.progress_m, self.deviation_m = max(s, self.progress_m - self.search_window_m), d
        return self.route

    @property
    def remaining_m(self) -> float:
        """Route length still ahead of the vehicle, metres."""
        return 0.0 if self.route is None else max(0.0, float(self.route.cumulative_m[-1]) - self.progress_m)
