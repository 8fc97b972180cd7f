"""The off-road term of the training loss: how far each decoded mode's planned footprint lies off the road.

The open-loop loss scores waypoints against the driven path only, so a plan 0.5 m to one side costs the same on
an open road as against a kerb; in closed loop the second is the one that leaves the road. This term reads the
sample's own semantic crop (the model's input, nothing else): per sample a field ``d(u, v)``, the distance in
metres from (u, v) to the drivable area (0 on it), and per mode the mean of ``d`` at the four footprint corners
of the vehicle placed on each waypoint.

- The field: :func:`tridentnet.scene.drivable_field.offroad_distance_m` of each crop (its non-drivable mask at
  ``field_px × field_px`` blocks, 0.4 m for a 400 px, 0.2 m/px crop, and OpenCV's Euclidean distance
  transform). A footprint on the road costs nothing, so the term does not pull a ground truth that keeps to its
  lane (unlike a blurred mask, which charges a vehicle 0.35 m from the kerb); off the road its gradient has unit
  length and points back onto it.
- The footprint: the vehicle's rear axle on waypoint t, its heading along the chord from waypoint t − 1 (the ego
  origin for t = 0), corners at ``front_m`` ahead / ``rear_m`` behind and ``half_width_m`` to either side.
- Sampled bilinearly (``grid_sample``); corners outside the crop read 0 (nothing is known there).

Frames: waypoints are ego metres (x forward, y left, rear axle); the crop is heading-up with the ego origin on
``ego_pixel_uv`` (:func:`tridentnet.geometry.se2.pixel_from_ego_matrix`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional

from tridentnet.closedloop.vehicle import PACIFICA
from tridentnet.geometry.se2 import pixel_from_ego_matrix
from tridentnet.scene.classes import DRIVABLE_CLASSES
from tridentnet.scene.drivable_field import offroad_distance_m

#: Batch key of the off-road distance fields, (B, 1, F, F) float32 metres (the training datasets add it).
OFFROAD_FIELD = "offroad_field_m"


@dataclass(frozen=True)
class CropGeometry:
    """Where the ego sits in the semantic crop and how large a pixel is.

    Attributes:
        size_px: side S of the square crop, pixels.
        resolution_m_per_px: metres per pixel.
        ego_pixel_uv: (u, v) of the ego origin, pixel-centre coordinates.
    """

    size_px: int
    resolution_m_per_px: float
    ego_pixel_uv: tuple[float, float]


@dataclass(frozen=True)
class Footprint:
    """The vehicle's rectangle about its rear axle, metres (nuPlan's Pacifica by default, as the simulator's)."""

    front_m: float = PACIFICA.front_length_m
    rear_m: float = PACIFICA.rear_length_m
    half_width_m: float = 0.5 * PACIFICA.width_m


def offroad_distance_field(
    semantic_ids: np.ndarray | torch.Tensor,
    resolution_m_per_px: float,
    field_px: int = 200,
    drivable_classes: Sequence[int] = DRIVABLE_CLASSES,
) -> torch.Tensor:
    """How far each point of each crop lies off the drivable classes, (B, 1, field_px, field_px) float32 metres.

    The crop is area-averaged to ``field_px × field_px`` blocks; a block is off the road when at least half of it is not
    drivable; an off-road block holds the Euclidean distance from its centre to the nearest drivable block's
    centre less half a block (so ≈ the distance from its centre to the road's edge), a drivable block 0.

    Args:
        semantic_ids: (B, S, S) uint8 class ids, ego-centric heading-up crops.
        resolution_m_per_px: metres per crop pixel.
        field_px: side of the field (blocks of S / field_px pixels).
        drivable_classes: the classes a vehicle may drive on.
    """
    ids = semantic_ids.numpy() if isinstance(semantic_ids, torch.Tensor) else np.asarray(semantic_ids)
    if ids.ndim != 3 or ids.dtype != np.uint8:
        raise ValueError(f"semantic_ids must be (B, S, S) uint8, got {ids.shape} {ids.dtype}")
    out = np.empty((len(ids), field_px, field_px), dtype=np.float32)
    for b in range(len(ids)):
        out[b] = offroad_distance_m(ids[b], resolution_m_per_px, field_px, drivable_classes)
    return torch.from_numpy(out).unsqueeze(1)


def footprint_corners_ego_m(xy_m: torch.Tensor, footprint: Footprint = Footprint()) -> torch.Tensor:
    """Corners of the vehicle placed on each waypoint, (..., H, 4, 2) ego metres.

    Args:
        xy_m: (..., H, 2) waypoints, ego metres; the heading at waypoint t follows the chord from waypoint t − 1
            (from the ego origin for t = 0).
        footprint: the vehicle's rectangle about its rear axle.

    Returns:
        Corners in the order front-left, front-right, rear-right, rear-left.
    """
    prev = torch.cat([torch.zeros_like(xy_m[..., :1, :]), xy_m[..., :-1, :]], dim=-2)
    chord = xy_m - prev
    # a zero chord (a stopped plan) has no heading: keep ego forward there
    forward = functional.normalize(chord + xy_m.new_tensor([1e-6, 0.0]), dim=-1)
    left = torch.stack([-forward[..., 1], forward[..., 0]], dim=-1)
    f, r, w = footprint.front_m, footprint.rear_m, footprint.half_width_m
    offsets = [(f, w), (f, -w), (-r, -w), (-r, w)]
    corners = [xy_m + a * forward + b * left for a, b in offsets]
    return torch.stack(corners, dim=-2)


def offroad_per_mode(
    modes_xy_m: torch.Tensor,
    field: torch.Tensor,
    geometry: CropGeometry,
    footprint: Footprint = Footprint(),
) -> torch.Tensor:
    """Mean distance (m) of the footprint corners of each mode's waypoints off the drivable area, (B, K) ≥ 0.

    Args:
        modes_xy_m: (B, K, H, 2) decoded modes, ego metres.
        field: (B, 1, F, F) from :func:`offroad_distance_field` of the same samples' crops.
        geometry: the crops' size, resolution and ego pixel.
        footprint: the vehicle's rectangle about its rear axle.
    """
    B, K, H, _ = modes_xy_m.shape
    corners = footprint_corners_ego_m(modes_xy_m, footprint)  # (B, K, H, 4, 2)
    pixel_from_ego = corners.new_tensor(pixel_from_ego_matrix(geometry.resolution_m_per_px, geometry.ego_pixel_uv))
    uv = corners @ pixel_from_ego[:2, :2].T + pixel_from_ego[:2, 2]  # (B, K, H, 4, 2) crop pixels (u, v)
    # align_corners=False: pixel (u, v) of an S-pixel crop is at 2 (u + 0.5) / S − 1, whatever the field's size
    grid = uv.add(0.5).mul(2.0 / geometry.size_px).sub(1.0)
    sampled = functional.grid_sample(
        field.to(modes_xy_m.dtype), grid.view(B, K * H * 4, 1, 2), mode="bilinear", align_corners=False
    )
    return sampled.view(B, K, H * 4).mean(-1)
