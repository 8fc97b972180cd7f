"""Routing: closed-form routes on the tiny town, snapping, errors, and real files against networkx."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from tridentnet.errors import TridentnetError
from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan import Router, load_road_graph

SIDE = 40.0 * math.sin(math.pi / 16.0)  # roundabout side (16-gon, radius 20 m)
EAST, NORTH, WEST, SOUTH = 0.0, math.pi / 2, math.pi, -math.pi / 2
TOL = 0.05  # OSM stores 1e-7 degrees (~1 cm)


@pytest.mark.parametrize(
    ("start", "goal", "yaw", "length_m"),
    [
        # same edge, ahead
        ((20, 0), (80, 0), EAST, 60.0),
        # same two-way edge, behind while heading east: no U-turn at node 2 (was 80 + 90 with it), so round the
        # west block: on to node 2, up one-way Centre Avenue to 5, west to 4, south to 1, east to the goal
        ((20, 0), (10, 0), EAST, 80.0 + 100.0 + 100.0 + 100.0 + 10.0),
        # into the North Spoke's dead end (node 40): turning there is the only way, so it is allowed
        ((300, 150), (250, 100), NORTH, 20.0 + 50.0 + 4 * SIDE + 30.0),
        # heading west instead: straight back
        ((20, 0), (10, 0), WEST, 10.0),
        # no heading: the shorter direction
        ((20, 0), (10, 0), None, 10.0),
        # one-way Centre Avenue is northbound only: from (100,150) to (100,50) drive around the west block
        ((100, 150), (100, 50), SOUTH, 50.0 + 100.0 + 200.0 + 100.0 + 50.0),
        # a heading against a one-way road does not reverse it
        ((100, 150), (100, 180), SOUTH, 30.0),
        # counter-clockwise roundabout: west entry to north spoke is 12 sides, not 4
        ((250, 100), (300, 150), EAST, 30.0 + 12 * SIDE + 30.0),
        # through the roundabout (8 sides either way) onto East Lane (oneway=-1 written backwards)
        ((250, 100), (360, 100), EAST, 30.0 + 8 * SIDE + 40.0),
        # from the north spoke back west: 4 sides
        ((300, 150), (250, 100), SOUTH, 30.0 + 4 * SIDE + 30.0),
        # across the grid through the signal at node 5
        ((0, 50), (150, 100), NORTH, 50.0 + 150.0),
    ],
)
def test_closed_form_routes(town_router, start, goal, yaw, length_m):
    route = town_router.route(start, goal, yaw)
    assert route.length_m == pytest.approx(length_m, abs=TOL)
    poly = route.polyline_local_m
    assert np.hypot(*np.diff(poly, axis=0).T).sum() == pytest.approx(route.length_m, abs=1e-6)
    np.testing.assert_allclose(route.cumulative_m[-1], route.length_m, atol=1e-6)
    np.testing.assert_allclose(poly[0], start, atol=TOL)
    np.testing.assert_allclose(poly[-1], goal, atol=TOL)
    assert route.polyline_latlon.shape == poly.shape
    np.testing.assert_allclose(town_router.graph.projection.to_local(*route.polyline_latlon.T), poly, atol=1e-6)


def test_route_lists_every_osm_node_passed(town_router):
    route = town_router.route((0, 50), (150, 100), NORTH)  # West Avenue north, Middle Street east
    assert route.osm_node_ids == [4, 5]
    route = town_router.route((20, 5), (100, 150), EAST)  # South Street past crossing 10, up Centre Avenue
    assert route.osm_node_ids == [10, 2, 5]
    assert route.polyline_flags.tolist() == [0, 1, 0, 2, 0]  # crossing at 10, signal at 5, projections 0
    route = town_router.route((250, 100), (300, 150), EAST)
    assert route.osm_node_ids == list(range(20, 33))


def test_snap_distances_exact(town_router):
    route = town_router.route((50, 10), (150, 95), None)
    assert route.start_snap_m == pytest.approx(10.0, abs=TOL)
    assert route.goal_snap_m == pytest.approx(5.0, abs=TOL)
    snap = town_router.snap((130, 37))
    assert snap.distance_m == pytest.approx(30.0, abs=TOL)  # East of Centre Avenue, nearest is x = 100
    np.testing.assert_allclose(snap.xy_m, (100, 37), atol=TOL)
    assert len(snap.options) == 1  # one-way: a single direction even without a heading
    two_way = town_router.snap((50, 3))
    assert len(two_way.options) == 2
    assert len(town_router.snap((50, 3), EAST).options) == 1


def test_heading_picks_direction_within_90_degrees(town_router):
    g = town_router.graph
    snap_e = town_router.snap((50, 3), math.radians(80))  # 80° from east: still eastbound
    snap_w = town_router.snap((50, 3), math.radians(100))
    for snap, direction in ((snap_e, +1), (snap_w, -1)):
        e = snap.options[0].edge
        d = g.node_xy_m[g.edge_to[e]] - g.node_xy_m[g.edge_from[e]]
        assert np.sign(d[0]) == direction


def test_snap_radius_error_names_point_and_nearest(town_router):
    with pytest.raises(
        TridentnetError,
        match=r"^start \(32\.88\d+, -117\.2\d+\): no drivable road within 50 m "
        r"\(nearest 60\.0 m\)$",
    ):
        town_router.route((380, 160), (0, 0))
    with pytest.raises(TridentnetError, match=r"^goal .*: no drivable road within 50 m \(nearest 75\.0 m\)$"):
        town_router.route((0, 0), (-75, 100))
    assert Router(town_router.graph, snap_radius_m=80).route((0, 0), (-75, 100)).goal_snap_m == pytest.approx(75.0)


def test_unreachable_goal(town_router):
    with pytest.raises(TridentnetError, match=r"^goal \(.*\) unreachable from start \(.*\)$"):
        town_router.route((380, 100), (250, 100))  # East Lane is a one-way dead end


def test_goal_end_uturn_blocked_and_dead_end_goal_allowed(town_router):
    r = town_router
    # goal on South Street heading west (edge 3→2): arriving at node 3 along 2→3 and turning there (80 + 100 + 50
    # before) is the goal-end U-turn; instead 2 → 5 → 6 → 3 and west
    route = r.route_between(r.snap((20, 0), EAST), r.snap((150, 0), WEST))
    assert route.length_m == pytest.approx(80.0 + 300.0 + 50.0, abs=TOL)
    assert route.osm_node_ids == [10, 2, 5, 6, 3]
    # goal in the North Spoke heading south: node 40 is a dead end, turning there is the only way in
    route = r.route_between(r.snap((250, 100), EAST), r.snap((300, 150), SOUTH))
    assert route.length_m == pytest.approx(30.0 + 12 * SIDE + 50.0 + 20.0, abs=TOL)


def test_uturn_allowed_when_the_only_way(tmp_path):
    """A two-way road A(0,0)–B(100,0) and a one-way trap B → C(100,100): heading east towards B with the goal
    behind, the blocked U-turn at B would leave the goal unreachable, so the route turns at B after all."""
    proj = LocalProjection(32.88, -117.23)
    (la, oa), (lb, ob), (lc, oc) = proj.to_latlon(np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]]))
    path = tmp_path / "trap.osm"
    path.write_text(
        f"""<?xml version="1.0" encoding="UTF-8"?>
<osm version="0.6" generator="test">
  <node id="1" version="1" lat="{la:.9f}" lon="{oa:.9f}"/>
  <node id="2" version="1" lat="{lb:.9f}" lon="{ob:.9f}"/>
  <node id="3" version="1" lat="{lc:.9f}" lon="{oc:.9f}"/>
  <way id="1" version="1"><nd ref="1"/><nd ref="2"/><tag k="highway" v="residential"/></way>
  <way id="2" version="1"><nd ref="2"/><nd ref="3"/><tag k="highway" v="residential"/>
    <tag k="oneway" v="yes"/></way>
</osm>
"""
    )
    router = Router(load_road_graph(path, proj))
    route = router.route((50, 0), (20, 0), EAST)
    assert route.length_m == pytest.approx(50.0 + 80.0, abs=TOL)
    assert route.osm_node_ids == [2]


def _nx_graph(g, blocked=()):
    G = nx.DiGraph()
    for e, (u, v, w) in enumerate(zip(g.edge_from.tolist(), g.edge_to.tolist(), g.edge_length_m.tolist(), strict=True)):
        if u != v and e not in blocked and (not G.has_edge(u, v) or G[u][v]["weight"] > w):
            G.add_edge(u, v, weight=w)
    return G


def _nx_best(g, G, e_s, s_start, goal_opts, blocked):
    """Shortest start → goal length on networkx graph G (built without the ``blocked`` edges)."""
    v = int(g.edge_to[e_s])
    dist = nx.single_source_dijkstra_path_length(G, v) if v in G else {v: 0.0}
    dist.setdefault(v, 0.0)
    best = math.inf
    for eg, sg in goal_opts:
        if eg == e_s and sg >= s_start:
            best = min(best, sg - s_start)
        if int(g.edge_from[eg]) in dist and not (eg in blocked and eg == int(g.edge_twin[e_s])):
            best = min(best, g.edge_length_m[e_s] - s_start + dist[int(g.edge_from[eg])] + sg)
    return best


@pytest.mark.shared
@pytest.mark.parametrize("rel", ["osm/monaco.osm.pbf", "osm/West-Oakland.osm.bz2"])
def test_routes_match_networkx(shared_data, rel):
    g = load_road_graph(shared_data(rel))
    router = Router(g)
    G = _nx_graph(g)
    rng = np.random.default_rng(7)
    checked = reachable = 0
    while checked < 40:
        e_s, e_g = (int(x) for x in rng.integers(0, g.n_edges, size=2))
        if g.edge_length_m[e_s] < 4 or g.edge_length_m[e_g] < 4:
            continue
        # start and goal on the middle point of an edge's first segment, heading along the edge
        a, b = g.edge_points_xy_m(e_s)[:2]
        s_start = 0.5 * float(np.hypot(*(b - a)))
        c, d = g.edge_points_xy_m(e_g)[:2]
        s_goal = 0.5 * float(np.hypot(*(d - c)))
        snap_s = router.snap((a + b) / 2, math.atan2(*(b - a)[::-1]))
        snap_g = router.snap((c + d) / 2)
        if snap_s.options[0].edge != e_s or e_g not in {o.edge for o in snap_g.options}:
            continue  # another road passes through the very same point (bridges, overlaps): ambiguous
        checked += 1
        goal_opts = [(e_g, s_goal)]
        if g.edge_twin[e_g] >= 0:
            goal_opts.append((int(g.edge_twin[e_g]), float(g.edge_length_m[e_g]) - s_goal))
        # U-turns blocked as the router does: the start edge's twin at its head (unless no other way out), each
        # goal edge's twin into its tail (unless no other way in); all allowed again if that leaves no route
        blocked = set()
        if g.edge_twin[e_s] >= 0 and G.out_degree(int(g.edge_to[e_s])) > 1:
            blocked.add(int(g.edge_twin[e_s]))
        for eg, _ in goal_opts:
            if g.edge_twin[eg] >= 0 and G.in_degree(int(g.edge_from[eg])) > 1:
                blocked.add(int(g.edge_twin[eg]))
        best = _nx_best(g, _nx_graph(g, blocked), e_s, s_start, goal_opts, blocked)
        if math.isinf(best):
            best = _nx_best(g, G, e_s, s_start, goal_opts, set())
        if math.isinf(best):
            with pytest.raises(TridentnetError, match="unreachable"):
                router.route_between(snap_s, snap_g)
            continue
        reachable += 1
        route = router.route_between(snap_s, snap_g)
        assert route.length_m == pytest.approx(best, rel=1e-9, abs=1e-6)
        assert np.hypot(*np.diff(route.polyline_local_m, axis=0).T).sum() == pytest.approx(best, abs=1e-6)
    assert reachable >= 20
