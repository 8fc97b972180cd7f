"""Route conditions where the future is ambiguous: the route hidden (dropout) or shifted (a stale plan).

Pure numpy on :class:`tridentnet.batch.SampleBatch` arrays (no torch): training applies them in its data loader
(``data.route_dropout_p``, ``data.route_shift_p``, ``data.route_shift_m``; :mod:`tridentnet.train.torch_data`)
and evaluation's route-hidden pass applies :func:`hide_route` to every sample.

- **hidden**: the plan raster shows the roads only (route code 2 → road 1, the raster a failed routing gives) and
  every route point is invalid (all six columns 0, as the dataset stores a frame without a route). The model
  knows it got no route from its input itself: no route pixels, no valid route points.
- **shifted**: the route pixels (and the route points' x, y) move by one offset drawn uniformly in a disk of
  radius ``route_shift_m`` in the ego frame (x forward, y left, metres; rounded to whole plan pixels); the
  pixels they leave become road. The roads stay where they are, so the model sees a route off its roads.

Plan codes: 0 background, 1 road, 2 route; rows grow down, ego forward is up (−v), left is −u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tridentnet.batch import PLAN, ROUTE_POINT_VALID, ROUTE_POINTS

ROAD_CODE, ROUTE_CODE = 1, 2
#: Batch key :meth:`RouteConditions.apply` adds: (B,) bool, which samples' route was hidden.
ROUTE_HIDDEN = "route_hidden"


def hide_route(plan: np.ndarray, route_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The route-hidden inputs.

    Args:
        plan: (B, P, P) uint8 plan codes.
        route_points: (B, R, 6) float32 route points.

    Returns:
        (plan with route pixels turned into road (B, P, P) uint8, all-zero route points (B, R, 6) float32);
        new arrays, the inputs are not changed.
    """
    p = np.array(plan, dtype=np.uint8, copy=True)
    p[p == ROUTE_CODE] = ROAD_CODE
    return p, np.zeros_like(np.asarray(route_points, dtype=np.float32))


def shift_route(
    plan: np.ndarray, route_points: np.ndarray, offset_xy_m: np.ndarray, plan_resolution_m_per_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """The route moved by ``offset_xy_m`` per sample.

    Args:
        plan: (B, P, P) uint8 plan codes.
        route_points: (B, R, 6) float32.
        offset_xy_m: (B, 2) ego-frame offsets (x forward, y left), metres.
        plan_resolution_m_per_px: metres per plan pixel.

    Returns:
        (plan (B, P, P) uint8, route points (B, R, 6) float32): the route pixels moved by the offset rounded to
        whole pixels (pixels moved outside the raster are dropped; the pixels left become road), the valid route
        points' x, y moved by the same rounded offset.
    """
    p = np.array(plan, dtype=np.uint8, copy=True)
    rp = np.array(route_points, dtype=np.float32, copy=True)
    off = np.asarray(offset_xy_m, dtype=np.float64).reshape(len(p), 2)
    size = p.shape[-1]
    for i in range(len(p)):
        dv = int(round(-off[i, 0] / plan_resolution_m_per_px))  # forward is up
        du = int(round(-off[i, 1] / plan_resolution_m_per_px))  # left is −u
        if du == 0 and dv == 0:
            continue
        route = p[i] == ROUTE_CODE
        rows, cols = np.nonzero(route)
        rows, cols = rows + dv, cols + du
        inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
        p[i][route] = ROAD_CODE
        p[i][rows[inside], cols[inside]] = ROUTE_CODE
        valid = rp[i, :, ROUTE_POINT_VALID] > 0.5
        rp[i, valid, 0] += np.float32(-dv * plan_resolution_m_per_px)
        rp[i, valid, 1] += np.float32(-du * plan_resolution_m_per_px)
    return p, rp


@dataclass(frozen=True)
class RouteConditions:
    """Per-sample random route conditions of a training batch.

    Attributes:
        dropout_p: probability that a sample's route is hidden.
        shift_p: probability that a sample's (not hidden) route is shifted.
        shift_m: radius of the shift's disk, metres.
        plan_resolution_m_per_px: the dataset's plan resolution.
        seed: with the batch's sample ids, seeds the draws (the same batch gets the same conditions, so a
            resumed run repeats them).
    """

    dropout_p: float = 0.0
    shift_p: float = 0.0
    shift_m: float = 0.0
    plan_resolution_m_per_px: float = 0.5
    seed: int = 0

    @property
    def active(self) -> bool:
        """Whether any sample can be changed."""
        return self.dropout_p > 0 or (self.shift_p > 0 and self.shift_m > 0)

    def draw(self, sample_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(hidden (B,) bool, shifted (B,) bool, offsets (B, 2) ego metres) for the batch of ``sample_ids``."""
        ids = np.asarray(sample_ids, dtype=np.int64)
        rng = np.random.default_rng([self.seed, len(ids), *ids[:8].tolist()])
        n = len(ids)
        hidden = rng.random(n) < self.dropout_p
        shifted = ~hidden & (rng.random(n) < self.shift_p)
        r = self.shift_m * np.sqrt(rng.random(n))
        a = rng.uniform(0.0, 2 * np.pi, n)
        return hidden, shifted, np.column_stack([r * np.cos(a), r * np.sin(a)])

    def apply(self, batch: dict[str, np.ndarray], sample_ids: np.ndarray) -> dict[str, np.ndarray]:
        """``batch`` with "plan" and "route_points" changed per :meth:`draw`, and :data:`ROUTE_HIDDEN` (B,) bool
        (other keys as they were)."""
        if not self.active:
            return batch
        hidden, shifted, off = self.draw(sample_ids)
        plan, rp = np.array(batch[PLAN], copy=True), np.array(batch[ROUTE_POINTS], copy=True)
        if shifted.any():
            plan[shifted], rp[shifted] = shift_route(
                plan[shifted], rp[shifted], off[shifted], self.plan_resolution_m_per_px
            )
        if hidden.any():
            plan[hidden], rp[hidden] = hide_route(plan[hidden], rp[hidden])
        return {**batch, PLAN: plan, ROUTE_POINTS: rp, ROUTE_HIDDEN: hidden}
