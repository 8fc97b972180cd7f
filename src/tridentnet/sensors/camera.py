"""A pinhole camera over a simulated world: projection, back-projection and the ground-truth class image.

Pixels (u, v) = (column, row) have their centres at integer coordinates. Camera points are in the optical
frame (x right, y down, z forward, metres). With distortion (radial k1, k2, k3), projection and undistortion
go through OpenCV (the radial polynomial; ``cv2.undistortPoints``, iterated to convergence, inverts it).

:meth:`PinholeCamera.render_classes` draws what the camera sees in a world whose ground (z = ``ground_z_m``)
carries a semantic map and on which boxes stand: each pixel's ray meets the ground plane and reads the map
(nearest cell; ``UNKNOWN`` — "other" — above the horizon or beyond ``max_distance_m``), then boxes are painted
far to near as the convex hull of their projected corners (boxes partly behind the camera are skipped).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.geometry.se3 import SE3
from tridentnet.scene.classes import UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.calibration import PinholeIntrinsics
from tridentnet.sensors.objects import Boxes

FloatArray = npt.NDArray[np.float64]
MIN_DEPTH_M = 0.1


class PinholeCamera:
    """Projection and rendering for one camera's intrinsics."""

    def __init__(self, intrinsics: PinholeIntrinsics) -> None:
        self.intrinsics = intrinsics
        self._rays: FloatArray | None = None
        self._max_radius2: float = np.inf
        if intrinsics.has_distortion:
            # Undistorted radius² of the image border: beyond it the distortion polynomial folds back.
            w, h = intrinsics.width_px, intrinsics.height_px
            border = np.array(
                [[u, v] for u in (-0.5, w / 2, w - 0.5) for v in (-0.5, h / 2, h - 0.5) if (u, v) != (w / 2, h / 2)]
            )
            xy = self.undistort_normalized(border)
            self._max_radius2 = float((xy**2).sum(axis=1).max()) * 1.05

    def undistort_normalized(self, uv_px: npt.ArrayLike) -> FloatArray:
        """Pixels (N, 2) → undistorted normalised image coordinates (N, 2) (x/z, y/z)."""
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        k = self.intrinsics
        if not k.has_distortion:
            return np.column_stack([(uv[:, 0] - k.cx_px) / k.fx_px, (uv[:, 1] - k.cy_px) / k.fy_px])
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
        out = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), k.camera_matrix, k.opencv_distortion, None, None, None, criteria
        )
        return out.reshape(-1, 2)

    def project(self, points_camera_m: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Camera-frame points (N, 3), metres → pixels (N, 2) and whether each lands in the image in front of
        the camera (depth > 0.1 m, inside the image, within the distortion model's valid radius)."""
        p = np.asarray(points_camera_m, dtype=np.float64).reshape(-1, 3)
        k = self.intrinsics
        z = p[:, 2]
        front = z > MIN_DEPTH_M
        zs = np.where(front, z, 1.0)
        xn, yn = p[:, 0] / zs, p[:, 1] / zs
        if k.has_distortion:
            r2 = xn * xn + yn * yn
            front &= r2 <= self._max_radius2
            k1, k2, k3 = k.distortion
            f = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xn, yn = xn * f, yn * f
        uv = np.column_stack([k.fx_px * xn + k.cx_px, k.fy_px * yn + k.cy_px])
        inside = (uv[:, 0] > -0.5) & (uv[:, 0] < k.width_px - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < k.height_px - 0.5)
        return uv, front & inside

    def back_project(self, uv_px: npt.ArrayLike, depth_m: npt.ArrayLike) -> FloatArray:
        """Pixels (N, 2) at depths (N,) along the optical axis, metres → camera-frame points (N, 3)."""
        xy = self.undistort_normalized(uv_px)
        z = np.asarray(depth_m, dtype=np.float64).reshape(-1)
        return np.column_stack([xy[:, 0] * z, xy[:, 1] * z, z])

    def pixel_rays(self) -> npt.NDArray[np.float32]:
        """(3, H·W) float32 ray of every pixel (row-major) in the camera frame, z = 1; computed once."""
        if self._rays is None:
            k = self.intrinsics
            v, u = np.mgrid[0 : k.height_px, 0 : k.width_px]
            xy = self.undistort_normalized(np.column_stack([u.reshape(-1), v.reshape(-1)]))
            self._rays = np.ascontiguousarray(np.vstack([xy.T, np.ones(len(xy))]).astype(np.float32))
        return self._rays

    def render_classes(
        self,
        world_from_camera: SE3,
        semantic_map: SemanticMap,
        boxes: Boxes | None = None,
        ground_z_m: float = 0.0,
        max_distance_m: float = 80.0,
    ) -> npt.NDArray[np.uint8]:
        """The ground-truth class image (H, W) uint8 seen from ``world_from_camera``."""
        k = self.intrinsics
        v, u = np.mgrid[0 : k.height_px, 0 : k.width_px]
        uv = np.column_stack([u.reshape(-1), v.reshape(-1)])
        view = self.view(world_from_camera, semantic_map, boxes, ground_z_m, max_distance_m)
        return view.classes_at(uv).reshape(k.height_px, k.width_px)

    def view(
        self,
        world_from_camera: SE3,
        semantic_map: SemanticMap,
        boxes: Boxes | None = None,
        ground_z_m: float = 0.0,
        max_distance_m: float = 80.0,
    ) -> CameraView:
        """What the camera sees from ``world_from_camera``, evaluated lazily at the pixels asked for."""
        return CameraView(self, world_from_camera, semantic_map, boxes, ground_z_m, max_distance_m)


class CameraView:
    """One camera pose in a simulated world. The boxes are painted once into an (H, W) layer (far to near, the
    convex hull of each box's projected corners); the ground is ray-cast only at the pixels asked for."""

    def __init__(
        self,
        camera: PinholeCamera,
        world_from_camera: SE3,
        semantic_map: SemanticMap,
        boxes: Boxes | None,
        ground_z_m: float,
        max_distance_m: float,
    ) -> None:
        self.camera = camera
        self.world_from_camera = world_from_camera
        self.semantic_map = semantic_map
        self.ground_z_m = ground_z_m
        self.max_distance_m = max_distance_m
        k = camera.intrinsics
        self.box_layer: npt.NDArray[np.int16] | None = None
        if boxes is not None and len(boxes):
            layer = np.full((k.height_px, k.width_px), -1, np.int16)
            if self._paint_boxes(layer, boxes):
                self.box_layer = layer

    def classes_at(self, uv_px: npt.ArrayLike) -> npt.NDArray[np.uint8]:
        """Class (M,) uint8 seen at integer pixels (M, 2) (u, v) inside the image."""
        uv = np.asarray(uv_px, dtype=np.int64).reshape(-1, 2)
        k = self.camera.intrinsics
        rays = self.camera.pixel_rays()[:, uv[:, 1] * k.width_px + uv[:, 0]]
        r = self.world_from_camera.rotation.astype(np.float32)
        d = r @ rays  # (3, M) world directions
        o = self.world_from_camera.translation_m
        out = np.full(len(uv), UNKNOWN, np.uint8)
        down = d[2] < -1e-7
        s = (self.ground_z_m - o[2]) / d[2, down]
        dx, dy = d[0, down] * s, d[1, down] * s
        near = dx * dx + dy * dy <= self.max_distance_m**2
        m = self.semantic_map.pixel_from_local
        x, y = o[0] + dx[near], o[1] + dy[near]
        cu = np.rint(m[0, 0] * x + m[0, 1] * y + m[0, 2]).astype(np.int64)
        cv = np.rint(m[1, 0] * x + m[1, 1] * y + m[1, 2]).astype(np.int64)
        h, w = self.semantic_map.shape_hw
        inside = (cu >= 0) & (cu < w) & (cv >= 0) & (cv < h)
        idx = np.flatnonzero(down)[near][inside]
        out[idx] = self.semantic_map.class_ids[cv[inside], cu[inside]]
        if self.box_layer is not None:
            b = self.box_layer[uv[:, 1], uv[:, 0]]
            on_box = b >= 0
            out[on_box] = b[on_box].astype(np.uint8)
        return out

    def _paint_boxes(self, layer: np.ndarray, boxes: Boxes) -> bool:
        o = self.world_from_camera.translation_m
        dist = np.hypot(*(boxes.centre_xy_m - o[:2]).T)
        near = np.flatnonzero(dist <= self.max_distance_m + boxes.bounding_radius_m())
        if len(near) == 0:
            return False
        bx = boxes.subset(near)
        corners = bx.corners_xyz_m()
        corners[..., 2] += self.ground_z_m
        c_cam = self.world_from_camera.inverse().transform_points(corners.reshape(-1, 3))
        uv, ok = self.camera.project(c_cam)
        uv, ok = uv.reshape(-1, 8, 2), ok.reshape(-1, 8)
        depth = c_cam[:, 2].reshape(-1, 8)
        in_front = (depth > MIN_DEPTH_M).all(axis=1)
        k = self.camera.intrinsics
        lim = 4.0 * max(k.width_px, k.height_px)
        painted = False
        for i in np.argsort(-dist[near]):  # far to near: nearer boxes paint over farther ones
            if not in_front[i] or not (ok[i].any() or _hull_covers_image(uv[i], k)):
                continue
            pts = np.clip(np.round(uv[i] * 8.0), -lim * 8, lim * 8).astype(np.int32)
            hull = cv2.convexHull(pts.reshape(-1, 1, 2))
            cv2.fillConvexPoly(layer, hull, int(bx.class_id[i]), cv2.LINE_8, 3)
            painted = True
        return painted


def _hull_covers_image(uv: FloatArray, k: PinholeIntrinsics) -> bool:
    """Whether the projected corners' bounding box overlaps the image (a box may fill the view with no corner
    inside it)."""
    return bool(
        uv[:, 0].max() >= 0 and uv[:, 0].min() < k.width_px and uv[:, 1].max() >= 0 and uv[:, 1].min() < k.height_px
    )
