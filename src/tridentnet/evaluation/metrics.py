"""Trajectory metrics of the paper (§4.3) and the lab's evaluation, as small pure numpy functions (no torch).

All trajectories are in the ego frame (x forward, y left, metres, origin at the rear axle). Shapes:
``gt_xy`` (N, H, 2), ``pred_xy`` (N, H, 2), ``modes_xy`` (N, K, H, 2), ``modes_cov`` (N, K, H, 2, 2),
``mode_probs`` (N, K). Every metric is first computed per sample (an (N,) array) and then averaged over
samples, so that any subset (a manoeuvre) aggregates the same way.

Definitions (displacement d_h = ‖y_h − ŷ_h‖, metres, h = 1..H):

- ``ade_full_m``: mean over samples of mean_h d_h.
- ``ade_half_m``: the same over the first ⌊(H−1)/2⌋ waypoints (4 for H = 10, 7 for H = 15).
- ``fde_m``: mean over samples of d_H.
- ``mde_m``: mean over samples of max_h d_h.
- ``min_ade_k_m`` / ``min_fde_k_m``: mean over samples of the minimum over the K modes of that mode's ADE
  (resp. FDE); the two minima are taken independently (the mode with the least ADE need not have the least FDE).
- ``nll``: the mixture's negative log-likelihood in nats per waypoint: for each step h the K bivariate Gaussians
  N(μ_kh, Σ_kh) weighted by p(z=k|m) form a mixture; −log of its density at y_h is averaged over the H steps
  of a sample, then over samples. No clamp (a clamp would hide over-confident models). Positions in metres,
  so the density is per m².
- ``compliance``: share of predicted waypoints whose pixel in the ego semantic crop (nearest pixel) is road,
  lane marking or crosswalk. Waypoints that fall outside the crop count as not compliant (the denominator is
  always H per sample); with the default 80 m crop no waypoint of H10-S3 or H15-S2 can leave it. The crop's
  resolution and ego pixel are the dataset's (``InputSpec``), whatever they are.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import apply_transform, pixel_from_ego_matrix
from tridentnet.scene.classes import DRIVABLE_CLASSES

#: The metric keys of metrics.json, in the order of the report.
METRIC_KEYS: tuple[str, ...] = (
    "ade_full_m",
    "ade_half_m",
    "fde_m",
    "mde_m",
    "min_ade_k_m",
    "min_fde_k_m",
    "nll",
    "compliance",
)

_LOG_2PI = float(np.log(2.0 * np.pi))


def half_horizon(horizon: int) -> int:
    """Number of waypoints ADE_HALF averages over: ⌊(H − 1) / 2⌋ (4 for H = 10, 7 for H = 15)."""
    if horizon < 3:
        raise TridentnetError(f"ADE_HALF needs a horizon of at least 3 waypoints, got {horizon}")
    return (horizon - 1) // 2


def _check_xy(name: str, arr: np.ndarray, ndim: int) -> np.ndarray:
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim != ndim or a.shape[-1] != 2:
        raise TridentnetError(f"{name} must have {ndim} dimensions ending in 2, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise TridentnetError(f"{name} holds NaN or infinite values")
    return a


def displacement_errors(pred_xy: np.ndarray, gt_xy: np.ndarray) -> np.ndarray:
    """Euclidean error of every waypoint.

    Args:
        pred_xy: (N, H, 2) predicted waypoints, ego frame, metres (or (N, K, H, 2) for K modes).
        gt_xy: (N, H, 2) ground-truth waypoints, ego frame, metres.

    Returns:
        (N, H) (or (N, K, H)) errors in metres.
    """
    gt = _check_xy("gt_xy", gt_xy, 3)
    pred = np.asarray(pred_xy, dtype=np.float64)
    if pred.ndim == 4:
        gt = gt[:, None]
    if pred.shape[-2:] != gt.shape[-2:] or pred.shape[0] != gt.shape[0]:
        raise TridentnetError(f"predictions of shape {pred.shape} do not match ground truth of shape {gt.shape}")
    if not np.all(np.isfinite(pred)):
        raise TridentnetError("predictions hold NaN or infinite values")
    return np.linalg.norm(pred - gt, axis=-1)


def per_sample_displacement_metrics(pred_xy: np.ndarray, gt_xy: np.ndarray) -> dict[str, np.ndarray]:
    """ADE_FULL, ADE_HALF, FDE and MDE of one trajectory per sample, each (N,) metres."""
    err = displacement_errors(pred_xy, gt_xy)
    n_half = half_horizon(err.shape[-1])
    return {
        "ade_full_m": err.mean(axis=-1),
        "ade_half_m": err[:, :n_half].mean(axis=-1),
        "fde_m": err[:, -1],
        "mde_m": err.max(axis=-1),
    }


def per_sample_min_over_modes(modes_xy: np.ndarray, gt_xy: np.ndarray) -> dict[str, np.ndarray]:
    """minADE_K and minFDE_K per sample, each (N,) metres (minima over the K modes taken independently)."""
    modes = _check_xy("modes_xy", modes_xy, 4)
    err = displacement_errors(modes, gt_xy)  # (N, K, H)
    return {"min_ade_k_m": err.mean(axis=-1).min(axis=-1), "min_fde_k_m": err[..., -1].min(axis=-1)}


def gaussian_log_density(xy: np.ndarray, mean_xy: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """log N(xy; mean, cov) of bivariate Gaussians, broadcast over leading axes (nats, density per m²).

    Args:
        xy: (..., 2) points, metres.
        mean_xy: (..., 2) means, metres.
        cov: (..., 2, 2) covariances, m², symmetric positive definite.

    Returns:
        (...) log densities.
    """
    cov = np.asarray(cov, dtype=np.float64)
    a, d = cov[..., 0, 0], cov[..., 1, 1]
    b = 0.5 * (cov[..., 0, 1] + cov[..., 1, 0])
    det = a * d - b * b
    if not np.all(np.isfinite(det)) or np.any(det <= 0.0) or np.any(a <= 0.0):
        raise TridentnetError("a covariance is not positive definite (or holds NaN)")
    r = np.asarray(xy, dtype=np.float64) - np.asarray(mean_xy, dtype=np.float64)
    rx, ry = r[..., 0], r[..., 1]
    maha = (d * rx * rx - 2.0 * b * rx * ry + a * ry * ry) / det
    return -_LOG_2PI - 0.5 * np.log(det) - 0.5 * maha


def _logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(x - m), axis=axis))


def _check_mixture(
    modes_xy: np.ndarray, modes_cov: np.ndarray, mode_probs: np.ndarray, gt: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    modes = _check_xy("modes_xy", modes_xy, 4)
    cov = np.asarray(modes_cov, dtype=np.float64)
    probs = np.asarray(mode_probs, dtype=np.float64)
    if cov.shape != modes.shape + (2,):
        raise TridentnetError(f"modes_cov must have shape {modes.shape + (2,)}, got {cov.shape}")
    if probs.shape != modes.shape[:2]:
        raise TridentnetError(f"mode_probs must have shape {modes.shape[:2]}, got {probs.shape}")
    if np.any(probs < 0.0) or not np.allclose(probs.sum(axis=1), 1.0, atol=1e-3):
        raise TridentnetError("mode_probs must be non-negative and sum to 1 over the modes")
    if modes.shape[0] != gt.shape[0] or modes.shape[2:] != gt.shape[1:]:
        raise TridentnetError(f"modes of shape {modes.shape} do not match ground truth of shape {gt.shape}")
    return modes, cov, probs


def per_sample_mixture_nll(
    modes_xy: np.ndarray, modes_cov: np.ndarray, mode_probs: np.ndarray, gt_xy: np.ndarray
) -> np.ndarray:
    """Per-step Gaussian-mixture NLL averaged over the H steps, (N,) nats per waypoint (see module doc)."""
    gt = _check_xy("gt_xy", gt_xy, 3)
    modes, cov, probs = _check_mixture(modes_xy, modes_cov, mode_probs, gt)
    with np.errstate(divide="ignore"):
        log_w = np.log(probs)[:, :, None]  # (N, K, 1)
    log_comp = gaussian_log_density(gt[:, None], modes, cov)  # (N, K, H)
    log_mix = _logsumexp(log_w + log_comp, axis=1)  # (N, H)
    return -log_mix.mean(axis=-1)


def posterior_mode_probs(
    modes_xy: np.ndarray, modes_cov: np.ndarray, mode_probs: np.ndarray, gt_xy: np.ndarray
) -> np.ndarray:
    """The generative model's exact posterior over modes given the ground truth, (N, K).

    p(z=k | m, y) ∝ p(z=k | m) · Π_h N(y_h; μ_kh, Σ_kh): the CVAE's trajectory likelihood p(y|m) =
    Σ_z p(z|m) p(y|m,z), inverted by Bayes' rule. Used for the posterior-best-mode upper bound when the model
    does not expose its recognition network q(z|m, y).
    """
    gt = _check_xy("gt_xy", gt_xy, 3)
    modes, cov, probs = _check_mixture(modes_xy, modes_cov, mode_probs, gt)
    with np.errstate(divide="ignore"):
        log_joint = np.log(probs) + gaussian_log_density(gt[:, None], modes, cov).sum(axis=-1)  # (N, K)
    log_post = log_joint - _logsumexp(log_joint, axis=1)[:, None]
    return np.exp(log_post)


def per_sample_compliance(
    pred_xy: np.ndarray,
    semantic: np.ndarray,
    resolution_m_per_px: float,
    ego_pixel_uv: tuple[float, float] | None = None,
    drivable_classes: Sequence[int] = DRIVABLE_CLASSES,
) -> np.ndarray:
    """Share of each sample's waypoints that fall on a drivable class of its semantic crop, (N,) in [0, 1].

    Args:
        pred_xy: (N, H, 2) waypoints, ego frame, metres.
        semantic: (N, S, S) uint8 ego-centric heading-up class ids.
        resolution_m_per_px: metres per pixel of the crop (the dataset's ``input_spec.semantic_resolution_m_per_px``).
        ego_pixel_uv: (u, v) of the ego origin; None → (W // 2, H // 2).
        drivable_classes: class ids that count as compliant.

    Waypoints outside the crop count as not compliant.
    """
    pred = _check_xy("pred_xy", pred_xy, 3)
    sem = np.asarray(semantic)
    if sem.ndim != 3 or sem.shape[0] != pred.shape[0]:
        raise TridentnetError(f"semantic must have shape (N={pred.shape[0]}, H, W), got {sem.shape}")
    n, h_px, w_px = sem.shape
    if ego_pixel_uv is None:
        ego_pixel_uv = (w_px // 2, h_px // 2)
    uv = np.rint(apply_transform(pixel_from_ego_matrix(resolution_m_per_px, ego_pixel_uv), pred)).astype(np.int64)
    u, v = uv[..., 0], uv[..., 1]
    inside = (u >= 0) & (u < w_px) & (v >= 0) & (v < h_px)
    rows = np.broadcast_to(np.arange(n)[:, None], u.shape)
    cls = np.zeros(u.shape, dtype=np.int64)
    cls[inside] = sem[rows[inside], v[inside], u[inside]]
    ok = inside & np.isin(cls, np.asarray(drivable_classes))
    return ok.mean(axis=-1)


def per_sample_metrics(
    gt_xy: np.ndarray,
    pred_xy: np.ndarray,
    modes_xy: np.ndarray | None = None,
    modes_cov: np.ndarray | None = None,
    mode_probs: np.ndarray | None = None,
) -> dict[str, np.ndarray | None]:
    """Every metric of :data:`METRIC_KEYS` per sample, (N,) each, or None where it is undefined.

    A deterministic predictor (no modes) has K = 1: minADE_K and minFDE_K equal its ADE and FDE, and its NLL is
    None (it has no distribution). NLL needs ``modes_cov`` and ``mode_probs``. Compliance needs the crops and
    their geometry: it is None here; set it from :func:`per_sample_compliance`.
    """
    out: dict[str, np.ndarray | None] = dict(per_sample_displacement_metrics(pred_xy, gt_xy))
    if modes_xy is None:
        out["min_ade_k_m"] = out["ade_full_m"]
        out["min_fde_k_m"] = out["fde_m"]
    else:
        out.update(per_sample_min_over_modes(modes_xy, gt_xy))
    if modes_xy is not None and modes_cov is not None and mode_probs is not None:
        out["nll"] = per_sample_mixture_nll(modes_xy, modes_cov, mode_probs, gt_xy)
    else:
        out["nll"] = None
    out["compliance"] = None
    return out


def aggregate(per_sample: Mapping[str, np.ndarray | None], mask: np.ndarray | None = None) -> dict:
    """Mean of each per-sample metric over the samples in ``mask`` (all if None), plus ``n_samples``.

    Returns a dict with the keys of :data:`METRIC_KEYS` (floats, or None when undefined or no sample) and
    ``n_samples`` (int).
    """
    n_total = len(next(v for v in per_sample.values() if v is not None))
    sel = np.ones(n_total, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    n = int(sel.sum())
    out: dict = {}
    for key in METRIC_KEYS:
        values = per_sample.get(key)
        out[key] = None if values is None or n == 0 else float(np.mean(np.asarray(values)[sel]))
    out["n_samples"] = n
    return out


def per_manoeuvre(
    per_sample: Mapping[str, np.ndarray | None], manoeuvre: np.ndarray, names: Sequence[str]
) -> dict[str, dict]:
    """:func:`aggregate` for each manoeuvre id; every name appears (``n_samples`` 0 and None metrics if absent).

    Args:
        per_sample: output of :func:`per_sample_metrics`.
        manoeuvre: (N,) integer manoeuvre ids, indices into ``names``.
        names: manoeuvre names by id, e.g. ("straight", "left", "right", "u_turn", "curve").
    """
    ids = np.asarray(manoeuvre).astype(np.int64)
    return {name: aggregate(per_sample, ids == i) for i, name in enumerate(names)}
