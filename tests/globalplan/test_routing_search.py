"""The two route searches (networkit's bidirectional Dijkstra, A* with landmark bounds) give the same routes (the
routes themselves are checked against networkx and an independent reachability search in the other tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.errors import TridentnetError
from tridentnet.globalplan import Router, load_road_graph


def _route_or_none(router: Router, s_xy, g_xy, yaw):
    try:
        return router.route(s_xy, g_xy, yaw)
    except TridentnetError as exc:
        assert "unreachable" in str(exc)
        return None


def _random_pairs(g, n: int, seed: int):
    rng = np.random.default_rng(seed)
    for k in range(n):
        e_s, e_g = (int(x) for x in rng.integers(0, g.n_edges, size=2))
        a, b = g.edge_points_xy_m(e_s)[:2]
        c, d = g.edge_points_xy_m(e_g)[:2]
        yaw = math.atan2(b[1] - a[1], b[0] - a[0]) if k % 2 == 0 else None
        yield (a + b) / 2 + rng.normal(0.0, 2.0, 2), (c + d) / 2, yaw


def test_unknown_search_is_refused(town_graph):
    with pytest.raises(TridentnetError, match="route search must be"):
        Router(town_graph, search="dfs")


def test_alt_and_bidirectional_agree_on_the_town(town_graph):
    alt, bidi = Router(town_graph, search="alt"), Router(town_graph, search="bidirectional")
    xs = np.linspace(-20.0, 420.0, 12)
    ys = np.linspace(-20.0, 220.0, 7)
    points = [np.array([x, y]) for x in xs for y in ys]
    n_routed = 0
    for i, p in enumerate(points):
        for q in points[i % 9 :: 9]:
            for yaw in (None, math.pi / 2):
                try:
                    r_alt = alt.route(p, q, yaw)
                except TridentnetError:
                    with pytest.raises(TridentnetError):
                        bidi.route(p, q, yaw)
                    continue
                r_bidi = bidi.route(p, q, yaw)
                assert r_alt.length_m == pytest.approx(r_bidi.length_m, abs=1e-9)
                n_routed += 1
    assert n_routed > 500


@pytest.mark.shared
def test_alt_and_bidirectional_agree_on_monaco(shared_data):
    """Monaco has 112 strongly connected components, so the landmark bounds meet unreachable nodes often."""
    g = load_road_graph(shared_data("osm/monaco.osm.pbf"))
    alt, bidi = Router(g, search="alt"), Router(g, search="bidirectional")
    n_routed = n_unreachable = 0
    for s_xy, g_xy, yaw in _random_pairs(g, 1500, seed=16):
        r_alt, r_bidi = _route_or_none(alt, s_xy, g_xy, yaw), _route_or_none(bidi, s_xy, g_xy, yaw)
        assert (r_alt is None) == (r_bidi is None)
        if r_alt is None:
            n_unreachable += 1
            continue
        n_routed += 1
        assert r_alt.length_m == pytest.approx(r_bidi.length_m, abs=1e-6)
        e = np.asarray(r_alt.edges)
        assert np.array_equal(g.edge_to[e[:-1]], g.edge_from[e[1:]])
        if len(e) >= 3 and r_alt.edges[1:-1] != r_bidi.edges[1:-1]:  # a tie: both whole parts equally long
            assert g.edge_length_m[e[1:-1]].sum() == pytest.approx(g.edge_length_m[r_bidi.edges[1:-1]].sum())
    assert n_routed > 1000 and n_unreachable > 0
