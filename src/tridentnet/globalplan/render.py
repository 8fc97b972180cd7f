"""The ego-centric global-plan image (paper §3.2): nearby roads white, the route ahead green, heading up.

Road segments are kept in the local frame with a KD-tree over ≤ 10 m pieces; a frame transforms only the pieces
near the window and draws them with ``cv2.polylines`` (8-connected, no anti-aliasing).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2, pixel_from_ego_matrix
from tridentnet.globalplan.road_graph import RoadGraph
from tridentnet.globalplan.routing import Route

#: Pixel codes of :meth:`GlobalPlanRenderer.render_codes`.
BACKGROUND, ROAD, ROUTE = 0, 1, 2
#: RGB colour of each code in :meth:`GlobalPlanRenderer.render`.
PALETTE_RGB = np.array([[0, 0, 0], [255, 255, 255], [0, 255, 0]], dtype=np.uint8)
_SHIFT = 4  # cv2 fixed-point fractional bits: sub-pixel placement without anti-aliasing
_PIECE_M = 10.0


class GlobalPlanRenderer:
    """Renders global-plan images of one road graph.

    Args:
        graph: the road graph.
        size_px: image side (square), pixels.
        resolution_m_per_px: metres per pixel.
        road_thickness_px: road line thickness, pixels.
        route_thickness_px: route line thickness, pixels.
        ego_pixel_uv: (column, row) of the ego origin; None → (size_px // 2, size_px // 2).
    """

    def __init__(
        self,
        graph: RoadGraph,
        size_px: int,
        resolution_m_per_px: float,
        road_thickness_px: int = 8,
        route_thickness_px: int = 8,
        ego_pixel_uv: tuple[float, float] | None = None,
    ) -> None:
        if size_px <= 0 or resolution_m_per_px <= 0 or road_thickness_px <= 0 or route_thickness_px <= 0:
            raise TridentnetError(
                f"global plan: size ({size_px}), resolution ({resolution_m_per_px}) and thicknesses "
                f"({road_thickness_px}, {route_thickness_px}) must be positive"
            )
        self.graph = graph
        self.size_px = int(size_px)
        self.resolution_m_per_px = float(resolution_m_per_px)
        self.road_thickness_px = int(road_thickness_px)
        self.route_thickness_px = int(route_thickness_px)
        half = self.size_px // 2
        self.ego_pixel_uv = (float(half), float(half)) if ego_pixel_uv is None else tuple(map(float, ego_pixel_uv))
        self._pixel_from_ego = pixel_from_ego_matrix(self.resolution_m_per_px, self.ego_pixel_uv)
        # Pieces of road segments (each road piece once), ≤ 10 m, local frame.
        phys = graph.physical_edges()
        starts, stops = graph.edge_point_offsets[phys], graph.edge_point_offsets[phys + 1]
        nseg = stops - starts - 1
        first = np.repeat(starts - np.concatenate([[0], np.cumsum(nseg)[:-1]]), nseg) + np.arange(nseg.sum())
        a, b = graph.point_xy_m[first], graph.point_xy_m[first + 1]
        length = np.hypot(*(b - a).T)
        npieces = np.maximum(1, np.ceil(length / _PIECE_M).astype(np.int64))
        seg = np.repeat(np.arange(len(a)), npieces)
        k = np.arange(npieces.sum()) - np.repeat(np.cumsum(npieces) - npieces, npieces)
        t0, t1 = k / npieces[seg], (k + 1) / npieces[seg]
        d = (b - a)[seg]
        self._piece_ab = np.stack([a[seg] + t0[:, None] * d, a[seg] + t1[:, None] * d], axis=1)  # (Q, 2, 2)
        self._tree = cKDTree(self._piece_ab.mean(axis=1)) if len(seg) else None
        # Radius around the ego that covers the window (+ half a piece + the line thickness).
        u0, v0 = self.ego_pixel_uv
        corners = np.array([[0, 0], [self.size_px, 0], [0, self.size_px], [self.size_px, self.size_px]], float)
        far_px = float(np.max(np.hypot(corners[:, 0] - u0, corners[:, 1] - v0)))
        self._query_radius_m = (far_px + max(road_thickness_px, route_thickness_px)) * self.resolution_m_per_px
        self._query_radius_m += _PIECE_M / 2.0 + 1.0

    def pixel_from_local(self, pose: Pose2) -> npt.NDArray[np.float64]:
        """3×3 ``pixel_from_local`` for an ego at ``pose`` (local frame)."""
        return self._pixel_from_ego @ pose.inverse_matrix()

    def _to_fixed(self, m: npt.NDArray[np.float64], pts: npt.NDArray[np.float64]) -> npt.NDArray[np.int32]:
        uv = pts @ m[:2, :2].T + m[:2, 2]
        lim = 1 << (30 - _SHIFT)
        return np.clip(np.rint(uv * (1 << _SHIFT)), -lim, lim).astype(np.int32)

    def route_ahead(self, pose: Pose2, route: Route, progress_m: float | None = None) -> npt.NDArray[np.float64]:
        """(k, 2) part of the route polyline ahead of the ego's projection onto it, local metres.

        It starts half a route thickness ahead of the projection: the round end of the drawn line then reaches
        back exactly to the ego, and no route pixel lies behind it.

        Args:
            pose: ego pose in the local frame.
            route: the route.
            progress_m: the ego's arc length along the route if known (e.g. from a
                :class:`~tridentnet.globalplan.replan.Replanner`); otherwise the nearest projection is used.
        """
        s0 = route.project(pose.xy)[0] if progress_m is None else float(progress_m)
        # start half a line thickness ahead, so the round cap of the thick line ends at the ego, not behind it
        s0 += 0.5 * self.route_thickness_px * self.resolution_m_per_px
        cum = route.cumulative_m
        if s0 >= cum[-1]:
            return route.polyline_local_m[-1:]
        i = int(np.searchsorted(cum, s0, side="right"))
        return np.concatenate([route.points_at(s0)[None, :], route.polyline_local_m[i:]])

    def render_codes(
        self, pose: Pose2, route: Route | None = None, progress_m: float | None = None
    ) -> npt.NDArray[np.uint8]:
        """(size, size) uint8 image: 0 background, 1 road, 2 route ahead of the ego (heading up).

        Args:
            pose: ego pose in the local frame (x, y metres; yaw radians CCW from east).
            route: the route to draw ahead of the ego, or None for roads only.
            progress_m: optional arc length of the ego along ``route`` (see :meth:`route_ahead`).
        """
        img = np.zeros((self.size_px, self.size_px), dtype=np.uint8)
        m = self.pixel_from_local(pose)
        if self._tree is not None:
            idx = self._tree.query_ball_point(pose.xy, self._query_radius_m)
            if idx:
                pts = self._to_fixed(m, self._piece_ab[np.asarray(idx, dtype=np.int64)])
                cv2.polylines(img, pts, False, ROAD, self.road_thickness_px, cv2.LINE_8, _SHIFT)
        if route is not None and len(route.polyline_local_m):
            ahead = self.route_ahead(pose, route, progress_m)
            if len(ahead) >= 2:
                pts = [self._to_fixed(m, ahead)]
                cv2.polylines(img, pts, False, ROUTE, self.route_thickness_px, cv2.LINE_8, _SHIFT)
        return img

    def render(self, pose: Pose2, route: Route | None = None, progress_m: float | None = None) -> npt.NDArray[np.uint8]:
        """(size, size, 3) uint8 RGB image: black background, white (255, 255, 255) roads, green (0, 255, 0) route."""
        return PALETTE_RGB[self.render_codes(pose, route, progress_m)]

    @property
    def window_m(self) -> float:
        """Side of the square window, metres."""
        return self.size_px * self.resolution_m_per_px

    def __repr__(self) -> str:
        return (
            f"GlobalPlanRenderer(size_px={self.size_px}, resolution_m_per_px={self.resolution_m_per_px}, "
            f"road_thickness_px={self.road_thickness_px}, ego_pixel_uv={self.ego_pixel_uv})"
        )


def codes_to_rgb(codes: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """(…, H, W) codes 0/1/2 → (…, H, W, 3) RGB with :data:`PALETTE_RGB`."""
    return PALETTE_RGB[codes]
