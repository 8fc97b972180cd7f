"""A global semantic map: a raster of class ids plus the transform from the local frame to its pixels.

On disk: ``<name>.png`` (single-channel 8-bit PNG of class ids) and ``<name>.json`` (the sidecar)::

    {"format": "tridentnet-semantic-map", "version": 1,
     "resolution_m_per_px": 0.2,
     "pixel_from_local": [[1/r, 0, -x_min/r], [0, -1/r, y_max/r], [0, 0, 1]],
     "shape_hw": [H, W], "classes": {"0": "unknown", ...}, "palette_rgb": {"0": [0, 0, 0], ...},
     "world_id": "..."}

Pixel (u, v) = (column, row) has its centre at integer coordinates. North-up maps have
``pixel_from_local = [[1/r, 0, -x_min/r], [0, -1/r, y_max/r]]`` (local x east → columns, y north → up).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from tridentnet.errors import InputFileError, require_file
from tridentnet.geometry.se2 import apply_transform
from tridentnet.io import atomic_write_bytes, read_format_json
from tridentnet.scene.classes import CLASS_NAMES, NUM_CLASSES, PALETTE_RGB, colorize

FORMAT_NAME = "tridentnet-semantic-map"
FORMAT_VERSION = 1


@dataclass
class SemanticMap:
    """Class ids ``class_ids`` (H, W) uint8 and ``pixel_from_local`` (3, 3), local metres → pixels."""

    class_ids: np.ndarray
    pixel_from_local: np.ndarray
    resolution_m_per_px: float
    world_id: str = ""

    def __post_init__(self) -> None:
        if self.class_ids.ndim != 2 or self.class_ids.dtype != np.uint8:
            raise ValueError(f"class_ids must be (H, W) uint8, got {self.class_ids.shape} {self.class_ids.dtype}")
        self.pixel_from_local = np.asarray(self.pixel_from_local, dtype=np.float64)

    @classmethod
    def north_up(
        cls, class_ids: np.ndarray, x_min_m: float, y_max_m: float, resolution_m_per_px: float, world_id: str = ""
    ) -> SemanticMap:
        """A north-up map whose pixel (0, 0) is centred on local (x_min_m, y_max_m)."""
        k = 1.0 / resolution_m_per_px
        m = np.array([[k, 0.0, -x_min_m * k], [0.0, -k, y_max_m * k], [0.0, 0.0, 1.0]])
        return cls(class_ids, m, resolution_m_per_px, world_id)

    @property
    def shape_hw(self) -> tuple[int, int]:
        return (int(self.class_ids.shape[0]), int(self.class_ids.shape[1]))

    def local_from_pixel(self) -> np.ndarray:
        return np.linalg.inv(self.pixel_from_local)

    def extent_local_m(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` local metres of the box around the map's pixels (outer edges)."""
        h, w = self.shape_hw
        corners_uv = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        xy = apply_transform(self.local_from_pixel(), corners_uv)
        return float(xy[:, 0].min()), float(xy[:, 1].min()), float(xy[:, 0].max()), float(xy[:, 1].max())

    def lookup(self, xy_local_m: np.ndarray) -> np.ndarray:
        """Class id at local points (..., 2), nearest pixel; UNKNOWN (0) outside the map."""
        uv = np.rint(apply_transform(self.pixel_from_local, xy_local_m)).astype(np.int64)
        h, w = self.shape_hw
        inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        out = np.zeros(uv.shape[:-1], dtype=np.uint8)
        out[inside] = self.class_ids[uv[..., 1][inside], uv[..., 0][inside]]
        return out

    def sidecar(self) -> dict:
        return {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "resolution_m_per_px": self.resolution_m_per_px,
            "pixel_from_local": self.pixel_from_local.tolist(),
            "shape_hw": list(self.shape_hw),
            "classes": {str(k): v for k, v in CLASS_NAMES.items()},
            "palette_rgb": {str(k): list(v) for k, v in PALETTE_RGB.items()},
            "world_id": self.world_id,
        }

    def save(self, png_path: str | Path, preview: bool = True) -> None:
        """Write ``png_path`` (class ids), its ``.json`` sidecar and ``*_preview.png`` atomically."""

        png_path = Path(png_path)
        ok, buf = cv2.imencode(".png", self.class_ids)
        if not ok:
            raise RuntimeError(f"could not encode {png_path}")
        atomic_write_bytes(png_path, buf.tobytes())
        atomic_write_bytes(png_path.with_suffix(".json"), json.dumps(self.sidecar(), indent=2).encode())
        if preview:
            ok, buf = cv2.imencode(".png", colorize(self.class_ids, bgr=True))
            atomic_write_bytes(png_path.with_name(png_path.stem + "_preview.png"), buf.tobytes())

    @classmethod
    def load(cls, png_path: str | Path) -> SemanticMap:
        """Read a map written by :meth:`save`; clear errors for a missing sidecar or corrupt PNG."""
        png_path = require_file(png_path, "semantic map")
        side_path = require_file(png_path.with_suffix(".json"), "semantic map sidecar")
        side = read_format_json(side_path, FORMAT_NAME, FORMAT_VERSION, "semantic map sidecar")
        pixel_from_local, resolution_m_per_px, shape_hw = _check_sidecar(side, side_path)
        ids = cv2.imread(str(png_path), cv2.IMREAD_UNCHANGED)
        if ids is None:
            raise InputFileError(png_path, "corrupt or unreadable PNG")
        if ids.ndim != 2 or ids.dtype != np.uint8:
            raise InputFileError(png_path, f"expected a single-channel 8-bit PNG of class ids, got {ids.shape}")
        if tuple(ids.shape) != shape_hw:
            raise InputFileError(png_path, f"size {ids.shape} does not match its sidecar {list(shape_hw)}")
        if int(ids.max(initial=0)) >= NUM_CLASSES:
            raise InputFileError(png_path, f"class id {int(ids.max())} is not in the class table")
        return cls(ids, pixel_from_local, resolution_m_per_px, str(side.get("world_id", "")))


def _check_sidecar(side: dict, side_path: Path) -> tuple[np.ndarray, float, tuple[int, int]]:
    """``pixel_from_local`` (3, 3), the resolution (m/px) and ``shape_hw`` of a sidecar, checked."""
    for key in ("pixel_from_local", "resolution_m_per_px", "shape_hw"):
        if key not in side:
            raise InputFileError(side_path, f"sidecar lacks {key!r}")
    try:
        m = np.asarray(side["pixel_from_local"], dtype=np.float64)
    except (TypeError, ValueError):
        m = None
    if m is None or m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputFileError(side_path, '"pixel_from_local" must be a 3×3 matrix of finite numbers')
    if not np.allclose(m[2], [0.0, 0.0, 1.0]) or abs(np.linalg.det(m[:2, :2])) < 1e-12:
        raise InputFileError(side_path, '"pixel_from_local" must be an invertible affine matrix (last row 0, 0, 1)')
    res = side["resolution_m_per_px"]
    if isinstance(res, bool) or not isinstance(res, int | float) or not (np.isfinite(res) and res > 0):
        raise InputFileError(side_path, f'"resolution_m_per_px" must be a positive number, got {res!r}')
    shape = side["shape_hw"]
    if not (isinstance(shape, list) and len(shape) == 2 and all(isinstance(v, int) and v > 0 for v in shape)):
        raise InputFileError(side_path, f'"shape_hw" must be [height, width] in pixels, got {shape!r}')
    return m, float(res), (int(shape[0]), int(shape[1]))
