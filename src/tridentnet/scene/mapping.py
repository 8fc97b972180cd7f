"""Probabilistic semantic mapping: fuse labelled LiDAR points into a global semantic map.

The paper's local scene comes from a map built offline: camera segmentation labels the LiDAR points, the points are
flattened to 2-D, and each cell keeps a probability over classes updated with the segmenter's confusion matrix.
For a cell with true class ``c`` and independent observations ``o_1 … o_n``::

    log P(c | o_1..n) = log P(c) + Σ_i log P(o_i | c) − log Z,     P(o | c) = confusion[c, o]

The update is additive, so the mapper stores only per-cell counts of each observed label, ``counts[v, u, o]``,
and the log-posterior is ``log_prior + counts @ log(confusion).T``: exact, order-independent, cheap to merge
(maps from several drives add), and integer (so re-running is bit-identical).

A cell's class is its most probable one *with spatial support*: among the classes observed at least
``min_support`` times in the ``support_px`` × ``support_px`` cells around it. A segmenter's mistakes come in
image blobs; one blob puts a few points of one ring, all with the same wrong label, into one or two cells, which
the per-cell update alone would accept (a thin class's confusion row makes one wrong crosswalk label outweigh
several right road labels). A real structure is seen by several rings and scans, so it has support.

Counts live in square tiles of ``TILE_PX`` cells allocated when a point first lands in them, so memory grows with
the area observed, not with the map's extent (a 2 × 2 km campus at 0.2 m/px would need 2.4 GB dense).
:meth:`SemanticMapper.save_counts` / :meth:`SemanticMapper.load_counts` store them (``.npz``, atomic) and
:meth:`SemanticMapper.merge` adds another mapper's: partial maps of several drives merge exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tridentnet.errors import InputFileError, require_file
from tridentnet.geometry.se2 import Pose2, apply_transform
from tridentnet.io import atomic_open
from tridentnet.scene.classes import NUM_CLASSES, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap

#: Side of the count tiles, cells.
TILE_PX = 256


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
        support_px: side of the square neighbourhood of the support rule, cells (odd).
        min_support: observations of a class a cell's neighbourhood must hold for the cell to take that class;
            when no class has them, the most probable class. 0 (default): no support rule.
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
        support_px: int = 1,
        min_support: int = 0,
    ) -> None:
        if x_max_m <= x_min_m or y_max_m <= y_min_m:
            raise ValueError("map extent is empty")
        if support_px < 1 or support_px % 2 == 0 or support_px > 2 * TILE_PX + 1 or min_support < 0:
            raise ValueError(f"need an odd support_px in [1, {2 * TILE_PX + 1}] and min_support >= 0")
        self.support_px = int(support_px)
        self.min_support = int(min_support)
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
        self._shape_hw = (h, w)
        self._tiles_x = (w + TILE_PX - 1) // TILE_PX
        self._tiles_y = (h + TILE_PX - 1) // TILE_PX
        #: tile index (row * tiles_x + column) → (TILE_PX, TILE_PX, C) uint32 counts.
        self.tiles: dict[int, np.ndarray] = {}

    @property
    def shape_hw(self) -> tuple[int, int]:
        return self._shape_hw

    @property
    def counts(self) -> np.ndarray:
        """(H, W, C) uint32 dense counts of each observed label per cell (assembled from the tiles)."""
        h, w = self._shape_hw
        out = np.zeros((h, w, self.num_classes), dtype=np.uint32)
        for key, tile in self.tiles.items():
            ty, tx = divmod(key, self._tiles_x)
            v0, u0 = ty * TILE_PX, tx * TILE_PX
            out[v0 : v0 + TILE_PX, u0 : u0 + TILE_PX] = tile[: h - v0, : w - u0]
        return out

    def observed_cells(self) -> int:
        """Number of cells with at least one observation."""
        return int(sum(int((t.sum(axis=-1) > 0).sum()) for t in self.tiles.values()))

    def memory_bytes(self) -> int:
        """Bytes held by the count tiles."""
        return int(sum(t.nbytes for t in self.tiles.values()))

    def integrate(self, points_xy_local_m: np.ndarray, labels: np.ndarray, once_per_cell: bool = False) -> int:
        """Add observations: points (N, 2) local metres with segmenter labels (N,) ints in [0, C).

        ``once_per_cell`` counts each (cell, label) pair once: the points of one camera image that land in one
        cell read the same few pixels, so their labels are one observation, not many independent ones.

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
        u, v, lab = uv[ok, 0], uv[ok, 1], lab[ok].astype(np.int64)
        c = self.num_classes
        key = (v // TILE_PX) * self._tiles_x + u // TILE_PX
        flat = (((v % TILE_PX) * TILE_PX + u % TILE_PX) * c + lab) + key * (TILE_PX * TILE_PX * c)
        cells, n = np.unique(flat, return_counts=True)  # O(points), not O(map): scans touch a few cells
        if once_per_cell:
            n = np.ones_like(n)
        tile_of, within = np.divmod(cells, TILE_PX * TILE_PX * c)
        bounds = np.flatnonzero(np.r_[True, tile_of[1:] != tile_of[:-1], True])
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            k = int(tile_of[a])
            tile = self.tiles.get(k)
            if tile is None:
                tile = self.tiles[k] = np.zeros((TILE_PX, TILE_PX, c), dtype=np.uint32)
            tile.reshape(-1)[within[a:b]] += n[a:b].astype(np.uint32)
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
        ids, _ = self.class_and_confidence(min_observations, min_probability)
        return SemanticMap(ids, self.pixel_from_local.copy(), self.resolution_m_per_px)

    def support(self, key: int) -> np.ndarray:
        """(TILE_PX, TILE_PX, C) int64: per cell of tile ``key``, the observations of each class in the
        ``support_px`` × ``support_px`` cells around it (the neighbouring tiles included)."""
        r, t = self.support_px // 2, TILE_PX
        ty, tx = divmod(key, self._tiles_x)
        pad = np.zeros((t + 2 * r, t + 2 * r, self.num_classes), dtype=np.int64)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ny, nx = ty + dy, tx + dx
                tile = (
                    self.tiles.get(ny * self._tiles_x + nx)
                    if 0 <= ny < self._tiles_y and 0 <= nx < self._tiles_x
                    else None
                )
                if tile is None:
                    continue
                # the neighbour's rows/columns in pad coordinates start at r + d * t; keep those inside pad
                v0, u0 = r + dy * t, r + dx * t
                a0, a1 = max(v0, 0), min(v0 + t, t + 2 * r)
                b0, b1 = max(u0, 0), min(u0 + t, t + 2 * r)
                if a0 < a1 and b0 < b1:
                    pad[a0:a1, b0:b1] = tile[a0 - v0 : a1 - v0, b0 - u0 : b1 - u0]
        s = np.zeros((t + 2 * r + 1, t + 2 * r + 1, self.num_classes), dtype=np.int64)
        s[1:, 1:] = pad.cumsum(axis=0).cumsum(axis=1)
        k = 2 * r + 1
        return s[k:, k:] - s[:-k, k:] - s[k:, :-k] + s[:-k, :-k]

    def _best(self, key: int, score: np.ndarray) -> np.ndarray:
        """(T, T) the best class of each cell of tile ``key`` by ``score`` (T, T, C), among the classes with
        spatial support where any has it."""
        if self.min_support <= 0:
            return score.argmax(axis=-1)
        ok = self.support(key) >= self.min_support
        supported = np.where(ok, score, -np.inf).argmax(axis=-1)
        return np.where(ok.any(axis=-1), supported, score.argmax(axis=-1))

    def class_and_confidence(
        self, min_observations: int = 1, min_probability: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) uint8 MAP class (as :meth:`to_semantic_map`; with spatial support when ``min_support`` > 0)
        and (H, W) uint8 its posterior probability × 255 (0 where nothing was observed), computed tile by tile."""
        h, w = self._shape_hw
        ids = np.zeros((h, w), dtype=np.uint8)
        conf = np.zeros((h, w), dtype=np.uint8)
        for key in sorted(self.tiles):
            counts = self.tiles[key]
            lp = self.log_prior + counts.astype(np.float64) @ self.log_confusion.T
            best = self._best(key, lp)
            lp -= lp.max(axis=-1, keepdims=True)
            p = np.exp(lp)
            p_best = np.take_along_axis(p, best[..., None], axis=-1)[..., 0] / p.sum(axis=-1)
            n_obs = counts.sum(axis=-1)
            keep = (n_obs >= max(min_observations, 1)) & (p_best >= min_probability)
            ty, tx = divmod(key, self._tiles_x)
            v0, u0 = ty * TILE_PX, tx * TILE_PX
            sl = np.s_[v0 : v0 + TILE_PX, u0 : u0 + TILE_PX]
            ids[sl] = np.where(keep, best, UNKNOWN).astype(np.uint8)[: h - v0, : w - u0]
            c = np.where(n_obs > 0, np.clip(np.rint(p_best * 255.0), 1, 255), 0).astype(np.uint8)
            conf[sl] = c[: h - v0, : w - u0]
        return ids, conf

    def majority_vote_map(self, min_observations: int = 1) -> SemanticMap:
        """The most frequent observed label per cell (ties to the lower id; with the same spatial support rule),
        ignoring the confusion matrix and the prior: the baseline the Bayes update is measured against."""
        h, w = self._shape_hw
        out = np.zeros((h, w), dtype=np.uint8)
        tie_break = 1e-3 * np.arange(self.num_classes)[::-1]  # ties to the lower id
        for key in sorted(self.tiles):
            counts = self.tiles[key]
            best = self._best(key, counts.astype(np.float64) + tie_break)
            ty, tx = divmod(key, self._tiles_x)
            v0, u0 = ty * TILE_PX, tx * TILE_PX
            keep = counts.sum(axis=-1) >= max(min_observations, 1)
            out[v0 : v0 + TILE_PX, u0 : u0 + TILE_PX] = np.where(keep, best, UNKNOWN).astype(np.uint8)[
                : h - v0, : w - u0
            ]
        return SemanticMap(out, self.pixel_from_local.copy(), self.resolution_m_per_px)

    def _check_same_grid(self, other: SemanticMapper, where: str) -> None:
        same = (
            self._shape_hw == other._shape_hw
            and np.allclose(self.pixel_from_local, other.pixel_from_local)
            and self.num_classes == other.num_classes
        )
        if not same:
            raise ValueError(f"{where}: the counts were made on another map grid or class table")

    def merge(self, other: SemanticMapper) -> None:
        """Add ``other``'s counts (same grid and classes): the result equals integrating both point sets."""
        self._check_same_grid(other, "merge")
        for key, tile in other.tiles.items():
            mine = self.tiles.get(key)
            self.tiles[key] = tile.copy() if mine is None else mine + tile

    def save_counts(self, path: str | Path) -> None:
        """Write the count tiles and the grid they belong to, ``.npz``, atomically."""
        keys = np.array(sorted(self.tiles), dtype=np.int64)
        tiles = (
            np.stack([self.tiles[int(k)] for k in keys])
            if len(keys)
            else np.zeros((0, TILE_PX, TILE_PX, self.num_classes), np.uint32)
        )
        with atomic_open(path) as fh:
            np.savez_compressed(
                fh,
                keys=keys,
                tiles=tiles,
                shape_hw=np.array(self._shape_hw),
                pixel_from_local=self.pixel_from_local,
                tile_px=np.array(TILE_PX),
            )

    def load_counts(self, path: str | Path) -> None:
        """Replace the counts with those of a file written by :meth:`save_counts` on the same grid."""
        path = require_file(path, "partial map")
        try:
            with np.load(path, allow_pickle=False) as z:
                keys, tiles = z["keys"], z["tiles"]
                shape_hw, pfl, tile_px = tuple(int(v) for v in z["shape_hw"]), z["pixel_from_local"], int(z["tile_px"])
        except (OSError, ValueError, KeyError) as exc:
            raise InputFileError(path, f"not a partial map written by tridentnet ({exc})") from None
        if (
            shape_hw != self._shape_hw
            or tile_px != TILE_PX
            or not np.allclose(pfl, self.pixel_from_local)
            or tiles.shape[1:] != (TILE_PX, TILE_PX, self.num_classes)
            or len(keys) != len(tiles)
        ):
            raise InputFileError(path, "partial map was made on another map grid or class table")
        self.tiles = {int(k): t.astype(np.uint32) for k, t in zip(keys, tiles, strict=True)}
