"""Packed shards (``--image-codec zlib``), ``--frame-stride`` and ``dataset merge`` (several worlds together)."""

from __future__ import annotations

import json
import shutil
import zlib

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.packed import PackedImages, pack_npy_in_place
from tridentnet.data.store import PACKED_SHARD_FILES, DatasetReader
from tridentnet.errors import InputFileError, TridentnetError


def _build(world, out, *extra):
    args = ["dataset", "build", "--world", str(world), "--out", str(out), "--preset", "h10s3", "--quiet", *extra]
    assert main([*args, "--workers", "1"]) == 0
    return DatasetReader(out)


@pytest.fixture(scope="module")
def packed_dataset(small_world, tmp_path_factory):
    """The H10-S3 dataset of ``small_world`` built with ``--image-codec zlib``."""
    out = tmp_path_factory.mktemp("packed") / "z"
    _build(small_world, out, "--image-codec", "zlib")
    return out


def test_packed_images_roundtrip_and_indexing(tmp_path):
    rng = np.random.default_rng(0)
    arr = (rng.integers(0, 3, size=(5, 20, 30)) * (rng.random((5, 20, 30)) > 0.7)).astype(np.uint8)
    np.save(tmp_path / "semantic.npy", arr)
    assert pack_npy_in_place(tmp_path, "semantic") == (20, 30)
    assert not (tmp_path / "semantic.npy").exists()
    off = np.load(tmp_path / "semantic.offsets.npy")
    data = np.load(tmp_path / "semantic.zlib.npy")
    # independent decode of sample 3 from the documented layout
    s3 = np.frombuffer(zlib.decompress(data[off[3] : off[4]].tobytes()), np.uint8).reshape(20, 30)
    np.testing.assert_array_equal(s3, arr[3])
    p = PackedImages(tmp_path, "semantic", (20, 30))
    assert p.shape == (5, 20, 30) and p.dtype == np.uint8 and len(p) == 5
    np.testing.assert_array_equal(p[[4, 0, 4]], arr[[4, 0, 4]])
    np.testing.assert_array_equal(p[-1], arr[-1])
    np.testing.assert_array_equal(p[1:4], arr[1:4])
    np.testing.assert_array_equal(np.asarray(p), arr)
    with pytest.raises(IndexError):
        p[5]


def test_packed_dataset_equals_raw_and_is_small(small_world, built_dataset, packed_dataset, tmp_path):
    shutil.copytree(packed_dataset, tmp_path / "z")  # this test corrupts its copy
    packed = DatasetReader(tmp_path / "z")
    raw = DatasetReader(built_dataset)
    assert packed.manifest["splits"] == raw.manifest["splits"]
    for split in ("train", "test"):
        a, b = raw.split(split), packed.split(split)
        idx = np.random.default_rng(1).permutation(len(a))[:64]
        x, y = a.get(idx), b.get(idx)
        for k in x:
            np.testing.assert_array_equal(x[k], y[k], err_msg=k)
    shard = next((tmp_path / "z" / "shards").iterdir())
    assert sorted(p.name for p in shard.iterdir()) == sorted(PACKED_SHARD_FILES)

    def size(root):
        return sum(p.stat().st_size for p in (root / "shards").rglob("*") if p.is_file())

    n = raw.manifest["n_train"] + raw.manifest["n_test"]
    assert size(tmp_path / "z") / n < 0.15 * size(built_dataset) / n  # > 6x smaller per sample
    # resume: a rerun skips every shard (same bytes), and a corrupt stream is one clear error
    before = (shard / "semantic.zlib.npy").read_bytes()
    _build(small_world, tmp_path / "z", "--image-codec", "zlib")
    assert (shard / "semantic.zlib.npy").read_bytes() == before
    data = np.load(shard / "semantic.zlib.npy")
    data[: len(data) // 2] = 7
    np.save(shard / "semantic.zlib.npy", data)
    reader = DatasetReader(tmp_path / "z")
    meta = json.loads((shard / "shard.json").read_text())
    split = next(s for s, ds in reader.manifest["splits"].items() if meta["drive_id"] in ds)
    view = reader.split(split)
    mine = np.flatnonzero(view.sample_ids // 1_000_000 == meta["drive_index"])
    with pytest.raises(InputFileError, match="semantic.zlib.npy"):
        view.get(mine)


def test_frame_stride_keeps_every_nth_frame(small_world, built_dataset, tmp_path):
    strided = _build(small_world, tmp_path / "s4", "--frame-stride", "4", "--image-codec", "zlib")
    raw = DatasetReader(built_dataset)
    full = np.concatenate([raw.split(s).sample_ids for s in ("train", "test")])
    part = np.concatenate([strided.split(s).sample_ids for s in ("train", "test")])
    np.testing.assert_array_equal(np.sort(part), np.sort(full[(full % 1_000_000) % 4 == 0]))
    a = raw.split("train")
    where = {int(s): i for i, s in enumerate(a.sample_ids)}
    b = strided.split("train")
    common = [i for i, s in enumerate(b.sample_ids) if int(s) in where][:20]
    np.testing.assert_array_equal(
        b.get(common)["waypoints"], a.get([where[int(b.sample_ids[i])] for i in common])["waypoints"]
    )
    assert main(["dataset", "build", "--world", str(small_world), "--out", str(tmp_path / "x"), "--preset", "h10s3",
                 "--frame-stride", "0"]) == 2  # fmt: skip


def test_merge_splits_by_recording(built_dataset, packed_dataset, tmp_path, capsys):
    other = DatasetReader(packed_dataset)
    a = DatasetReader(built_dataset)
    out = tmp_path / "merged"
    assert main(["dataset", "merge", f"{built_dataset}:train", f"{packed_dataset}:test", "--out", str(out)]) == 0
    m = DatasetReader(out)
    n_a = a.manifest["n_train"] + a.manifest["n_test"]
    n_b = other.manifest["n_train"] + other.manifest["n_test"]
    assert m.manifest["n_train"] == n_a and m.manifest["n_test"] == n_b
    assert all(d.startswith("h10s3__") for d in m.manifest["splits"]["train"])
    assert all(d.startswith("z__") for d in m.manifest["splits"]["test"])
    assert [s["assignment"] for s in m.manifest["merged_from"]] == ["train", "test"]
    tr, te = m.split("train"), m.split("test")
    assert len(np.intersect1d(tr.sample_ids, te.sample_ids)) == 0
    # the samples are the sources' own: the same arrays in the same drive order
    a_all = np.concatenate([a.split(s).get(np.arange(len(a.split(s))))["waypoints"] for s in ("train", "test")])
    a_ids = np.concatenate([a.split(s).sample_ids for s in ("train", "test")])
    order = np.argsort(a_ids, kind="stable")
    np.testing.assert_array_equal(tr.get(np.arange(len(tr)))["waypoints"], a_all[order])
    counts = m.manifest["manoeuvres"]["test"]
    assert sum(counts.values()) == n_b
    # keep: the sources' own splits; drive indices interleave the sources (each spread over the index range),
    # so the highest indices, training's validation hold-out, come from every source
    assert main(["dataset", "merge", str(built_dataset), str(packed_dataset), "--out", str(tmp_path / "k")]) == 0
    k = DatasetReader(tmp_path / "k").manifest
    assert k["n_test"] == a.manifest["n_test"] + other.manifest["n_test"]
    by_index = sorted(k["drives"], key=lambda d: d["index"])
    assert [d["index"] for d in by_index] == list(range(len(by_index)))
    assert {d["id"].split("__")[0] for d in by_index[-2:]} == {"h10s3", "z"}
    assert [d["id"] for d in by_index[::2]] == [f"h10s3__{d['id']}" for d in a.manifest["drives"] if d["split"]]
    # different rules do not merge (the manifest is all a merge reads of its sources)
    (tmp_path / "h15").mkdir()
    doc = json.loads((built_dataset / "manifest.json").read_text())
    (tmp_path / "h15" / "manifest.json").write_text(json.dumps({**doc, "horizon": 15, "spacing_m": 2.0}))
    capsys.readouterr()
    assert main(["dataset", "merge", str(built_dataset), str(tmp_path / "h15"), "--out", str(tmp_path / "bad")]) == 2
    assert "differs" in capsys.readouterr().err


def test_merge_refuses_a_world_folder(small_world, built_dataset):
    from tridentnet.data.multi import merge_datasets

    with pytest.raises(TridentnetError, match="refusing to write over it"):
        merge_datasets([(built_dataset, "keep")], small_world)
