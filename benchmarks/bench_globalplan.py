"""Global plan on the Monaco PBF: load + graph build, 1,000 random route queries (vs networkx Dijkstra on the same
graph, same run), and global-plan rendering. Writes benchmarks/results/globalplan.json."""

from __future__ import annotations

import math
import sys
import time

import networkx as nx
import numpy as np
from scipy.sparse.csgraph import dijkstra

from _common import SHARED_DATA, summary_ms, time_calls, write_result
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan import GlobalPlanRenderer, Router, load_road_graph

N_QUERIES = 1000


def main() -> int:
    path = SHARED_DATA / "osm" / "monaco.osm.pbf"
    if not path.exists():
        print(f"skipped: {path} is absent", file=sys.stderr)
        return 0
    load_s = []
    for _ in range(3):
        t0 = time.perf_counter()
        graph = load_road_graph(path)
        load_s.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    router = Router(graph)
    router_build_s = time.perf_counter() - t0

    # random start/goal pairs at points on edges (start heading along its edge), all snapped in advance
    rng = np.random.default_rng(0)
    pairs = []
    while len(pairs) < N_QUERIES:
        e_s, e_g = (int(x) for x in rng.integers(0, graph.n_edges, size=2))
        a, b = graph.edge_points_xy_m(e_s)[:2]
        c, d = graph.edge_points_xy_m(e_g)[:2]
        try:
            route = router.route((a + b) / 2, (c + d) / 2, math.atan2(b[1] - a[1], b[0] - a[0]))
        except Exception:  # unreachable pairs (one-way dead ends, islands) are not timed
            continue
        pairs.append(((a + b) / 2, (c + d) / 2, math.atan2(b[1] - a[1], b[0] - a[0]), route))

    ours = np.empty(N_QUERIES)
    for i, (s, g, yaw, _) in enumerate(pairs):
        t0 = time.perf_counter()
        router.route(s, g, yaw)
        ours[i] = (time.perf_counter() - t0) * 1e3

    # networkx on the same edges: node-to-node single-target Dijkstra between the same edges' end nodes
    G = nx.DiGraph()
    for u, v, w in zip(graph.edge_from.tolist(), graph.edge_to.tolist(), graph.edge_length_m.tolist(), strict=True):
        if u != v and (not G.has_edge(u, v) or G[u][v]["weight"] > w):
            G.add_edge(u, v, weight=w)
    theirs_plain = []
    for _, _, _, route in pairs:
        src, dst = int(graph.edge_to[route.edges[0]]), int(graph.edge_from[route.edges[-1]])
        if src == dst:
            continue
        t0 = time.perf_counter()
        nx.dijkstra_path(G, src, dst, weight="weight")
        theirs_plain.append((time.perf_counter() - t0) * 1e3)
    theirs_plain = np.asarray(theirs_plain)

    # our search stage alone (what networkx's dijkstra_path does): compiled Dijkstra on the precomputed CSR
    # from the start edge's head node, with predecessors, plus the predecessor walk to the goal edge's tail
    mat = graph.csr()[0]
    search = np.empty(N_QUERIES)
    for i, (_, _, _, route) in enumerate(pairs):
        src, dst = int(graph.edge_to[route.edges[0]]), int(graph.edge_from[route.edges[-1]])
        t0 = time.perf_counter()
        _, pred = dijkstra(mat, directed=True, indices=src, return_predecessors=True)
        node = dst
        while node != src and node >= 0:
            node = pred[node]
        search[i] = (time.perf_counter() - t0) * 1e3

    renderer = GlobalPlanRenderer(graph, 200, 0.5)
    s, g, yaw, route = max(pairs, key=lambda p: p[3].length_m)
    poses = [Pose2(*route.points_at(t), yaw) for t in np.linspace(0, route.length_m, 50)]
    it = iter(range(10**9))

    def render_one() -> None:
        k = next(it) % len(poses)
        renderer.render_codes(poses[k], route)

    render_ms = time_calls(render_one, 1000)
    render_roads_ms = time_calls(lambda: renderer.render_codes(poses[7], None), 500)

    figures = {
        "graph": graph.stats(),
        "load_build_s": {"median": float(np.median(load_s)), "min": float(np.min(load_s)), "target": 3.0},
        "router_build_s": router_build_s,
        "route_query": {**summary_ms(ours), "target_median_ms": 5.0},
        "networkx_dijkstra_path": summary_ms(theirs_plain),
        "route_search_only": summary_ms(search),
        "speedup_median_full_query_vs_networkx": float(np.median(theirs_plain) / np.median(ours)),
        "speedup_median_search_vs_networkx": float(np.median(theirs_plain) / np.median(search)),
        "render_route_frame": {**summary_ms(render_ms), "target_median_ms": 1.0},
        "render_roads_only_frame": summary_ms(render_roads_ms),
    }
    write_result("globalplan", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
