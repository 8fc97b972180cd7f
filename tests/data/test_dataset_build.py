"""``tridentnet dataset build`` / ``info`` end to end on the small synthetic world, in-process."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.manoeuvre import MANOEUVRE_NAMES
from tridentnet.data.store import DatasetReader
from tridentnet.geometry.se2 import Pose2
from tridentnet.scene.classes import DRIVABLE_CLASSES
from tridentnet.scene.crop import crop_ego_centric
from tridentnet.world.format import World


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def info_json(path: Path, capsys) -> dict:
    capsys.readouterr()
    assert main(["dataset", "info", str(path), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_info_values(built_dataset, capsys):
    info = info_json(built_dataset, capsys)
    assert set(info) == {"n_train", "n_test", "horizon", "spacing_m", "train_drives", "test_drives", "manoeuvres"}
    assert info["horizon"] == 10 and info["spacing_m"] == 3.0
    # counts against the shards themselves
    for split in ("train", "test"):
        n = sum(
            len(np.load(built_dataset / "shards" / d / "waypoints.npy", mmap_mode="r")) for d in info[f"{split}_drives"]
        )
        assert n == info[f"n_{split}"] > 0
        labels = np.concatenate(
            [np.load(built_dataset / "shards" / d / "frames.npz")["manoeuvre"] for d in info[f"{split}_drives"]]
        )
        counts = np.bincount(labels, minlength=len(MANOEUVRE_NAMES))
        assert info["manoeuvres"][split] == {name: int(counts[i]) for i, name in enumerate(MANOEUVRE_NAMES)}
    # split by drive, disjoint, about 2:1 by samples
    assert not set(info["train_drives"]) & set(info["test_drives"])
    share = info["n_test"] / (info["n_train"] + info["n_test"])
    assert 0.2 < share < 0.45
    # human-readable form
    assert main(["dataset", "info", str(built_dataset)]) == 0
    assert "train:" in capsys.readouterr().out


def test_every_sample_obeys_the_rule(built_dataset, small_world):
    reader = DatasetReader(built_dataset)
    world = World(small_world)
    for split in ("train", "test"):
        view = reader.split(split)
        batch = view.get(np.arange(len(view)))
        wp = batch["waypoints"].astype(np.float64)
        chain = np.concatenate([np.zeros((len(wp), 1, 2)), wp], axis=1)
        gaps = np.linalg.norm(np.diff(chain, axis=1), axis=2)
        # float32 storage: ~1e-5 m
        assert np.all(gaps >= 3.0 - 1e-4) and np.all(gaps <= 3.2 + 1e-4)
        assert np.all(batch["speed_mps"] > 0.2)
        # waypoints back in the local frame lie on the drive's path ahead
        pose_xy, pose_yaw, frame = view.frames("pose_xy_m"), view.frames("pose_yaw_rad"), view.frames("frame")
        ids = view.sample_ids
        drive_index = {d["id"]: d["index"] for d in reader.manifest["drives"]}
        for k in np.linspace(0, len(view) - 1, 25).astype(int):
            drive_id = world.drive_ids()[int(ids[k] // 1_000_000)]
            assert drive_index[drive_id] == ids[k] // 1_000_000 and ids[k] % 1_000_000 == frame[k]
            drive = world.load_drive(drive_id)
            np.testing.assert_allclose(drive.xy_m[frame[k]], pose_xy[k], atol=1e-9)
            local = Pose2(*pose_xy[k], pose_yaw[k]).to_parent(wp[k])
            path = drive.xy_m[frame[k] :]
            d = np.min(np.linalg.norm(path[None, :, :] - local[:, None, :], axis=2), axis=1)
            assert np.all(d < 0.5), d  # on the polyline of 10 Hz poses (≤ ~0.8 m apart)


def test_images(built_dataset, small_world):
    reader = DatasetReader(built_dataset)
    smap = World(small_world).semantic_map
    view = reader.split("train")
    idx = np.linspace(0, len(view) - 1, 12).astype(int)
    batch = view.get(idx)
    assert batch["semantic"].shape == (12, 400, 400) and batch["semantic"].dtype == np.uint8
    assert batch["plan"].shape == (12, 200, 200) and set(np.unique(batch["plan"])) <= {0, 1, 2}
    assert batch["route_points"].shape == (12, 50, 6) and batch["route_points"].dtype == np.float32
    assert batch["waypoints"].shape == (12, 10, 2) and batch["sample_id"].dtype == np.int64
    xy, yaw = view.frames("pose_xy_m")[idx], view.frames("pose_yaw_rad")[idx]
    for k in range(12):
        np.testing.assert_array_equal(
            batch["semantic"][k], crop_ego_centric(smap, Pose2(*xy[k], yaw[k]), (400, 400), 0.2)
        )
    # the ego stands on a drivable class in (nearly) every sample; the route is drawn near the ego
    all_b = view.get(np.arange(len(view)))
    ego_class = all_b["semantic"][:, 200, 200]
    assert np.mean(np.isin(ego_class, DRIVABLE_CLASSES)) > 0.95
    near_route = (all_b["plan"][:, 90:110, 90:110] == 2).any(axis=(1, 2))
    assert near_route.mean() > 0.9
    assert all_b["route_points"][:, 25, 2].mean() > 0.9  # the route point at the ego is valid


def test_deterministic_across_workers_and_resumable(built_dataset, small_world, tmp_path):
    reference = tree_digest(built_dataset)
    out = tmp_path / "two"
    assert (
        main(
            [
                "dataset",
                "build",
                "--world",
                str(small_world),
                "--out",
                str(out),
                "--preset",
                "h10s3",
                "--workers",
                "2",
                "--quiet",
            ]
        )
        == 0
    )
    assert tree_digest(out) == reference
    # interrupt: a shard gone, a stale temporary folder, no manifest
    victim = sorted((out / "shards").iterdir())[1]
    shutil.rmtree(victim)
    stale = out / "shards" / f".tmp-{victim.name}-99999"
    stale.mkdir()
    (stale / "semantic.npy").write_bytes(b"half")
    (out / "manifest.json").unlink()
    with pytest.raises(Exception, match="manifest"):
        DatasetReader(out)
    untouched = sorted((out / "shards").glob("[!.]*"))[0] / "semantic.npy"
    mtime = untouched.stat().st_mtime_ns
    assert (
        main(["dataset", "build", "--world", str(small_world), "--out", str(out), "--preset", "h10s3", "--quiet"]) == 0
    )
    assert tree_digest(out) == reference
    assert untouched.stat().st_mtime_ns == mtime  # complete shards were skipped, not rewritten


def test_h15s2_and_custom_rule(small_world, tmp_path, capsys):
    out = tmp_path / "h15s2"
    assert (
        main(["dataset", "build", "--world", str(small_world), "--out", str(out), "--preset", "h15s2", "--quiet"]) == 0
    )
    info = info_json(out, capsys)
    assert (info["horizon"], info["spacing_m"]) == (15, 2.0)
    wp = DatasetReader(out).split("test").get([0])["waypoints"]
    assert wp.shape == (1, 15, 2)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def test_errors(small_world, tmp_path, capsys):
    def build(*extra, world=small_world):
        capsys.readouterr()
        return main(["dataset", "build", "--world", str(world), "--out", str(tmp_path / "x"), "--quiet", *extra])

    assert build("--preset", "h20s1") == 2
    assert "unknown preset 'h20s1'" in one_error_line(capsys)
    assert build() == 2
    assert "--preset" in one_error_line(capsys)
    assert build("--horizon", "30", "--spacing", "3") == 2
    line = one_error_line(capsys)
    assert "needs 90 m of future; the longest future available is" in line
    assert build("--preset", "h10s3", "--horizon", "5") == 2
    one_error_line(capsys)
    # mismatched world files: a semantic map from elsewhere
    bad = tmp_path / "bad_world"
    shutil.copytree(small_world, bad)
    png = bad / "semantic.png"
    import cv2

    ids = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    ids[0, 0] = (int(ids[0, 0]) + 1) % 6
    cv2.imwrite(str(png), ids)
    assert build("--preset", "h10s3", world=bad) == 2
    assert "semantic.png" in one_error_line(capsys)
    (bad / "roads.osm").unlink()
    assert build("--preset", "h10s3", world=bad) == 2
    assert "roads.osm" in one_error_line(capsys)
    # not a dataset
    capsys.readouterr()
    assert main(["dataset", "info", str(tmp_path)]) == 2
    assert "not a tridentnet dataset" in one_error_line(capsys)
    assert main(["dataset", "info", str(tmp_path / "nowhere")]) == 2
    assert "not found" in one_error_line(capsys)
