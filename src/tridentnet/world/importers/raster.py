"""Rasterising vector maps (polygons, painted lines) into a north-up class-id canvas at 0.2 m/px.

Shared by the AV2 and Lanelet2 importers. Drawing is nearest-pixel, no anti-aliasing (class ids must stay
ids); vertices are placed with 1/16-pixel precision (OpenCV fixed-point ``shift``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.errors import TridentnetError
from tridentnet.geometry.polyline import arc_length_m
from tridentnet.geometry.se2 import apply_transform
from tridentnet.scene.semantic_map import SemanticMap

FloatArray = npt.NDArray[np.float64]

_SHIFT = 4  # OpenCV fixed-point bits: vertices at 1/16 px
#: Refuse maps larger than this (pixels); 200 M px = a 2.8 km square at 0.2 m/px, 200 MB of uint8.
MAX_MAP_PIXELS = 200_000_000


class MapCanvas:
    """A north-up raster of class ids covering ``[x_min, x_max] × [y_min, y_max]`` (local metres).

    Args:
        x_min_m, y_min_m, x_max_m, y_max_m: extent, local metres.
        resolution_m_per_px: metres per pixel.
    """

    def __init__(
        self, x_min_m: float, y_min_m: float, x_max_m: float, y_max_m: float, resolution_m_per_px: float = 0.2
    ) -> None:
        if not (x_max_m > x_min_m and y_max_m > y_min_m):
            raise TridentnetError(f"map extent is empty: x [{x_min_m}, {x_max_m}], y [{y_min_m}, {y_max_m}]")
        self.resolution_m_per_px = float(resolution_m_per_px)
        w = int(math.ceil((x_max_m - x_min_m) / resolution_m_per_px)) + 1
        h = int(math.ceil((y_max_m - y_min_m) / resolution_m_per_px)) + 1
        if w * h > MAX_MAP_PIXELS:
            raise TridentnetError(
                f"map extent {x_max_m - x_min_m:.0f} m × {y_max_m - y_min_m:.0f} m is {w * h / 1e6:.0f} M pixels at "
                f"{resolution_m_per_px} m/px, above the limit of {MAX_MAP_PIXELS / 1e6:.0f} M; import fewer or "
                "closer logs at a time"
            )
        self.class_ids = np.zeros((h, w), dtype=np.uint8)
        self._map = SemanticMap.north_up(self.class_ids, x_min_m, y_max_m, resolution_m_per_px)

    @property
    def pixel_from_local(self) -> FloatArray:
        return self._map.pixel_from_local

    def _fixed_px(self, xy_local_m: npt.ArrayLike) -> npt.NDArray[np.int32]:
        uv = apply_transform(self.pixel_from_local, np.asarray(xy_local_m, dtype=np.float64).reshape(-1, 2))
        return np.rint(uv * (1 << _SHIFT)).astype(np.int32)

    def fill_polygons(self, polygons_xy_m: list[FloatArray], class_id: int) -> None:
        """Fill polygons (each (M, 2), local metres, M ≥ 3) with ``class_id``; overlaps are filled (the union),
        each polygon by itself (one ``fillPoly`` call with several would cut overlaps out, even-odd)."""
        for p in polygons_xy_m:
            if len(p) >= 3:
                cv2.fillPoly(
                    self.class_ids,
                    [self._fixed_px(p).reshape(-1, 1, 2)],
                    int(class_id),
                    lineType=cv2.LINE_8,
                    shift=_SHIFT,
                )

    def draw_polyline(
        self,
        xy_m: FloatArray,
        class_id: int,
        width_m: float,
        dash_m: tuple[float, float] | None = None,
    ) -> None:
        """Draw a polyline (M, 2), local metres, ``width_m`` wide (at least 1 px); dashed if ``dash_m`` =
        (dash length, gap length) in metres, the first dash starting at the line's start."""
        xy = np.asarray(xy_m, dtype=np.float64)
        if len(xy) < 2:
            return
        thickness = max(1, int(round(width_m / self.resolution_m_per_px)))
        pieces = dash_pieces(xy, *dash_m) if dash_m else [xy]
        pts = [self._fixed_px(p).reshape(-1, 1, 2) for p in pieces if len(p) >= 2]
        if pts:
            cv2.polylines(
                self.class_ids, pts, False, int(class_id), thickness=thickness, lineType=cv2.LINE_8, shift=_SHIFT
            )

    def to_semantic_map(self) -> SemanticMap:
        return SemanticMap(self.class_ids, self.pixel_from_local.copy(), self.resolution_m_per_px)


def dash_pieces(xy_m: FloatArray, dash_len_m: float, gap_len_m: float) -> list[FloatArray]:
    """Split a polyline (M, 2) into dashes: arc-length intervals [k p, k p + dash) with period p = dash + gap.

    Returns a list of polylines (each (K, 2), K ≥ 2), with the dash ends interpolated exactly.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    s = arc_length_m(xy)
    total = float(s[-1])
    period = dash_len_m + gap_len_m
    out: list[FloatArray] = []
    start = 0.0
    while start < total:
        end = min(start + dash_len_m, total)
        inner = (s > start) & (s < end)
        a = np.array([np.interp(start, s, xy[:, 0]), np.interp(start, s, xy[:, 1])])
        b = np.array([np.interp(end, s, xy[:, 0]), np.interp(end, s, xy[:, 1])])
        out.append(np.vstack([a, xy[inner], b]))
        start += period
    return out


def offset_polyline(xy_m: FloatArray, offset_m: float) -> FloatArray:
    """The polyline (M, 2) shifted sideways by ``offset_m`` (positive = to the left of its direction)."""
    xy = np.asarray(xy_m, dtype=np.float64)
    if len(xy) < 2:
        return xy.copy()
    d = np.gradient(xy, axis=0)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    d = d / np.maximum(n, 1e-12)
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    return xy + offset_m * normal
