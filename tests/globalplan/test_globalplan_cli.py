"""``tridentnet osm-info`` and ``tridentnet route`` in-process, including every error of the issue."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan.sample import TINY_TOWN_ORIGIN_LATLON, tiny_town_osm_path

TOWN = str(tiny_town_osm_path())
P = LocalProjection(*TINY_TOWN_ORIGIN_LATLON)


def ll(x: float, y: float) -> str:
    lat, lon = P.to_latlon([x, y])
    return f"{lat:.8f},{lon:.8f}"


def test_osm_info_text_and_json(capsys):
    assert main(["osm-info", TOWN]) == 0
    out = capsys.readouterr().out
    assert "nodes           14" in out and "drivable edges  30" in out and "scc             2" in out
    assert main(["osm-info", TOWN, "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["nodes"] == 14 and stats["ways"] == 10 and stats["drivable_edges"] == 30 and stats["scc"] == 2
    assert stats["drivable_km"] == pytest.approx(1.5349, abs=2e-4)


@pytest.mark.shared
def test_osm_info_real_pbf(shared_data, capsys):
    assert main(["osm-info", str(shared_data("osm/monaco.osm.pbf")), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["drivable_edges"] > 4000 and 300 < stats["drivable_km"] < 400


def test_route_prints_length_and_writes_json_and_png(tmp_path, capsys):
    out_json, out_png = tmp_path / "r.json", tmp_path / "r.png"
    # heading 90 = east; goal on Centre Avenue 50 m north of node 2
    argv = ["route", "--osm", TOWN, "--start", ll(20, 0) + ",90", "--goal", ll(100, 50)]
    assert main([*argv, "--json", str(out_json), "--png", str(out_png)]) == 0
    assert capsys.readouterr().out.strip() == "130.0 m"
    doc = json.loads(out_json.read_text())
    assert set(doc) == {
        "length_m",
        "osm_node_ids",
        "polyline_latlon",
        "polyline_local_m",
        "start_snap_m",
        "goal_snap_m",
    }
    assert doc["length_m"] == pytest.approx(130.0, abs=0.05)
    assert doc["osm_node_ids"] == [10, 2]
    assert doc["start_snap_m"] < 0.05 and doc["goal_snap_m"] < 0.05
    np.testing.assert_allclose(doc["polyline_latlon"][0], [float(v) for v in ll(20, 0).split(",")], atol=1e-6)
    bgr = cv2.imread(str(out_png))
    assert bgr.shape == (200, 200, 3)
    assert tuple(bgr[50, 100]) == (0, 255, 0)  # route ahead, straight up: green (same in BGR)
    assert tuple(bgr[130, 100]) == (255, 255, 255)  # road behind (15 m back)
    assert tuple(bgr[150, 100]) == (0, 0, 0)  # 25 m back is west of West Avenue: nothing
    # heading west (270): no U-turn at node 1, so north, east along Middle Street, round the east block (5, 6,
    # 3, 2) and up one-way Centre Avenue
    assert main(["route", "--osm", TOWN, "--start", ll(20, 0) + ",270", "--goal", ll(100, 50)]) == 0
    assert capsys.readouterr().out.strip() == f"{20 + 100 + 100 + 300 + 50:.1f} m"


def _fails(capsys, argv, pattern):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("tridentnet: error: ")
    assert pattern in err, err


def test_route_errors(tmp_path, capsys):
    start, goal = ll(20, 0), ll(100, 50)
    _fails(
        capsys,
        ["route", "--osm", str(tmp_path / "no.osm"), "--start", start, "--goal", goal],
        "no.osm: OSM file not found",
    )
    (tmp_path / "text.osm").write_text("hello\n")
    _fails(
        capsys,
        ["route", "--osm", str(tmp_path / "text.osm"), "--start", start, "--goal", goal],
        "text.osm: not an OSM file",
    )
    (tmp_path / "dir.osm").mkdir()
    _fails(
        capsys, ["route", "--osm", str(tmp_path / "dir.osm"), "--start", start, "--goal", goal], "not a regular file"
    )
    (tmp_path / "paths.osm").write_text(
        "<osm version='0.6'><node id='1' lat='0' lon='0'/><node id='2' lat='0' lon='0.001'/>"
        "<way id='3'><nd ref='1'/><nd ref='2'/><tag k='highway' v='footway'/></way></osm>"
    )
    _fails(
        capsys, ["route", "--osm", str(tmp_path / "paths.osm"), "--start", start, "--goal", goal], "no drivable roads"
    )
    _fails(
        capsys,
        ["route", "--osm", TOWN, "--start", ll(380, 160), "--goal", goal],
        "no drivable road within 50 m (nearest 60.0 m)",
    )
    _fails(
        capsys,
        ["route", "--osm", TOWN, "--start", start, "--goal", ll(-75, 100)],
        "no drivable road within 50 m (nearest 75.0 m)",
    )
    _fails(capsys, ["route", "--osm", TOWN, "--start", ll(380, 100), "--goal", ll(250, 100)], "unreachable from start")
    _fails(capsys, ["route", "--osm", TOWN, "--start", "32.88", "--goal", goal], "expected LAT,LON[,HEADING_DEG]")
    _fails(capsys, ["route", "--osm", TOWN, "--start", start, "--goal", goal + ",90"], "goal")
    _fails(capsys, ["route", "--osm", TOWN, "--start", "95,10", "--goal", goal], "latitude must be in")
    _fails(capsys, ["route", "--osm", TOWN, "--start", start, "--goal", goal, "--snap-radius", "-1"], "--snap-radius")


def test_osm_info_errors(tmp_path, capsys):
    _fails(capsys, ["osm-info", str(tmp_path / "none.osm.pbf")], "none.osm.pbf: OSM file not found")
    (tmp_path / "junk.pbf").write_bytes(b"\x00\x00\x00\x0dOSMHeader-but-then-junk" * 3)
    _fails(capsys, ["osm-info", str(tmp_path / "junk.pbf")], "junk.pbf: not a readable OSM file")
