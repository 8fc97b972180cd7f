"""A tiny, learnable dataset written through the dataset format's writer (``tridentnet.data.store``).

Each sample drives an arc of curvature κ; the plan raster draws the route along that arc and the semantic crop
the road, so the waypoints are a function of the images (a model can learn them, a constant cannot).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tridentnet.data.build import BuildConfig
from tridentnet.data.store import ShardWriter, write_manifest
from tridentnet.input_spec import InputSpec


def arc_xy_m(kappa: float, s_m: np.ndarray) -> np.ndarray:
    """Points (n, 2) ego metres at arc lengths s_m on a circle of curvature kappa starting along +x."""
    if abs(kappa) < 1e-9:
        return np.stack([s_m, np.zeros_like(s_m)], -1)
    return np.stack([np.sin(kappa * s_m) / kappa, (1 - np.cos(kappa * s_m)) / kappa], -1)


def _draw(img: np.ndarray, xy_m: np.ndarray, res: float, radius_px: int, value: int) -> None:
    c = img.shape[0] // 2
    rows = np.round(c - xy_m[:, 0] / res).astype(int)
    cols = np.round(c - xy_m[:, 1] / res).astype(int)
    for dr in range(-radius_px, radius_px + 1):
        for dc in range(-radius_px, radius_px + 1):
            if dr * dr + dc * dc <= radius_px * radius_px:
                r, q = rows + dr, cols + dc
                ok = (r >= 0) & (r < img.shape[0]) & (q >= 0) & (q < img.shape[1])
                img[r[ok], q[ok]] = value


def write_fake_dataset(
    root: Path,
    n_drives: int = 3,
    n_per_drive: int = 24,
    horizon: int = 10,
    spacing_m: float = 3.0,
    seed: int = 0,
    semantic_px: int = 400,
    plan_px: int = 200,
) -> Path:
    """Write the dataset through the format's own writer (ShardWriter, write_manifest); the last drive is the
    test split."""
    rng = np.random.default_rng(seed)
    cfg = BuildConfig(horizon, spacing_m, input_spec=InputSpec(semantic_size_px=semantic_px, plan_size_px=plan_px))
    dense_s = np.arange(0.0, 60.0, 0.1)
    drives = []
    for d in range(n_drives):
        did = f"drive{d:02d}"
        n = n_per_drive
        kappas = rng.uniform(-0.05, 0.05, n)
        w = ShardWriter(root / "shards", did, d, n, horizon, semantic_px, plan_px, cfg.input_spec.route_points_each)
        w.semantic[:] = 5
        for i, k in enumerate(kappas):
            dense = arc_xy_m(k, dense_s)
            _draw(w.semantic[i], dense, 0.2, 12, 1)
            _draw(w.semantic[i], dense, 0.2, 1, 2)
            _draw(w.plan[i], dense + [0.0, 1.0], 0.5, 6, 1)
            _draw(w.plan[i], dense, 0.5, 3, 2)
            # chord spacing ≈ arc spacing for these gentle curvatures
            w.waypoints[i] = arc_xy_m(k, spacing_m * np.arange(1, horizon + 1))
            w.route_points[i, 25:, :2] = arc_xy_m(k, 2.0 * np.arange(25))
            w.route_points[i, :25, :2] = -arc_xy_m(-k, 2.0 * np.arange(25, 0, -1))
            w.route_points[i, :, 2] = 1.0
        frames = {
            "frame": np.arange(n) * 5,
            "t_s": np.arange(n) * 0.5,
            "pose_xy_m": np.zeros((n, 2)),
            "pose_yaw_rad": np.zeros(n),
            "gps_xy_m": np.zeros((n, 2)),
            "gps_yaw_rad": np.zeros(n),
            "speed_mps": np.full(n, 5.0),
            "manoeuvre": np.where(kappas > 0.02, 1, np.where(kappas < -0.02, 2, 0)),
        }
        w.finish(frames, {"t_s": np.arange(n) * 0.5}, {"fake": seed})
        drives.append((did, d))
    ids = [did for did, _ in drives]
    world = {"name": f"fake-{seed}", "source": "test", "world_id": "", "file_sha256": {}, "n_drives": n_drives}
    write_manifest(root, cfg, world, drives, splits={"train": ids[:-1], "test": ids[-1:]})
    return root


@pytest.fixture(scope="session")
def fake_dataset(tmp_path_factory) -> Path:
    """3 drives × 24 samples (2 train drives, 1 test), H10-S3."""
    return write_fake_dataset(tmp_path_factory.mktemp("ds") / "h10s3")


@pytest.fixture(scope="session")
def fake_dataset_h15(tmp_path_factory) -> Path:
    """Like fake_dataset but H15-S2 (for the mismatch test)."""
    return write_fake_dataset(
        tmp_path_factory.mktemp("ds") / "h15s2", n_drives=2, n_per_drive=8, horizon=15, spacing_m=2.0
    )
