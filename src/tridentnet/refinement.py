"""Plan refinement on the drivable area: move a planned path sideways until the vehicle's footprint keeps to the road.

The model's most likely mode is a regression of the driven paths; where its training drives are few (a turning
bulb, the end of a route) its near waypoints can put the footprint over a kerb, and a tracker follows them there.
This step reads only what the model read, the semantic crop, and moves each waypoint along its own normal by an
offset ``o_t`` that minimises (Gauss-Newton, a few iterations)

    Σ_t Σ_corners max(0, d(c_t,k(o_t)) + margin)²  +  w_s Σ (D o)²  +  w_o Σ o_t²

- ``d``: the crop's signed distance to its drivable area's edge (:func:`tridentnet.scene.drivable_field.
  signed_drivable_distance_m`; > 0 off the road), sampled bilinearly with its exact gradient.
- ``c_t,k``: the four corners of the vehicle's footprint with its rear axle on waypoint t, heading along the chord
  from waypoint t − 1 (the vehicle for t = 0), as the off-road loss term places it (DAC uses the same Pacifica
  at the simulated pose). The normals and headings are the model's (held fixed), so the waypoints keep their
  spacing along the path.
- ``D o``: second differences of the offsets along the path with the vehicle's own position and heading fixed
  (two zero offsets before waypoint 0), so the refined path leaves the vehicle smoothly.
- ``margin``: how far inside the edge the corners should stay (0.3 m: nuPlan's DAC tolerance is 0.3 m outside).

A plan whose corners all lie ``margin`` inside the edge is returned unchanged (no iteration). Offsets are
capped at ``max_offset_m``: the refinement corrects a plan, it does not replace one (a plan that would need more
is left as far off as the cap leaves it and reported so).

Frames: waypoints are ego metres (x forward, y left, rear axle); the crop is heading-up with the ego origin on
the input spec's ``semantic_ego_pixel_uv`` (:func:`tridentnet.geometry.se2.pixel_from_ego_matrix`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tridentnet.closedloop.vehicle import PACIFICA, VehicleParams
from tridentnet.geometry.se2 import pixel_from_ego_matrix
from tridentnet.input_spec import InputSpec
from tridentnet.scene.drivable_field import signed_drivable_distance_m

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class RefineConfig:
    """Weights and limits of :func:`refine_plan_on_drivable`.

    Attributes:
        margin_m: corners should lie this far inside the drivable area's edge, metres.
        smoothness_weight: w_s, on the offsets' second differences (m⁻² per m² of violation).
        offset_weight: w_o, on the offsets themselves.
        max_iterations: Gauss-Newton iterations at most.
        tolerance_m: stop when no offset moves more than this in an iteration, metres.
        max_offset_m: |o_t| cap, metres.
        block_px: the distance field's block side in crop pixels (2 → 0.4 m at 0.2 m/px).
        context_m: the field is computed on the window of the crop around the footprints, widened by this much
            beyond ``max_offset_m`` (edges farther away cannot change the result).
    """

    margin_m: float = 0.3
    smoothness_weight: float = 2.0
    offset_weight: float = 0.05
    max_iterations: int = 8
    tolerance_m: float = 0.01
    max_offset_m: float = 2.0
    block_px: int = 2
    context_m: float = 2.0


@dataclass(frozen=True)
class RefinedPlan:
    """What :func:`refine_plan_on_drivable` returns.

    Attributes:
        xy_ego_m: (H, 2) the refined waypoints, ego metres.
        offsets_m: (H,) each waypoint's move along its normal (left positive), metres.
        iterations: Gauss-Newton steps taken (0: the plan is returned as is: it was already clear of the edge, or
            no step lowered the cost).
        worst_corner_before_m: the largest signed distance of any footprint corner before, metres (> 0: off).
        worst_corner_after_m: the same after.
    """

    xy_ego_m: FloatArray
    offsets_m: FloatArray
    iterations: int
    worst_corner_before_m: float
    worst_corner_after_m: float


def _bilinear_with_gradient(field: np.ndarray, col: np.ndarray, row: np.ndarray) -> tuple[np.ndarray, ...]:
    """Bilinear samples of ``field`` (R, C) at float block coordinates, and the interpolant's exact gradient
    (d/dcol, d/drow). Points outside the field read −inf (nothing is known there: no cost) with a zero gradient."""
    n_rows, n_cols = field.shape
    inside = (col >= 0) & (col <= n_cols - 1) & (row >= 0) & (row <= n_rows - 1)
    if n_rows < 2 or n_cols < 2:
        return np.full(col.shape, -np.inf), np.zeros(col.shape), np.zeros(col.shape)
    c = np.clip(col, 0.0, n_cols - 1 - 1e-6)
    r = np.clip(row, 0.0, n_rows - 1 - 1e-6)
    c0, r0 = c.astype(np.int64), r.astype(np.int64)
    ac, ar = c - c0, r - r0
    f00, f01 = field[r0, c0], field[r0, c0 + 1]
    f10, f11 = field[r0 + 1, c0], field[r0 + 1, c0 + 1]
    top, bottom = f00 + (f01 - f00) * ac, f10 + (f11 - f10) * ac
    value = top + (bottom - top) * ar
    d_col = (f01 - f00) * (1.0 - ar) + (f11 - f10) * ar
    d_row = bottom - top
    return np.where(inside, value, -np.inf), np.where(inside, d_col, 0.0), np.where(inside, d_row, 0.0)


def _smoothness_matrix(horizon: int) -> FloatArray:
    """(H, H) D: second differences of (0, 0, o_0, …, o_{H−1}) from the first zero on (the last is dropped)."""
    full = np.zeros((horizon, horizon + 2))
    for i in range(horizon):
        full[i, i : i + 3] = (1.0, -2.0, 1.0)
    return full[:, 2:]


def refine_plan_on_drivable(
    xy_ego_m: np.ndarray,
    semantic_ids: np.ndarray,
    spec: InputSpec,
    config: RefineConfig = RefineConfig(),
    vehicle: VehicleParams = PACIFICA,
) -> RefinedPlan:
    """Move a plan's waypoints sideways so that the footprint keeps ``config.margin_m`` inside the crop's road.

    Args:
        xy_ego_m: (H, 2) waypoints, ego metres (the model's z*).
        semantic_ids: (S, S) uint8 class ids, the crop the model read (heading-up, at ``spec``'s geometry).
        spec: the crop's size, resolution and ego pixel.
        config: weights and limits.
        vehicle: the footprint (front / rear overhang from the rear axle, width).

    Raises:
        ValueError: a plan that is not (H, 2) finite, or a crop that does not match ``spec``.
    """
    xy = np.asarray(xy_ego_m, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 1 or not np.isfinite(xy).all():
        raise ValueError(f"plan must be (H, 2) finite ego metres, got {xy.shape}")
    size = spec.semantic_size_px
    if np.shape(semantic_ids) != (size, size):
        raise ValueError(f"semantic crop is {np.shape(semantic_ids)}, the input spec's is ({size}, {size})")
    # fixed per-waypoint frames: forward along the chord from the previous waypoint, the normal to its left
    prev = np.vstack([np.zeros((1, 2)), xy[:-1]])
    chord = xy - prev
    length = np.linalg.norm(chord, axis=1, keepdims=True)
    forward = np.where(length > 1e-6, chord / np.maximum(length, 1e-12), [1.0, 0.0])
    normal = np.stack([-forward[:, 1], forward[:, 0]], axis=1)
    half_w = 0.5 * vehicle.width_m
    along = np.array([vehicle.front_length_m, vehicle.front_length_m, -vehicle.rear_length_m, -vehicle.rear_length_m])
    side = np.array([half_w, -half_w, -half_w, half_w])
    corners0 = xy[:, None] + along[None, :, None] * forward[:, None] + side[None, :, None] * normal[:, None]

    res = spec.semantic_resolution_m_per_px
    ego_uv = spec.semantic_ego_pixel_uv or (size // 2, size // 2)  # InputSpec sets it; the default for the type
    pixel_from_ego = pixel_from_ego_matrix(res, (float(ego_uv[0]), float(ego_uv[1])))
    rot, trans = pixel_from_ego[:2, :2], pixel_from_ego[:2, 2]
    # the field on the window of blocks the footprints can reach (corners move at most max_offset_m)
    b = config.block_px
    blocks_per_px = 1.0 / b
    uv0 = corners0 @ rot.T + trans
    pad = int(np.ceil((config.max_offset_m + config.margin_m + config.context_m) / (res * b)))
    lo = np.floor((uv0.reshape(-1, 2).min(axis=0) + 0.5) * blocks_per_px - 0.5).astype(int) - pad
    hi = np.ceil((uv0.reshape(-1, 2).max(axis=0) + 0.5) * blocks_per_px - 0.5).astype(int) + pad + 1
    c0, r0 = np.maximum(lo, 0)
    c1, r1 = np.minimum(hi, size // b)
    h = len(xy)
    if c1 <= c0 or r1 <= r0:  # every footprint outside the crop: nothing is known there
        return RefinedPlan(xy.copy(), np.zeros(h), 0, -np.inf, -np.inf)
    field = signed_drivable_distance_m(semantic_ids[r0 * b : r1 * b, c0 * b : c1 * b], res, b)

    def residuals(offsets: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Signed corner distances (H, 4), the hinge residuals (H, 4) and their derivatives d r / d o_t (H, 4)."""
        corners = corners0 + offsets[:, None, None] * normal[:, None]
        uv = corners @ rot.T + trans
        col = (uv[..., 0] + 0.5) * blocks_per_px - 0.5 - c0
        row = (uv[..., 1] + 0.5) * blocks_per_px - 0.5 - r0
        d, d_col, d_row = _bilinear_with_gradient(field, col, row)
        grad_uv = np.stack([d_col, d_row], axis=-1) * blocks_per_px  # per crop pixel
        grad_ego = grad_uv @ rot  # d d / d (ego x, ego y)
        r = np.maximum(d + config.margin_m, 0.0)
        jac = np.where(r > 0.0, np.einsum("hkj,hj->hk", grad_ego, normal), 0.0)
        return d, r, jac

    offsets = np.zeros(h)
    d, r, jac = residuals(offsets)
    worst_before = float(np.max(d))
    if not (r > 0.0).any():
        return RefinedPlan(xy.copy(), offsets, 0, worst_before, worst_before)
    dmat = _smoothness_matrix(h)
    reg = config.smoothness_weight * dmat.T @ dmat + config.offset_weight * np.eye(h)

    def cost(offsets: FloatArray, r: FloatArray) -> float:
        return float(np.sum(r * r) + offsets @ reg @ offsets)

    current = cost(offsets, r)
    iterations = 0
    for _ in range(config.max_iterations):
        grad = (r * jac).sum(axis=1) + reg @ offsets
        hess = np.diag((jac * jac).sum(axis=1)) + reg
        step = np.linalg.solve(hess, -grad)
        for _ in range(4):  # backtrack when the hinge's kinks make the full step overshoot
            trial = np.clip(offsets + step, -config.max_offset_m, config.max_offset_m)
            d_t, r_t, jac_t = residuals(trial)
            new = cost(trial, r_t)
            if new <= current:
                break
            step = 0.5 * step
        else:
            break
        moved = float(np.max(np.abs(trial - offsets)))
        offsets, d, r, jac, current = trial, d_t, r_t, jac_t, new
        iterations += 1
        if moved < config.tolerance_m:
            break
    return RefinedPlan(xy + offsets[:, None] * normal, offsets, iterations, worst_before, float(np.max(d)))
