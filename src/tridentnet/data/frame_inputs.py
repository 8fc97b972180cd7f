"""The model's inputs for one frame of a drive, made the same way for training data and for online use.

:class:`FrameInputs` follows one drive towards its destination: for each (precise pose, GPS pose) it crops the
semantic map at the precise pose and renders the global plan and the structured route points from the GPS pose,
with a route kept up to date by :class:`tridentnet.globalplan.Replanner`. The dataset builder and
:class:`tridentnet.inference.OnlinePlanner` both use it, so a deployed model sees exactly what it was trained on.

If routing fails (e.g. the GPS pose is farther than the snap radius from every road), the plan shows the roads
only, the route points are all invalid (zeros), and routing is retried ``retry_frames`` frames later.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from tridentnet.batch import ROUTE_POINT_COLUMNS
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.input_spec import InputSpec
from tridentnet.scene.crop import crop_ego_centric
from tridentnet.scene.semantic_map import SemanticMap

if TYPE_CHECKING:
    from tridentnet.globalplan import GlobalPlanRenderer, RoadGraph, Router


def plan_renderer(graph: RoadGraph, spec: InputSpec) -> GlobalPlanRenderer:
    """The global-plan renderer of ``graph`` at the spec's plan size, resolution and ego pixel."""
    from tridentnet.globalplan import GlobalPlanRenderer

    return GlobalPlanRenderer(
        graph,
        size_px=spec.plan_size_px,
        resolution_m_per_px=spec.plan_resolution_m_per_px,
        ego_pixel_uv=spec.plan_ego_pixel_uv,
    )


@dataclass
class Frame:
    """One frame's inputs: ``semantic`` (S, S) u8 class ids at the precise pose; ``plan`` (P, P) u8 codes 0/1/2
    and ``route_points`` (2·n_each, 6) f32 from the GPS pose; ``routed``: whether a route was available."""

    semantic: np.ndarray
    plan: np.ndarray
    route_points: np.ndarray
    routed: bool


class FrameInputs:
    """Inputs for successive frames of one drive to ``destination_xy_m`` (local metres).

    Args:
        semantic_map: the world's global semantic map.
        router: a :class:`tridentnet.globalplan.Router` of the world's road graph.
        renderer: a :class:`tridentnet.globalplan.GlobalPlanRenderer` of the same graph at the spec's plan size,
            resolution and ego pixel (:func:`plan_renderer`).
        destination_xy_m: (2,) the drive's goal, local metres.
        spec: sizes, resolutions, route-point layout and replanning rule.
    """

    def __init__(
        self,
        semantic_map: SemanticMap,
        router: Router,
        renderer: GlobalPlanRenderer,
        destination_xy_m: np.ndarray,
        spec: InputSpec,
    ) -> None:
        from tridentnet.globalplan import Replanner

        self.semantic_map = semantic_map
        self.renderer = renderer
        self.spec = spec
        self.replanner = Replanner(
            router, np.asarray(destination_xy_m, dtype=np.float64).reshape(2), max_deviation_m=spec.reroute_distance_m
        )
        self._calls = 0
        self._last_failure = -(10**9)

    def semantic(self, pose_local: Pose2, out: np.ndarray | None = None) -> np.ndarray:
        """(S, S) u8 heading-up crop at the precise pose (written into ``out`` when given)."""
        s = self.spec
        crop = crop_ego_centric(
            self.semantic_map,
            pose_local,
            (s.semantic_size_px, s.semantic_size_px),
            s.semantic_resolution_m_per_px,
            s.semantic_ego_pixel_uv,
        )
        if out is None:
            return crop
        out[...] = crop
        return out

    def plan(self, gps_pose_local: Pose2, frame_index: int | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """(plan codes (P, P) u8, route points (2·n_each, 6) f32, routed) at the GPS pose; advances the route.

        ``frame_index`` (the frame's index in its drive) times the retry after a routing failure; None counts
        calls instead.
        """
        from tridentnet.globalplan import route_points_ego

        s = self.spec
        call = self._calls if frame_index is None else int(frame_index)
        self._calls += 1
        route = None
        if call - self._last_failure >= s.retry_frames:
            try:
                route = self.replanner.update(gps_pose_local)
            except TridentnetError:  # e.g. the GPS pose is beyond the snap radius of every road
                self.replanner.route, self._last_failure = None, call
        if route is None:
            return (
                self.renderer.render_codes(gps_pose_local, None),
                np.zeros((s.route_points_rows, len(ROUTE_POINT_COLUMNS)), dtype=np.float32),
                False,
            )
        progress = self.replanner.progress_m
        plan = self.renderer.render_codes(gps_pose_local, route, progress_m=progress)
        points = route_points_ego(
            route, gps_pose_local, n_each=s.route_points_each, spacing_m=s.route_points_spacing_m, progress_m=progress
        )
        return plan, np.asarray(points, dtype=np.float32), True

    def frame(self, pose_local: Pose2, gps_pose_local: Pose2) -> Frame:
        """All inputs of one frame: the crop at the precise pose, the plan and route points at the GPS pose."""
        plan, points, routed = self.plan(gps_pose_local)
        return Frame(self.semantic(pose_local), plan, points, routed)
