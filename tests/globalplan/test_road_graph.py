"""The road graph: closed-form counts on the tiny town, real files against independent counts, the projection."""

from __future__ import annotations

import math

import numpy as np
import osmium
import pytest
from pyproj import Geod

from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan import CROSSING, GIVE_WAY, SIGNAL, STOP, load_road_graph
from tridentnet.globalplan.osm_reader import is_drivable
from tridentnet.globalplan.sample import tiny_town_osm_path

ROUNDABOUT_SIDE_M = 40.0 * math.sin(math.pi / 16.0)  # regular 16-gon of radius 20 m


def test_tiny_town_closed_form_stats(town_graph):
    stats = town_graph.stats()
    total_m = 6 * 200.0 + 80.0 + 16 * ROUNDABOUT_SIDE_M + 50.0 + 80.0
    assert stats["nodes"] == 14  # 9 grid nodes, 3 roundabout junctions, 2 dead ends
    assert stats["ways"] == 10
    assert stats["drivable_edges"] == 30  # 12 two-way pieces x 2 + 2 one-way avenue + 3 roundabout + 1 lane
    assert stats["drivable_km"] == pytest.approx(total_m / 1000.0, abs=2e-4)
    assert stats["scc"] == 2  # the one-way dead end (node 41) cannot be left
    assert stats["largest_scc_nodes"] == 13
    assert stats["skipped_ways"] == 1


def test_tiny_town_node_positions_and_flags(town_graph):
    xy = dict(zip(town_graph.osm_node_ids.tolist(), town_graph.node_xy_m, strict=True))
    assert set(xy) == {1, 2, 3, 4, 5, 6, 7, 8, 9, 20, 28, 32, 40, 41}  # node 10 is mid-way, not a graph node
    for osm_id, (x, y) in {1: (0, 0), 5: (100, 100), 9: (200, 200), 20: (280, 100), 32: (300, 120)}.items():
        np.testing.assert_allclose(xy[osm_id], (x, y), atol=0.02)
    flags = dict(zip(town_graph.osm_node_ids.tolist(), town_graph.node_flags.tolist(), strict=True))
    assert flags[4] == STOP and flags[5] == SIGNAL and flags[20] == GIVE_WAY and flags[1] == 0
    crossing = town_graph.point_flags[town_graph.point_osm_ids == 10]
    assert len(crossing) == 2 and np.all(crossing == CROSSING)  # node 10 on both directions of South Street


def test_edges_keep_geometry_lengths_and_direction(town_graph):
    g = town_graph
    idx = {int(o): i for i, o in enumerate(g.osm_node_ids)}
    for e in range(g.n_edges):
        pts = g.edge_points_xy_m(e)
        np.testing.assert_allclose(pts[0], g.node_xy_m[g.edge_from[e]])
        np.testing.assert_allclose(pts[-1], g.node_xy_m[g.edge_to[e]])
        assert g.edge_length_m[e] == pytest.approx(np.hypot(*np.diff(pts, axis=0).T).sum())
        if g.edge_twin[e] >= 0:
            t = g.edge_twin[e]
            assert g.edge_twin[t] == e and g.edge_from[t] == g.edge_to[e]
            np.testing.assert_allclose(g.edge_points_xy_m(t), pts[::-1])
    pairs = set(zip(g.edge_from.tolist(), g.edge_to.tolist(), strict=True))
    assert (idx[2], idx[5]) in pairs and (idx[5], idx[2]) not in pairs  # one-way Centre Avenue
    assert (idx[28], idx[41]) in pairs and (idx[41], idx[28]) not in pairs  # oneway=-1 East Lane
    assert (idx[20], idx[28]) in pairs and (idx[28], idx[20]) not in pairs  # counter-clockwise roundabout
    e_sw = next(e for e in range(g.n_edges) if g.edge_from[e] == idx[1] and g.edge_to[e] == idx[2])
    lo, hi = g.edge_point_offsets[e_sw], g.edge_point_offsets[e_sw + 1]
    assert g.point_osm_ids[lo:hi].tolist() == [1, 10, 2]
    np.testing.assert_allclose(g.point_s_m[lo:hi], [0.0, 50.0, 100.0], atol=0.02)


def test_default_projection_is_bbox_centre_of_drivable_nodes():
    g = load_road_graph(tiny_town_osm_path())
    lat0, lon0 = g.projection.origin_lat_deg, g.projection.origin_lon_deg
    expected = LocalProjection(32.8801, -117.2340).to_latlon([200.0, 100.0])  # x 0..400, y 0..200 (+ roundabout)
    assert lat0 == pytest.approx(expected[0], abs=2e-7) and lon0 == pytest.approx(expected[1], abs=2e-7)


@pytest.mark.parametrize("bearing_deg", [0.0, 45.0, 90.0, 135.0, 200.0])
def test_projection_distance_error_below_0_1_percent_over_20km(bearing_deg):
    proj = LocalProjection(43.73, 7.42)
    geod = Geod(ellps="WGS84")
    # points 10 km either side of the origin: a 20 km line through the frame
    lon_a, lat_a, _ = geod.fwd(7.42, 43.73, bearing_deg, 10_000.0)
    lon_b, lat_b, _ = geod.fwd(7.42, 43.73, bearing_deg + 180.0, 10_000.0)
    a, b = proj.to_local(lat_a, lon_a), proj.to_local(lat_b, lon_b)
    _, _, geodesic_m = geod.inv(lon_a, lat_a, lon_b, lat_b)
    assert abs(np.hypot(*(a - b)) - geodesic_m) / geodesic_m < 1e-3
    # an offset 20 km chord away from the origin too
    lon_c, lat_c, _ = geod.fwd(7.42, 43.73, bearing_deg + 90.0, 14_000.0)
    lon_d, lat_d, _ = geod.fwd(lon_c, lat_c, bearing_deg, 20_000.0)
    c, d = proj.to_local(lat_c, lon_c), proj.to_local(lat_d, lon_d)
    assert abs(np.hypot(*(c - d)) - 20_000.0) / 20_000.0 < 1e-3


def _independent_counts(path):
    """Distinct OSM nodes and number of the drivable ways whose nodes are all present (and ≥ 2 distinct)."""
    node_ids: set[int] = set()
    n_ways = 0
    for obj in osmium.FileProcessor(str(path)).with_locations().with_filter(osmium.filter.KeyFilter("highway")):
        refs = obj.nodes if obj.is_way() else []
        if refs and is_drivable(obj.tags) and all(n.location.valid() for n in refs) and len({n.ref for n in refs}) > 1:
            n_ways += 1
            node_ids.update(n.ref for n in refs)
    return node_ids, n_ways


@pytest.mark.shared
@pytest.mark.parametrize(
    ("rel", "readme_osm_nodes", "readme_km"),
    [("osm/monaco.osm.pbf", 16_380, 357.0), ("osm/West-Oakland.osm.bz2", 147, 7.8)],
)
def test_real_files_counts(shared_data, rel, readme_osm_nodes, readme_km):
    path = shared_data(rel)
    g = load_road_graph(path)
    stats = g.stats()
    node_ids, n_ways = _independent_counts(path)
    assert set(g.point_osm_ids.tolist()) == node_ids  # every node of every drivable way is on some edge
    assert stats["ways"] == n_ways
    # the data README's figures come from a looser drivable rule (it keeps access=private ways): within 15 %
    assert abs(len(node_ids) - readme_osm_nodes) / readme_osm_nodes < 0.15
    assert abs(stats["drivable_km"] - readme_km) / readme_km < 0.15
    assert stats["scc"] >= 1 and stats["largest_scc_nodes"] <= stats["nodes"]
    assert np.all(np.abs(g.node_xy_m) < 30_000)


@pytest.mark.shared
def test_monaco_largest_component_and_crossings(shared_data):
    g = load_road_graph(shared_data("osm/monaco.osm.pbf"))
    stats = g.stats()
    assert stats["largest_scc_nodes"] > 0.85 * stats["nodes"]
    n_crossings = len(set(g.point_osm_ids[(g.point_flags & CROSSING) != 0].tolist()))
    assert 100 < n_crossings <= 386  # README: 386 highway=crossing nodes in the file, most on drivable ways


@pytest.mark.shared
def test_hamlet_xml(shared_data):
    g = load_road_graph(shared_data("osm/planet_10.068,48.135_10.071,48.137.osm"))
    stats = g.stats()
    node_ids, n_ways = _independent_counts(shared_data("osm/planet_10.068,48.135_10.071,48.137.osm"))
    assert stats["ways"] == n_ways == 4 and set(g.point_osm_ids.tolist()) == node_ids
    assert stats["skipped_ways"] == 2  # two ways cut down to a single node by the extract
    assert 48.13 < g.projection.origin_lat_deg < 48.14 and 10.06 < g.projection.origin_lon_deg < 10.08
