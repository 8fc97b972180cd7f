"""City-scale road graphs: load + graph build, peak memory, the cached graph's load, the router build and
cross-region route queries (A* with landmarks, the bidirectional Dijkstra on the same pairs, and the previous
release's one-source scipy Dijkstra) on generated regional extracts of three sizes (up to more than a million OSM
nodes).

The extract is a generated street grid (jittered junctions ~120 m apart, gently curved streets with a shape node
every ~12 m as in real OSM, a few one-ways and missing blocks, residential and secondary roads) written as an
``.osm.pbf`` with pyosmium. Each size is measured in a fresh subprocess so its peak resident memory is its own.
Writes benchmarks/results/cityscale.json.
"""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import summary_ms, write_result

#: grid sides (junctions per side) of the three sizes
SIDES = (120, 170, 245)
BLOCK_M = 120.0
SHAPE_STEP_M = 12.0
N_QUERIES = 200
#: the previous release's search is timed on this many of the pairs
N_BASELINE = 50


def write_grid_extract(path: Path, side: int, seed: int = 0) -> int:
    """Write the generated extract with ``side × side`` junctions; returns its number of OSM nodes."""
    import osmium

    rng = np.random.default_rng(seed)
    lat0, lon0 = 32.88, -117.23
    m_per_deg_lat, m_per_deg_lon = 111_320.0, 111_320.0 * math.cos(math.radians(lat0))
    jxy = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2) * BLOCK_M
    jxy = jxy + rng.uniform(-15.0, 15.0, jxy.shape)
    writer = osmium.SimpleWriter(str(path))
    next_id = 1

    def add_node(xy: np.ndarray) -> int:
        nonlocal next_id
        loc = (lon0 + xy[0] / m_per_deg_lon, lat0 + xy[1] / m_per_deg_lat)
        writer.add_node(osmium.osm.mutable.Node(id=next_id, location=loc))
        next_id += 1
        return next_id - 1

    junction_ids = [add_node(p) for p in jxy]
    way_id = 1
    for i in range(side):
        for j in range(side):
            a = i * side + j
            for di, dj in ((1, 0), (0, 1)):
                if i + di >= side or j + dj >= side or rng.random() < 0.04:  # a few missing blocks
                    continue
                b = (i + di) * side + (j + dj)
                p, q = jxy[a], jxy[b]
                length = float(np.hypot(*(q - p)))
                n_shape = max(1, int(length / SHAPE_STEP_M))
                t = np.linspace(0.0, 1.0, n_shape + 1)[1:-1]
                normal = np.array([-(q - p)[1], (q - p)[0]]) / length
                bow = rng.uniform(-6.0, 6.0)
                inner = p + t[:, None] * (q - p) + (bow * np.sin(np.pi * t))[:, None] * normal
                nodes = [junction_ids[a], *(add_node(x) for x in inner), junction_ids[b]]
                arterial = (i % 10 == 0 and di == 0) or (j % 10 == 0 and dj == 0)
                tags = {"highway": "secondary" if arterial else "residential"}
                if not arterial and rng.random() < 0.08:
                    tags["oneway"] = "yes"
                writer.add_way(osmium.osm.mutable.Way(id=way_id, nodes=nodes, tags=tags))
                way_id += 1
    writer.close()
    return next_id - 1


def measure_one(path: Path, cache_dir: Path) -> dict:
    """Runs in a subprocess: parse + build, cache write, cached load, router build, cross-region queries."""
    from scipy.sparse.csgraph import dijkstra

    from tridentnet.errors import TridentnetError
    from tridentnet.globalplan import Router, load_road_graph

    t0 = time.perf_counter()
    graph = load_road_graph(path, cache=False)
    build_s = time.perf_counter() - t0
    rss_after_build = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    load_road_graph(path, cache=cache_dir)  # writes the cache entry
    t0 = time.perf_counter()
    cached = load_road_graph(path, cache=cache_dir)
    cached_s = time.perf_counter() - t0
    routers, router_s = {}, {}
    for search in ("alt", "bidirectional"):
        t0 = time.perf_counter()
        routers[search] = Router(cached, search=search)
        router_s[search] = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    lo, hi = graph.node_xy_m.min(0), graph.node_xy_m.max(0)
    span = hi - lo
    pairs, lengths = [], []
    while len(pairs) < N_QUERIES:
        # cross-region: start in one quarter of the extract, goal in the opposite one
        s = lo + span * rng.uniform(0.0, 0.25, 2)
        g = hi - span * rng.uniform(0.0, 0.25, 2)
        try:
            lengths.append(routers["alt"].route(s, g).length_m)
        except TridentnetError:
            continue
        pairs.append((s, g))
    times: dict[str, list[float]] = {"alt": [], "bidirectional": []}
    for search, router in routers.items():
        for (s, g), length in zip(pairs, lengths, strict=True):
            t0 = time.perf_counter()
            r = router.route(s, g)
            times[search].append((time.perf_counter() - t0) * 1e3)
            assert abs(r.length_m - length) < 1e-6, (search, r.length_m, length)  # both searches: same routes
    # the previous release's search: a one-source scipy Dijkstra over the graph from the start edge's head
    csr, _ = cached.csr()
    scipy_ms = []
    for s, g in pairs[:N_BASELINE]:
        r = routers["alt"].route(s, g)
        head = int(cached.edge_to[r.edges[0]])
        t0 = time.perf_counter()
        dijkstra(csr, directed=True, indices=[head], return_predecessors=True)
        scipy_ms.append((time.perf_counter() - t0) * 1e3)
    return {
        "graph": graph.stats(),
        "load_build_s": build_s,
        "cached_load_s": cached_s,
        "router_build_s": router_s["alt"],
        "router_build_without_landmarks_s": router_s["bidirectional"],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "peak_rss_after_build_mb": rss_after_build,
        "cross_region_route": {
            **summary_ms(np.asarray(times["alt"])),
            "search": "alt",
            "mean_length_km": float(np.mean(lengths)) / 1000,
        },
        "cross_region_route_bidirectional": summary_ms(np.asarray(times["bidirectional"])),
        "baseline_scipy_one_source_dijkstra_search_only": summary_ms(np.asarray(scipy_ms)),
        "load_average_at_end": list(os.getloadavg()),
    }


def main() -> int:
    if len(sys.argv) == 4 and sys.argv[1] == "--measure":
        print(json.dumps(measure_one(Path(sys.argv[2]), Path(sys.argv[3]))))
        return 0
    sizes = []
    with tempfile.TemporaryDirectory() as tmp:
        for side in SIDES:
            path = Path(tmp) / f"grid_{side}.osm.pbf"
            t0 = time.perf_counter()
            n_osm = write_grid_extract(path, side)
            gen_s = time.perf_counter() - t0
            out = subprocess.run(
                [sys.executable, __file__, "--measure", str(path), str(Path(tmp) / "cache")],
                check=True,
                capture_output=True,
                text=True,
            )
            fig = json.loads(out.stdout.strip().splitlines()[-1])
            fig.update({"osm_nodes": n_osm, "pbf_mb": path.stat().st_size / 1e6, "generate_s": gen_s})
            print(
                f"{n_osm:>9,} OSM nodes: build {fig['load_build_s']:.2f} s, peak {fig['peak_rss_mb']:.0f} MB, "
                f"cached {fig['cached_load_s']:.2f} s, route p50/p99 {fig['cross_region_route']['median_ms']:.1f}/"
                f"{fig['cross_region_route']['p99_ms']:.1f} ms (bidirectional "
                f"{fig['cross_region_route_bidirectional']['median_ms']:.1f}/"
                f"{fig['cross_region_route_bidirectional']['p99_ms']:.1f}), router {fig['router_build_s']:.2f} s",
                file=sys.stderr,
            )
            sizes.append(fig)
    n = np.array([s["osm_nodes"] for s in sizes], dtype=float)
    growth = {
        key: float(np.polyfit(np.log(n), np.log([s[key] for s in sizes]), 1)[0])
        for key in ("load_build_s", "peak_rss_mb", "cached_load_s", "router_build_s")
    }
    write_result(
        "cityscale",
        {
            "sizes": sizes,
            "growth_exponent_vs_osm_nodes": growth,
            "targets": {"cached_load_s_at_1M": "a few seconds", "cross_region_route_p99_ms": 20.0},
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
