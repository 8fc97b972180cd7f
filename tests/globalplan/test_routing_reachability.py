"""Property test: a goal reachable in the graph is never reported unreachable, and every route is a valid chain of
edges whose length is what it says and no shorter than the plain shortest path (thousands of random pairs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from tridentnet.errors import TridentnetError
from tridentnet.globalplan import Router, load_road_graph
from tridentnet.globalplan.routing import NODE_SNAP_M


def _random_point_on_edge(g, rng) -> tuple[np.ndarray, float]:
    """A point at a uniform arc position of a random edge and the heading along it there."""
    e = int(rng.integers(0, g.n_edges))
    pts = g.edge_points_xy_m(e)
    s = g.point_s_m[g.edge_point_offsets[e] : g.edge_point_offsets[e + 1]]
    t = float(rng.uniform(0.0, s[-1]))
    k = min(int(np.searchsorted(s, t, side="right")) - 1, len(pts) - 2)
    frac = (t - s[k]) / max(s[k + 1] - s[k], 1e-12)
    d = pts[k + 1] - pts[k]
    return pts[k] + frac * d, math.atan2(d[1], d[0])


def _sources(g, snap, role: str) -> set[int]:
    """Graph nodes from which (start) or to which (goal) the snapped point is connected, found independently of
    the router: the ends of its edges that it can drive to / from, and any node within NODE_SNAP_M of it."""
    nodes = set()
    for o in snap.options:
        nodes.add(int(g.edge_to[o.edge]) if role == "start" else int(g.edge_from[o.edge]))
    near = np.flatnonzero(np.hypot(*(g.node_xy_m - snap.xy_m).T) <= NODE_SNAP_M + 1e-9)
    return nodes | {int(n) for n in near}


@pytest.mark.shared
@pytest.mark.parametrize("rel", ["osm/monaco.osm.pbf", "osm/West-Oakland.osm.bz2"])
def test_reachable_goals_are_always_routed(shared_data, rel):
    g = load_road_graph(shared_data(rel))
    router = Router(g)
    n = g.n_nodes
    loop_free = g.edge_from != g.edge_to
    # independent adjacency: every directed edge, no dedupe, unit weights for reachability
    adj = csr_matrix((np.ones(int(loop_free.sum())), (g.edge_from[loop_free], g.edge_to[loop_free])), shape=(n, n))
    rng = np.random.default_rng(2026)
    n_pairs, unreachable, routed = 2000, 0, 0
    for k in range(n_pairs):
        s_xy, s_yaw = _random_point_on_edge(g, rng)
        t_xy, _ = _random_point_on_edge(g, rng)
        yaw = s_yaw if k % 2 == 0 else None  # half with a heading along the road, half without
        start, goal = router.snap(s_xy, yaw, "start"), router.snap(t_xy, None, "goal")
        try:
            route = router.route_between(start, goal)
        except TridentnetError as exc:
            assert "unreachable" in str(exc)
            unreachable += 1
            # independent check: no directed path from any start-side node to any goal-side node, and the goal
            # is not ahead on the same edge
            targets = _sources(g, goal, "goal")
            for src in _sources(g, start, "start"):
                seen = breadth_first_order(adj, src, directed=True, return_predecessors=False)
                assert not targets.intersection(seen.tolist()), (rel, k, "reachable goal reported unreachable")
            for so in start.options:
                for go in goal.options:
                    assert not (so.edge == go.edge and go.s_m >= so.s_m), (rel, k)
            continue
        routed += 1
        e = np.asarray(route.edges)
        assert np.array_equal(g.edge_to[e[:-1]], g.edge_from[e[1:]]), "route edges do not chain"
        step = np.hypot(*np.diff(route.polyline_local_m, axis=0).T).sum()
        assert step == pytest.approx(route.length_m, abs=1e-6 + 2 * NODE_SNAP_M)
        # never shorter than the plain shortest path between the start-side and goal-side nodes (no rules; a
        # node near the point counts as reached at no cost, a lower bound of what the router charges)
        src_cost: dict[int, float] = {n: 0.0 for n in _sources(g, start, "start")}
        dst_cost: dict[int, float] = {n: 0.0 for n in _sources(g, goal, "goal")}
        for o in start.options:  # an option's own end node: the rest of its edge (the least over options)
            h = int(g.edge_to[o.edge])
            near = np.hypot(*(g.node_xy_m[h] - start.xy_m)) <= NODE_SNAP_M + 1e-9
            src_cost[h] = 0.0 if near else min(src_cost.get(h, math.inf), float(g.edge_length_m[o.edge] - o.s_m))
        for o in goal.options:
            t = int(g.edge_from[o.edge])
            near = np.hypot(*(g.node_xy_m[t] - goal.xy_m)) <= NODE_SNAP_M + 1e-9
            dst_cost[t] = 0.0 if near else min(dst_cost.get(t, math.inf), float(o.s_m))
        heads, tails = list(src_cost), list(dst_cost)
        dist = dijkstra(router.graph.csr()[0], directed=True, indices=heads)[:, tails]
        plain = float(
            (np.array([src_cost[h] for h in heads])[:, None] + dist + np.array([dst_cost[t] for t in tails])).min()
        )
        for so in start.options:
            for go in goal.options:
                if so.edge == go.edge and go.s_m >= so.s_m:
                    plain = min(plain, go.s_m - so.s_m)
        assert route.length_m >= plain - 1e-6
    assert routed > n_pairs // 2


def test_monaco_pair_of_the_issue_is_routed(shared_data):
    """A start 4 cm from a junction, on a one-way piece into a dead end: the junction's other way leads on."""
    g = load_road_graph(shared_data("osm/monaco.osm.pbf"))
    route = Router(g).route_latlon((43.738513, 7.422998), (43.763995, 7.484518))
    assert route.length_m == pytest.approx(7874.5, abs=1.0)
