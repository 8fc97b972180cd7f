"""Lanelet2 HD map (OSM XML) → tridentnet world, with drives generated along lanelet sequences.

What is read (Lanelet2 tagging):

- nodes (lat/lon) → the local frame, a transverse Mercator around the centre of the file's nodes;
- ``type=lanelet`` relations with ``left`` / ``right`` way members; ``subtype`` road / highway / bicycle_lane
  (road surface), crosswalk, walkway; ``one_way`` (default yes for road and highway lanelets). The right bound
  is reversed when it runs against the left one (the left bound gives the lanelet's direction);
- ``type=multipolygon`` relations (``outer`` ways joined into rings) with subtype vegetation, walkway, parking;
- line strings: ``line_thin`` / ``line_thick`` with subtype solid / dashed / solid_solid / solid_dashed /
  dashed_solid, ``stop_line``, ``zebra_marking``.

Semantic map (0.2 m/px, drawn in this order, later on top): vegetation areas → vegetation; walkway areas and
walkway lanelets → sidewalk; road, highway and bicycle lanelets and parking areas → road; crosswalk lanelets,
lanelets bounded by zebra markings, and zebra-marking lines (0.5 m wide) → crosswalk; painted lines (thin
0.15 m, thick 0.3 m, dashes 3 m with 6 m gaps as in German towns; double lines ±0.15 m) and stop lines → lane
marking.

Routing graph: lanelet B follows A when A's left and right bounds end at the nodes where B's begin (two-way
lanelets are also entered from their end). Drives: random successor walks of 150–400 m (deterministic in the
seed), their centre lines smoothed (``smooth_path``), driven (``drive_along_path``) with occasional stops at
branching junctions, and given GPS noise (``gps_noise``); destination = the last pose.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pyproj import Proj

from tridentnet.errors import InputFileError, TridentnetError, require_file
from tridentnet.geometry.polyline import polyline_length_m
from tridentnet.geometry.projection import LocalProjection
from tridentnet.progress import progress as progress_bar
from tridentnet.scene import classes
from tridentnet.world import dynamics
from tridentnet.world.format import DriveLog, WorldManifest, write_world
from tridentnet.world.importers.osm_export import build_osm_xml, centre_line, lane_graph_lines
from tridentnet.world.importers.raster import MapCanvas, offset_polyline
from tridentnet.world.importers.recording import MapLane, RecordingMap

FloatArray = npt.NDArray[np.float64]

ROAD_SUBTYPES = ("road", "highway", "bicycle_lane", "bus_lane", "emergency_lane")
DRIVABLE_SUBTYPES = ("road", "highway", "bus_lane")
LINE_WIDTH_M = {"line_thin": 0.15, "line_thick": 0.3, "stop_line": 0.3}
DASH_M = (3.0, 6.0)
DOUBLE_OFFSET_M = 0.15
ZEBRA_WIDTH_M = 0.5
CLASSES_MAPPED = ["road", "lane_marking", "crosswalk", "sidewalk", "vegetation"]


@dataclass
class OsmData:
    """Raw OSM elements: node id → (lat, lon); way id → (node ids, tags); relation id → (members, tags)."""

    nodes: dict[int, tuple[float, float]] = field(default_factory=dict)
    ways: dict[int, tuple[list[int], dict[str, str]]] = field(default_factory=dict)
    relations: dict[int, tuple[list[tuple[str, int, str]], dict[str, str]]] = field(default_factory=dict)


def read_osm_xml(path: Path) -> OsmData:
    """Stream an OSM XML file (stdlib iterparse)."""
    data = OsmData()
    try:
        for _, el in ET.iterparse(path, events=("end",)):
            tag = el.tag
            if tag == "node":
                lat, lon = float(el.get("lat")), float(el.get("lon"))
                if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):  # also False for NaN
                    raise InputFileError(
                        path, f"node {el.get('id')}: lat={el.get('lat')!r} lon={el.get('lon')!r} is not a coordinate"
                    )
                data.nodes[int(el.get("id"))] = (lat, lon)
                el.clear()
            elif tag == "way":
                tags = {t.get("k"): t.get("v") for t in el.findall("tag")}
                data.ways[int(el.get("id"))] = ([int(n.get("ref")) for n in el.findall("nd")], tags)
                el.clear()
            elif tag == "relation":
                tags = {t.get("k"): t.get("v") for t in el.findall("tag")}
                members = [(m.get("type"), int(m.get("ref")), m.get("role") or "") for m in el.findall("member")]
                data.relations[int(el.get("id"))] = (members, tags)
                el.clear()
    except ET.ParseError as exc:
        raise InputFileError(path, f"not an OSM XML file ({exc})") from exc
    except (TypeError, ValueError) as exc:
        raise InputFileError(path, f"malformed OSM element ({exc})") from exc
    return data


@dataclass
class Lanelet:
    """A lanelet: bounds (M, 2) local metres in its direction, their node ids, tags."""

    id: int
    subtype: str
    one_way: bool
    left_xy: FloatArray
    right_xy: FloatArray
    left_nodes: list[int]
    right_nodes: list[int]
    left_way: int
    right_way: int
    right_reversed: bool
    left_reversed: bool
    left_type: str
    right_type: str

    @property
    def polygon(self) -> FloatArray:
        return np.vstack([self.left_xy, self.right_xy[::-1]])

    def centre(self) -> FloatArray:
        return centre_line(self.left_xy, self.right_xy)


@dataclass
class Lanelet2Map:
    projection: LocalProjection
    lanelets: dict[int, Lanelet]
    areas: dict[str, list[FloatArray]]  # multipolygon subtype → outer rings (M, 2)
    lines: list[tuple[str, str, FloatArray]]  # (type, subtype, (M, 2)) of every way
    skipped: int = 0


def utm_origin_xy_from_latlon(lat_deg: FloatArray, lon_deg: FloatArray) -> FloatArray:
    """Lat/lon of a Lanelet2 map that stores local x/y (INTERACTION, SinD) → those x/y, metres: Lanelet2's
    ``UtmProjector`` around (0, 0), i.e. UTM zone 31 minus the UTM coordinates of (0, 0), as the datasets' tools
    wrote them (SinD's map then meets its CommonRoad lanelets' extremes to 0.1 mm)."""
    utm = Proj(proj="utm", zone=31, ellps="WGS84")
    e0, n0 = utm(0.0, 0.0)
    e, n = utm(np.asarray(lon_deg, dtype=np.float64), np.asarray(lat_deg, dtype=np.float64))
    return np.column_stack([np.asarray(e) - e0, np.asarray(n) - n0])


def middle_point(xy_m: FloatArray) -> FloatArray:
    """The middle vertex of a polyline (M, 2) with more than two points, else the mean of its ends (Lanelet2's)."""
    return xy_m[len(xy_m) // 2] if len(xy_m) > 2 else 0.5 * (xy_m[0] + xy_m[-1])


def signed_distance_m(line_xy_m: FloatArray, p_xy_m: FloatArray) -> float:
    """Distance (m) from ``p`` to the polyline (M, 2), positive when ``p`` lies to its left (nearest segment)."""
    a, b = line_xy_m[:-1], line_xy_m[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", p_xy_m - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-18), 0.0, 1.0)
    q = a + t[:, None] * d
    dist = np.hypot(*(p_xy_m - q).T)
    i = int(np.argmin(dist))
    side = d[i, 0] * (p_xy_m[1] - a[i, 1]) - d[i, 1] * (p_xy_m[0] - a[i, 0])
    return float(dist[i] if side > 0 else -dist[i])


def assemble_rings(ways: list[list[int]]) -> list[list[int]]:
    """Join way node lists that share end nodes into closed rings (open leftovers are closed directly)."""
    pending = [list(w) for w in ways if len(w) >= 2]
    rings = []
    while pending:
        ring = pending.pop(0)
        grown = True
        while ring[0] != ring[-1] and grown:
            grown = False
            for i, w in enumerate(pending):
                if w[0] == ring[-1]:
                    ring += w[1:]
                elif w[-1] == ring[-1]:
                    ring += w[::-1][1:]
                elif w[-1] == ring[0]:
                    ring = w[:-1] + ring
                elif w[0] == ring[0]:
                    ring = w[::-1][:-1] + ring
                else:
                    continue
                pending.pop(i)
                grown = True
                break
        rings.append(ring)
    return rings


def load_lanelet2(
    path: str | Path,
    xy_from_latlon: Callable[[FloatArray, FloatArray], FloatArray] | None = None,
) -> Lanelet2Map:
    """Read a Lanelet2 OSM XML file.

    Args:
        path: the map.
        xy_from_latlon: (lat (N,), lon (N,)) degrees → (N, 2) metres: the frame to read the map into, e.g. a
            dataset's own projection of a map that is not georeferenced. None: the local frame around the
            centre of the file's nodes (then ``projection`` relates it to lat/lon; otherwise ``projection`` is
            the identity frame at (0, 0), see :class:`~tridentnet.world.importers.recording.SourceFrame`).
    """
    path = require_file(path, "Lanelet2 map")
    data = read_osm_xml(path)
    if not data.nodes:
        raise InputFileError(path, "no nodes: not an OSM/Lanelet2 file")
    ll = np.array(list(data.nodes.values()))
    ids = np.fromiter(data.nodes.keys(), dtype=np.int64, count=len(data.nodes))
    if xy_from_latlon is None:
        lat0 = 0.5 * (ll[:, 0].min() + ll[:, 0].max())
        lon0 = 0.5 * (ll[:, 1].min() + ll[:, 1].max())
        proj = LocalProjection(round(float(lat0), 7), round(float(lon0), 7))
        xy_all = proj.to_local(ll[:, 0], ll[:, 1])
    else:
        proj = LocalProjection(0.0, 0.0)
        xy_all = np.asarray(xy_from_latlon(ll[:, 0], ll[:, 1]), dtype=np.float64).reshape(-1, 2)
    node_xy = dict(zip(ids.tolist(), xy_all, strict=True))
    skipped = 0

    def way_xy(nids: list[int]) -> FloatArray | None:
        try:
            return np.array([node_xy[n] for n in nids], dtype=np.float64).reshape(-1, 2)
        except KeyError:
            return None

    lines = []
    for nids, tags in data.ways.values():
        xy = way_xy(nids)
        if xy is None:
            skipped += 1
            continue
        lines.append((tags.get("type", ""), tags.get("subtype", ""), xy))
    lanelets: dict[int, Lanelet] = {}
    areas: dict[str, list[FloatArray]] = {}
    for rid, (members, tags) in sorted(data.relations.items()):
        rtype = tags.get("type")
        if rtype == "lanelet":
            roles = {role: ref for mtype, ref, role in members if mtype == "way"}
            if (
                "left" not in roles
                or "right" not in roles
                or roles["left"] not in data.ways
                or roles["right"] not in data.ways
            ):
                skipped += 1
                continue
            ln_, lt = data.ways[roles["left"]]
            rn, rt = data.ways[roles["right"]]
            lxy, rxy = way_xy(ln_), way_xy(rn)
            if lxy is None or rxy is None or len(lxy) < 2 or len(rxy) < 2:
                skipped += 1
                continue
            # Lanelet2's own rule (lanelet2_core geometry::align): the left bound is inverted unless the right
            # bound's middle lies to its right, then the right bound unless the left's middle lies to its left.
            left_rev = bool(signed_distance_m(lxy, middle_point(rxy)) >= 0.0)
            if left_rev:
                lxy, ln_ = lxy[::-1], list(ln_)[::-1]
            rev = bool(signed_distance_m(rxy, middle_point(lxy)) <= 0.0)
            if rev:
                rxy, rn = rxy[::-1], list(rn)[::-1]
            subtype = tags.get("subtype", "road")
            ow = tags.get("one_way", "yes" if subtype in ("road", "highway", "bus_lane") else "no")
            lanelets[rid] = Lanelet(
                rid,
                subtype,
                ow.lower() in ("yes", "true", "1"),
                lxy,
                rxy,
                list(ln_),
                list(rn),
                roles["left"],
                roles["right"],
                rev,
                left_rev,
                lt.get("type", ""),
                rt.get("type", ""),
            )
        elif rtype == "multipolygon":
            outer = [
                data.ways[ref][0]
                for mtype, ref, role in members
                if mtype == "way" and role in ("outer", "") and ref in data.ways
            ]
            for ring in assemble_rings(outer):
                xy = way_xy(ring)
                if xy is None:
                    skipped += 1
                elif len(xy) >= 3:
                    areas.setdefault(tags.get("subtype", ""), []).append(xy)
    if not lanelets:
        raise InputFileError(path, "no lanelets (relations with type=lanelet and left/right ways): not a Lanelet2 map")
    return Lanelet2Map(proj, lanelets, areas, lines, skipped)


def rasterise(m: Lanelet2Map, resolution_m_per_px: float = 0.2, margin_m: float = 10.0) -> MapCanvas:
    """The five-class semantic map of a Lanelet2 map (see the module docstring for the rules)."""
    pts = np.concatenate([ln.polygon for ln in m.lanelets.values()] + [p for _, _, p in m.lines])
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    canvas = MapCanvas(lo[0], lo[1], hi[0], hi[1], resolution_m_per_px)
    lanelets = [m.lanelets[k] for k in sorted(m.lanelets)]
    canvas.fill_polygons(m.areas.get("vegetation", []), classes.VEGETATION)
    canvas.fill_polygons(
        m.areas.get("walkway", []) + [ln.polygon for ln in lanelets if ln.subtype == "walkway"], classes.SIDEWALK
    )
    canvas.fill_polygons(
        m.areas.get("parking", []) + [ln.polygon for ln in lanelets if ln.subtype in ROAD_SUBTYPES], classes.ROAD
    )
    zebra = [
        ln.polygon
        for ln in lanelets
        if ln.subtype == "crosswalk" or (ln.left_type == "zebra_marking" and ln.right_type == "zebra_marking")
    ]
    canvas.fill_polygons(zebra, classes.CROSSWALK)
    for ltype, _, xy in m.lines:
        if ltype == "zebra_marking":
            canvas.draw_polyline(xy, classes.CROSSWALK, ZEBRA_WIDTH_M)
    for ltype, sub, xy in m.lines:
        if ltype not in LINE_WIDTH_M:
            continue
        width = LINE_WIDTH_M[ltype]
        parts = sub.split("_") if ltype != "stop_line" else ["solid"]
        patterns = [(0.0, parts[0])] if len(parts) == 1 else [(DOUBLE_OFFSET_M, parts[0]), (-DOUBLE_OFFSET_M, parts[1])]
        for off, kind in patterns:
            if kind not in ("solid", "dashed"):
                continue
            canvas.draw_polyline(
                offset_polyline(xy, off) if off else xy,
                classes.LANE_MARKING,
                width,
                DASH_M if kind == "dashed" else None,
            )
    return canvas


@dataclass(frozen=True)
class DirectedLanelet:
    """A lanelet as driven: ``reverse`` for a two-way lanelet entered from its end."""

    id: int
    reverse: bool

    @property
    def start_key(self) -> str:
        return f"e:{self.id}" if self.reverse else f"s:{self.id}"

    @property
    def end_key(self) -> str:
        return f"s:{self.id}" if self.reverse else f"e:{self.id}"


def routing_graph(m: Lanelet2Map) -> tuple[dict[DirectedLanelet, list[DirectedLanelet]], dict[int, FloatArray]]:
    """Successors of every drivable directed lanelet, and the centre line (K, 2) of every drivable lanelet."""
    drivable = {k: ln for k, ln in m.lanelets.items() if ln.subtype in DRIVABLE_SUBTYPES}
    centres = {k: ln.centre() for k, ln in drivable.items()}
    ends: dict[DirectedLanelet, tuple[tuple[int, int], tuple[int, int]]] = {}
    for k, ln in drivable.items():
        fwd = DirectedLanelet(k, False)
        ends[fwd] = ((ln.left_nodes[0], ln.right_nodes[0]), (ln.left_nodes[-1], ln.right_nodes[-1]))
        if not ln.one_way:  # driven the other way, the right bound becomes the left
            ends[DirectedLanelet(k, True)] = (
                (ln.right_nodes[-1], ln.left_nodes[-1]),
                (ln.right_nodes[0], ln.left_nodes[0]),
            )
    by_start: dict[tuple[int, int], list[DirectedLanelet]] = {}
    for d, (start, _) in ends.items():
        by_start.setdefault(start, []).append(d)
    succ = {
        d: sorted((b for b in by_start.get(end, []) if b.id != d.id), key=lambda x: (x.id, x.reverse))
        for d, (_, end) in ends.items()
    }
    return succ, centres


def road_lines(m: Lanelet2Map) -> list:
    succ, centres = routing_graph(m)
    joins = [(a.end_key, b.start_key) for a, bs in succ.items() for b in bs]
    pairs = []
    by_right = {(ln.right_way, ln.right_reversed): k for k, ln in m.lanelets.items() if k in centres}
    for k, ln in m.lanelets.items():
        nb = by_right.get((ln.left_way, ln.left_reversed))  # its right bound is my left bound, same direction
        if k in centres and nb is not None and nb != k and ln.one_way and m.lanelets[nb].one_way:
            pairs.append((str(k), str(nb)))
    hw = {str(k): ("primary" if m.lanelets[k].subtype == "highway" else "residential") for k in centres}
    return lane_graph_lines(
        {str(k): c for k, c in centres.items()}, {}, {str(k): m.lanelets[k].one_way for k in centres}, pairs, hw, joins
    )


def generate_drives(
    m: Lanelet2Map, n_drives: int, rng: np.random.Generator, min_length_m: float = 60.0, progress: bool = True
) -> list[DriveLog]:
    """``n_drives`` drives along random successor walks (see the module docstring)."""
    succ, centres = routing_graph(m)
    starts = sorted(succ, key=lambda d: (d.id, d.reverse))
    if not starts:
        raise TridentnetError("the Lanelet2 map has no drivable (road/highway) lanelets to drive on")

    def line(d: DirectedLanelet) -> FloatArray:
        c = centres[d.id]
        return c[::-1] if d.reverse else c

    drives = []
    attempts = 0
    bar = progress_bar(total=n_drives, desc="lanelet2 drives", unit="drive", disable=not progress)
    while len(drives) < n_drives:
        attempts += 1
        if attempts > 50 * n_drives:
            raise TridentnetError(
                f"could not find {n_drives} lanelet sequences of at least {min_length_m:.0f} m "
                f"(found {len(drives)}); the map's lanelets may not connect"
            )
        target = rng.uniform(150.0, 400.0)
        d = starts[int(rng.integers(len(starts)))]
        seq, seen = [d], {d.id}
        length = polyline_length_m(line(d))
        stops: list[float] = []
        while length < target:
            nxt = [b for b in succ[seq[-1]] if b.id not in seen]
            if not nxt:
                break
            if len(nxt) > 1 and rng.random() < 0.25:
                stops.append(length)
            b = nxt[int(rng.integers(len(nxt)))]
            seq.append(b)
            seen.add(b.id)
            length += polyline_length_m(line(b))
        if length < min_length_m:
            continue
        pts = np.concatenate([line(seq[0])] + [line(b)[1:] for b in seq[1:]])
        path = dynamics.smooth_path(pts, min_radius_m=6.0)
        t, xy, yaw, speed = dynamics.drive_along_path(path, rng, v_max_mps=10.0, stops=stops)
        gps_xy, gps_yaw = dynamics.gps_noise(xy, yaw, rng)
        drives.append(DriveLog(f"drive_{len(drives):03d}", t, xy, yaw, speed, gps_xy, gps_yaw, xy[-1].copy()))
        bar.update(1)
    bar.close()
    return drives


def import_lanelet2(
    path: str | Path,
    out: str | Path,
    n_drives: int = 20,
    seed: int = 0,
    resolution_m_per_px: float = 0.2,
    progress: bool = True,
) -> tuple[Path, list[float]]:
    """Import a Lanelet2 map as a world at ``out``; returns the folder and the drive lengths (m)."""
    if n_drives < 1:
        raise TridentnetError(f"the number of drives must be at least 1, got {n_drives}")
    path = Path(path)
    m = load_lanelet2(path)
    rng = np.random.default_rng(seed)
    drives = generate_drives(m, n_drives, rng, progress=progress)
    canvas = rasterise(m, resolution_m_per_px)
    osm_xml = build_osm_xml(road_lines(m), m.projection, rng, source="tridentnet-lanelet2")
    manifest = WorldManifest(
        name=f"lanelet2-{path.stem}",
        source="lanelet2",
        origin_lat_deg=m.projection.origin_lat_deg,
        origin_lon_deg=m.projection.origin_lon_deg,
        classes_mapped=list(CLASSES_MAPPED),
        world_id=f"lanelet2-{path.stem}-seed{seed}",
        notes="Lanelet2 map; drives generated along lanelet successor walks; roads.osm from lanelet centre "
        "lines, coarsened and offset 0.5-3 m like real OSM.",
        extra={"source_file": str(path), "seed": seed, "n_lanelets": len(m.lanelets), "skipped_elements": m.skipped},
    )
    write_world(out, manifest, canvas.to_semantic_map(), drives, osm_xml)
    return Path(out), [polyline_length_m(d.xy_m) for d in drives]


# ----------------------------------------------------------------------------------------------------------
# As a recording's map (for importers of recorded tracks on a Lanelet2 map, e.g. INTERACTION)

#: Lanelets whose ends lie this close (m) are joined when they share no nodes.
JOIN_GAP_M = 1.0
#: Painted line kinds of Lanelet2 line subtypes (``dashed_dashed`` is not in the Lanelet2 spec but harmless).
LINE_KINDS = ("solid", "dashed", "solid_solid", "solid_dashed", "dashed_solid", "dashed_dashed")


def _buffer(xy: FloatArray, width_m: float) -> FloatArray:
    """A polyline (M, 2) widened into a polygon (2M, 2) ``width_m`` wide."""
    return np.vstack([offset_polyline(xy, 0.5 * width_m), offset_polyline(xy, -0.5 * width_m)[::-1]])


def pair_pedestrian_markings(lines: list[FloatArray], min_gap_m: float = 1.5, max_gap_m: float = 8.0) -> tuple:
    """Pair the two painted edges of each crosswalk (``pedestrian_marking`` lines): nearly parallel
    (|cos| > 0.9), their midpoints ``min_gap_m``–``max_gap_m`` apart across the lines and within half a line's
    length along them; the closest pairs first. Returns (polygons (K, 2) of the pairs, the unpaired lines)."""
    ok = [np.asarray(ln, dtype=np.float64) for ln in lines if len(ln) >= 2]
    info = []
    for ln in ok:
        d = ln[-1] - ln[0]
        length = float(np.linalg.norm(d))
        info.append((ln.mean(axis=0), d / max(length, 1e-9), length))
    cands = []
    for i in range(len(ok)):
        for j in range(i + 1, len(ok)):
            (ci, ui, li), (cj, uj, lj) = info[i], info[j]
            if abs(float(ui @ uj)) < 0.9:
                continue
            v = cj - ci
            along = abs(float(v @ ui))
            across = abs(float(ui[0] * v[1] - ui[1] * v[0]))
            if min_gap_m <= across <= max_gap_m and along <= 0.5 * max(li, lj):
                cands.append((across, i, j))
    used: set[int] = set()
    polys = []
    for _, i, j in sorted(cands):
        if i in used or j in used:
            continue
        used |= {i, j}
        b = ok[j] if float(info[i][1] @ info[j][1]) > 0 else ok[j][::-1]
        polys.append(np.vstack([ok[i], b[::-1]]))
    return polys, [ln for k, ln in enumerate(ok) if k not in used]


def to_recording_map(m: Lanelet2Map) -> RecordingMap:
    """The Lanelet2 map as a :class:`~tridentnet.world.importers.recording.RecordingMap` (same frame).

    Surfaces as in :func:`rasterise` (road/highway/bus lanelets routed; bicycle and emergency lanes paved;
    crosswalk and zebra-bounded lanelets crosswalk; walkway lanelets sidewalk); areas: vegetation, walkway
    (sidewalk), parking (road); crosswalks also from zebra markings (0.5 m) and from pairs of
    ``pedestrian_marking`` lines (the edges of a crosswalk; an unpaired one is painted 0.5 m wide); painted lines
    from ``line_thin`` / ``line_thick`` ways by subtype and from stop lines. A layer the map has none of is
    None (its class stays unknown).
    """
    lanes: dict[str, MapLane] = {}
    for k, ln in sorted(m.lanelets.items()):
        if ln.subtype == "crosswalk" or (ln.left_type == "zebra_marking" and ln.right_type == "zebra_marking"):
            surface = "crosswalk"
        elif ln.subtype == "walkway":
            surface = "sidewalk"
        elif ln.subtype in DRIVABLE_SUBTYPES:
            surface = "road"
        elif ln.subtype in ROAD_SUBTYPES:
            surface = "paved"
        else:
            surface = "other"
        lanes[str(k)] = MapLane(str(k), ln.left_xy, ln.right_xy, surface=surface, one_way=ln.one_way)
    succ, centres = routing_graph(m)
    for d, bs in succ.items():
        if not d.reverse:
            lanes[str(d.id)].successors = sorted({str(b.id) for b in bs if not b.reverse})
    # Lanelets that meet without sharing nodes (maps drawn by hand): B follows A when A's centre line ends
    # within JOIN_GAP_M of where B's begins, heading within 45 degrees.
    ends = {k: (c[-1], c[-1] - c[max(len(c) - 3, 0)], c[0], c[min(2, len(c) - 1)] - c[0]) for k, c in centres.items()}
    for a, (ea, ta, _, _) in ends.items():
        for b, (_, _, sb, tb) in ends.items():
            if a == b or str(b) in lanes[str(a)].successors or np.hypot(*(ea - sb)) > JOIN_GAP_M:
                continue
            if float(ta @ tb) > np.cos(np.pi / 4) * np.linalg.norm(ta) * np.linalg.norm(tb):
                lanes[str(a)].successors.append(str(b))
    # same-direction neighbours: one's left bound is the other's right bound, the same way round
    by_right = {(ln.right_way, ln.right_reversed): k for k, ln in m.lanelets.items()}
    for k, ln in m.lanelets.items():
        nb = by_right.get((ln.left_way, ln.left_reversed))
        if nb is not None and nb != k:
            lanes[str(k)].left_neighbor, lanes[str(k)].left_same_direction = str(nb), True
            lanes[str(nb)].right_neighbor, lanes[str(nb)].right_same_direction = str(k), True
    crosswalks = [_buffer(xy, ZEBRA_WIDTH_M) for t, _, xy in m.lines if t == "zebra_marking" and len(xy) >= 2]
    paired, single = pair_pedestrian_markings([xy for t, _, xy in m.lines if t == "pedestrian_marking"])
    crosswalks += paired + [_buffer(xy, ZEBRA_WIDTH_M) for xy in single]
    extra_lines = []
    for ltype, sub, xy in m.lines:
        if ltype == "stop_line":
            extra_lines.append((xy, "solid", LINE_WIDTH_M["stop_line"]))
        elif ltype in ("line_thin", "line_thick") and sub in LINE_KINDS:
            extra_lines.append((xy, sub, LINE_WIDTH_M[ltype]))
    has_crosswalk = bool(crosswalks) or any(ln.surface == "crosswalk" for ln in lanes.values())
    walk = m.areas.get("walkway", [])
    return RecordingMap(
        lanes=lanes,
        road_areas_xy_m=list(m.areas.get("parking", [])),
        crosswalks_xy_m=crosswalks if has_crosswalk else None,
        sidewalks_xy_m=walk if walk or any(ln.surface == "sidewalk" for ln in lanes.values()) else None,
        vegetation_xy_m=m.areas.get("vegetation") or None,
        extra_lines=extra_lines,
        dash_m=DASH_M,
    )
