"""A road-graph OSM XML file made from lane centre lines, as imperfect as real OpenStreetMap.

Both importers hand their lane (or lanelet) centre lines here as :class:`RoadLine` s: the polyline in the
local frame plus two topology keys (lines that share a key meet at one OSM node, which is how successors
connect). The file written is what the global planner reads (``tridentnet.globalplan.load_road_graph``):

- one way per centre line, tagged ``highway`` (default ``residential``), ``oneway=yes|no``, ``lanes=1`` and
  ``tridentnet:source``; connectors between neighbouring same-direction lanes (lane changes) are short ways
  with the same tags;
- **coarsened**: each way's interior nodes are simplified with Douglas–Peucker (tolerance ``coarsen_tol_m``,
  default 1 m), as hand-drawn OSM ways are;
- **offset**: every node is displaced by one smooth random field, ``d(p) = c + v(p)`` with ``|c|`` in
  U(1.5, 2.0) m in a random direction and ``|v(p)| ≤ 1`` m a sum of sinusoids of 150–400 m wavelength, so every
  point of the OSM road lies 0.5–3 m from the true centre line (plus the coarsening) — the regionally
  correlated misregistration of real OSM against imagery — while shared nodes stay shared and the graph keeps
  its topology.

Deterministic in the ``rng`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.geometry.projection import LocalProjection

FloatArray = npt.NDArray[np.float64]

OFFSET_RANGE_M = (0.5, 3.0)


@dataclass
class RoadLine:
    """One centre line to export.

    Attributes:
        xy_m: (M, 2) polyline in the local frame, metres, in the direction of travel (M ≥ 2).
        start_key: topology key of its first point; lines sharing a key share that OSM node.
        end_key: topology key of its last point.
        oneway: True if it may only be driven from start to end.
        highway: the OSM ``highway`` value.
        name: optional ``name`` tag.
    """

    xy_m: FloatArray
    start_key: str
    end_key: str
    oneway: bool = True
    highway: str = "residential"
    name: str = ""


class OffsetField:
    """The smooth displacement field ``d(p) = c + v(p)`` (metres) described in the module docstring."""

    def __init__(self, rng: np.random.Generator, n_waves: int = 3) -> None:
        c_len = rng.uniform(1.5, 2.0)
        c_dir = rng.uniform(0.0, 2.0 * np.pi)
        self.c = c_len * np.array([np.cos(c_dir), np.sin(c_dir)])
        wavelength = rng.uniform(150.0, 400.0, size=(2, n_waves))
        direction = rng.uniform(0.0, 2.0 * np.pi, size=(2, n_waves))
        self.k = (2.0 * np.pi / wavelength)[..., None] * np.stack([np.cos(direction), np.sin(direction)], axis=-1)
        self.phase = rng.uniform(0.0, 2.0 * np.pi, size=(2, n_waves))
        # per-axis amplitudes summing to 1/sqrt(2): |v| <= 1 m
        w = rng.uniform(0.5, 1.0, size=(2, n_waves))
        self.amp = w / w.sum(axis=1, keepdims=True) / np.sqrt(2.0)

    def __call__(self, xy_m: FloatArray) -> FloatArray:
        """Displacements (N, 2), metres, at points (N, 2), local metres."""
        p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        arg = np.einsum("awc,nc->naw", self.k, p) + self.phase[None]
        v = np.sum(self.amp[None] * np.sin(arg), axis=2)
        return self.c[None] + v


def coarsen_polyline(xy_m: FloatArray, tol_m: float) -> FloatArray:
    """Douglas–Peucker simplification of a polyline (M, 2), keeping both ends; tolerance in metres."""
    xy = np.asarray(xy_m, dtype=np.float64)
    if len(xy) <= 2 or tol_m <= 0:
        return xy.copy()
    rel = (xy - xy[0]).astype(np.float32).reshape(-1, 1, 2)
    simp = cv2.approxPolyDP(rel, float(tol_m), False).reshape(-1, 2).astype(np.float64) + xy[0]
    simp[0], simp[-1] = xy[0], xy[-1]
    return simp


def build_osm_xml(
    lines: list[RoadLine],
    projection: LocalProjection,
    rng: np.random.Generator,
    coarsen_tol_m: float = 1.0,
    offset: bool = True,
    source: str = "tridentnet",
    offset_scale: float = 1.0,
) -> str:
    """OSM XML (version 0.6) of the road lines, coarsened and offset like real OSM.

    Args:
        lines: centre lines with topology keys.
        projection: local frame → lat/lon.
        rng: random generator for the offset field.
        coarsen_tol_m: Douglas–Peucker tolerance, metres.
        offset: apply the offset field (False: nodes on the true centre lines, for tests).
        offset_scale: the field's displacements are multiplied by this (lane-level graphs of recorded traffic
            use 0.5: a road-scale 1.5–2 m shift puts a lane's centre line onto its neighbour's).
        source: value of each way's ``tridentnet:source`` tag.

    Returns:
        The file's text.
    """
    field = OffsetField(rng) if offset else None
    # Shared endpoint nodes: mean position of every line end that carries the key.
    key_pts: dict[str, list[FloatArray]] = {}
    for ln in lines:
        key_pts.setdefault(ln.start_key, []).append(ln.xy_m[0])
        key_pts.setdefault(ln.end_key, []).append(ln.xy_m[-1])
    key_id = {k: i + 1 for i, k in enumerate(sorted(key_pts))}
    node_xy: list[FloatArray] = [np.mean(key_pts[k], axis=0) for k in sorted(key_pts)]
    next_id = len(node_xy) + 1
    ways: list[tuple[list[int], RoadLine]] = []
    for ln in lines:
        inner = coarsen_polyline(ln.xy_m, coarsen_tol_m)[1:-1]
        refs = [key_id[ln.start_key]]
        for p in inner:
            node_xy.append(p)
            refs.append(next_id)
            next_id += 1
        refs.append(key_id[ln.end_key])
        if len(set(refs)) < 2:
            continue
        ways.append((refs, ln))
    xy = np.asarray(node_xy, dtype=np.float64).reshape(-1, 2)
    if field is not None and len(xy):
        xy = xy + offset_scale * field(xy)
    latlon = projection.to_latlon(xy) if len(xy) else np.zeros((0, 2))
    out = ["<?xml version='1.0' encoding='UTF-8'?>", f"<osm version='0.6' generator={quoteattr(source)}>"]
    for i, (lat, lon) in enumerate(latlon, start=1):
        out.append(f"  <node id='{i}' version='1' lat='{lat:.8f}' lon='{lon:.8f}' />")
    for wid, (refs, ln) in enumerate(ways, start=1):
        out.append(f"  <way id='{wid}' version='1'>")
        out.extend(f"    <nd ref='{r}' />" for r in refs)
        tags = {
            "highway": ln.highway,
            "oneway": "yes" if ln.oneway else "no",
            "lanes": "1",
            "tridentnet:source": source,
        }
        if ln.name:
            tags["name"] = ln.name
        out.extend(f"    <tag k={quoteattr(k)} v={quoteattr(v)} />" for k, v in tags.items())
        out.append("  </way>")
    out.append("</osm>")
    return "\n".join(out) + "\n"


class UnionFind:
    """Disjoint sets over string keys (topology keys of line ends)."""

    def __init__(self) -> None:
        self.parent: dict[str, str] = {}

    def find(self, k: str) -> str:
        self.parent.setdefault(k, k)
        root = k
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[k] != root:
            self.parent[k], k = root, self.parent[k]
        return root

    def union(self, a: str, b: str) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


def centre_line(left_xy_m: FloatArray, right_xy_m: FloatArray, spacing_m: float = 1.0) -> FloatArray:
    """Centre line (K, 2) of a lane: the mean of its left and right boundaries (each (M, 2), same direction),
    both resampled at the same fractions of their arc length (about ``spacing_m`` apart)."""
    left = np.asarray(left_xy_m, dtype=np.float64)
    right = np.asarray(right_xy_m, dtype=np.float64)

    sl, sr = arc_length_m(left), arc_length_m(right)
    n = max(int(np.ceil(max(sl[-1], sr[-1]) / spacing_m)), 1) + 1
    f = np.linspace(0.0, 1.0, n)

    def at(p: FloatArray, s: FloatArray) -> FloatArray:
        if s[-1] <= 0:
            return np.repeat(p[:1], n, axis=0)
        return np.column_stack([np.interp(f * s[-1], s, p[:, 0]), np.interp(f * s[-1], s, p[:, 1])])

    return 0.5 * (at(left, sl) + at(right, sr))


def lane_graph_lines(
    centre_xy_m: dict[str, FloatArray],
    successors: dict[str, list[str]],
    oneway: dict[str, bool],
    lane_change_pairs: list[tuple[str, str]] = (),
    highway: dict[str, str] | None = None,
    joins: list[tuple[str, str]] = (),
) -> list[RoadLine]:
    """Road lines of a lane graph: one per lane, joined where a lane follows another.

    Lane ``a``'s end and lane ``b``'s start share a node when ``b`` is in ``successors[a]`` (for a two-way
    lane, either of its ends may join). A lane in ``lane_change_pairs`` is split at its middle, and a short
    two-way connector joins the middles of the pair (a lane change, which the lane graph itself does not hold).

    Args:
        centre_xy_m: lane id → centre line (M, 2), local metres, in the lane's direction.
        successors: lane id → ids of the lanes that follow it (ids missing from ``centre_xy_m`` are ignored).
        oneway: lane id → one-way flag.
        lane_change_pairs: pairs of neighbouring same-direction lanes.
        highway: lane id → ``highway`` tag (default residential).
        joins: further pairs of lane ends that meet, as keys ``"s:<id>"`` (start) / ``"e:<id>"`` (end), e.g.
            where a two-way lane is entered from its end.
    """
    uf = UnionFind()
    for ka, kb in joins:
        uf.union(ka, kb)
    for a, succ in successors.items():
        if a not in centre_xy_m:
            continue
        for b in succ:
            if b in centre_xy_m:
                uf.union(f"e:{a}", f"s:{b}")
    split = {a for pair in lane_change_pairs for a in pair if a in centre_xy_m}
    lines: list[RoadLine] = []
    mids: dict[str, FloatArray] = {}
    for lid in sorted(centre_xy_m):
        xy = centre_xy_m[lid]
        hw = (highway or {}).get(lid, "residential")
        ow = oneway.get(lid, True)
        s_key, e_key = uf.find(f"s:{lid}"), uf.find(f"e:{lid}")
        if lid in split and len(xy) >= 2:
            s = arc_length_m(xy)
            half = 0.5 * s[-1]
            mid = np.array([np.interp(half, s, xy[:, 0]), np.interp(half, s, xy[:, 1])])
            first = np.vstack([xy[s < half], mid])
            second = np.vstack([mid, xy[s > half]])
            mids[lid] = mid
            lines.append(RoadLine(first, s_key, f"m:{lid}", ow, hw))
            lines.append(RoadLine(second, f"m:{lid}", e_key, ow, hw))
        else:
            lines.append(RoadLine(xy, s_key, e_key, ow, hw))
    done: set[tuple[str, str]] = set()
    for a, b in lane_change_pairs:
        pair = (min(a, b), max(a, b))
        if a in mids and b in mids and pair not in done:
            done.add(pair)
            hw = (highway or {}).get(a, "residential")
            lines.append(RoadLine(np.vstack([mids[pair[0]], mids[pair[1]]]), f"m:{pair[0]}", f"m:{pair[1]}", False, hw))
    return lines
