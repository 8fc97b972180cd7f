"""Global plan on the shared real extracts (Monaco PBF, West Oakland XML): load + graph build, the cached graph's
load, 1,000 seeded route queries against networkx on the same graph and pairs in the same run (each pair also
timed as the fastest of three runs, which drops the preemption that dominates p99 on a loaded machine), the split
of a query into snaps / search / polyline, where the route length's excess over the plain shortest path comes
from, and global-plan rendering.
Writes benchmarks/results/globalplan.json."""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import networkx as nx
import numpy as np

from _common import SHARED_DATA, summary_ms, time_calls, write_result
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan import GlobalPlanRenderer, Router, load_road_graph

N_QUERIES = 1000
EXTRACTS = {"monaco": "osm/monaco.osm.pbf", "west_oakland": "osm/West-Oakland.osm.bz2"}


def _pairs(graph, router, n: int, seed: int) -> list:
    """Seeded start/goal pairs at the middle of random edges' first segments (start heading along it), reachable."""
    rng = np.random.default_rng(seed)
    pairs = []
    while len(pairs) < n:
        e_s, e_g = (int(x) for x in rng.integers(0, graph.n_edges, size=2))
        a, b = graph.edge_points_xy_m(e_s)[:2]
        c, d = graph.edge_points_xy_m(e_g)[:2]
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        try:
            route = router.route((a + b) / 2, (c + d) / 2, yaw)
        except TridentnetError:  # unreachable pairs (one-way dead ends, islands) are not timed
            continue
        pairs.append(((a + b) / 2, (c + d) / 2, yaw, route))
    return pairs


def _split(router, pairs: list) -> dict[str, float]:
    """Median milliseconds of the two snaps, the search (route_between less the polyline) and the polyline."""
    polyline_ms: list[float] = []
    assemble = router._assemble

    def timed(*args):
        t0 = time.perf_counter()
        out = assemble(*args)
        polyline_ms.append((time.perf_counter() - t0) * 1e3)
        return out

    router._assemble = timed
    snaps, between = [], []
    try:
        for s, g, yaw, _ in pairs:
            t0 = time.perf_counter()
            start, goal = router.snap(s, yaw, "start"), router.snap(g, None, "goal")
            t1 = time.perf_counter()
            router.route_between(start, goal)
            snaps.append((t1 - t0) * 1e3)
            between.append((time.perf_counter() - t1) * 1e3)
    finally:
        del router._assemble
    search = np.asarray(between) - np.asarray(polyline_ms)
    return {
        "snaps": float(np.median(snaps)),
        "search": float(np.median(search)),
        "polyline": float(np.median(polyline_ms)),
    }


def _extract(name: str, path: Path, render: bool) -> dict:
    load_s = []
    for _ in range(3):
        t0 = time.perf_counter()
        graph = load_road_graph(path, cache=False)
        load_s.append(time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as cache:
        load_road_graph(path, cache=Path(cache))  # writes the cache
        cached_s = []
        for _ in range(5):
            t0 = time.perf_counter()
            load_road_graph(path, cache=Path(cache))
            cached_s.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    router = Router(graph)
    router_build_s = time.perf_counter() - t0
    pairs = _pairs(graph, router, N_QUERIES, seed=0)

    ours_runs = np.empty((3, len(pairs)))
    for rep in range(3):
        for i, (s, g, yaw, _) in enumerate(pairs):
            t0 = time.perf_counter()
            router.route(s, g, yaw)
            ours_runs[rep, i] = (time.perf_counter() - t0) * 1e3
    ours, ours_min = ours_runs[0], ours_runs.min(axis=0)
    split = _split(router, pairs)

    # networkx on the same edges: node-to-node single-target Dijkstra between the same routes' end nodes
    G = nx.DiGraph()
    for u, v, w in zip(graph.edge_from.tolist(), graph.edge_to.tolist(), graph.edge_length_m.tolist(), strict=True):
        if u != v and (not G.has_edge(u, v) or G[u][v]["weight"] > w):
            G.add_edge(u, v, weight=w)
    theirs_runs, node_to_node_m, idx = [], [], []
    for k, (_, _, _, route) in enumerate(pairs):
        src, dst = int(graph.edge_to[route.edges[0]]), int(graph.edge_from[route.edges[-1]])
        if src == dst or len(route.edges) < 2:
            continue
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            length = nx.dijkstra_path_length(G, src, dst, weight="weight")
            runs.append((time.perf_counter() - t0) * 1e3)
        theirs_runs.append(runs)
        node_to_node_m.append(length)
        idx.append(k)
    theirs, theirs_min = np.asarray(theirs_runs)[:, 0], np.asarray(theirs_runs).min(axis=1)

    # where the excess over the plain shortest path comes from: the same queries without the U-turn rule, and
    # the plain node-to-node length (what networkx computes) plus the partial start and goal edges
    plain_router = Router(graph, no_uturn_at_ends=False)
    with_rules = np.array([pairs[k][3].length_m for k in idx])
    no_rules = np.array([plain_router.route(*pairs[k][:3]).length_m for k in idx])
    no_heading = np.array([plain_router.route(*pairs[k][:2], None).length_m for k in idx])
    excess_heading = no_rules / np.maximum(no_heading, 1.0) - 1.0
    excess_total = with_rules / np.maximum(np.asarray(node_to_node_m), 1.0) - 1.0
    excess_uturn = with_rules / np.maximum(no_rules, 1.0) - 1.0
    out = {
        "graph": graph.stats(),
        "load_build_s": {"median": float(np.median(load_s)), "min": float(np.min(load_s)), "target": 3.0},
        "cached_graph_load_s": {"median": float(np.median(cached_s)), "target": 1.0},
        "router_build_s": router_build_s,
        "route_search": router.search,
        "route_query_full": {**summary_ms(ours), "target_p99_ms": 3.0},
        "route_query_full_fastest_of_3": summary_ms(ours_min),
        "route_query_split_median_ms": split,
        "networkx_dijkstra_path_length": summary_ms(theirs),
        "networkx_dijkstra_path_length_fastest_of_3": summary_ms(theirs_min),
        "speedup_median_full_query_vs_networkx": float(np.median(theirs) / np.median(ours[idx])),
        "speedup_median_fastest_of_3": float(np.median(theirs_min) / np.median(ours_min[idx])),
        "load_average_at_start": list(os.getloadavg()),
        "route_excess_over_node_to_node": {
            "median": float(np.median(excess_total)),
            "p99": float(np.percentile(excess_total, 99)),
            "note": "our route includes the partial start and goal edges that a node-to-node path leaves out",
        },
        "route_excess_from_start_heading": {
            "median": float(np.median(excess_heading)),
            "p99": float(np.percentile(excess_heading, 99)),
            "share_of_routes_lengthened": float(np.mean(excess_heading > 1e-9)),
            "note": "U-turn rule off; the start snapped with its heading vs without (either direction of the road)",
        },
        "route_excess_from_uturn_rule": {
            "median": float(np.median(excess_uturn)),
            "p99": float(np.percentile(excess_uturn, 99)),
            "share_of_routes_lengthened": float(np.mean(excess_uturn > 1e-9)),
        },
    }
    out["load_average_at_end_of_queries"] = list(os.getloadavg())
    if render:
        renderer = GlobalPlanRenderer(graph, 200, 0.5)
        s, g, yaw, route = max(pairs, key=lambda p: p[3].length_m)
        poses = [Pose2(*route.points_at(t), yaw) for t in np.linspace(0, route.length_m, 50)]
        it = iter(range(10**9))

        def render_one() -> None:
            renderer.render_codes(poses[next(it) % len(poses)], route)

        out["render_route_frame"] = {**summary_ms(time_calls(render_one, 1000)), "target_median_ms": 1.0}
        out["render_roads_only_frame"] = summary_ms(time_calls(lambda: renderer.render_codes(poses[7], None), 500))
    print(
        f"{name}: full query p50 {np.median(ours):.3f} ms p99 {np.percentile(ours, 99):.3f} ms (fastest of 3: p99 "
        f"{np.percentile(ours_min, 99):.3f} ms); networkx p50 {np.median(theirs):.3f} ms; split {split}",
        file=sys.stderr,
    )
    return out


def main() -> int:
    figures = {}
    for name, rel in EXTRACTS.items():
        path = SHARED_DATA / rel
        if not path.exists():
            print(f"skipped {name}: {path} is absent", file=sys.stderr)
            continue
        figures[name] = _extract(name, path, render=name == "monaco")
    if not figures:
        return 0
    write_result("globalplan", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
