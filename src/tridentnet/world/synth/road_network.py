"""The true road geometry of a synthetic world: centre lines, lanes, widths, one-ways, junctions.

The network is a non-orthogonal street grid (two families of straight lines meeting at 65–80°), thinned so that
some crossings become T-junctions and some become bends (curves of 15–60 m radius), with S-shaped bumps
(curves of 50–150 m radius) on some blocks, one roundabout (a one-way ring of 16–22 m radius), dead-end spurs
ending in a turning bulb, and some one-way streets. Everything is in the world's local frame (x east, y north,
metres).

Topology: :class:`Junction` nodes (intersections of degree 3–4, ring nodes, dead ends) joined by
:class:`Road` pieces, each with a dense centre line from its start junction to its end junction. A one-way road
is driven from start to end. The directed edges of :meth:`RoadNetwork.directed_edges` are what drives are routed
on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.world.dynamics import resample_polyline, smooth_path
from tridentnet.world.synth.presets import SynthPreset

#: Centre-line sample spacing of the true geometry, metres.
GEOMETRY_SPACING_M = 0.5

STREET_NAMES = (
    "Gilman Drive", "Voigt Drive", "Library Walk", "Myers Drive", "Russell Lane", "Scholars Drive",
    "Hopkins Drive", "Muir College Drive", "Revelle College Drive", "Lyman Lane", "Matthews Lane", "Eucalyptus Way",
    "Torrey Pines Road", "La Jolla Farms Road", "North Point Drive", "Expedition Way", "Equality Lane",
    "Osler Lane", "Justice Lane", "Villa La Jolla Drive", "Regents Road", "Genesee Avenue", "Nobel Drive",
    "Executive Way", "Lebon Drive", "Arriba Street", "Palmilla Drive", "Caminito Plaza", "Via Alicante",
    "Miramar Street",
)  # fmt: skip


@dataclass
class Junction:
    """A node of the road network.

    Attributes:
        id: index in :attr:`RoadNetwork.junctions`.
        xy_m: (2,) local metres.
        kind: ``"intersection"`` (degree 3–4), ``"ring"`` (a roundabout entry), ``"dead_end"``.
        control: ``"none"``, ``"stop"`` (all-way stop) or ``"signals"``; intersections only.
        crosswalks: zebra crosswalks on every arm (intersections only).
    """

    id: int
    xy_m: np.ndarray
    kind: str
    control: str = "none"
    crosswalks: bool = False


@dataclass
class Road:
    """A road piece between two junctions.

    Attributes:
        id: index in :attr:`RoadNetwork.roads`.
        start: junction id of ``centre_xy_m[0]``; end: junction id of ``centre_xy_m[-1]``.
        centre_xy_m: (M, 2) dense true centre line, local metres, GEOMETRY_SPACING_M apart.
        lanes: total number of lanes (2 for two-way roads: one each way).
        lane_width_m: width of each lane, metres (3.0–3.7).
        oneway: driven only from start to end.
        name: street name; highway: OSM ``highway`` value; kind: ``"street"``, ``"spur"`` or ``"ring"``.
        marked: has painted lines (centre and edge).
        curve_radius_m: radius of the curve generated on this piece (None: straight).
    """

    id: int
    start: int
    end: int
    centre_xy_m: np.ndarray
    lanes: int
    lane_width_m: float
    oneway: bool
    name: str
    highway: str
    kind: str
    marked: bool = True
    curve_radius_m: float | None = None

    @property
    def width_m(self) -> float:
        return self.lanes * self.lane_width_m

    @property
    def length_m(self) -> float:
        return float(arc_length_m(self.centre_xy_m)[-1])

    @property
    def right_lane_offset_m(self) -> float:
        """Lateral offset (m, to the right of the direction of travel) of the right-hand lane's centre."""
        if self.oneway:
            return 0.5 * (self.lanes - 1) * self.lane_width_m
        return 0.5 * (self.lanes / 2 - 1) * self.lane_width_m + 0.5 * self.lane_width_m


@dataclass
class Roundabout:
    centre_xy_m: np.ndarray  # (2,) local metres
    radius_m: float  # radius of the ring's centre line
    lane_width_m: float
    junction_ids: list[int]  # ring nodes, counter-clockwise


@dataclass
class DirectedEdge:
    """A road driven in one direction: ``road`` forwards (``sign`` +1) or backwards (-1)."""

    id: int
    road: int
    sign: int
    tail: int
    head: int


@dataclass
class RoadNetwork:
    roads: list[Road]
    junctions: list[Junction]
    roundabout: Roundabout | None
    bounds_m: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max of the roads
    #: radii (m) of every curve generated (bends, bumps, the ring), for checks and docs.
    curve_radii_m: list[float] = field(default_factory=list)
    trim_m: dict[int, float] = field(default_factory=dict)  # junction id -> stop-line distance from its centre

    def incident_roads(self, junction_id: int) -> list[int]:
        return [r.id for r in self.roads if junction_id in (r.start, r.end)]

    def degree(self, junction_id: int) -> int:
        return sum((r.start == junction_id) + (r.end == junction_id) for r in self.roads)

    def directed_edges(self) -> list[DirectedEdge]:
        """Every drivable (road, direction), in road order, forwards first."""
        out: list[DirectedEdge] = []
        for r in self.roads:
            out.append(DirectedEdge(len(out), r.id, 1, r.start, r.end))
            if not r.oneway:
                out.append(DirectedEdge(len(out), r.id, -1, r.end, r.start))
        return out

    def edge_centre(self, e: DirectedEdge) -> np.ndarray:
        """(M, 2) centre line in the edge's direction of travel."""
        c = self.roads[e.road].centre_xy_m
        return c if e.sign > 0 else c[::-1]

    def edge_lane(self, e: DirectedEdge) -> np.ndarray:
        """(M, 2) centre of the right-hand lane in the edge's direction of travel, local metres."""
        road = self.roads[e.road]
        return offset_polyline(self.edge_centre(e), -road.right_lane_offset_m)


def offset_polyline(p: np.ndarray, left_m: float) -> np.ndarray:
    """A polyline (M, 2) moved ``left_m`` metres to its left (negative: right), normal to its tangent."""
    if left_m == 0.0:
        return p.copy()
    d = np.gradient(p, axis=0)
    d /= np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    return p + left_m * np.column_stack([-d[:, 1], d[:, 0]])


def build_road_network(preset: SynthPreset, rng: np.random.Generator) -> RoadNetwork:
    """Generate the true road network of ``preset``, deterministic in ``rng``."""
    nodes, edges, line_of_edge = _grid(preset, rng)
    edges = _thin_edges(nodes, edges, preset.remove_edge_fraction, rng)
    # Spurs (dead ends) split a straight block edge at its middle.
    junction_xy: list[np.ndarray] = [nodes[k] for k in sorted(nodes)]
    key_index = {k: i for i, k in enumerate(sorted(nodes))}
    edge_list = [(key_index[a], key_index[b], line_of_edge[(a, b)]) for a, b in sorted(edges)]
    degree = np.zeros(len(junction_xy), dtype=np.int64)
    for a, b, _ in edge_list:
        degree[a] += 1
        degree[b] += 1
    centre = np.mean(junction_xy, axis=0)
    # The roundabout: a degree-4 node near the centre.
    rb_node = _pick_roundabout_node(junction_xy, edge_list, degree, centre, rng)
    pieces = _chain_pieces(junction_xy, edge_list, degree)  # list of (node list, line id)
    radii: list[float] = []
    roads_geo: list[tuple[int, int, np.ndarray, str, float | None]] = []  # start, end, centre, kind, radius
    # S-bumps on a share (at least one) of the straight single-edge pieces long enough for them
    eligible = [
        k
        for k, (ch, _) in enumerate(pieces)
        if len(ch) == 2 and rb_node not in ch and np.hypot(*(junction_xy[ch[1]] - junction_xy[ch[0]])) > 90.0
    ]
    n_bumps = max(1, int(round(preset.bump_fraction * len(eligible)))) if eligible else 0
    bumped = {eligible[i] for i in rng.permutation(len(eligible))[:n_bumps]}
    for k_piece, (nodes_chain, line_id) in enumerate(pieces):
        pts = np.array([junction_xy[n] for n in nodes_chain])
        a, b = nodes_chain[0], nodes_chain[-1]
        if len(nodes_chain) > 2:
            seg = np.hypot(*np.diff(pts, axis=0).T)
            turns = _turn_angles(pts)
            r = float(rng.uniform(*preset.bend_radius_m))
            sharp = turns > np.deg2rad(5.0)
            for i in np.flatnonzero(sharp):  # the arc must fit in half of each neighbouring segment
                r = min(r, 0.45 * min(seg[i], seg[i + 1]) / np.tan(turns[i] / 2))
            r = float(r)
            geo = smooth_path(pts, GEOMETRY_SPACING_M, r)
            roads_geo.append((a, b, geo, "street", r if np.any(sharp) else None))
        elif k_piece in bumped:
            geo, r = _bump(pts[0], pts[1], preset, rng)
            roads_geo.append((a, b, geo, "street", r))
        else:
            roads_geo.append((a, b, resample_polyline(pts, GEOMETRY_SPACING_M), "street", None))
        radii += [roads_geo[-1][4]] if roads_geo[-1][4] is not None else []
        roads_geo[-1] = (*roads_geo[-1][:3], f"line{line_id}", roads_geo[-1][4])
    # Only junctions that remain ends of pieces exist from here on.
    used = sorted({g[0] for g in roads_geo} | {g[1] for g in roads_geo})
    junctions = [Junction(i, np.asarray(junction_xy[n], dtype=np.float64), "intersection") for i, n in enumerate(used)]
    remap = {n: i for i, n in enumerate(used)}
    rb_j = remap[rb_node] if rb_node is not None else None
    geo_list = [[remap[a], remap[b], g, lab, r] for a, b, g, lab, r in roads_geo]
    # Dead-end spurs.
    geo_list, junctions = _add_spurs(geo_list, junctions, rb_j, preset, rng)
    # Roundabout: cut the approaches at the ring and add the ring pieces.
    roundabout = None
    if rb_j is not None:
        geo_list, junctions, roundabout = _make_roundabout(geo_list, junctions, rb_j, preset, rng)
        radii.append(roundabout.radius_m)
    # Attributes, names.
    line_names = {}
    names = list(STREET_NAMES)
    order = rng.permutation(len(names))
    roads: list[Road] = []
    for i, (a, b, g, lab, r) in enumerate(geo_list):
        if lab not in line_names:
            line_names[lab] = names[order[len(line_names) % len(names)]]
        kind = "ring" if lab == "ring" else ("spur" if lab.startswith("spur") else "street")
        lane_w = float(np.round(rng.uniform(3.0, 3.7), 2))
        if kind == "ring":
            lanes, lane_w, highway, marked = 1, roundabout.lane_width_m, "tertiary", True
        elif kind == "spur":
            lanes, highway, marked = 2, "residential", bool(rng.random() < 0.5)
        else:
            lanes, highway, marked = 2, str(rng.choice(["residential", "tertiary", "secondary"], p=[0.5, 0.3, 0.2])), \
                bool(rng.random() > preset.unmarked_fraction)  # fmt: skip
        roads.append(Road(i, a, b, g, lanes, lane_w, kind == "ring", line_names[lab], highway, kind, marked, r))
    _assign_oneways(roads, junctions, preset, rng)
    for j in junctions:
        deg = sum((r.start == j.id) + (r.end == j.id) for r in roads)
        if j.kind == "intersection" and deg == 1:
            j.kind = "dead_end"
        if j.kind == "intersection":
            j.control = str(rng.choice(["none", "stop", "signals"], p=preset.control_probs))
            j.crosswalks = j.control != "none" or bool(rng.random() < 0.5)
    allxy = np.concatenate([r.centre_xy_m for r in roads])
    bounds = (float(allxy[:, 0].min()), float(allxy[:, 1].min()), float(allxy[:, 0].max()), float(allxy[:, 1].max()))
    net = RoadNetwork(roads, junctions, roundabout, bounds, sorted(float(r) for r in radii))
    for j in junctions:
        widths = [roads[r].width_m for r in net.incident_roads(j.id)]
        net.trim_m[j.id] = 6.0 + max(widths) if j.kind == "intersection" else 0.0
    return net


def _grid(preset: SynthPreset, rng: np.random.Generator):
    """Crossings of two families of jittered parallel lines; grid-neighbour edges between them."""
    half = 0.5 * preset.size_m
    a1 = np.deg2rad(rng.uniform(5.0, 20.0))
    a2 = a1 + np.deg2rad(rng.uniform(65.0, 80.0))
    dirs = [np.array([np.cos(a1), np.sin(a1)]), np.array([np.cos(a2), np.sin(a2)])]
    normals = [np.array([-d[1], d[0]]) for d in dirs]
    offsets = []
    for _ in range(2):
        c, cs = -1.5 * preset.size_m, []
        while c < 1.5 * preset.size_m:
            cs.append(c)
            c += rng.uniform(*preset.spacing_m)
        offsets.append(np.array(cs) - np.mean(cs))
    nodes: dict[tuple[int, int], np.ndarray] = {}
    mat = np.array([normals[0], normals[1]])
    margin = 0.5 * preset.spacing_m[0] * 0.3
    for i, c1 in enumerate(offsets[0]):
        for j, c2 in enumerate(offsets[1]):
            p = np.linalg.solve(mat, np.array([c1, c2]))
            if np.all(np.abs(p) <= half - margin):
                nodes[(i, j)] = p + rng.uniform(-3.0, 3.0, size=2)
    edges, line_of_edge = set(), {}
    for i, j in sorted(nodes):
        for di, dj, fam in ((1, 0, 1), (0, 1, 0)):  # moving along family-0 lines changes j
            nb = (i + di, j + dj)
            if nb in nodes:
                edges.add(((i, j), nb))
                line_of_edge[((i, j), nb)] = f"{fam}-{j if fam == 1 else i}"
    # Corner nodes with a single neighbour would be dead ends without a turning bulb: prune them.
    while True:
        deg: dict[tuple[int, int], int] = {k: 0 for k in nodes}
        for a, b in edges:
            deg[a] += 1
            deg[b] += 1
        lonely = {k for k, d in deg.items() if d <= 1}
        if not lonely:
            break
        for k in lonely:
            del nodes[k]
        edges = {e for e in edges if e[0] not in lonely and e[1] not in lonely}
    return nodes, edges, line_of_edge


def _thin_edges(nodes, edges, fraction: float, rng: np.random.Generator):
    """Remove about ``fraction`` of the edges, keeping every node at degree ≥ 2 and the grid connected."""
    edges = sorted(edges)
    keys = sorted(nodes)
    idx = {k: i for i, k in enumerate(keys)}
    deg = {k: 0 for k in keys}
    for a, b in edges:
        deg[a] += 1
        deg[b] += 1
    alive = set(edges)
    n_remove = int(round(fraction * len(edges)))
    for e in [edges[i] for i in rng.permutation(len(edges))]:
        if n_remove <= 0:
            break
        a, b = e
        if deg[a] <= 2 or deg[b] <= 2:
            continue
        trial = sorted(alive - {e})
        rows = [idx[x] for x, _ in trial]
        cols = [idx[y] for _, y in trial]
        g = csr_matrix((np.ones(len(trial)), (rows, cols)), shape=(len(keys), len(keys)))
        if connected_components(g, directed=False)[0] != 1:
            continue
        alive.discard(e)
        deg[a] -= 1
        deg[b] -= 1
        n_remove -= 1
    return alive


def _pick_roundabout_node(xy, edge_list, degree, centre, rng) -> int | None:
    # A 4-way crossing if there are several (so that 4-way intersections remain), else a 3-way one.
    cand = [i for i in range(len(xy)) if degree[i] == 4]
    if len(cand) < 3:
        cand = [i for i in range(len(xy)) if degree[i] == 3] or cand
    if not cand:
        return None
    # Neighbours of the roundabout must be real junctions, so that its approaches are straight.
    nbrs = {i: [b if a == i else a for a, b, _ in edge_list if i in (a, b)] for i in cand}
    good = [i for i in cand if all(degree[n] >= 3 for n in nbrs[i])] or cand
    dist = np.array([np.hypot(*(xy[i] - centre)) for i in good])
    best = [good[k] for k in np.argsort(dist, kind="stable")[:3]]
    return int(best[int(rng.integers(len(best)))])


def _chain_pieces(xy, edge_list, degree):
    """Merge edges through degree-2 nodes into pieces: list of (node chain, line id of the first edge)."""
    adj: dict[int, list[tuple[int, int]]] = {i: [] for i in range(len(xy))}
    for k, (a, b, _) in enumerate(edge_list):
        adj[a].append((b, k))
        adj[b].append((a, k))
    seen = set()
    pieces = []
    for k, (a, b, line) in enumerate(edge_list):
        if k in seen:
            continue
        seen.add(k)
        chain = [a, b]
        # extend forwards from b, backwards from a, through degree-2 nodes
        for end in (1, 0):
            while True:
                n = chain[-1] if end else chain[0]
                if degree[n] != 2:
                    break
                nxt = [(m, kk) for m, kk in adj[n] if kk not in seen]
                if not nxt:
                    break
                m, kk = nxt[0]
                seen.add(kk)
                if end:
                    chain.append(m)
                else:
                    chain.insert(0, m)
                if m in chain[1:-1] or (m == chain[0] and end) or (m == chain[-1] and not end):
                    break
        pieces.append((chain, line))
    return pieces


def _turn_angles(pts: np.ndarray) -> np.ndarray:
    d = np.diff(pts, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)


def _bump(a: np.ndarray, b: np.ndarray, preset: SynthPreset, rng: np.random.Generator):
    """A straight block edge with an S-shaped sideways bump of curves R ∈ preset.bump_radius_m in its middle."""
    c = float(np.hypot(*(b - a)))
    u = (b - a) / c
    n = np.array([-u[1], u[0]]) * (1.0 if rng.random() < 0.5 else -1.0)
    ell = rng.uniform(0.5, 0.6) * c
    h = rng.uniform(5.0, 11.0)
    p1 = a + u * (0.5 * c - 0.5 * ell)
    p2 = a + u * 0.5 * c + n * h
    p3 = a + u * (0.5 * c + 0.5 * ell)
    beta = np.arctan2(h, 0.5 * ell)
    l12 = np.hypot(0.5 * ell, h)
    r_max = min(0.5 * l12 / np.tan(beta), 0.5 * l12 / np.tan(beta / 2), 0.5 * (0.5 * c - 0.5 * ell) / np.tan(beta / 2))
    r = float(min(rng.uniform(*preset.bump_radius_m), 0.98 * r_max))
    return smooth_path(np.array([a, p1, p2, p3, b]), GEOMETRY_SPACING_M, r), r


def _add_spurs(geo_list, junctions, rb_j, preset: SynthPreset, rng: np.random.Generator):
    """Split some straight pieces at their middle and add a dead-end spur there."""
    tree_pts = np.concatenate([g[2] for g in geo_list])
    tree = cKDTree(tree_pts)
    n_added = 0
    spur_pts: list[np.ndarray] = []
    order = rng.permutation(len(geo_list))
    for k in order:
        if n_added >= preset.n_dead_ends:
            break
        a, b, g, lab, r = geo_list[k]
        if r is not None or lab.startswith("spur") or rb_j in (a, b) or arc_length_m(g)[-1] < 100:
            continue
        mid = g[len(g) // 2]
        u = g[-1] - g[0]
        u /= np.hypot(*u)
        side = 1.0 if rng.random() < 0.5 else -1.0
        ang = np.arctan2(u[1], u[0]) + side * np.deg2rad(rng.uniform(75.0, 105.0))
        length = rng.uniform(*preset.spur_length_m)
        tip = mid + length * np.array([np.cos(ang), np.sin(ang)])
        spur = resample_polyline(np.array([mid, tip]), GEOMETRY_SPACING_M)
        # Clearance: the spur (beyond 26 m from its base) and its bulb keep 22 m from every other road.
        far = spur[np.hypot(*(spur - mid).T) > 26.0]
        if len(far) == 0 or np.min(tree.query(far)[0]) < 22.0:
            continue
        if any(np.min(np.hypot(*(sp[:, None, :] - far[None, :, :]).transpose(2, 0, 1))) < 30.0 for sp in spur_pts):
            continue
        lo, hi = preset.size_m * -0.5, preset.size_m * 0.5
        if np.any(tip < lo + 15) or np.any(tip > hi - 15):
            continue
        jm = len(junctions)
        junctions.append(Junction(jm, mid.copy(), "intersection"))
        jt = len(junctions)
        junctions.append(Junction(jt, tip.copy(), "dead_end"))
        i_mid = len(g) // 2
        geo_list[k] = [a, jm, g[: i_mid + 1], lab, None]
        geo_list.append([jm, b, g[i_mid:], lab, None])
        geo_list.append([jm, jt, spur, f"spur{n_added}", None])
        spur_pts.append(far)
        n_added += 1
    return geo_list, junctions


def _make_roundabout(geo_list, junctions, rb_j, preset: SynthPreset, rng: np.random.Generator):
    centre = junctions[rb_j].xy_m.copy()
    radius = float(rng.uniform(*preset.ring_radius_m))
    lane_w = float(np.round(rng.uniform(3.4, 3.7), 2))
    entries = []  # (angle, geo index, which end)
    for k, (a, b, g, _lab, _r) in enumerate(geo_list):
        for end, node in ((0, a), (1, b)):
            if node != rb_j:
                continue
            gg = g if end == 0 else g[::-1]
            d = np.hypot(*(gg - centre).T)
            i = int(np.argmax(d >= radius))
            # exact point on the ring between samples i-1 and i
            p0, p1 = gg[i - 1], gg[i]
            t = (radius - d[i - 1]) / max(d[i] - d[i - 1], 1e-9)
            p = p0 + t * (p1 - p0)
            cut = np.vstack([p, gg[i:]])
            entries.append((float(np.arctan2(*(p - centre)[::-1])), k, end, cut))
    entries.sort(key=lambda e: e[0])
    ring_ids = []
    for ang, k, end, cut in entries:
        jid = len(junctions)
        junctions.append(Junction(jid, centre + radius * np.array([np.cos(ang), np.sin(ang)]), "ring"))
        ring_ids.append(jid)
        geo_list[k][2] = cut if end == 0 else cut[::-1]
        geo_list[k][0 if end == 0 else 1] = jid
    for i, (ang, *_rest) in enumerate(entries):
        ang2 = entries[(i + 1) % len(entries)][0]
        if ang2 <= ang:
            ang2 += 2 * np.pi
        n = max(int(np.ceil(radius * (ang2 - ang) / GEOMETRY_SPACING_M)), 2)
        phi = np.linspace(ang, ang2, n + 1)
        arc = centre + radius * np.column_stack([np.cos(phi), np.sin(phi)])
        geo_list.append([ring_ids[i], ring_ids[(i + 1) % len(ring_ids)], arc, "ring", radius])
    # The old centre junction stays in the list as an isolated node; mark it so it is dropped.
    junctions[rb_j].kind = "removed"
    keep = [j for j in junctions if j.kind != "removed"]
    remap = {j.id: i for i, j in enumerate(keep)}
    for j in keep:
        j.id = remap[j.id]
    for g in geo_list:
        g[0], g[1] = remap[g[0]], remap[g[1]]
    return geo_list, keep, Roundabout(centre, radius, lane_w, [remap[i] for i in ring_ids])


def _assign_oneways(roads: list[Road], junctions: list[Junction], preset: SynthPreset, rng) -> None:
    """Make about ``preset.oneway_fraction`` of the streets one-way, keeping the directed graph strongly connected."""
    ring_nodes = {j.id for j in junctions if j.kind == "ring"}
    cand = [r.id for r in roads if r.kind == "street" and r.start not in ring_nodes and r.end not in ring_nodes]
    target = max(preset.min_oneways, int(round(preset.oneway_fraction * len(cand))))
    n_done = 0
    for rid in [cand[i] for i in rng.permutation(len(cand))]:
        if n_done >= target:
            break
        road = roads[rid]
        flip = rng.random() < 0.5
        for attempt in (flip, not flip):
            if attempt:
                road.start, road.end = road.end, road.start
                road.centre_xy_m = road.centre_xy_m[::-1].copy()
            road.oneway = True
            if _strongly_connected(roads, len(junctions)):
                break
            road.oneway = False
        if road.oneway:
            road.lanes = int(rng.choice([1, 2]))
            n_done += 1


def _strongly_connected(roads: list[Road], n: int) -> bool:
    rows, cols = [], []
    for r in roads:
        rows.append(r.start)
        cols.append(r.end)
        if not r.oneway:
            rows.append(r.end)
            cols.append(r.start)
    g = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return connected_components(g, directed=True, connection="strong")[0] == 1
