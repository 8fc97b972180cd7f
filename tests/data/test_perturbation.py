"""Recovery samples: the shifted pose's targets in closed form, and a build whose test split is untouched."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.perturbation import perturb_drive_samples
from tridentnet.data.store import DatasetReader

RULE = dict(densify_step_m=0.2, lookahead_m=60.0, spacing_m=3.0)


def _straight_drive(n: int = 400):
    xy = np.stack([np.arange(n) * 0.5, np.zeros(n)], axis=1)  # 0.5 m apart along +x, heading 0
    return xy, np.zeros(n)


def test_targets_merge_back_onto_the_path():
    xy, yaw = _straight_drive()
    frames = np.array([10, 50])
    logged = np.zeros((2, 10, 2), np.float32)
    p = perturb_drive_samples(xy, yaw, frames, logged, fraction=1.0, lateral_m=1.0, yaw_max_rad=0.0, merge_m=20.0,
                              seed=(0, 3), **RULE)  # fmt: skip
    assert p.mask.all() and np.all(np.abs(p.lateral_m) <= 1.0) and np.all(p.yaw_rad == 0)
    for k, i in enumerate(frames):
        d = p.lateral_m[k]
        np.testing.assert_allclose(p.pose_xy_m[k], [xy[i, 0], d], atol=1e-12)
        x, y = p.waypoints_ego_m[k, :, 0].astype(float), p.waypoints_ego_m[k, :, 1].astype(float)
        # along the shifted path: y = −d·x/20 until x = 20 m (back on the path), then y = −d
        np.testing.assert_allclose(y, -d * np.minimum(x, 20.0) / 20.0, atol=2e-3)
        steps = np.linalg.norm(np.diff(np.vstack([[0.0, 0.0], p.waypoints_ego_m[k]]), axis=0), axis=1)
        assert np.all(steps >= 3.0 - 1e-3) and np.all(steps < 3.0 + 0.25)  # the waypoint rule's spacing


def test_turned_pose_and_shares():
    xy, yaw = _straight_drive()
    frames = np.arange(0, 300, 5)
    logged = np.zeros((len(frames), 10, 2), np.float32)
    p = perturb_drive_samples(xy, yaw, frames, logged, fraction=0.5, lateral_m=0.0, yaw_max_rad=0.2, merge_m=20.0,
                              seed=(1, 0), **RULE)  # fmt: skip
    assert 0.3 < p.mask.mean() < 0.7
    k = int(np.flatnonzero(p.mask)[0])
    psi = p.yaw_rad[k]
    # no shift: the targets are the logged straight path seen from a heading turned by ψ
    expect = np.array([np.cos(psi), -np.sin(psi)]) * (3.0 * np.arange(1, 11))[:, None]  # (10, 2)
    np.testing.assert_allclose(p.waypoints_ego_m[k], expect, atol=0.21)
    np.testing.assert_array_equal(p.waypoints_ego_m[~p.mask], logged[~p.mask])
    again = perturb_drive_samples(xy, yaw, frames, logged, fraction=0.5, lateral_m=0.0, yaw_max_rad=0.2, merge_m=20.0,
                                  seed=(1, 0), **RULE)  # fmt: skip
    np.testing.assert_array_equal(again.waypoints_ego_m, p.waypoints_ego_m)


@pytest.mark.xdist_group("small_world_builds")
def test_build_perturbs_training_drives_only(small_world, built_dataset, tmp_path, capsys):
    out = tmp_path / "perturbed"
    argv = ["dataset", "build", "--world", str(small_world), "--out", str(out), "--preset", "h10s3"]
    assert main([*argv, "--perturb", "0.5", "--workers", "1", "--quiet"]) == 0
    a, b = DatasetReader(built_dataset), DatasetReader(out)
    assert a.manifest["splits"] == b.manifest["splits"]
    ta, tb = a.split("test"), b.split("test")
    idx = np.arange(len(ta))
    np.testing.assert_array_equal(ta.get(idx)["waypoints"], tb.get(idx)["waypoints"])
    np.testing.assert_array_equal(ta.get(idx)["semantic"], tb.get(idx)["semantic"])
    ra, rb = a.split("train"), b.split("train")
    idx = np.arange(len(ra))
    wa, wb = ra.get(idx)["waypoints"], rb.get(idx)["waypoints"]
    changed = np.any(np.abs(wa - wb) > 1e-6, axis=(1, 2))
    assert 0.3 < changed.mean() < 0.7
    assert b.manifest["build"]["perturb_fraction"] == 0.5 and a.manifest["build"]["perturb_fraction"] == 0.0
    capsys.readouterr()
