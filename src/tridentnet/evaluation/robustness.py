"""Robustness to other sensor set-ups (the paper's claim, §1): rigid perturbations of the model's inputs.

Two kinds, each a rigid transform E = (dx_m, dy_m, dyaw_deg) in the ego frame (x forward, y left, metres):

- ``calibration``: the local semantic map is misregistered by E (a camera/LiDAR calibration error): what lies
  at ego point q appears in the crop at E·q. Only the semantic crop changes; the global plan comes from GPS
  and OSM. Predictions are compared with the unchanged ground truth.
- ``reference``: the ego reference point moves to ``ego_from_ref`` = E (e.g. 1 m forward: a vehicle whose
  localisation origin is not the rear axle). Both images are re-centred on the new reference (the content at
  ego point q appears at ref_from_ego·q), the route points are expressed in the reference frame, and the
  model's outputs are mapped back into the ego frame by the known ``ego_from_ref`` (means and covariances)
  before scoring.

Crops are re-warped with ``cv2.warpAffine`` (nearest neighbour, class ids stay exact) at the resolutions and ego
pixels of the dataset's :class:`~tridentnet.input_spec.InputSpec`; pixels that come from outside the stored crop
become 0 (unknown / background): a band of |shift| / resolution pixels at one edge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from tridentnet.batch import BEST_COV_M2, BEST_XY_M, MODES_COV_M2, MODES_XY_M, ROUTE_POINT_VALID
from tridentnet.errors import TridentnetError
from tridentnet.evaluation.metrics import METRIC_KEYS
from tridentnet.geometry.se2 import Pose2, apply_transform, pixel_from_ego_matrix
from tridentnet.input_spec import InputSpec


@dataclass(frozen=True)
class Perturbation:
    """A named rigid perturbation; ``kind`` is "calibration" or "reference" (see the module doc)."""

    name: str
    kind: str
    dx_m: float = 0.0
    dy_m: float = 0.0
    dyaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("calibration", "reference"):
            raise TridentnetError(f"perturbation {self.name!r}: kind must be 'calibration' or 'reference'")

    @property
    def pose(self) -> Pose2:
        """E as a pose: ``new_from_old`` for a calibration error, ``ego_from_ref`` for a moved reference."""
        return Pose2(self.dx_m, self.dy_m, math.radians(self.dyaw_deg))

    def describe(self) -> dict[str, float | str]:
        """The perturbation as metrics.json records it."""
        return {"kind": self.kind, "dx_m": self.dx_m, "dy_m": self.dy_m, "dyaw_deg": self.dyaw_deg}


#: The perturbations ``evaluate`` reports: 0.5 m lateral + 2° calibration error; the reference 1 m forward.
DEFAULT_PERTURBATIONS: tuple[Perturbation, ...] = (
    Perturbation("calibration_0.5m_2deg", "calibration", dx_m=0.0, dy_m=0.5, dyaw_deg=2.0),
    Perturbation("reference_forward_1m", "reference", dx_m=1.0, dy_m=0.0, dyaw_deg=0.0),
)


def warp_ego_images(
    images: np.ndarray, new_from_old: np.ndarray, resolution_m_per_px: float, ego_pixel_uv: tuple[float, float] | None
) -> np.ndarray:
    """Re-render heading-up ego-centric images in a moved frame, nearest neighbour, outside → 0.

    Args:
        images: (N, S, S) uint8 class ids or codes.
        new_from_old: 3×3 rigid transform, ego metres: a point at q in the old image appears at new_from_old·q.
        resolution_m_per_px: metres per pixel.
        ego_pixel_uv: (u, v) of the ego origin; None → (S // 2, S // 2).

    Returns:
        (N, S, S) uint8.
    """
    imgs = np.asarray(images)
    if imgs.ndim != 3:
        raise TridentnetError(f"images must have shape (N, H, W), got {imgs.shape}")
    h_px, w_px = imgs.shape[1:]
    if ego_pixel_uv is None:
        ego_pixel_uv = (w_px // 2, h_px // 2)
    pixel_from_ego = pixel_from_ego_matrix(resolution_m_per_px, ego_pixel_uv)
    # warpAffine with WARP_INVERSE_MAP wants src_from_dst: pixel_old ← ego_old ← ego_new ← pixel_new.
    src_from_dst = pixel_from_ego @ np.linalg.inv(new_from_old) @ np.linalg.inv(pixel_from_ego)
    m = src_from_dst[:2].astype(np.float64)
    out = np.empty_like(imgs)
    for i in range(imgs.shape[0]):
        out[i] = cv2.warpAffine(
            np.ascontiguousarray(imgs[i]),
            m,
            (w_px, h_px),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
    return out


def perturb_batch(
    batch: Mapping[str, np.ndarray], perturbation: Perturbation, input_spec: InputSpec
) -> dict[str, np.ndarray]:
    """The model inputs as the perturbed set-up sees them (numpy batch in, numpy batch out; others copied).

    Args:
        batch: a sample batch (keys of :mod:`tridentnet.batch`).
        perturbation: what to apply.
        input_spec: the batch's image geometry (resolutions and ego pixels).
    """
    out = dict(batch)
    e = perturbation.pose
    sem_res, sem_uv = input_spec.semantic_resolution_m_per_px, input_spec.semantic_ego_pixel_uv
    if perturbation.kind == "calibration":
        out["semantic"] = warp_ego_images(batch["semantic"], e.matrix(), sem_res, sem_uv)
        return out
    ref_from_ego = e.inverse_matrix()
    out["semantic"] = warp_ego_images(batch["semantic"], ref_from_ego, sem_res, sem_uv)
    if "plan" in batch:
        out["plan"] = warp_ego_images(
            batch["plan"], ref_from_ego, input_spec.plan_resolution_m_per_px, input_spec.plan_ego_pixel_uv
        )
    if "route_points" in batch:
        rp = np.array(batch["route_points"], dtype=np.float32, copy=True)
        valid = rp[..., ROUTE_POINT_VALID] > 0.5
        moved = apply_transform(ref_from_ego, rp[..., :2]).astype(np.float32)
        rp[..., :2] = np.where(valid[..., None], moved, rp[..., :2])
        out["route_points"] = rp
    if "waypoints" in batch:
        out["waypoints"] = apply_transform(ref_from_ego, batch["waypoints"]).astype(np.float32)
    return out


def restore_predictions(pred: Mapping[str, np.ndarray], perturbation: Perturbation) -> dict[str, np.ndarray]:
    """Map model outputs back into the ego frame: identity for a calibration error, ``ego_from_ref`` otherwise.

    Keys handled: "best_xy_m" (B,H,2), "best_cov_m2" (B,H,2,2), "modes_xy_m" (B,K,H,2), "modes_cov_m2"
    (B,K,H,2,2), "posterior_xy_m" (B,H,2); others ("mode_probs", ...) are passed through.
    """
    out = dict(pred)
    if perturbation.kind == "calibration":
        return out
    ego_from_ref = perturbation.pose.matrix()
    rot = ego_from_ref[:2, :2]
    for key in (BEST_XY_M, MODES_XY_M, "posterior_xy_m"):
        if key in pred:
            out[key] = apply_transform(ego_from_ref, pred[key])
    for key in (BEST_COV_M2, MODES_COV_M2):
        if key in pred:
            out[key] = rot @ np.asarray(pred[key], dtype=np.float64) @ rot.T
    return out


def metric_deltas(perturbed: Mapping[str, float | None], nominal: Mapping[str, float | None]) -> dict:
    """Perturbed minus nominal for each metric of :data:`METRIC_KEYS` (None where either is None)."""
    out = {}
    for key in METRIC_KEYS:
        a, b = perturbed.get(key), nominal.get(key)
        out[key] = None if a is None or b is None else float(a) - float(b)
    return out
