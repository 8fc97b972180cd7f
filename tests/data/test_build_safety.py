"""Review fixes of ``dataset build`` / ``import``: foreign output folders, stale shards after a drive log
changes, OSM / semantic map from another place, the import's recorded rule, and the rule's error messages."""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.data.build import BuildConfig
from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.world.format import World


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def build(world: Path, out: Path, *extra: str) -> int:
    return main(
        [
            "dataset",
            "build",
            "--world",
            str(world),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "1",
            *(extra or ("--preset", "h10s3")),
        ]
    )


def user_world(small_world: Path, dest: Path) -> Path:
    """A copy of the small world as a user would hand-make it: no checksums, no world id."""
    shutil.copytree(small_world, dest)
    m = json.loads((dest / "manifest.json").read_text())
    m["file_sha256"] = {}
    m["world_id"] = ""
    (dest / "manifest.json").write_text(json.dumps(m))
    return dest


def osm_xml(latlon_ways: list[np.ndarray]) -> str:
    """OSM XML with one residential way per (k, 2) array of (lat, lon)."""
    nodes, ways, nid = [], [], 1
    for wi, pts in enumerate(latlon_ways):
        refs = []
        for lat, lon in pts:
            nodes.append(f'  <node id="{nid}" lat="{lat:.8f}" lon="{lon:.8f}"/>')
            refs.append(f'    <nd ref="{nid}"/>')
            nid += 1
        ways.append(f'  <way id="{wi + 1}">\n' + "\n".join(refs) + '\n    <tag k="highway" v="residential"/>\n  </way>')
    return '<?xml version="1.0"?>\n<osm version="0.6">\n' + "\n".join(nodes + ways) + "\n</osm>\n"


# ------------------------------------------------------------------------------------- 1. foreign folders
def test_build_refuses_a_world_folder_as_out(small_world, tmp_path, capsys):
    world = tmp_path / "w"
    shutil.copytree(small_world, world)
    before = tree_digest(world)
    assert build(small_world, world) == 2
    line = error_line(capsys)
    assert "tridentnet-world" in line and "tridentnet-dataset" in line
    assert tree_digest(world) == before


def test_world_synth_and_avl_import_refuse_a_foreign_manifest(built_dataset, small_world, tmp_path, capsys):
    data = tmp_path / "d"
    shutil.copytree(built_dataset, data)
    before = tree_digest(data)
    assert main(["world", "synth", "--out", str(data)]) == 2
    line = error_line(capsys)
    assert "tridentnet-dataset" in line and "tridentnet-world" in line
    assert tree_digest(data) == before
    world = tmp_path / "w"
    shutil.copytree(small_world, world)
    world_before = tree_digest(world)
    v1 = tmp_path / "v1"
    assert main(["dataset", "export", str(built_dataset), "--format", "avl-v1", "--out", str(world)]) == 2
    assert "manifest.json" in error_line(capsys)
    assert main(["dataset", "export", str(built_dataset), "--format", "avl-v1", "--out", str(v1), "--quiet"]) == 0
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(world), "--quiet"]) == 2
    assert "tridentnet-world" in error_line(capsys)
    assert tree_digest(world) == world_before
    # a failed import into an existing dataset leaves it whole: one image of the wrong size, found first
    seq = sorted(p for p in v1.iterdir() if p.is_dir())[-1]
    victim = sorted((seq / "routed").glob("*.png"))[-1]
    import cv2

    cv2.imwrite(str(victim), np.zeros((50, 50, 3), np.uint8))
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(data), "--quiet"]) == 2
    assert victim.name in error_line(capsys)
    assert tree_digest(data) == before
    assert DatasetReader(data).info()["n_train"] > 0


def test_build_deletes_only_its_own_shard_folders(built_dataset, small_world, tmp_path):
    out = tmp_path / "d"
    shutil.copytree(built_dataset, out)
    reference = tree_digest(built_dataset)
    mine = out / "shards" / "notes"
    mine.mkdir()
    (mine / "todo.txt").write_text("keep me")
    (out / "shards" / ".tmp-file").write_text("a file, not our temporary folder")
    ghost = out / "shards" / "ghost"  # a shard of an earlier build with another drive: ours to remove
    shutil.copytree(sorted(p for p in (out / "shards").iterdir() if (p / "shard.json").is_file())[0], ghost)
    assert build(small_world, out) == 0
    assert (mine / "todo.txt").read_text() == "keep me"
    assert (out / "shards" / ".tmp-file").is_file()
    assert not ghost.exists()
    after = tree_digest(out)
    del after["shards/notes/todo.txt"], after["shards/.tmp-file"]
    assert after == reference


# ------------------------------------------------------------------------------------- 2. stale shards
def test_a_changed_drive_log_is_rebuilt_on_resume(built_dataset, small_world, tmp_path, capsys):
    world = tmp_path / "w"
    shutil.copytree(small_world, world)
    m = json.loads((world / "manifest.json").read_text())
    drive_files = [d["file"] for d in m["drives"]]
    assert set(drive_files) <= set(m["file_sha256"])  # write_world records the drive logs' hashes
    out = tmp_path / "d"
    shutil.copytree(built_dataset, out)
    csv = world / drive_files[0]
    lines = csv.read_text().splitlines(keepends=True)
    csv.write_text("".join(lines[: len(lines) // 2]))  # the drive log is cut in half
    assert build(world, out) == 2
    line = error_line(capsys)
    assert "drive log changed" in line and str(csv) in line
    # a world whose manifest does not list drive hashes (written before they were, or by hand): hashed at build
    m["file_sha256"] = {k: v for k, v in m["file_sha256"].items() if k not in drive_files}
    (world / "manifest.json").write_text(json.dumps(m))
    others = [out / "shards" / Path(f).stem / "semantic.npy" for f in drive_files[1:]]
    others = [p for p in others if p.exists()]
    mtimes = [p.stat().st_mtime_ns for p in others]
    assert build(world, out) == 0
    fresh = tmp_path / "fresh"
    assert build(world, fresh) == 0
    assert tree_digest(out) == tree_digest(fresh)
    assert tree_digest(out) != tree_digest(built_dataset)
    assert [p.stat().st_mtime_ns for p in others] == mtimes  # only the changed drive's shard was rebuilt


# ------------------------------------------------------------------------------------- 3. wrong place
def test_osm_or_semantic_map_from_another_place_is_refused(small_world, tmp_path, capsys):
    world = user_world(small_world, tmp_path / "w")
    proj = World(world).projection
    far = proj.to_latlon(np.array([[20_000.0, 20_000.0], [20_300.0, 20_000.0]]))
    (world / "roads.osm").write_text(osm_xml([far]))
    assert build(world, tmp_path / "d") == 2
    line = error_line(capsys)
    assert "roads.osm" in line and "extent" in line and "x 19950..20350 m" in line
    assert not (tmp_path / "d").exists()

    world2 = user_world(small_world, tmp_path / "w2")
    SemanticMap.north_up(np.ones((50, 50), np.uint8), 10_000.0, 10_000.0, 0.2).save(world2 / "semantic.png")
    assert build(world2, tmp_path / "d2") == 2
    line = error_line(capsys)
    assert "semantic.png" in line and "x 10000..10010 m" in line


def test_a_build_where_most_samples_get_no_route_fails(small_world, tmp_path, capsys):
    world = user_world(small_world, tmp_path / "w")
    w = World(world)
    xy = np.concatenate([d.xy_m for d in w.drives()])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    # two short roads at opposite corners: their extent covers the drives, but the drives are far from them
    ways = [
        w.projection.to_latlon(np.array([lo, lo + [20.0, 0.0]])),
        w.projection.to_latlon(np.array([hi, hi - [20.0, 0.0]])),
    ]
    (world / "roads.osm").write_text(osm_xml(ways))
    assert build(world, tmp_path / "d") == 2
    line = error_line(capsys)
    assert "roads.osm" in line and "got a route" in line
    assert not (tmp_path / "d" / "manifest.json").exists()


# ------------------------------------------------------------------------------------- 4. import rule
@pytest.mark.slow
def test_import_takes_the_rule_recorded_by_the_export(small_world, tmp_path, capsys):
    d15 = tmp_path / "d15"
    assert build(small_world, d15, "--preset", "h15s2") == 0
    v1 = tmp_path / "v1"
    assert main(["dataset", "export", str(d15), "--format", "avl-v1", "--out", str(v1), "--quiet"]) == 0
    idx = json.loads((v1 / "sequences.json").read_text())
    keep = idx["sequences"][0]  # one sequence is enough (and fast)
    for s in idx["sequences"][1:]:
        shutil.rmtree(v1 / s["name"])
    idx["sequences"] = [keep]
    (v1 / "sequences.json").write_text(json.dumps(idx))
    back = tmp_path / "back"
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(back), "--quiet"]) == 0
    src, imp = DatasetReader(d15), DatasetReader(back)
    assert (imp.horizon, imp.spacing_m) == (15, 2.0)
    view = imp.split(keep["split"])
    assert len(view) == keep["n_images"]
    src_view = src.split(keep["split"])
    k = src_view.drive_ids.index(keep["name"])
    first = int(sum(s.n for s in src_view._shards[:k]))
    np.testing.assert_allclose(view.get([0])["waypoints"], src_view.get([first])["waypoints"], atol=1e-4)
    # without a recorded rule: h10s3
    idx = json.loads((v1 / "sequences.json").read_text())
    del idx["horizon"], idx["spacing_m"]
    (v1 / "sequences.json").write_text(json.dumps(idx))
    back10 = tmp_path / "back10"
    assert main(["dataset", "import", str(v1), "--format", "avl-v1", "--out", str(back10), "--quiet"]) == 0
    assert (DatasetReader(back10).horizon, DatasetReader(back10).spacing_m) == (10, 3.0)


# ------------------------------------------------------------------------------------- 5. malformed inputs
def test_truncated_frames_npz_is_one_line(built_dataset, tmp_path, capsys):
    data = tmp_path / "d"
    shutil.copytree(built_dataset, data)
    frames = sorted((data / "shards").glob("[!.]*/frames.npz"))[0]
    frames.write_bytes(frames.read_bytes()[:100])
    assert main(["dataset", "export", str(data), "--format", "avl-v1", "--out", str(tmp_path / "v1"), "--quiet"]) == 2
    line = error_line(capsys)
    assert str(frames) in line and "truncated or corrupt" in line


def test_header_only_drive_log_says_no_rows(small_world, tmp_path, capsys):
    world = user_world(small_world, tmp_path / "w")
    csv = world / json.loads((world / "manifest.json").read_text())["drives"][0]["file"]
    csv.write_text(csv.read_text().splitlines()[0] + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert build(world, tmp_path / "d") == 2
    line = error_line(capsys)
    assert str(csv) in line and "no rows" in line


# ------------------------------------------------------------------------------------- 6. seeds
@pytest.mark.parametrize(
    "argv",
    [
        ["world", "synth", "--out", "X", "--seed", "-1"],
        ["world", "import", "lanelet2", "f.osm", "--out", "X", "--seed", "-3"],
        ["world", "import", "av2", "p", "--out", "X", "--seed=-1"],
        ["dataset", "build", "--world", "W", "--out", "X", "--preset", "h10s3", "--split-seed", "-1"],
    ],
)
def test_negative_seeds_are_usage_errors(argv, tmp_path, capsys):
    argv = [str(tmp_path / a) if a in ("X", "W") else a for a in argv]
    assert main(argv) == 2
    assert "non-negative integer" in capsys.readouterr().err
    assert not (tmp_path / "X").exists()
    with pytest.raises(TridentnetError, match="split seed"):
        BuildConfig(10, 3.0, split_seed=-1)


# ------------------------------------------------------------------------------------- 8. rule messages
def test_rule_messages(small_world, tmp_path, capsys):
    assert build(small_world, tmp_path / "d", "--horizon", "20", "--spacing", "3") == 2
    line = error_line(capsys)
    assert "no frame of any drive" in line and "the longest future available is 60.0 m" in line
    assert build(small_world, tmp_path / "d", "--horizon", "10", "--spacing", "0.1") == 2
    assert "below the 0.2 m densification step" in error_line(capsys)
    assert BuildConfig(10, 0.2).spacing_m == 0.2
