"""Ground-truth waypoints: the reference's interpolation rule (``../shared/docs/reference.md`` §2).

For a frame i of a drive:

1. densify the future poses to ``step_m`` = 0.2 m spacing along the path (linear in x, y and unwrapped yaw
   between consecutive logged poses), from the current pose up to ``lookahead_m`` = 60 m ahead;
2. walk the densified points and keep one whenever it is ≥ S metres (straight line) from the last kept one,
   the first measured from the current pose, until H points are kept (≥ means ≥ S − 1e-9 m, a float
   tolerance);
3. a frame with fewer than H kept points has no sample (``None``);
4. transform the kept points into the ego frame of the current precise pose (x forward, y left, metres).

Densification samples the path at arc lengths ``s_i + k·step_m`` (k = 0, 1, …), ``s`` being the cumulative
path length of the drive's positions; this is the same polyline the reference densifies segment by segment.
"""

from __future__ import annotations

import numpy as np

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.geometry.se2 import Pose2

DENSIFY_STEP_M = 0.2
LOOKAHEAD_M = 60.0
#: float tolerance of the ≥ S test (metres): points 0.2 m apart on a line are S apart up to rounding.
SPACING_TOLERANCE_M = 1e-9


class DriveFuture:
    """The densified future of every frame of one drive.

    Args:
        xy_local_m: (N, 2) precise positions, local frame, metres.
        yaw_rad: (N,) precise yaw, radians.
        step_m: densification spacing along the path, metres.
        lookahead_m: how far ahead the future is densified, metres.
    """

    def __init__(
        self,
        xy_local_m: np.ndarray,
        yaw_rad: np.ndarray,
        step_m: float = DENSIFY_STEP_M,
        lookahead_m: float = LOOKAHEAD_M,
    ) -> None:
        self.xy_local_m = np.asarray(xy_local_m, dtype=np.float64)
        self.yaw_unwrapped_rad = np.unwrap(np.asarray(yaw_rad, dtype=np.float64))
        self.s_m = arc_length_m(self.xy_local_m)
        self.step_m = float(step_m)
        self.lookahead_m = float(lookahead_m)
        self._k = np.arange(int(np.floor(self.lookahead_m / self.step_m + 1e-9)) + 1) * self.step_m

    def __len__(self) -> int:
        return len(self.s_m)

    def remaining_m(self) -> np.ndarray:
        """(N,) path length from each frame to the end of the drive, metres."""
        return self.s_m[-1] - self.s_m

    def densified(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Densified future of frame ``i``: arc length from the frame (M,) m, xy (M, 2) local m, yaw (M,) rad.

        The first point is the current pose; points stop at ``lookahead_m`` or at the end of the drive.
        """
        s = self.s_m[i] + self._k
        s = s[s <= self.s_m[-1] + 1e-9]
        # Logged frames from i to the first one past the look-ahead (s is non-decreasing; a repeated s
        # means a stopped vehicle, i.e. the same position, so np.interp's choice among them is immaterial).
        j_end = min(int(np.searchsorted(self.s_m, self.s_m[i] + self.lookahead_m, side="right")) + 1, len(self.s_m))
        s_tail = self.s_m[i:j_end]
        x = np.interp(s, s_tail, self.xy_local_m[i:j_end, 0])
        y = np.interp(s, s_tail, self.xy_local_m[i:j_end, 1])
        yaw = np.interp(s, s_tail, self.yaw_unwrapped_rad[i:j_end])
        x[0], y[0], yaw[0] = self.xy_local_m[i, 0], self.xy_local_m[i, 1], self.yaw_unwrapped_rad[i]
        return s - self.s_m[i], np.column_stack([x, y]), yaw

    def waypoints(self, i: int, horizon: int, spacing_m: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Ground-truth waypoints of frame ``i`` by the rule of this module.

        Returns:
            ``(xy_ego_m, kept_index)``: waypoints (H, 2) float64 in the ego frame of frame i (x forward,
            y left, metres) and the indices (H,) of the kept points in :meth:`densified`'s arrays; or
            None when fewer than ``horizon`` points can be kept.
        """
        s_rel, xy, yaw = self.densified(i)
        kept = select_spaced(xy, horizon, spacing_m)
        if kept is None:
            return None
        pose = Pose2(float(self.xy_local_m[i, 0]), float(self.xy_local_m[i, 1]), float(self.yaw_unwrapped_rad[i]))
        return pose.to_body(xy[kept]), kept


def select_spaced(points_m: np.ndarray, horizon: int, spacing_m: float) -> np.ndarray | None:
    """Greedy walk of the rule: indices (H,) of points each ≥ ``spacing_m`` from the previous kept one.

    Args:
        points_m: (M, 2) densified points, metres; ``points_m[0]`` is the current pose (the first
            reference, never kept itself).
        horizon: H, the number of points to keep.
        spacing_m: S, the minimum straight-line distance to the previously kept point, metres.

    Returns:
        (H,) int64 indices into ``points_m``, increasing; None if fewer than H can be kept.
    """
    kept = np.empty(horizon, dtype=np.int64)
    last = 0
    s2 = (spacing_m - SPACING_TOLERANCE_M) ** 2
    for h in range(horizon):
        d2 = np.sum((points_m[last + 1 :] - points_m[last]) ** 2, axis=1)
        hit = np.flatnonzero(d2 >= s2)
        if len(hit) == 0:
            return None
        last = last + 1 + int(hit[0])
        kept[h] = last
    return kept


def waypoints_ego(
    xy_local_m: np.ndarray,
    yaw_rad: np.ndarray,
    i: int,
    horizon: int,
    spacing_m: float,
    step_m: float = DENSIFY_STEP_M,
    lookahead_m: float = LOOKAHEAD_M,
) -> np.ndarray | None:
    """One-frame convenience: the (H, 2) ego-frame waypoints of frame ``i`` of a drive, or None."""
    out = DriveFuture(xy_local_m, yaw_rad, step_m, lookahead_m).waypoints(i, horizon, spacing_m)
    return None if out is None else out[0]
