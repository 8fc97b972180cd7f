"""OSM XML of a synthetic world, with geometry as imperfect as real OpenStreetMap.

One way per road piece, with ``highway``, ``name``, ``lanes``, ``width``, ``oneway`` (and ``junction=roundabout``
on the ring) tags, nodes in travel order for one-ways. Junction nodes are shared between ways and carry
``highway=traffic_signals`` / ``highway=stop`` where the junction is controlled, ``highway=turning_circle`` at
dead ends; every zebra crosswalk is a ``highway=crossing`` node on its way. The imperfections: each way's interior
nodes are shifted by one random vector of 0.5–3 m (per way), each junction node by its own 0.5–3 m, and the node
geometry is simplified (Douglas–Peucker, 0.5–1.5 m tolerance) as mappers do.

Node and way ids count up from 1 in a fixed order, coordinates are printed with 7 decimals: identical networks
and seeds give identical bytes.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import cv2
import numpy as np

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.geometry.projection import LocalProjection
from tridentnet.world.synth.road_network import RoadNetwork
from tridentnet.world.synth.semantic_raster import CROSSWALK_DEPTH_M, CROSSWALK_FROM_STOP_M

OFFSET_RANGE_M = (0.5, 3.0)


def _random_offset(rng: np.random.Generator, offset_range_m: tuple[float, float] = OFFSET_RANGE_M) -> np.ndarray:
    mag = float(rng.uniform(*offset_range_m))
    ang = float(rng.uniform(0.0, 2 * np.pi))
    return mag * np.array([np.cos(ang), np.sin(ang)])


def simplify(p: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Douglas–Peucker simplification of a polyline (M, 2), end points kept."""
    if len(p) <= 2:
        return p.copy()
    out = cv2.approxPolyDP(p.astype(np.float32).reshape(-1, 1, 2), float(tolerance_m), False).reshape(-1, 2)
    out = out.astype(np.float64)
    out[0], out[-1] = p[0], p[-1]
    return out


def osm_xml(
    net: RoadNetwork,
    projection: LocalProjection,
    rng: np.random.Generator,
    offset_range_m: tuple[float, float] = OFFSET_RANGE_M,
) -> str:
    """The OSM XML text of ``net`` (local metres → lat/lon by ``projection``), deterministic in ``rng``;
    ``offset_range_m`` bounds the random node offsets (metres; (0, 0) keeps the true positions)."""
    junction_xy = {j.id: j.xy_m + _random_offset(rng, offset_range_m) for j in net.junctions}
    nodes: list[tuple[int, np.ndarray, dict[str, str]]] = []  # (id, xy, tags)
    junction_node: dict[int, int] = {}
    for j in net.junctions:
        tags: dict[str, str] = {}
        if j.kind == "intersection" and j.control == "signals":
            tags["highway"] = "traffic_signals"
        elif j.kind == "intersection" and j.control == "stop":
            tags["highway"] = "stop"
        elif j.kind == "dead_end":
            tags["highway"] = "turning_circle"
            tags["noexit"] = "yes"
        nodes.append((len(nodes) + 1, junction_xy[j.id], tags))
        junction_node[j.id] = len(nodes)
    ways: list[tuple[int, list[int], dict[str, str]]] = []
    for r in net.roads:
        off = _random_offset(rng, offset_range_m)
        tol = float(rng.uniform(0.5, 1.5))
        c = r.centre_xy_m
        s = arc_length_m(c)
        simple = simplify(c, tol)
        s_simple = _arc_positions(c, s, simple)
        # crossing nodes on arms of intersections with crosswalks
        crossings: list[float] = []
        for end, j_id in ((0, r.start), (1, r.end)):
            j = net.junctions[j_id]
            if j.kind != "intersection" or not j.crosswalks:
                continue
            d = net.trim_m[j_id] - CROSSWALK_FROM_STOP_M - 0.5 - 0.5 * CROSSWALK_DEPTH_M
            if s[-1] - 2 * d < 5.0:
                continue
            crossings.append(d if end == 0 else s[-1] - d)
        pts: list[tuple[float, np.ndarray, dict[str, str]]] = []
        for k in range(1, len(simple) - 1):
            pts.append((s_simple[k], simple[k] + off, {}))
        for sc in crossings:
            p = np.array([np.interp(sc, s, c[:, 0]), np.interp(sc, s, c[:, 1])])
            pts.append((sc, p + off, {"highway": "crossing", "crossing": "zebra"}))
        pts.sort(key=lambda t: t[0])
        refs = [junction_node[r.start]]
        for _, xy, tags in pts:
            nodes.append((len(nodes) + 1, xy, tags))
            refs.append(len(nodes))
        refs.append(junction_node[r.end])
        tags = {"highway": r.highway, "name": r.name, "lanes": str(r.lanes), "width": f"{r.width_m:.1f}"}
        if r.kind == "ring":
            tags["junction"] = "roundabout"
        if r.oneway:
            tags["oneway"] = "yes"
        if not r.marked:
            tags["lane_markings"] = "no"
        ways.append((len(ways) + 1, refs, tags))
    latlon = projection.to_latlon(np.array([n[1] for n in nodes]))
    lat_min, lon_min = latlon.min(axis=0)
    lat_max, lon_max = latlon.max(axis=0)
    out = [
        "<?xml version='1.0' encoding='UTF-8'?>",
        '<osm version="0.6" generator="tridentnet world synth">',
        f'  <bounds minlat="{lat_min:.7f}" minlon="{lon_min:.7f}" maxlat="{lat_max:.7f}" maxlon="{lon_max:.7f}"/>',
    ]
    for (nid, _xy, tags), (lat, lon) in zip(nodes, latlon, strict=True):
        head = f'  <node id="{nid}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"'
        if tags:
            out.append(head + ">")
            out += [f"    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in sorted(tags.items())]
            out.append("  </node>")
        else:
            out.append(head + "/>")
    for wid, refs, tags in ways:
        out.append(f'  <way id="{wid}" version="1">')
        out += [f'    <nd ref="{ref}"/>' for ref in refs]
        out += [f"    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in sorted(tags.items())]
        out.append("  </way>")
    out.append("</osm>")
    return "\n".join(out) + "\n"


def _arc_positions(c: np.ndarray, s: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Arc length along c of each point of pts (which are points of c, in order)."""
    out = np.empty(len(pts))
    j = 0
    for k, p in enumerate(pts):
        d = np.hypot(*(c[j:] - p).T)
        i = j + int(np.argmin(d))
        out[k] = s[i]
        j = i
    return out
