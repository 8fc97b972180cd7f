"""Distance fields of an ego-centric semantic crop to its drivable area (NumPy + OpenCV, no torch).

A crop of class ids is reduced to square blocks (area averaging of the non-drivable mask;
a block is off the road when at least half of it is not drivable: every class but
:data:`~tridentnet.scene.classes.DRIVABLE_CLASSES`, unknown included), then OpenCV's Euclidean distance transform
gives, per block, the distance from its centre to the nearest block of the other kind, less half a block (≈ the
distance from its centre to the road's edge). Blocks of 0.4 m (2 px at 0.2 m/px) keep
the transform cheap and let single label-noise pixels vanish in the majority.

- :func:`offroad_distance_m`: how far each block lies off the road, metres, 0 on it (the off-road loss term's
  field, :mod:`tridentnet.model.offroad`).
- :func:`signed_drivable_distance_m`: the same off the road and minus the distance to the road's edge on it, so a
  footprint corner's value says how far inside (< 0) or outside (> 0) the edge it is (the plan refinement's
  field, :mod:`tridentnet.refinement`).

Both fields keep the crop's orientation (heading-up, rows growing down): block (r, c) covers crop pixels
``[c·f, (c + 1)·f) × [r·f, (r + 1)·f)`` with ``f`` the block side in pixels (``S / field_px``, ``block_px``).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.scene.classes import DRIVABLE_CLASSES

FloatArray32 = npt.NDArray[np.float32]


def _offroad_blocks(ids: np.ndarray, rows: int, cols: int, drivable_classes: Sequence[int]) -> np.ndarray:
    """(rows, cols) bool: blocks of the (h, w) uint8 crop that are at least half not drivable."""
    lut = np.full(256, 255, dtype=np.uint8)
    lut[list(drivable_classes)] = 0
    off = cv2.resize(cv2.LUT(np.ascontiguousarray(ids), lut), (cols, rows), interpolation=cv2.INTER_AREA)
    return off > 127


def _distance_to_other_m(mask: np.ndarray, block_m: float) -> FloatArray32:
    """Per block of ``mask``: metres from its centre to the nearest block outside ``mask``, less half a block
    (0 outside ``mask``; the image's height + width when no block is outside it)."""
    blocks = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5)
    blocks = np.minimum(blocks, float(sum(mask.shape)))
    return (np.maximum(blocks - 0.5, 0.0) * block_m).astype(np.float32)


def _check_crop(ids: np.ndarray) -> None:
    if ids.ndim != 2 or ids.dtype != np.uint8 or min(ids.shape) < 1:
        raise ValueError(f"semantic crop must be (h, w) uint8, got {ids.shape} {ids.dtype}")


def offroad_distance_m(
    semantic_ids: np.ndarray,
    resolution_m_per_px: float,
    field_px: int = 200,
    drivable_classes: Sequence[int] = DRIVABLE_CLASSES,
) -> FloatArray32:
    """(field_px, field_px) float32 metres: how far each block of the crop lies off the drivable area (0 on it).

    Args:
        semantic_ids: (S, S) uint8 class ids, an ego-centric heading-up crop.
        resolution_m_per_px: metres per crop pixel.
        field_px: side of the field (blocks of S / field_px pixels).
        drivable_classes: the classes a vehicle may drive on.
    """
    ids = np.asarray(semantic_ids)
    _check_crop(ids)
    if ids.shape[0] != ids.shape[1] or not 0 < field_px <= ids.shape[0]:
        raise ValueError(f"offroad field: a square crop and field_px in 1 … S, got {ids.shape} and {field_px}")
    block_m = resolution_m_per_px * ids.shape[-1] / field_px
    return _distance_to_other_m(_offroad_blocks(ids, field_px, field_px, drivable_classes), block_m)


def signed_drivable_distance_m(
    semantic_ids: np.ndarray,
    resolution_m_per_px: float,
    block_px: int = 2,
    drivable_classes: Sequence[int] = DRIVABLE_CLASSES,
) -> FloatArray32:
    """(h / block_px, w / block_px) float32 metres: signed distance of each block to the drivable area's edge.

    Positive off the road (how far off it), negative on it (minus how far inside the edge); a block on the edge
    reads about 0 (within half a block). Only edges inside the given image count: a window of a crop reads
    distances to edges in the window.

    Args:
        semantic_ids: (h, w) uint8 class ids, an ego-centric heading-up crop or a window of one; h and w are
            multiples of ``block_px``.
        resolution_m_per_px: metres per crop pixel.
        block_px: block side in crop pixels (2 → 0.4 m blocks at 0.2 m/px).
        drivable_classes: the classes a vehicle may drive on.
    """
    ids = np.asarray(semantic_ids)
    _check_crop(ids)
    h, w = ids.shape
    if block_px < 1 or h % block_px or w % block_px:
        raise ValueError(f"signed drivable distance: a {h} × {w} crop is not made of {block_px} px blocks")
    block_m = resolution_m_per_px * block_px
    off = _offroad_blocks(ids, h // block_px, w // block_px, drivable_classes)
    return _distance_to_other_m(off, block_m) - _distance_to_other_m(~off, block_m)
