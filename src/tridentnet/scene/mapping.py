"""Probabilistic semantic mapping: fuse labelled LiDAR points into a global semantic map.

The paper's local scene comes from a map built offline: camera segmentation labels the LiDAR points, the points are
flattened to 2-D, and each cell keeps a probability over classes updated with the segmenter's confusion matrix.
For a cell with true class ``c`` and independent observations ``o_1 … o_n``::

    log P(c | o_1..n) = log P(c) + Σ_i log P(o_i | c) − log Z,     P(o | c) = confusion[c, o]

The update is additive, so the mapper stores only per-cell counts of each observed label, ``counts[v, u, o]``,
and the log-posterior is ``log_prior + counts @ log(confusion).T``: exact, order-independent, cheap to merge
(maps from several drives add), and integer (so re-running is bit-identical).
"""

from __future__ import annotations

import numpy as np

from tridentnet.geometry.se2 import Pose2, apply_transform
from tridentnet.scene.classes import NUM_CLASSES, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap


def default_confusion(num_classes: int = NUM_CLASSES, accuracy: float = 0.85) -> np.ndarray:
    """A confusion matrix ``P(observed | true)`` (rows true, columns observed) with ``accuracy`` on the diagonal
    and the rest spread evenly over the other known classes; the unknown row/column is uniform."""
    if not 0.0 < accuracy < 1.0:
        raise ValueError(f"accuracy must be in (0, 1), got {accuracy}")
    k = num_classes - 1
    conf = np.full((num_classes, num_classes), (1.0 - accuracy) / max(k - 1, 1))
    np.fill_diagonal(conf, accuracy)
    conf[UNKNOWN, :] = 1.0 / num_classes
    conf[:, UNKNOWN] = 1e-6
    return conf / conf.sum(axis=1, keepdims=True)


class SemanticMapper:
    """Fuses labelled points into a north-up grid covering [x_min, x_max] × [y_min, y_max] (local metres).

    Args:
        x_min_m, y_min_m, x_max_m, y_max_m: extent of the map, local frame, metres.
        resolution_m_per_px: cell size, metres.
        confusion: (C, C) P(observed label | true class), rows sum to 1. Default: :func:`default_confusion`.
        prior: (C,) prior over true classes; default uniform over the known classes.
    """

    def __init__(
        self,
        x_min_m: float,
        y_min_m: float,
        x_max_m: float,
        y_max_m: float,
        resolution_m_per_px: float = 0.2,
        confusion: np.ndarray | None = None,
        prior: np.ndarray | None = None,
    ) -> None:
        if x_max_m <= x_min_m or y_max_m <= y_min_m:
            raise ValueError("map extent is empty")
        self.resolution_m_per_px = float(resolution_m_per_px)
        conf = default_confusion() if confusion is None else np.asarray(confusion, dtype=np.float64)
        c = conf.shape[0]
        if conf.shape != (c, c) or not np.allclose(conf.sum(axis=1), 1.0, atol=1e-6) or np.any(conf < 0):
            raise ValueError("confusion must be a (C, C) matrix of P(observed | true) whose rows sum to 1")
        self.num_classes = c
        self.log_confusion = np.log(np.clip(conf, 1e-12, None))
        if prior is None:
            prior = np.ones(c)
            prior[UNKNOWN] = 0.0
        prior = np.asarray(prior, dtype=np.float64)
        self.log_prior = np.log(np.clip(prior / prior.sum(), 1e-300, None))
        w = int(np.ceil((x_max_m - x_min_m) / self.resolution_m_per_px)) + 1
        h = int(np.ceil((y_max_m - y_min_m) / self.resolution_m_per_px)) + 1
        self._template = SemanticMap.north_up(np.zeros((1, 1), np.uint8), x_min_m, y_max_m, self.resolution_m_per_px)
        self.pixel_from_local = self._template.pixel_from_local
        self.counts = np.zeros((h, w, c), dtype=np.uint32)

    @property
    def shape_hw(self) -> tuple[int, int]:
        return (self.counts.shape[0], self.counts.shape[1])

    def integrate(self, points_xy_local_m: np.ndarray, labels: np.ndarray) -> int:
        """Add observations: points (N, 2) local metres with segmenter labels (N,) ints in [0, C).

        Returns the number of points that fell inside the map (the others are ignored).
        """
        pts = np.asarray(points_xy_local_m, dtype=np.float64)
        lab = np.asarray(labels)
        if pts.ndim != 2 or pts.shape[1] != 2 or lab.shape != (len(pts),):
            raise ValueError(f"points must be (N, 2) and labels (N,), got {pts.shape} and {lab.shape}")
        if len(lab) and (lab.min() < 0 or lab.max() >= self.num_classes):
            raise ValueError(f"labels must be in [0, {self.num_classes}), got [{lab.min()}, {lab.max()}]")
        uv = np.rint(apply_transform(self.pixel_from_local, pts)).astype(np.int64)
        h, w = self.shape_hw
        ok = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        flat = (uv[ok, 1] * w + uv[ok, 0]) * self.num_classes + lab[ok].astype(np.int64)
        cells, n = np.unique(flat, return_counts=True)  # O(points), not O(map): scans touch a few cells
        self.counts.reshape(-1)[cells] += n.astype(np.uint32)
        return int(ok.sum())

    def integrate_scan(
        self,
        points_xyz_sensor_m: np.ndarray,
        labels: np.ndarray,
        local_from_sensor: Pose2,
        z_range_m: tuple[float, float] = (-3.0, 0.5),
    ) -> int:
        """Add one labelled LiDAR scan: points (N, 3) in the sensor frame (x forward, y left, z up, metres),
        flattened to 2-D after keeping ``z_range_m`` (ground-level points), placed with the sensor's pose."""
        p = np.asarray(points_xyz_sensor_m, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"scan points must be (N, 3), got {p.shape}")
        keep = (p[:, 2] >= z_range_m[0]) & (p[:, 2] <= z_range_m[1])
        return self.integrate(local_from_sensor.to_parent(p[keep, :2]), np.asarray(labels)[keep])

    def log_posterior(self) -> np.ndarray:
        """(H, W, C) unnormalised log P(class | observations) per cell."""
        return self.log_prior + self.counts.astype(np.float64) @ self.log_confusion.T

    def probabilities(self) -> np.ndarray:
        """(H, W, C) normalised posterior per cell (the prior where nothing was observed)."""
        lp = self.log_posterior()
        lp -= lp.max(axis=-1, keepdims=True)
        p = np.exp(lp)
        return p / p.sum(axis=-1, keepdims=True)

    def to_semantic_map(self, min_observations: int = 1, min_probability: float = 0.0) -> SemanticMap:
        """The MAP class per cell; cells with fewer than ``min_observations`` points, or whose best class is less
        likely than ``min_probability``, are unknown."""
        n_obs = self.counts.sum(axis=-1)
        if min_probability > 0.0:
            p = self.probabilities()
            best = p.argmax(axis=-1)
            sure = p.max(axis=-1) >= min_probability
        else:
            best = self.log_posterior().argmax(axis=-1)
            sure = True
        ids = np.where((n_obs >= min_observations) & sure, best, UNKNOWN).astype(np.uint8)
        return SemanticMap(ids, self.pixel_from_local.copy(), self.resolution_m_per_px)
