"""The router's per-query fast paths against plain, obviously correct computations: the snap against a brute force
over every segment of the graph (the documented rule), and the polyline assembly against a walk over the edges'
points one by one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.errors import TridentnetError
from tridentnet.globalplan import Router, Snap, SnapOption, load_road_graph
from tridentnet.globalplan.routing import _HEADING_PREFERENCE_M


def _segments(g):
    """(a (S, 2), b (S, 2), edge (S,), s0 (S,)): every segment of one directed edge per road piece, in the order
    the router numbers them (by edge, then along it)."""
    a, b, edge, s0 = [], [], [], []
    for e in g.physical_edges().tolist():
        lo, hi = int(g.edge_point_offsets[e]), int(g.edge_point_offsets[e + 1])
        for i in range(lo, hi - 1):
            a.append(g.point_xy_m[i])
            b.append(g.point_xy_m[i + 1])
            edge.append(e)
            s0.append(g.point_s_m[i])
    return np.array(a), np.array(b), np.array(edge), np.array(s0)


def _brute_force_snap(g, segs, p, yaw, radius_m):
    """(edge, s_m along it, foot (2,), distance, segment direction (2,)) by the documented rule over all segments;
    None: no segment within the radius."""
    a, b, edge, s0 = segs
    ab = b - a
    inv_len2 = 1.0 / np.maximum(ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1], 1e-18)
    ax, ay = p[0] - a[:, 0], p[1] - a[:, 1]
    t = np.clip((ax * ab[:, 0] + ay * ab[:, 1]) * inv_len2, 0.0, 1.0)
    d = np.hypot(ax - t * ab[:, 0], ay - t * ab[:, 1])
    if d.min() > radius_m:
        return None
    if yaw is None:
        k = int(np.argmin(d))
    else:
        agree = ab[:, 0] * math.cos(yaw) + ab[:, 1] * math.sin(yaw)
        ok = ((agree >= 0.0) | (g.edge_twin[edge] >= 0)) & (d <= d.min() + _HEADING_PREFERENCE_M)
        score = d + np.where(ok, 0.0, 1e6) - 1e-6 * (np.abs(agree) / np.maximum(np.hypot(ab[:, 0], ab[:, 1]), 1e-12))
        score[d > radius_m] = np.inf
        k = int(np.argmin(score))
    return int(edge[k]), float(s0[k] + t[k] * math.hypot(*ab[k])), a[k] + t[k] * ab[k], float(d[k]), ab[k]


def _check_snaps(g, radius_m: float, n: int, seed: int, spreads_m=(0.0, 0.3, 4.0, 15.0, 35.0)) -> int:
    router, segs = Router(g, snap_radius_m=radius_m), _segments(g)
    rng = np.random.default_rng(seed)
    # near shape points (on them, a little off, far off), at graph nodes, and with or without a heading
    spread = rng.choice(spreads_m, size=(n, 1))
    pts = g.point_xy_m[rng.integers(len(g.point_xy_m), size=n)] + rng.normal(size=(n, 2)) * spread
    pts[: n // 10] = g.node_xy_m[rng.integers(g.n_nodes, size=n // 10)]
    n_snapped = 0
    for i, p in enumerate(pts):
        yaw = float(rng.uniform(-math.pi, math.pi)) if i % 2 else None
        expected = _brute_force_snap(g, segs, p, yaw, radius_m)
        if expected is None:
            with pytest.raises(TridentnetError, match="no drivable road within"):
                router.snap(p, yaw, "start")
            continue
        snap = router.snap(p, yaw, "start")
        edge, s_m, foot, dist, direction = expected
        np.testing.assert_allclose(snap.xy_m, foot, atol=1e-9)
        assert snap.distance_m == pytest.approx(dist, abs=1e-9)
        twin = int(g.edge_twin[edge])
        fwd = SnapOption(edge, s_m)
        back = SnapOption(twin, float(g.edge_length_m[twin]) - s_m) if twin >= 0 else None
        if yaw is None:
            want = [fwd] if back is None else [fwd, back]
        else:  # the direction within 90° of the heading, on a two-way road
            want = [fwd] if back is None or direction @ [math.cos(yaw), math.sin(yaw)] >= 0.0 else [back]
        assert [o.edge for o in snap.options] == [o.edge for o in want]
        np.testing.assert_allclose([o.s_m for o in snap.options], [o.s_m for o in want], atol=1e-9)
        n_snapped += 1
    return n_snapped


def test_snap_matches_brute_force_on_the_town(town_graph):
    assert _check_snaps(town_graph, 50.0, 600, seed=0) > 400
    assert _check_snaps(town_graph, 8.0, 300, seed=1) > 100
    # about the first ball's radius (10 m) from the roads, where a snap must look farther than its first ball
    assert _check_snaps(town_graph, 50.0, 1500, seed=5, spreads_m=(8.0, 12.0)) > 1000


@pytest.mark.shared
def test_snap_matches_brute_force_on_monaco(shared_data):
    g = load_road_graph(shared_data("osm/monaco.osm.pbf"))
    assert _check_snaps(g, 50.0, 1500, seed=2) > 1000


def _walk(g, edges, s_first, s_last, start_xy, goal_xy):
    """The polyline by a plain walk: (xy (M, 2), flags (M,), osm ids, cumulative (M,))."""
    kept = []
    for k, e in enumerate(edges):
        lo, hi = int(g.edge_point_offsets[e]), int(g.edge_point_offsets[e + 1])
        for i in range(lo if k == 0 else lo + 1, hi):
            s = float(g.point_s_m[i])
            if k == 0 and not s > s_first + 1e-9:
                continue
            if k == len(edges) - 1 and not s < s_last - 1e-9:
                continue
            kept.append(i)
    xy = [tuple(start_xy)] + [tuple(g.point_xy_m[i]) for i in kept] + [tuple(goal_xy)]
    flags = [0] + [int(g.point_flags[i]) for i in kept] + [0]
    out_xy, out_flags, cum = [xy[0]], [flags[0]], [0.0]
    for q in range(1, len(xy)):
        step = math.dist(xy[q], xy[q - 1])
        if step >= 1e-9:
            out_xy.append(xy[q])
            out_flags.append(flags[q])
            cum.append(cum[-1] + step)
        else:  # a zero-length step: the point merges into the one before it
            out_flags[-1] |= flags[q]
    return np.array(out_xy), np.array(out_flags), [int(g.point_osm_ids[i]) for i in kept], np.array(cum)


def _point_at(g, e: int, s_m: float):
    """(2,) the point at arc position ``s_m`` along edge ``e``, local metres."""
    lo, hi = int(g.edge_point_offsets[e]), int(g.edge_point_offsets[e + 1])
    return np.array([np.interp(s_m, g.point_s_m[lo:hi], g.point_xy_m[lo:hi, c]) for c in (0, 1)])


def _check_assembly(g, n: int, seed: int) -> None:
    router = Router(g)
    out_of = [np.flatnonzero(g.edge_from == v) for v in range(g.n_nodes)]
    rng = np.random.default_rng(seed)
    for k in range(n):
        edges = [int(rng.integers(g.n_edges))]
        for _ in range(int(rng.integers(0, 8))):
            nxt = out_of[int(g.edge_to[edges[-1]])]
            if not len(nxt):
                break
            edges.append(int(rng.choice(nxt)))
        pts_first = g.point_s_m[g.edge_point_offsets[edges[0]] : g.edge_point_offsets[edges[0] + 1]]
        pts_last = g.point_s_m[g.edge_point_offsets[edges[-1]] : g.edge_point_offsets[edges[-1] + 1]]
        # arc positions at random, or exactly on a geometry point (its step to the projection is zero)
        s_first = float(rng.choice(pts_first)) if k % 3 == 0 else float(rng.uniform(0.0, pts_first[-1]))
        s_last = float(rng.choice(pts_last)) if k % 4 == 0 else float(rng.uniform(0.0, pts_last[-1]))
        if len(edges) == 1 and s_last < s_first:
            s_first, s_last = s_last, s_first
        start_xy, goal_xy = _point_at(g, edges[0], s_first), _point_at(g, edges[-1], s_last)
        if k % 3 == 0:  # on a point exactly (interpolation may be off by an ulp)
            start_xy = g.point_xy_m[g.edge_point_offsets[edges[0]] + int(np.searchsorted(pts_first, s_first))]
        start = Snap(start_xy, start_xy, 0.0, (SnapOption(edges[0], s_first),))
        goal = Snap(goal_xy, goal_xy, 0.0, (SnapOption(edges[-1], s_last),))
        route = router._assemble(edges, s_first, s_last, start, goal, 123.0)
        xy, flags, ids, cum = _walk(g, edges, s_first, s_last, start_xy, goal_xy)
        np.testing.assert_array_equal(route.polyline_local_m, xy)
        np.testing.assert_array_equal(route.polyline_flags, flags)
        assert route.osm_node_ids == ids
        np.testing.assert_allclose(route.cumulative_m, cum, rtol=1e-12, atol=1e-9)
        assert route.edges == edges and route.length_m == 123.0


def test_polyline_assembly_matches_a_plain_walk_on_the_town(town_graph):
    _check_assembly(town_graph, 600, seed=3)


@pytest.mark.shared
def test_polyline_assembly_matches_a_plain_walk_on_monaco(shared_data):
    _check_assembly(load_road_graph(shared_data("osm/monaco.osm.pbf")), 600, seed=4)
