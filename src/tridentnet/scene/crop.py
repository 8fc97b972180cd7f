"""Ego-centric crops of a global semantic map: any map, any SE(2) pose, any output size and resolution.

Frames (see ``tridentnet.geometry``): the crop is heading-up, ego +x (forward) is image up (-v), ego +y (left)
is image left (-u), and the ego origin (the rear axle) lands on ``ego_pixel_uv`` = (column, row), by default
``(W // 2, H // 2)``. Pixel centres are at integer coordinates. Each crop pixel takes the class id of the map
pixel nearest to its centre (nearest neighbour: class ids are never blended); crop pixels whose centre falls
outside the map are ``UNKNOWN`` (0).

The composed transform is ``map_pixel_from_crop_pixel = map.pixel_from_local @ local_from_ego @ ego_from_crop_pixel``
and the sampling is ``cv2.warpAffine(..., INTER_NEAREST | WARP_INVERSE_MAP, BORDER_CONSTANT = 0)``, applied to
the window of the map the crop covers (so maps of any size, including ones wider than OpenCV's 32,767 px
coordinate limit, crop in time independent of the map's size).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from tridentnet.geometry.se2 import Pose2, pixel_from_ego_matrix
from tridentnet.scene.classes import UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap


def _size_hw(size_px: int | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size_px, int | np.integer):
        return int(size_px), int(size_px)
    h, w = (int(v) for v in size_px)
    if h <= 0 or w <= 0:
        raise ValueError(f"crop size must be positive, got {size_px}")
    return h, w


def default_ego_pixel_uv(size_px: int | tuple[int, int]) -> tuple[int, int]:
    """The ego pixel (u, v) = (W // 2, H // 2) of a crop of ``size_px`` (H, W)."""
    h, w = _size_hw(size_px)
    return w // 2, h // 2


def crop_pixel_from_local(
    pose_local: Pose2,
    resolution_m_per_px: float,
    ego_pixel_uv: tuple[float, float],
) -> np.ndarray:
    """3×3 ``crop_pixel_from_local``: local metres → pixel (u, v) of the heading-up crop at ``pose_local``.

    Args:
        pose_local: the ego pose in the local frame (``local_from_ego``), metres and radians.
        resolution_m_per_px: metres per crop pixel.
        ego_pixel_uv: (u, v) pixel of the ego origin in the crop.

    Returns:
        (3, 3) float64 homogeneous matrix.
    """
    return pixel_from_ego_matrix(resolution_m_per_px, ego_pixel_uv) @ pose_local.inverse_matrix()


def map_pixel_from_crop_pixel(
    semantic_map: SemanticMap,
    pose_local: Pose2,
    resolution_m_per_px: float,
    ego_pixel_uv: tuple[float, float],
) -> np.ndarray:
    """3×3 affine taking crop pixels (u, v) to the map's pixels (u, v); the sampling map of the crop."""
    return semantic_map.pixel_from_local @ np.linalg.inv(
        crop_pixel_from_local(pose_local, resolution_m_per_px, ego_pixel_uv)
    )


def crop_ego_centric(
    semantic_map: SemanticMap,
    pose_local: Pose2,
    size_px: int | tuple[int, int],
    resolution_m_per_px: float,
    ego_pixel_uv: tuple[float, float] | None = None,
) -> np.ndarray:
    """Heading-up ego-centric crop of class ids.

    Args:
        semantic_map: the global map (class ids + ``pixel_from_local``).
        pose_local: ego pose in the map's local frame (x, y metres; yaw radians CCW from east).
        size_px: output (H, W) in pixels, or one int for a square.
        resolution_m_per_px: metres per output pixel (need not equal the map's).
        ego_pixel_uv: (u, v) of the ego origin in the output; None → (W // 2, H // 2).

    Returns:
        (H, W) uint8 class ids; UNKNOWN (0) where the crop leaves the map.
    """
    h, w = _size_hw(size_px)
    if not (resolution_m_per_px > 0 and math.isfinite(resolution_m_per_px)):
        raise ValueError(f"resolution_m_per_px must be positive, got {resolution_m_per_px}")
    if ego_pixel_uv is None:
        ego_pixel_uv = default_ego_pixel_uv((h, w))
    m = map_pixel_from_crop_pixel(semantic_map, pose_local, resolution_m_per_px, ego_pixel_uv)
    # The map window the crop can sample: the crop's pixel-centre corners in map pixels, plus a margin.
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], dtype=np.float64)
    uv = corners @ m[:2].T
    map_h, map_w = semantic_map.shape_hw
    u0 = max(int(math.floor(uv[:, 0].min())) - 1, 0)
    v0 = max(int(math.floor(uv[:, 1].min())) - 1, 0)
    u1 = min(int(math.ceil(uv[:, 0].max())) + 2, map_w)
    v1 = min(int(math.ceil(uv[:, 1].max())) + 2, map_h)
    if u1 <= u0 or v1 <= v0:
        return np.full((h, w), UNKNOWN, dtype=np.uint8)
    window = semantic_map.class_ids[v0:v1, u0:u1]
    m_window = m[:2].copy()
    m_window[0, 2] -= u0
    m_window[1, 2] -= v0
    return cv2.warpAffine(
        window,
        m_window,
        (w, h),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=UNKNOWN,
    )
