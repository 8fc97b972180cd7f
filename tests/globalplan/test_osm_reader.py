"""OSM reading: formats, tag rules, and bad files."""

from __future__ import annotations

import bz2
import gzip
import shutil

import pytest

from tridentnet.errors import InputFileError
from tridentnet.globalplan import load_road_graph
from tridentnet.globalplan.osm_reader import is_drivable, oneway_direction, read_drivable_ways
from tridentnet.globalplan.sample import tiny_town_osm_path


@pytest.mark.parametrize(
    ("tags", "drivable"),
    [
        ({"highway": "residential"}, True),
        ({"highway": "motorway_link"}, True),
        ({"highway": "living_street"}, True),
        ({"highway": "footway"}, False),
        ({"highway": "track"}, False),
        ({"highway": "service", "area": "yes"}, False),
        ({"highway": "service", "access": "private"}, False),
        ({"highway": "primary", "motor_vehicle": "no"}, False),
        ({"highway": "primary", "motorcar": "private"}, False),
        ({"highway": "primary", "access": "destination"}, True),
        ({"building": "yes"}, False),
    ],
)
def test_drivable_rule(tags, drivable):
    assert is_drivable(tags) is drivable


@pytest.mark.parametrize(
    ("tags", "direction"),
    [
        ({"highway": "residential"}, 0),
        ({"highway": "residential", "oneway": "yes"}, 1),
        ({"highway": "residential", "oneway": "true"}, 1),
        ({"highway": "residential", "oneway": "1"}, 1),
        ({"highway": "residential", "oneway": "-1"}, -1),
        ({"highway": "residential", "oneway": "reverse"}, -1),
        ({"highway": "tertiary", "junction": "roundabout"}, 1),
        ({"highway": "tertiary", "junction": "circular"}, 1),
        ({"highway": "tertiary", "junction": "roundabout", "oneway": "no"}, 0),
        ({"highway": "motorway"}, 1),
        ({"highway": "motorway", "oneway": "no"}, 0),
    ],
)
def test_oneway_rule(tags, direction):
    assert oneway_direction(tags) == direction


def test_tiny_town_ways_flags_and_skipped():
    data = read_drivable_ways(tiny_town_osm_path())
    ids = sorted(w.way_id for w in data.ways)
    assert ids == list(range(101, 111))  # footway, private, area and the broken way are out
    assert data.skipped_ways == 1
    assert data.node_flags == {4: 4, 5: 2, 10: 1, 20: 8}
    east_lane = next(w for w in data.ways if w.way_id == 110)
    assert east_lane.oneway and east_lane.node_ids.tolist() == [28, 41]  # oneway=-1 reversed to travel order


@pytest.mark.parametrize("suffix", [".osm.bz2", ".osm.gz", ".misnamed"])
def test_compressed_and_misnamed_xml_read_like_plain(tmp_path, suffix):
    raw = tiny_town_osm_path().read_bytes()
    path = tmp_path / f"town{suffix}"
    if suffix == ".osm.bz2":
        path.write_bytes(bz2.compress(raw))
    elif suffix == ".osm.gz":
        path.write_bytes(gzip.compress(raw))
    else:
        shutil.copy(tiny_town_osm_path(), path)
    assert load_road_graph(path).stats() == load_road_graph(tiny_town_osm_path()).stats()


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        load_road_graph(tmp_path / "nope.osm")


@pytest.mark.parametrize(
    "content",
    [b"just some text\n", b"\x00\x00\x00\x0dgarbage bytes that are no pbf", b"<html><body>hi</body></html>"],
)
def test_not_osm(tmp_path, content):
    path = tmp_path / "bad.osm"
    path.write_bytes(content)
    with pytest.raises(InputFileError, match=r"bad\.osm: not (an|a readable) OSM file"):
        load_road_graph(path)


def test_truncated_pbf(tmp_path, shared_data):
    path = tmp_path / "cut.osm.pbf"
    path.write_bytes(shared_data("osm/monaco.osm.pbf").read_bytes()[:200_000])
    with pytest.raises(InputFileError, match="cut.osm.pbf: not a readable OSM file"):
        load_road_graph(path)


def test_no_drivable_roads(tmp_path):
    path = tmp_path / "paths.osm"
    path.write_text(
        "<osm version='0.6'><node id='1' lat='0' lon='0'/><node id='2' lat='0' lon='0.001'/>"
        "<way id='3'><nd ref='1'/><nd ref='2'/><tag k='highway' v='footway'/></way></osm>"
    )
    with pytest.raises(InputFileError, match="paths.osm: no drivable roads"):
        load_road_graph(path)


def test_only_broken_ways_is_no_drivable_roads(tmp_path):
    path = tmp_path / "broken.osm"
    path.write_text(
        "<osm version='0.6'><node id='1' lat='0' lon='0'/>"
        "<way id='3'><nd ref='1'/><nd ref='2'/><tag k='highway' v='primary'/></way></osm>"
    )
    with pytest.raises(InputFileError, match="no drivable roads"):
        load_road_graph(path)
