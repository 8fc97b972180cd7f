"""Multimodality metrics over a mixture's modes, as small pure numpy functions (no torch).

Shapes: ``gt_xy`` (N, H, 2) and ``modes_xy`` (N, K, H, 2) in the ego frame (metres), ``mode_probs`` (N, K)
summing to 1 per sample. Modes are ranked by probability (descending; ties by index) before any top-K cut, as
the Argoverse 2 motion-forecasting evaluation does. Every metric is computed per sample (an (N,) array) and then
averaged, so any subset aggregates the same way.

Definitions (AV2's ``datasets/motion_forecasting/eval/metrics.py`` for the first four):

- ``min_ade_at_k_m`` / ``min_fde_at_k_m``: over the K most likely modes, the least mean displacement (resp. the
  least final displacement), metres.
- ``miss_rate_at_k``: share of samples where no one of the K most likely modes ends within ``miss_m`` (2 m) of
  the ground truth's last point.
- ``brier_min_fde_at_k_m``: minFDE_K + (1 − p)², p the probability of the mode with the least FDE among the K.
- ``mode_diversity_m``: mean pairwise distance between the final points of the modes with p ≥ ``min_prob``
  (0.05); 0 when fewer than two such modes.
- ``distinct_endpoints``: number of modes with p ≥ ``min_prob`` left after non-maximum suppression of their
  final points at ``nms_m`` (2.5 m): modes visited by probability, each kept unless its end lies within
  ``nms_m`` of a kept one's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tridentnet.errors import TridentnetError

#: K values reported by default.
DEFAULT_KS: tuple[int, ...] = (1, 3, 6, 12)


def _check(gt_xy: np.ndarray, modes_xy: np.ndarray, mode_probs: np.ndarray) -> tuple[np.ndarray, ...]:
    gt = np.asarray(gt_xy, dtype=np.float64)
    modes = np.asarray(modes_xy, dtype=np.float64)
    probs = np.asarray(mode_probs, dtype=np.float64)
    if gt.ndim != 3 or gt.shape[-1] != 2:
        raise TridentnetError(f"gt_xy must have shape (N, H, 2), got {gt.shape}")
    if modes.ndim != 4 or modes.shape[0] != gt.shape[0] or modes.shape[2:] != gt.shape[1:]:
        raise TridentnetError(f"modes_xy must have shape (N, K, H, 2) matching gt_xy {gt.shape}, got {modes.shape}")
    if probs.shape != modes.shape[:2]:
        raise TridentnetError(f"mode_probs must have shape {modes.shape[:2]}, got {probs.shape}")
    return gt, modes, probs


def rank_modes(mode_probs: np.ndarray) -> np.ndarray:
    """(N, K) int64 mode indices per sample by descending probability (stable: ties keep index order)."""
    return np.argsort(-np.asarray(mode_probs, dtype=np.float64), axis=1, kind="stable")


def top_k_errors(
    gt_xy: np.ndarray, modes_xy: np.ndarray, mode_probs: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample, over the ``k`` most likely modes: (ADE (N, k), FDE (N, k), probabilities (N, k)), metres."""
    gt, modes, probs = _check(gt_xy, modes_xy, mode_probs)
    if not 1 <= k <= modes.shape[1]:
        raise TridentnetError(f"k must be between 1 and the number of modes ({modes.shape[1]}), got {k}")
    order = rank_modes(probs)[:, :k]
    top = np.take_along_axis(modes, order[:, :, None, None], axis=1)  # (N, k, H, 2)
    d = np.linalg.norm(top - gt[:, None], axis=-1)  # (N, k, H)
    return d.mean(axis=2), d[:, :, -1], np.take_along_axis(probs, order, axis=1)


def per_sample_multimodality(
    gt_xy: np.ndarray,
    modes_xy: np.ndarray,
    mode_probs: np.ndarray,
    ks: Sequence[int] = DEFAULT_KS,
    miss_m: float = 2.0,
    min_prob: float = 0.05,
    nms_m: float = 2.5,
) -> dict[str, np.ndarray]:
    """Every metric of the module docstring per sample: keys ``min_ade_at_{k}_m``, ``min_fde_at_{k}_m``,
    ``miss_rate_at_{k}``, ``brier_min_fde_at_{k}_m`` for each k ≤ K, ``mode_diversity_m`` and
    ``distinct_endpoints``; each (N,) float64."""
    gt, modes, probs = _check(gt_xy, modes_xy, mode_probs)
    out: dict[str, np.ndarray] = {}
    for k in ks:
        if k > modes.shape[1]:
            continue
        ade, fde, p = top_k_errors(gt, modes, probs, k)
        best = np.argmin(fde, axis=1)
        rows = np.arange(len(gt))
        out[f"min_ade_at_{k}_m"] = ade.min(axis=1)
        out[f"min_fde_at_{k}_m"] = fde[rows, best]
        out[f"miss_rate_at_{k}"] = (fde.min(axis=1) > miss_m).astype(np.float64)
        out[f"brier_min_fde_at_{k}_m"] = fde[rows, best] + (1.0 - p[rows, best]) ** 2
    ends = modes[:, :, -1]  # (N, K, 2)
    diversity = np.zeros(len(gt))
    distinct = np.zeros(len(gt))
    order = rank_modes(probs)
    for i in range(len(gt)):
        keep = [int(k) for k in order[i] if probs[i, k] >= min_prob]
        if len(keep) >= 2:
            e = ends[i, keep]
            pair = np.linalg.norm(e[:, None] - e[None], axis=-1)
            diversity[i] = pair[np.triu_indices(len(keep), 1)].mean()
        kept: list[np.ndarray] = []
        for k in keep:
            if all(np.linalg.norm(ends[i, k] - e) > nms_m for e in kept):
                kept.append(ends[i, k])
        distinct[i] = len(kept)
    out["mode_diversity_m"] = diversity
    out["distinct_endpoints"] = distinct
    return out


def multimodality_metrics(
    gt_xy: np.ndarray, modes_xy: np.ndarray, mode_probs: np.ndarray, ks: Sequence[int] = DEFAULT_KS, **kwargs: float
) -> dict[str, float]:
    """Means over samples of :func:`per_sample_multimodality` (the ``multimodality`` section of metrics.json)."""
    return {
        key: float(v.mean()) for key, v in per_sample_multimodality(gt_xy, modes_xy, mode_probs, ks, **kwargs).items()
    }
