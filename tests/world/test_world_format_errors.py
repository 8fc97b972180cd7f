"""Hand-written world manifests and drive logs give one-line errors naming the file; write_world refuses
to write over a folder of another format and records every file's checksum."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.world.format import DriveLog, World, WorldManifest, sha256_file, write_world


def tiny_world(root):
    n = 20
    t = np.arange(n) / 10.0
    xy = np.column_stack([t * 5.0, np.zeros(n)])
    drive = DriveLog("a", t, xy, np.zeros(n), np.full(n, 5.0), xy.copy(), np.zeros(n), xy[-1])
    smap = SemanticMap.north_up(np.ones((10, 10), np.uint8), -1.0, 1.0, 1.0)
    m = WorldManifest(name="tiny", source="user", origin_lat_deg=32.0, origin_lon_deg=-117.0)
    return write_world(root, m, smap, [drive], osm_xml='<?xml version="1.0"?>\n<osm version="0.6"/>\n')


def test_write_world_records_drive_hashes_and_verify_checks_them(tmp_path):
    root = tiny_world(tmp_path / "w")
    m = json.loads((root / "manifest.json").read_text())
    assert m["file_sha256"]["drives/a.csv"] == sha256_file(root / "drives/a.csv")
    World(root)
    csv = root / "drives/a.csv"
    csv.write_text(csv.read_text().replace("0.500000", "0.600000", 1))
    with pytest.raises(InputFileError, match="drive log changed") as exc:
        World(root)
    assert exc.value.path == csv


def test_write_world_refuses_another_format(tmp_path):
    data = tmp_path / "d"
    data.mkdir()
    (data / "manifest.json").write_text(json.dumps({"format": "tridentnet-dataset", "version": 1}))
    with pytest.raises(TridentnetError, match="tridentnet-dataset.*not a tridentnet-world"):
        tiny_world(data)
    assert sorted(p.name for p in data.iterdir()) == ["manifest.json"]
    (data / "manifest.json").write_text("not json")
    with pytest.raises(TridentnetError, match="unknown format"):
        tiny_world(data)
    tiny_world(tmp_path / "w")
    tiny_world(tmp_path / "w")  # rewriting a world is fine


@pytest.mark.parametrize(
    "text, problem",
    [
        ('{"format": "tridentnet-world", "version": "one"}', "version"),
        ("[1, 2, 3]", "not a tridentnet world manifest"),
        (
            '{"format": "tridentnet-world", "version": 1, "name": "x", "source": "u", "origin_lat_deg": 0, '
            '"origin_lon_deg": 0, "drives": {"a": 1}}',
            "drives",
        ),
    ],
)
def test_malformed_manifest(tmp_path, text, problem):
    root = tiny_world(tmp_path / "w")
    (root / "manifest.json").write_text(text)
    with pytest.raises(InputFileError, match=problem) as exc:
        World(root)
    assert exc.value.path == root / "manifest.json"


def test_header_only_drive_log(tmp_path):
    root = tiny_world(tmp_path / "w")
    csv = root / "drives/a.csv"
    csv.write_text(csv.read_text().splitlines()[0] + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputFileError, match="no rows") as exc:
            World(root, verify=False).load_drive("a")
    assert exc.value.path == csv
