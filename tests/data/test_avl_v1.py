"""The lab's v1 layout: colour conversions, export → import round trip, bad input."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.avl_v1 import (
    bgr_to_plan,
    bgr_to_semantic,
    ego_box_slice,
    plan_to_bgr,
    poses7_from_xy_yaw,
    semantic_to_bgr,
    xy_yaw_from_poses7,
)
from tridentnet.data.store import DatasetReader
from tridentnet.scene.classes import ROAD, SIDEWALK


def test_lab_colours_and_ego_box():
    ids = np.full((400, 400), SIDEWALK, np.uint8)
    ids[:, 150:250] = ROAD
    img = semantic_to_bgr(ids)
    assert tuple(img[0, 200]) == (128, 64, 128)  # road, BGR as the lab stores it
    rows, cols = ego_box_slice(400)
    assert (rows.start, rows.stop) == (195, 205)
    assert np.all(img[rows, cols] == (0, 0, 255)) and tuple(img[194, 200]) != (0, 0, 255)
    back = bgr_to_semantic(img)
    np.testing.assert_array_equal(back, ids)  # the box takes its ring's class (road)
    # slightly off colours (a lossy re-encode) still map to the nearest palette colour
    noisy = np.clip(img.astype(int) + np.random.default_rng(0).integers(-12, 13, img.shape), 0, 255).astype(np.uint8)
    assert np.mean(bgr_to_semantic(noisy) == ids) > 0.999
    codes = np.random.default_rng(1).integers(0, 3, (200, 200)).astype(np.uint8)
    np.testing.assert_array_equal(bgr_to_plan(plan_to_bgr(codes)), codes)


def test_pose_quaternions():
    yaw = np.linspace(-3.1, 3.1, 50)
    xy = np.random.default_rng(2).normal(size=(50, 2))
    p7 = poses7_from_xy_yaw(xy, yaw)
    np.testing.assert_allclose(np.linalg.norm(p7[:, 3:], axis=1), 1.0)
    xy2, yaw2 = xy_yaw_from_poses7(p7)
    np.testing.assert_allclose(xy2, xy)
    np.testing.assert_allclose(yaw2, yaw, atol=1e-12)


@pytest.fixture(scope="module")
def exported(built_dataset, tmp_path_factory):
    v1 = tmp_path_factory.mktemp("avl") / "v1"
    assert main(["dataset", "export", str(built_dataset), "--format", "avl-v1", "--out", str(v1), "--quiet"]) == 0
    return v1


def test_round_trip(built_dataset, exported, tmp_path, capsys):
    v1 = exported
    seqs = sorted(p for p in v1.iterdir() if p.is_dir())
    assert seqs and all((s / "poses.npy").is_file() and (s / "speed.npy").is_file() for s in seqs)
    img = cv2.imread(str(next((seqs[0] / "semantic").glob("*.png"))), cv2.IMREAD_COLOR)
    assert img.shape == (400, 400, 3) and np.all(img[200, 200] == (0, 0, 255))
    assert cv2.imread(str(next((seqs[0] / "routed").glob("*.png")))).shape == (200, 200, 3)

    back = tmp_path / "back"
    assert (
        main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(back), "--preset", "h10s3", "--quiet"])
        == 0
    )
    a, b = DatasetReader(built_dataset), DatasetReader(back)
    assert b.manifest["splits"] == a.manifest["splits"]
    assert b.manifest["manoeuvres"] == a.manifest["manoeuvres"]
    rows, cols = ego_box_slice(400)
    for split in ("train", "test"):
        va, vb = a.split(split), b.split(split)
        assert len(va) == len(vb)
        np.testing.assert_array_equal(va.sample_ids, vb.sample_ids)
        idx = np.arange(len(va))
        ba, bb = va.get(idx), vb.get(idx)
        np.testing.assert_allclose(bb["waypoints"], ba["waypoints"], atol=1e-5)  # recomputed from the poses
        np.testing.assert_array_equal(bb["plan"], ba["plan"])
        np.testing.assert_array_equal(bb["manoeuvre"], ba["manoeuvre"])
        outside = np.ones((400, 400), bool)
        outside[rows, cols] = False
        np.testing.assert_array_equal(bb["semantic"][:, outside], ba["semantic"][:, outside])
        # the ego box: one class, the most common of its ring
        box = bb["semantic"][:, rows, cols].reshape(len(idx), -1)
        assert np.all(box == box[:, :1])
        assert np.all(bb["route_points"] == 0)
    capsys.readouterr()


def test_import_errors(built_dataset, exported, tmp_path, capsys):
    v1 = tmp_path / "v1"
    shutil.copytree(exported, v1)
    capsys.readouterr()
    assert main(["dataset", "export", str(built_dataset), "--format", "v9", "--out", str(v1)]) == 2
    assert "unknown dataset format 'v9'" in capsys.readouterr().err
    # a corrupt PNG: one line naming it
    seq = sorted(p for p in v1.iterdir() if p.is_dir())[0]
    victim = sorted((seq / "semantic").glob("*.png"), key=lambda p: int(p.stem))[3]
    victim.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(victim) in err[0] and "corrupt" in err[0]
    # not an avl-v1 folder
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["dataset", "import", str(empty), "--format", "avl-v1", "--out", str(tmp_path / "o")]) == 2
    assert "not an avl-v1 dataset" in capsys.readouterr().err
    # bad poses
    (seq / "poses.npy").write_bytes(b"nonsense")
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(tmp_path / "o")]) == 2
    assert "poses.npy" in capsys.readouterr().err


@pytest.mark.parametrize("shape", [(10, 6)])
def test_bad_pose_shape(tmp_path, shape, capsys):
    seq = tmp_path / "v1" / "s0"
    seq.mkdir(parents=True)
    np.save(seq / "poses.npy", np.zeros(shape))
    np.save(seq / "speed.npy", np.zeros(shape[0]))
    (tmp_path / "v1" / "sequences.json").write_text(json.dumps({"sequences": [{"name": "s0"}]}))
    assert main(["dataset", "import", str(tmp_path / "v1"), "--format", "avl-v1", "--out", str(tmp_path / "o")]) == 2
    assert "expected shape (N, 7)" in capsys.readouterr().err


def test_export_of_a_merged_dataset_reads_each_source_shard(built_dataset, tmp_path):
    """A merged dataset keeps its shards in the sources (``shard_paths``): the export must read them there."""
    from tridentnet.data.multi import merge_datasets

    merged = tmp_path / "merged"
    merge_datasets([(built_dataset, "keep")], merged)
    assert not (merged / "shards").exists() or not any((merged / "shards").iterdir())
    v1 = tmp_path / "v1"
    assert main(["dataset", "export", str(merged), "--format", "avl-v1", "--out", str(v1), "--quiet"]) == 0
    index = json.loads((v1 / "sequences.json").read_text())
    reader = DatasetReader(merged)
    assert sorted(s["name"] for s in index["sequences"]) == sorted(
        d["id"] for d in reader.manifest["drives"] if d["split"] is not None
    )
    first = index["sequences"][0]
    source_id = first["name"].split("__")[-1]
    np.testing.assert_array_equal(
        np.load(v1 / first["name"] / "speed.npy"),
        np.load(built_dataset / "shards" / source_id / "drive.npz")["speed_mps"],
    )
