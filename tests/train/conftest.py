"""A tiny, learnable dataset in the documented format (docs/architecture.md "Dataset format").

Each sample drives an arc of curvature κ; the plan raster draws the route along that arc and the semantic crop
the road, so the waypoints are a function of the images (a model can learn them, a constant cannot).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from tridentnet.data.store import write_npz_deterministic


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
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    drives = []
    dense_s = np.arange(0.0, 60.0, 0.1)
    for d in range(n_drives):
        did = f"drive{d:02d}"
        n = n_per_drive
        kappas = rng.uniform(-0.05, 0.05, n)
        semantic = np.full((n, semantic_px, semantic_px), 5, np.uint8)
        plan = np.zeros((n, plan_px, plan_px), np.uint8)
        wps = np.zeros((n, horizon, 2), np.float32)
        rps = np.zeros((n, 50, 6), np.float32)
        for i, k in enumerate(kappas):
            dense = arc_xy_m(k, dense_s)
            _draw(semantic[i], dense, 0.2, 12, 1)
            _draw(semantic[i], dense, 0.2, 1, 2)
            _draw(plan[i], dense + [0.0, 1.0], 0.5, 6, 1)
            _draw(plan[i], dense, 0.5, 3, 2)
            # chord spacing ≈ arc spacing for these gentle curvatures
            wps[i] = arc_xy_m(k, spacing_m * np.arange(1, horizon + 1))
            rps[i, 25:, :2] = arc_xy_m(k, 2.0 * np.arange(25))
            rps[i, :25, :2] = -arc_xy_m(-k, 2.0 * np.arange(25, 0, -1))
            rps[i, :, 2] = 1.0
        sdir = root / "shards" / did
        sdir.mkdir(parents=True, exist_ok=True)
        for name, arr in (("semantic", semantic), ("plan", plan), ("route_points", rps), ("waypoints", wps)):
            np.save(sdir / f"{name}.npy", arr)
        frames = {
            "frame": np.arange(n, dtype=np.int32) * 5,
            "t_s": np.arange(n) * 0.5,
            "pose_xy_m": np.zeros((n, 2)),
            "pose_yaw_rad": np.zeros(n),
            "gps_xy_m": np.zeros((n, 2)),
            "gps_yaw_rad": np.zeros(n),
            "speed_mps": np.full(n, 5.0, np.float32),
            "manoeuvre": np.where(kappas > 0.02, 1, np.where(kappas < -0.02, 2, 0)).astype(np.uint8),
        }
        write_npz_deterministic(sdir / "frames.npz", frames)
        write_npz_deterministic(sdir / "drive.npz", {"t_s": np.arange(n) * 0.5})
        (sdir / "shard.json").write_text(json.dumps({"drive_id": did, "drive_index": d, "n": n}))
        drives.append({"id": did, "index": d, "n_samples": n})
    test_ids = [drives[-1]["id"]]
    train_ids = [d["id"] for d in drives[:-1]]
    manifest = {
        "format": "tridentnet-dataset",
        "version": 1,
        "horizon": horizon,
        "spacing_m": spacing_m,
        "images": {
            "semantic": {"shape_hw": [semantic_px] * 2, "resolution_m_per_px": 0.2},
            "plan": {"shape_hw": [plan_px] * 2, "resolution_m_per_px": 0.5},
        },
        "route_points": {"n_each": 25, "spacing_m": 2.0},
        "drives": drives,
        "splits": {"train": train_ids, "test": test_ids},
        "n_train": n_per_drive * len(train_ids),
        "n_test": n_per_drive,
        "manoeuvres": {},
        "content_sha256": hashlib.sha256(f"fake-{seed}-{n_drives}-{n_per_drive}-{horizon}".encode()).hexdigest(),
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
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
