"""Lanelet2 importer: closed-form cases on a hand-written map, and the real Karlsruhe map."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.errors import InputFileError
from tridentnet.geometry.projection import LocalProjection
from tridentnet.scene import classes
from tridentnet.world.format import World
from tridentnet.world.importers.lanelet2 import (
    DirectedLanelet,
    assemble_rings,
    generate_drives,
    load_lanelet2,
    rasterise,
    routing_graph,
)

KARLSRUHE = "lanelet2/karlsruhe_mapping_example.osm"
PROJ = LocalProjection(49.0, 8.4)


def write_map(path, nodes_xy, ways, relations):
    """A Lanelet2 OSM XML file: nodes {id: (x, y) local m}, ways {id: (refs, tags)}, relations
    {id: (members [(role, way)], tags)}."""
    out = ["<?xml version='1.0'?>", "<osm version='0.6'>"]
    for nid, xy in nodes_xy.items():
        lat, lon = PROJ.to_latlon(np.array(xy, dtype=float))
        out.append(f"<node id='{nid}' lat='{lat:.10f}' lon='{lon:.10f}'/>")
    for wid, (refs, tags) in ways.items():
        out.append(
            f"<way id='{wid}'>"
            + "".join(f"<nd ref='{r}'/>" for r in refs)
            + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
            + "</way>"
        )
    for rid, (members, tags) in relations.items():
        out.append(
            f"<relation id='{rid}'>"
            + "".join(f"<member type='way' ref='{w}' role='{r}'/>" for r, w in members)
            + "".join(f"<tag k='{k}' v='{v}'/>" for k, v in tags.items())
            + "</relation>"
        )
    out.append("</osm>")
    path.write_text("\n".join(out))
    return path


@pytest.fixture
def chain_map(tmp_path):
    """Lanelets 100 → 101 along +x (4 m wide, 20 m each), 101's right bound stored reversed; a two-way
    lanelet 102 after 101; a 10 × 4 m walkway area and a vegetation area."""
    nodes = {
        1: (0, 4),
        2: (20, 4),
        3: (40, 4),
        4: (60, 4),
        11: (0, 0),
        12: (20, 0),
        13: (40, 0),
        14: (60, 0),
        21: (0, 10),
        22: (10, 10),
        23: (10, 14),
        24: (0, 14),
        31: (30, 10),
        32: (40, 10),
        33: (40, 20),
    }
    ways = {
        200: ([1, 2], {"type": "line_thin", "subtype": "dashed"}),
        201: ([11, 12], {"type": "line_thin", "subtype": "solid"}),
        202: ([2, 3], {"type": "line_thin", "subtype": "solid"}),
        203: ([13, 12], {"type": "curbstone"}),
        204: ([3, 4], {"type": "virtual"}),
        205: ([13, 14], {"type": "virtual"}),
        206: ([21, 22, 23], {}),
        207: ([23, 24, 21], {}),
        208: ([31, 32, 33, 31], {}),
    }
    road = {"type": "lanelet", "subtype": "road"}
    rels = {
        100: ([("left", 200), ("right", 201)], road),
        101: ([("left", 202), ("right", 203)], road),
        102: ([("left", 204), ("right", 205)], {**road, "one_way": "no"}),
        300: ([("outer", 206), ("outer", 207)], {"type": "multipolygon", "subtype": "walkway"}),
        301: ([("outer", 208)], {"type": "multipolygon", "subtype": "vegetation"}),
    }
    return write_map(tmp_path / "chain.osm", nodes, ways, rels)


def test_successors_direction_and_reversed_bounds(chain_map):
    m = load_lanelet2(chain_map)
    assert m.lanelets[101].right_reversed and not m.lanelets[100].right_reversed
    succ, centres = routing_graph(m)
    f = {k: DirectedLanelet(k, False) for k in (100, 101, 102)}
    assert succ[f[100]] == [f[101]] and succ[f[101]] == [f[102]]
    assert succ[DirectedLanelet(102, True)] == []  # the two-way lanelet driven back does not enter 101 backwards
    assert succ[f[102]] == []
    c = m.projection.to_local(*PROJ.to_latlon(np.array([[0.0, 2.0]])).T)  # centre line of 100 starts at (0, 2)
    np.testing.assert_allclose(centres[100][0], c[0], atol=1e-6)


def test_rasterise_closed_form_areas(chain_map):
    m = load_lanelet2(chain_map)
    ids = rasterise(m).class_ids
    counts = np.bincount(ids.ravel(), minlength=classes.NUM_CLASSES)
    px = 0.2 * 0.2
    assert counts[classes.SIDEWALK] * px == pytest.approx(40.0, rel=0.08)  # 10 × 4 m walkway
    assert counts[classes.VEGETATION] * px == pytest.approx(50.0, rel=0.08)  # triangle 10 × 10 / 2
    road_and_marks = counts[classes.ROAD] + counts[classes.LANE_MARKING]
    assert road_and_marks * px == pytest.approx(240.0, rel=0.06)  # three 20 × 4 m lanelets
    # the 20 m dashed line (3 m dash / 6 m gap) paints 3 + 3 + 2 m; the two solid ones 20 m each, 1 px wide
    assert counts[classes.LANE_MARKING] * 0.2 == pytest.approx(8 + 20 + 20, rel=0.06)


def test_assemble_rings():
    assert assemble_rings([[1, 2, 3], [5, 1], [3, 4, 5]]) == [[5, 1, 2, 3, 4, 5]]


def test_bad_lanelet2_files(tmp_path):
    p = write_map(tmp_path / "none.osm", {1: (0, 0), 2: (1, 0)}, {10: ([1, 2], {"type": "line_thin"})}, {})
    with pytest.raises(InputFileError, match="no lanelets"):
        load_lanelet2(p)
    bad = tmp_path / "bad.osm"
    bad.write_text("this is not xml <")
    with pytest.raises(InputFileError, match="not an OSM XML file"):
        load_lanelet2(bad)
    with pytest.raises(InputFileError, match="not found"):
        load_lanelet2(tmp_path / "missing.osm")


@pytest.mark.slow
def test_karlsruhe_world_end_to_end(shared_data, tmp_path):
    import importlib.util
    import sys
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("_av2_tests", Path(__file__).with_name("test_import_av2.py"))
    helpers = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("_av2_tests", helpers)
    spec.loader.exec_module(helpers)
    out = tmp_path / "ka"
    assert (
        helpers.run_cli(
            [
                "world",
                "import",
                "lanelet2",
                str(shared_data(KARLSRUHE)),
                "--out",
                str(out),
                "--drives",
                "5",
                "--seed",
                "4",
            ]
        )
        == 0
    )
    world = World(out)
    smap = world.semantic_map
    counts = np.bincount(smap.class_ids.ravel(), minlength=classes.NUM_CLASSES)
    for cid in (classes.ROAD, classes.LANE_MARKING, classes.CROSSWALK, classes.SIDEWALK, classes.VEGETATION):
        assert counts[cid] > 5000, classes.CLASS_NAMES[cid]
    assert set(world.manifest.classes_mapped) == {"road", "lane_marking", "crosswalk", "sidewalk", "vegetation"}
    drives = world.drives()
    assert len(drives) == 5
    for d in drives:
        assert np.isin(smap.lookup(d.xy_m), classes.DRIVABLE_CLASSES).mean() >= 0.95
        assert np.sum(np.hypot(*np.diff(d.xy_m, axis=0).T)) >= 59.0
        np.testing.assert_allclose(np.diff(d.t_s), 0.1, atol=1e-6)
    gp = pytest.importorskip("tridentnet.globalplan")
    graph = gp.load_road_graph(world.osm_path, world.projection)
    assert graph.stats()["drivable_km"] > 5.0
    d = drives[0]
    route = gp.Router(graph).route(d.gps_xy_m[0], d.destination_xy_m, float(d.gps_yaw_rad[0]))
    length = np.sum(np.hypot(*np.diff(d.xy_m, axis=0).T))
    assert 0.5 * length < route.length_m < 2.0 * length + 20.0


def test_drives_deterministic_in_seed(shared_data):
    m = load_lanelet2(shared_data(KARLSRUHE))
    a = generate_drives(m, 3, np.random.default_rng(5), progress=False)
    b = generate_drives(m, 3, np.random.default_rng(5), progress=False)
    c = generate_drives(m, 3, np.random.default_rng(6), progress=False)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.xy_m, y.xy_m)
        np.testing.assert_array_equal(x.gps_xy_m, y.gps_xy_m)
    assert not np.array_equal(a[0].xy_m[:10], c[0].xy_m[:10]) or len(a[0]) != len(c[0])


@pytest.mark.parametrize(
    "rel",
    [
        "interaction/DR_USA_Intersection_EP0/DR_USA_Intersection_EP0.osm",
        "lanelet2/karlsruhe_mapping_example.osm",
        "commonroad/SinD/sind_tianjin_lanelet2.osm",
    ],
)
def test_reader_agrees_with_official_lanelet2_bindings(shared_data, rel):
    """The hand-written reader against the official bindings (lanelet2 on PyPI): the bound orientation of every
    lanelet, and the routing graph's successors of every drivable lanelet (a two-way lanelet entered from its
    end counts as that lanelet) — identical on all three shared maps."""
    lanelet2 = pytest.importorskip("lanelet2")
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    path = shared_data(rel)
    ours = load_lanelet2(path)
    ref = lanelet2.io.load(str(path), UtmProjector(Origin(0.0, 0.0)))
    rules = lanelet2.traffic_rules.create(
        lanelet2.traffic_rules.Locations.Germany, lanelet2.traffic_rules.Participants.Vehicle
    )
    graph = lanelet2.routing.RoutingGraph(ref, rules)
    succ, _ = routing_graph(ours)
    n = differ = 0
    for ll in ref.laneletLayer:
        mine = ours.lanelets[ll.id]
        assert mine.left_reversed == ll.leftBound.inverted() and mine.right_reversed == ll.rightBound.inverted()
        d = DirectedLanelet(ll.id, False)
        if d in succ and rules.canPass(ll):
            n += 1
            differ += {b.id for b in succ[d]} != {x.id for x in graph.following(ll)}
    assert n >= 50 and differ == 0
