"""A simulated spinning multi-beam LiDAR, ray-cast against the ground plane and boxes (vectorised numpy).

One sweep fires every beam at every azimuth step; each ray returns the nearest hit on the ground plane
``z = ground_z_m`` (world frame) or on a box (:class:`tridentnet.sensors.objects.Boxes`), with Gaussian range
noise and random dropouts, and nothing beyond ``max_range_m``. Points come back in the LiDAR frame (x forward,
y left, z up, metres), motion-compensated (the whole sweep is taken at the scan's pose).

Boxes are tested only against the rays whose azimuth falls in the box's angular span seen from the sensor, so a
sweep costs O(rays + Σ rays per box), not O(rays × boxes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tridentnet.geometry.se3 import SE3
from tridentnet.sensors.objects import Boxes

FloatArray = npt.NDArray[np.float64]

#: Velodyne VLP-16 beam elevations, degrees (−15° … +15° every 2°).
VLP16_ELEVATIONS_DEG: tuple[float, ...] = tuple(float(e) for e in range(-15, 16, 2))

HIT_NONE, HIT_GROUND, HIT_BOX = 0, 1, 2


@dataclass(frozen=True)
class LidarModel:
    """Beam pattern and noise of a spinning LiDAR.

    Attributes:
        beam_elevations_deg: elevation of each beam (laser), degrees above the sensor's xy plane.
        rotation_hz: sweeps per second (one scan per drive frame at 10 Hz).
        azimuth_step_deg: horizontal angle between firings, degrees (VLP-16 at 10 Hz: 0.2°).
        min_range_m, max_range_m: returns outside are dropped, metres.
        range_noise_m: standard deviation of the Gaussian range noise, metres.
        dropout: probability that a return is lost.
    """

    beam_elevations_deg: tuple[float, ...] = VLP16_ELEVATIONS_DEG
    rotation_hz: float = 10.0
    azimuth_step_deg: float = 0.2
    min_range_m: float = 0.5
    max_range_m: float = 100.0
    range_noise_m: float = 0.02
    dropout: float = 0.05

    def __post_init__(self) -> None:
        if not self.beam_elevations_deg or not all(-90.0 < e < 90.0 for e in self.beam_elevations_deg):
            raise ValueError("beam elevations must be in (-90, 90) degrees")
        if not 0.0 < self.azimuth_step_deg <= 10.0 or not 0.0 <= self.dropout < 1.0:
            raise ValueError("azimuth_step_deg must be in (0, 10] and dropout in [0, 1)")
        if not 0.0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")

    @property
    def n_azimuths(self) -> int:
        return int(round(360.0 / self.azimuth_step_deg))

    def ray_directions(self) -> tuple[FloatArray, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Unit directions (A·B, 3) in the LiDAR frame, azimuth-major (ray ``a * B + b`` is azimuth ``a``,
        beam ``b``), with each ray's azimuth index (A·B,) and beam index (A·B,)."""
        az = np.deg2rad(np.arange(self.n_azimuths) * 360.0 / self.n_azimuths)
        el = np.deg2rad(np.asarray(self.beam_elevations_deg))
        ce = np.cos(el)
        d = np.stack(
            [np.cos(az)[:, None] * ce, np.sin(az)[:, None] * ce, np.broadcast_to(np.sin(el), (len(az), len(el)))],
            axis=-1,
        )
        a_idx, b_idx = np.meshgrid(np.arange(len(az)), np.arange(len(el)), indexing="ij")
        return d.reshape(-1, 3), a_idx.reshape(-1), b_idx.reshape(-1)


@dataclass
class LidarScan:
    """One sweep. ``points_xyz_m`` (N, 3) in the LiDAR frame, metres; ``beam`` (N,) laser index;
    ``hit`` (N,) what each return hit (``HIT_GROUND`` or ``HIT_BOX``); ``box_index`` (N,) the box hit or -1."""

    points_xyz_m: FloatArray
    beam: npt.NDArray[np.int64]
    hit: npt.NDArray[np.uint8]
    box_index: npt.NDArray[np.int64]


class SpinningLidar:
    """Ray-casts sweeps of ``model`` from a pose; ray directions are computed once."""

    def __init__(self, model: LidarModel | None = None) -> None:
        self.model = model or LidarModel()
        self._dirs, self._az, self._beam = self.model.ray_directions()

    def ranges(
        self, world_from_lidar: SE3, boxes: Boxes | None = None, ground_z_m: float = 0.0
    ) -> tuple[FloatArray, npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
        """Noise-free first-hit range of every ray (A·B,), metres (inf: no hit within ``max_range_m``), what it
        hit (``HIT_*``) and the box index (-1 when not a box)."""
        m = self.model
        o = world_from_lidar.translation_m
        d = world_from_lidar.transform_directions(self._dirs)
        n = len(d)
        t = np.full(n, np.inf)
        hit = np.zeros(n, np.uint8)
        idx = np.full(n, -1, np.int64)
        down = d[:, 2] < -1e-9
        t_ground = np.full(n, np.inf)
        t_ground[down] = (ground_z_m - o[2]) / d[down, 2]
        ok = (t_ground > 0) & (t_ground <= m.max_range_m)
        t[ok] = t_ground[ok]
        hit[ok] = HIT_GROUND
        if boxes is not None and len(boxes):
            self._cast_boxes(world_from_lidar, d, boxes, ground_z_m, t, hit, idx)
        t[t > m.max_range_m] = np.inf
        hit[~np.isfinite(t)] = HIT_NONE
        return t, hit, idx

    def _cast_boxes(
        self,
        world_from_lidar: SE3,
        d: FloatArray,
        boxes: Boxes,
        ground_z_m: float,
        t: FloatArray,
        hit: np.ndarray,
        idx: np.ndarray,
    ) -> None:
        m = self.model
        o = world_from_lidar.translation_m
        near = np.hypot(*(boxes.centre_xy_m - o[:2]).T) <= m.max_range_m + boxes.bounding_radius_m()
        if not near.any():
            return
        kept = np.flatnonzero(near)
        bx = boxes.subset(kept)
        corners = bx.corners_xyz_m()
        corners[..., 2] += ground_z_m
        c_lidar = world_from_lidar.inverse().transform_points(corners)  # (K, 8, 3)
        az = np.arctan2(c_lidar[..., 1], c_lidar[..., 0])  # (K, 8)
        ref = az[:, :1]
        rel = (az - ref + np.pi) % (2 * np.pi) - np.pi  # azimuths relative to the first corner
        lo, hi = ref[:, 0] + rel.min(axis=1), ref[:, 0] + rel.max(axis=1)
        step = 2 * np.pi / m.n_azimuths
        a0 = np.floor(lo / step).astype(np.int64) - 1
        a1 = np.ceil(hi / step).astype(np.int64) + 1
        span = rel.max(axis=1) - rel.min(axis=1)
        # The sensor inside a box's footprint (or a span near π): test every azimuth.
        full = span > np.pi * 0.95
        a0[full], a1[full] = 0, m.n_azimuths - 1
        n_beams = len(m.beam_elevations_deg)
        count = (a1 - a0 + 1) * n_beams
        box_of_pair = np.repeat(np.arange(len(bx)), count)
        start = np.repeat(np.cumsum(count) - count, count)
        k = np.arange(int(count.sum())) - start
        az_i = (np.repeat(a0, count) + k // n_beams) % m.n_azimuths
        ray = az_i * n_beams + k % n_beams
        # Slab test in each box's frame (footprint centred, length along x, z from the ground up).
        cyaw, syaw = np.cos(bx.yaw_rad[box_of_pair]), np.sin(bx.yaw_rad[box_of_pair])
        rel_o = o[:2] - bx.centre_xy_m[box_of_pair]
        ox = cyaw * rel_o[:, 0] + syaw * rel_o[:, 1]
        oy = -syaw * rel_o[:, 0] + cyaw * rel_o[:, 1]
        oz = np.full(len(ray), o[2] - ground_z_m)
        dr = d[ray]
        dx = cyaw * dr[:, 0] + syaw * dr[:, 1]
        dy = -syaw * dr[:, 0] + cyaw * dr[:, 1]
        dz = dr[:, 2]
        half = 0.5 * bx.size_m[box_of_pair]
        t_near = np.full(len(ray), -np.inf)
        t_far = np.full(len(ray), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for oc, dc, lo_c, hi_c in ((ox, dx, -half[:, 0], half[:, 0]), (oy, dy, -half[:, 1], half[:, 1])):
                t1, t2 = (lo_c - oc) / dc, (hi_c - oc) / dc
                parallel = np.abs(dc) < 1e-12
                inside = (oc >= lo_c) & (oc <= hi_c)
                t1 = np.where(parallel, np.where(inside, -np.inf, np.inf), t1)
                t2 = np.where(parallel, np.where(inside, np.inf, -np.inf), t2)
                t_near = np.maximum(t_near, np.minimum(t1, t2))
                t_far = np.minimum(t_far, np.maximum(t1, t2))
            zt = half[:, 2] * 2.0
            t1, t2 = (0.0 - oz) / dz, (zt - oz) / dz
            parallel = np.abs(dz) < 1e-12
            inside = (oz >= 0.0) & (oz <= zt)
            t1 = np.where(parallel, np.where(inside, -np.inf, np.inf), t1)
            t2 = np.where(parallel, np.where(inside, np.inf, -np.inf), t2)
            t_near = np.maximum(t_near, np.minimum(t1, t2))
            t_far = np.minimum(t_far, np.maximum(t1, t2))
        good = (t_far >= t_near) & (t_near > 1e-6)
        if not good.any():
            return
        ray, t_hit, which = ray[good], t_near[good], kept[box_of_pair[good]]
        order = np.lexsort((t_hit, ray))  # per ray, nearest first
        ray, t_hit, which = ray[order], t_hit[order], which[order]
        first = np.r_[True, ray[1:] != ray[:-1]]
        ray, t_hit, which = ray[first], t_hit[first], which[first]
        closer = t_hit < t[ray]
        ray, t_hit, which = ray[closer], t_hit[closer], which[closer]
        t[ray] = t_hit
        hit[ray] = HIT_BOX
        idx[ray] = which

    def scan(
        self,
        world_from_lidar: SE3,
        boxes: Boxes | None = None,
        rng: np.random.Generator | None = None,
        ground_z_m: float = 0.0,
    ) -> LidarScan:
        """One sweep from ``world_from_lidar``: noisy returns (range noise, dropouts) in the LiDAR frame."""
        m = self.model
        t, hit, idx = self.ranges(world_from_lidar, boxes, ground_z_m)
        keep = np.isfinite(t)
        if rng is not None:
            if m.dropout > 0:
                keep &= rng.random(len(t)) >= m.dropout
            t = t + (rng.normal(0.0, m.range_noise_m, len(t)) if m.range_noise_m > 0 else 0.0)
        keep &= (t >= m.min_range_m) & (t <= m.max_range_m)
        pts = self._dirs[keep] * t[keep, None]
        return LidarScan(pts, self._beam[keep], hit[keep], idx[keep])
