"""ScenarioNet scenario pickles (nuScenes, Waymo, … converted by ScenarioNet) → tridentnet worlds.

A ScenarioNet scenario (``sd_*.pkl``) is a pickled dict: ``id``, ``length``, ``metadata`` (``map`` the location,
``sdc_id`` the recording vehicle, ``ts`` the timestamps, ``sample_rate``), ``tracks`` (id → ``type``,
``state`` with per-step ``position`` (N, 3), ``heading`` (N,), ``velocity`` (N, 2), ``valid`` (N,), ``length``
(N, 1) …) and ``map_features`` (id → ``type`` and ``polyline`` (M, 2|3) or ``polygon`` (M, 2)). Coordinates are
metres in the dataset's map frame of the location (x east, y north for nuScenes).

**Safety.** A pickle can run any code when it is loaded. :func:`load_pickle` reads one only through
:class:`RestrictedUnpickler`, whose ``find_class`` admits nothing but numpy's array reconstruction
(``ndarray``, ``dtype``, ``_reconstruct``, ``scalar``) and builtin containers; everything else is refused with
one line naming the file and the class, before any of it runs.

**Frames.** A world's local frame is the map frame shifted to the centre of its data. nuScenes map frames are
tied to WGS84 through the map origins of the nuScenes devkit (``NUSCENES_MAP_ORIGINS``, nuscenes-devkit issue
144): the world's lat/lon origin is that origin moved by the shift on the local tangent plane (good to a few
metres over a map; the drives and the semantic map use the metric frame directly). Other locations are not
georeferenced: origin (0, 0), said in the manifest's notes.

**Drives.** ``--agents ego`` takes the recording vehicle (``metadata.sdc_id``, whose pose is its rear axle as
in nuScenes' ego frame); ``vehicles`` (default) adds every ``VEHICLE`` track that moves at least
``--min-track-m`` (parked vehicles stay out). Other vehicles' states are box centres: they are moved back
along the heading by ``REAR_AXLE_BACK_FRACTION`` of the box length to their rear axle. A track's valid steps
are cut into runs at invalid steps and at pose jumps, resampled to 10 Hz, given GPS-grade noise
(:func:`tridentnet.world.dynamics.gps_noise`, seeded); the destination is the last pose.

**Semantic map** (0.2 m/px): lane polygons → road (lanes without a polygon, e.g. nuScenes lane connectors, are
drawn ``LANE_WIDTH_M`` wide along their centre line); road lines (``ROAD_LINE_*``) → lane marking, broken lines
dashed (3 m / 9 m); crosswalk polygons → crosswalk; road edges are the road's border and draw nothing.
Sidewalk and vegetation are not in ScenarioNet maps and stay unknown. ``roads.osm`` comes from the lane centre
lines, successors joined where a lane starts within ``JOIN_M`` of another's end in about its direction.
"""

from __future__ import annotations

import hashlib
import importlib
import pickle
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.projection import LocalProjection
from tridentnet.geometry.se2 import wrap_angle
from tridentnet.scene import classes
from tridentnet.world import dynamics
from tridentnet.world.format import FORMAT_NAME as WORLD_FORMAT_NAME
from tridentnet.world.format import DriveLog, WorldManifest, refuse_foreign_folder, write_world
from tridentnet.world.importers.av2 import resample_track, split_at_jumps
from tridentnet.world.importers.osm_export import build_osm_xml, lane_graph_lines
from tridentnet.world.importers.raster import MapCanvas

FloatArray = npt.NDArray[np.float64]

#: (module, name) pairs the unpickler resolves: numpy array and scalar reconstruction, builtin containers.
ALLOWED_GLOBALS = frozenset(
    {
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.numeric", "_frombuffer"),  # protocol 5
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "scalar"),
        ("_codecs", "encode"),  # protocol-2 pickles of arrays carry their bytes as latin-1 text
        ("builtins", "set"),
        ("builtins", "frozenset"),
        ("builtins", "bytearray"),
        ("builtins", "complex"),
        ("builtins", "slice"),
        ("builtins", "range"),
        ("collections", "OrderedDict"),
    }
)

#: nuScenes map origins (lat, lon) of the devkit (issue 144), for the four nuScenes locations.
NUSCENES_MAP_ORIGINS: dict[str, tuple[float, float]] = {
    "boston-seaport": (42.336849169438615, -71.05785369873047),
    "singapore-onenorth": (1.2882100868743724, 103.78475189208984),
    "singapore-hollandvillage": (1.2993652317780957, 103.78217697143555),
    "singapore-queenstown": (1.2782562240223188, 103.76741409301758),
}

#: files of a ScenarioNet folder that are indexes, not scenarios.
INDEX_FILES = ("dataset_summary.pkl", "dataset_mapping.pkl")
#: box centre → rear axle: this fraction of the box length back along the heading (0.3 × 4.6 m ≈ 1.4 m).
REAR_AXLE_BACK_FRACTION = 0.3
#: width of a lane drawn from its centre line when the map gives no polygon, metres.
LANE_WIDTH_M = 3.5
#: a lane follows another when it starts within this distance of the other's end, metres ...
JOIN_M = 1.0
#: ... and their directions there differ by less than this, radians.
JOIN_MAX_TURN_RAD = np.radians(60.0)
MARK_WIDTH_M = 0.15
DASH_M = (3.0, 9.0)
#: logs of one location whose extents come within this distance share a world.
AREA_LINK_M = 200.0


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that builds only numpy arrays and builtin containers and scalars.

    ``find_class`` is the one door through which a pickle reaches code (``__reduce__`` payloads name a
    callable by module and name); it answers only :data:`ALLOWED_GLOBALS` and raises
    :class:`pickle.UnpicklingError` naming anything else.
    """

    def find_class(self, module: str, name: str):  # noqa: D102 - see class docstring
        if module == "__builtin__":  # protocol 0-2 pickles name Python 2's module
            module = "builtins"
        if (module, name) not in ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(f"{module}.{name}")
        if module.startswith("numpy.core."):  # numpy >= 2 moved numpy.core to numpy._core
            module = "numpy._core." + module.removeprefix("numpy.core.")
        if module == "builtins":
            import builtins

            return getattr(builtins, name)
        return getattr(importlib.import_module(module), name)


def load_pickle(path: str | Path) -> object:
    """Read a pickle through :class:`RestrictedUnpickler`.

    Raises:
        InputFileError: the file is missing or unreadable, or the pickle names a class outside
            :data:`ALLOWED_GLOBALS` (the message names it; nothing of it has run).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return RestrictedUnpickler(fh).load()
    except FileNotFoundError as exc:
        raise InputFileError(p, "pickle not found") from exc
    except pickle.UnpicklingError as exc:
        msg = str(exc)
        if re.fullmatch(r"[\w.]+\.[\w]+", msg):
            raise InputFileError(
                p,
                f"refusing to unpickle {msg}: only numpy arrays and builtin containers are allowed "
                "(a pickle can run code when loaded)",
            ) from exc
        raise InputFileError(p, f"not a readable pickle ({msg})") from exc
    except (OSError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError, MemoryError) as exc:
        raise InputFileError(p, f"not a readable pickle ({type(exc).__name__}: {exc})") from exc


# ----------------------------------------------------------------------------------------------------------
# Reading (to plain arrays)


@dataclass
class ScenarioTrack:
    """One object track at the scenario's steps, map frame.

    Attributes:
        id: track id.
        type: ScenarioNet type (``VEHICLE``, ``PEDESTRIAN``, ...).
        xy_m: (N, 2) positions, metres (box centres, or the SDC's rear axle).
        yaw_rad: (N,) heading, radians CCW from the map's x axis.
        valid: (N,) bool.
        length_m: median box length over valid steps, metres (NaN when absent).
    """

    id: str
    type: str
    xy_m: FloatArray
    yaw_rad: FloatArray
    valid: npt.NDArray[np.bool_]
    length_m: float


@dataclass
class ScenarioMapData:
    """The map features of a scenario, map frame (metres).

    Attributes:
        lanes: lane id → centre line (M, 2) in the direction of travel.
        lane_polygons: lane id → surface polygon (M, 2), for the lanes that have one.
        road_lines: (type, polyline (M, 2)) of every ``ROAD_LINE_*`` feature.
        road_edges: polylines (M, 2) of every ``ROAD_EDGE_*`` feature.
        crosswalks: polygons (M, 2).
    """

    lanes: dict[str, FloatArray] = field(default_factory=dict)
    lane_polygons: dict[str, FloatArray] = field(default_factory=dict)
    road_lines: list[tuple[str, FloatArray]] = field(default_factory=list)
    road_edges: list[FloatArray] = field(default_factory=list)
    crosswalks: list[FloatArray] = field(default_factory=list)

    def all_points(self) -> FloatArray:
        pts = [*self.lanes.values(), *self.lane_polygons.values(), *(p for _, p in self.road_lines)]
        pts += [*self.road_edges, *self.crosswalks]
        return np.concatenate(pts) if pts else np.zeros((0, 2))


@dataclass
class Scenario:
    """One ScenarioNet scenario read into plain arrays.

    Attributes:
        id: scenario id (e.g. ``scene-0061``).
        path: the pickle.
        location: ``metadata.map`` (e.g. ``boston-seaport``), or ``unknown``.
        dataset: ``metadata.dataset`` (e.g. ``nuscenes``).
        t_s: (N,) timestamps from 0, seconds.
        sdc_id: id of the recording vehicle's track.
        tracks: every track.
        map: the map features.
    """

    id: str
    path: Path
    location: str
    dataset: str
    t_s: FloatArray
    sdc_id: str
    tracks: dict[str, ScenarioTrack]
    map: ScenarioMapData


def _polyline(value: object, path: Path, fid: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputFileError(path, f"map feature {fid}: malformed polyline ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise InputFileError(path, f"map feature {fid}: polyline has shape {arr.shape}, expected (M, 2) or (M, 3)")
    arr = arr[:, :2]
    if not np.all(np.isfinite(arr)):
        raise InputFileError(path, f"map feature {fid}: polyline holds NaN or infinite values")
    return arr


def _read_map(raw: dict, path: Path) -> ScenarioMapData:
    m = ScenarioMapData()
    for fid in sorted(raw, key=str):
        feat = raw[fid]
        if not isinstance(feat, dict):
            continue
        ftype = str(feat.get("type", "")).upper()
        fid = str(fid)
        if ftype.startswith("LANE"):
            if "polyline" in feat:
                line = _polyline(feat["polyline"], path, fid)
                if len(line) >= 2:
                    m.lanes[fid] = line
            if feat.get("polygon") is not None and len(feat["polygon"]) >= 3:
                m.lane_polygons[fid] = _polyline(feat["polygon"], path, fid)
        elif ftype.startswith("ROAD_LINE") and "polyline" in feat:
            m.road_lines.append((ftype, _polyline(feat["polyline"], path, fid)))
        elif ftype.startswith("ROAD_EDGE") and "polyline" in feat:
            m.road_edges.append(_polyline(feat["polyline"], path, fid))
        elif ftype == "CROSSWALK":
            poly = feat.get("polygon", feat.get("polyline"))
            if poly is not None and len(poly) >= 3:
                m.crosswalks.append(_polyline(poly, path, fid))
    return m


def _state(track: dict, key: str, n: int, tid: str, path: Path, width: int | None) -> np.ndarray:
    state = track.get("state")
    if not isinstance(state, dict) or key not in state:
        raise InputFileError(path, f"track {tid} lacks state.{key}")
    arr = np.asarray(state[key], dtype=np.float64)
    if arr.shape[0] != n or (width is not None and (arr.ndim != 2 or arr.shape[1] < width)):
        raise InputFileError(path, f"track {tid}: state.{key} has shape {arr.shape} for {n} steps")
    return arr


def read_scenario(path: str | Path) -> Scenario:
    """Read one ScenarioNet scenario pickle (safely, see :func:`load_pickle`) into plain arrays.

    Raises:
        InputFileError: a refused class, not a scenario dict, a track with NaN where valid, non-increasing
            timestamps, or malformed arrays; the message names the file.
    """
    p = Path(path)
    raw = load_pickle(p)
    if not isinstance(raw, dict) or not all(k in raw for k in ("tracks", "map_features", "metadata")):
        raise InputFileError(p, "not a ScenarioNet scenario (a dict with tracks, map_features and metadata)")
    meta = raw["metadata"] if isinstance(raw["metadata"], dict) else {}
    n = int(raw.get("length", 0) or 0)
    if "ts" in meta:
        t = np.asarray(meta["ts"], dtype=np.float64).reshape(-1)
    else:
        t = np.arange(n) * float(meta.get("sample_rate", 0.1))
    if n <= 0:
        n = len(t)
    if len(t) != n:
        raise InputFileError(p, f"metadata.ts has {len(t)} entries for a scenario of length {n}")
    if not np.all(np.isfinite(t)) or (n > 1 and np.any(np.diff(t) <= 0)):
        raise InputFileError(p, "metadata.ts holds NaN or non-increasing timestamps")
    sdc = str(meta.get("sdc_id", ""))
    tracks: dict[str, ScenarioTrack] = {}
    for tid in sorted(raw["tracks"], key=str):
        tr = raw["tracks"][tid]
        tid = str(tid)
        if not isinstance(tr, dict):
            raise InputFileError(p, f"track {tid} is not a dict")
        pos = _state(tr, "position", n, tid, p, 2)[:, :2]
        yaw = _state(tr, "heading", n, tid, p, None).reshape(n)
        valid = _state(tr, "valid", n, tid, p, None).reshape(n) > 0
        if np.any(~np.isfinite(pos[valid])) or np.any(~np.isfinite(yaw[valid])):
            raise InputFileError(p, f"track {tid} holds NaN or infinite positions or headings at valid steps")
        length = np.nan
        state = tr["state"]
        if "length" in state:
            lv = np.asarray(state["length"], dtype=np.float64).reshape(-1)
            if len(lv) == n and valid.any():
                lv = lv[valid]
                lv = lv[np.isfinite(lv) & (lv > 0)]
                length = float(np.median(lv)) if len(lv) else np.nan
        tracks[tid] = ScenarioTrack(tid, str(tr.get("type", "")).upper(), pos, yaw, valid, length)
    if sdc and sdc not in tracks:
        raise InputFileError(p, f"metadata.sdc_id {sdc!r} is not among the tracks")
    if not isinstance(raw["map_features"], dict):
        raise InputFileError(p, "map_features is not a dict")
    return Scenario(
        id=str(raw.get("id", meta.get("scenario_id", p.stem))),
        path=p,
        location=str(meta.get("map", "") or "unknown"),
        dataset=str(meta.get("dataset", "") or "unknown"),
        t_s=t - t[0] if n else t,
        sdc_id=sdc,
        tracks=tracks,
        map=_read_map(raw["map_features"], p),
    )


def find_scenarios(paths: list[str | Path]) -> list[Path]:
    """Scenario pickles at or under ``paths`` (files, or folders searched recursively; index files skipped).

    Raises:
        InputFileError: a path is missing, or no scenario pickle is found.
    """
    found: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise InputFileError(p, "ScenarioNet file or folder not found")
        if p.is_file():
            found.append(p)
        else:
            hits = sorted(q for q in p.rglob("*.pkl") if q.name not in INDEX_FILES)
            if not hits:
                raise InputFileError(p, "no ScenarioNet scenario pickles (*.pkl) in it or below it")
            found.extend(hits)
    return sorted(dict.fromkeys(found))


# ----------------------------------------------------------------------------------------------------------
# Drives


def rear_axle_xy(xy_m: FloatArray, yaw_rad: FloatArray, length_m: float) -> FloatArray:
    """Box centres (N, 2) → rear axles: ``REAR_AXLE_BACK_FRACTION · length_m`` back along the heading (N,).
    A NaN length leaves the centres as they are."""
    if not np.isfinite(length_m):
        return np.asarray(xy_m, dtype=np.float64).copy()
    back = REAR_AXLE_BACK_FRACTION * length_m
    return xy_m - back * np.column_stack([np.cos(yaw_rad), np.sin(yaw_rad)])


def _runs(valid: npt.NDArray[np.bool_]) -> list[slice]:
    """Maximal runs of True in ``valid`` (N,)."""
    v = np.concatenate([[False], valid, [False]]).astype(np.int8)
    d = np.diff(v)
    return [slice(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)]


def drive_tracks(sc: Scenario, agents: str, min_track_m: float) -> list[ScenarioTrack]:
    """The tracks of ``sc`` that become drives: the SDC first, then (``agents == "vehicles"``) every
    ``VEHICLE`` track whose valid path is at least ``min_track_m`` long."""
    out = []
    if sc.sdc_id:
        out.append(sc.tracks[sc.sdc_id])
    if agents == "vehicles":
        for tid, tr in sc.tracks.items():
            if tid == sc.sdc_id or tr.type != "VEHICLE":
                continue
            xy = tr.xy_m[tr.valid]
            if len(xy) >= 2 and float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) >= min_track_m:
                out.append(tr)
    return out


def _safe_id(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", s)


def make_drives(
    sc: Scenario,
    shift_xy_m: FloatArray,
    agents: str,
    min_track_m: float,
    rng: np.random.Generator,
    min_drive_s: float = 3.0,
) -> list[DriveLog]:
    """Drives of one scenario in the world's local frame (map frame minus ``shift_xy_m`` (2,))."""
    drives = []
    for tr in drive_tracks(sc, agents, min_track_m):
        is_sdc = tr.id == sc.sdc_id
        xy_all = tr.xy_m if is_sdc else rear_axle_xy(tr.xy_m, tr.yaw_rad, tr.length_m)
        name = f"{sc.path.name} track {tr.id}"
        parts = []
        for run in _runs(tr.valid):
            t, xy, yaw = sc.t_s[run], xy_all[run], tr.yaw_rad[run]
            parts += [(t[s], xy[s], yaw[s]) for s in split_at_jumps(t, xy, yaw, name)]
        parts = [q for q in parts if len(q[0]) >= 2]
        for k, (t_in, xy_in, yaw_in) in enumerate(parts):
            t, xy, yaw, speed = resample_track(t_in, xy_in, yaw_in)
            length = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
            if t[-1] < min_drive_s or (not is_sdc and length < min_track_m):
                continue
            xy = xy - shift_xy_m
            yaw = wrap_angle(yaw)
            gps_xy, gps_yaw = dynamics.gps_noise(xy, yaw, rng)
            who = "sdc" if is_sdc else tr.id[:12]
            did = _safe_id(f"{sc.id}_{who}" + (f"_p{k}" if len(parts) > 1 else ""))
            drives.append(DriveLog(did, t, xy, yaw, speed, gps_xy, gps_yaw, xy[-1].copy()))
    return drives


# ----------------------------------------------------------------------------------------------------------
# Map


def rasterise(m: ScenarioMapData, shift_xy_m: FloatArray, extra_points_local: FloatArray, resolution: float = 0.2):
    """The semantic map canvas (local frame = map frame − shift) of the features of ``m``."""
    lanes = {k: v - shift_xy_m for k, v in sorted(m.lanes.items())}
    polys = {k: v - shift_xy_m for k, v in sorted(m.lane_polygons.items())}
    lines = [(t, v - shift_xy_m) for t, v in m.road_lines]
    cw = [v - shift_xy_m for v in m.crosswalks]
    pts = [*lanes.values(), *polys.values(), *(v for _, v in lines), *cw, extra_points_local.reshape(-1, 2)]
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - 20.0, allp.max(axis=0) + 20.0
    canvas = MapCanvas(lo[0], lo[1], hi[0], hi[1], resolution)
    canvas.fill_polygons(list(polys.values()), classes.ROAD)
    for lid, line in lanes.items():
        if lid not in polys:
            canvas.draw_polyline(line, classes.ROAD, LANE_WIDTH_M)
    canvas.fill_polygons(cw, classes.CROSSWALK)
    for ltype, line in lines:
        canvas.draw_polyline(line, classes.LANE_MARKING, MARK_WIDTH_M, DASH_M if "BROKEN" in ltype else None)
    return canvas


def lane_successors(lanes: dict[str, FloatArray]) -> dict[str, list[str]]:
    """lane id → ids of the lanes that start within ``JOIN_M`` of its end, heading within ``JOIN_MAX_TURN_RAD``."""
    from scipy.spatial import cKDTree

    ids = sorted(lanes)
    if not ids:
        return {}
    starts = np.array([lanes[i][0] for i in ids])
    tree = cKDTree(starts)

    def heading(p: FloatArray, at_end: bool) -> float:
        d = p[-1] - p[-2] if at_end else p[1] - p[0]
        return float(np.arctan2(d[1], d[0]))

    succ: dict[str, list[str]] = {}
    for a in ids:
        end = lanes[a][-1]
        ha = heading(lanes[a], True)
        out = []
        for j in tree.query_ball_point(end, JOIN_M):
            b = ids[j]
            if b != a and abs(wrap_angle(heading(lanes[b], False) - ha)) < JOIN_MAX_TURN_RAD:
                out.append(b)
        succ[a] = sorted(out)
    return succ


def road_lines(m: ScenarioMapData, shift_xy_m: FloatArray) -> list:
    """Road lines for :func:`build_osm_xml`: one one-way line per lane centre line, joined at successors."""
    lanes = {k: v - shift_xy_m for k, v in m.lanes.items() if float(np.sum(np.hypot(*np.diff(v, axis=0).T))) > 0.1}
    return lane_graph_lines(lanes, lane_successors(lanes), dict.fromkeys(lanes, True))


# ----------------------------------------------------------------------------------------------------------
# Import


@dataclass
class ScenarioNetImportResult:
    name: str
    path: Path
    n_drives: int
    scenarios: list[str]


def group_areas(scenarios: list[Scenario]) -> list[tuple[str, list[Scenario]]]:
    """Scenarios grouped into worlds: by location, then by area (extents within ``AREA_LINK_M``, single
    linkage). Names: the location, or ``<location>-<k>`` (k = 1, 2, … west to east) for several areas."""
    out = []
    by_loc: dict[str, list[Scenario]] = {}
    for sc in scenarios:
        by_loc.setdefault(sc.location, []).append(sc)
    for loc, scs in sorted(by_loc.items()):
        boxes = []
        for sc in scs:
            pts = np.concatenate([sc.map.all_points(), *[t.xy_m[t.valid] for t in sc.tracks.values()]])
            boxes.append((pts.min(axis=0), pts.max(axis=0)))
        group = list(range(len(scs)))
        changed = True
        while changed:
            changed = False
            for i in range(len(scs)):
                for j in range(i + 1, len(scs)):
                    gap = np.maximum(boxes[i][0] - boxes[j][1], boxes[j][0] - boxes[i][1])
                    if group[i] != group[j] and np.all(gap < AREA_LINK_M):
                        old, new = max(group[i], group[j]), min(group[i], group[j])
                        group = [new if g == old else g for g in group]
                        changed = True
        members: dict[int, list[int]] = {}
        for i, g in enumerate(group):
            members.setdefault(g, []).append(i)
        ordered = sorted(members.values(), key=lambda idx: min(boxes[i][0][0] for i in idx))
        for k, idx in enumerate(ordered, start=1):
            out.append((loc if len(ordered) == 1 else f"{loc}-{k}", [scs[i] for i in idx]))
    return out


def import_scenarionet(
    paths: list[str | Path],
    out: str | Path,
    agents: str = "vehicles",
    min_track_m: float = 20.0,
    seed: int = 0,
    resolution_m_per_px: float = 0.2,
    progress: bool = True,
) -> list[ScenarioNetImportResult]:
    """Import ScenarioNet scenarios into one world per location area.

    A single world is written to ``out``; several to ``out/<location>`` (or ``out/<location>-<k>``).

    Args:
        paths: scenario pickles or folders holding them.
        out: output folder.
        agents: ``ego`` (the recording vehicle only) or ``vehicles`` (also every moving vehicle track).
        min_track_m: minimum path length of a non-ego track, metres.
        seed: seeds the GPS noise and the OSM offsets.
        resolution_m_per_px: semantic map resolution.
        progress: show a progress bar.
    """
    if agents not in ("ego", "vehicles"):
        raise TridentnetError(f"--agents must be 'ego' or 'vehicles', got {agents!r}")
    files = find_scenarios(list(paths))
    scenarios = []
    with tqdm(total=len(files), desc="scenarionet read", unit="scenario", file=sys.stderr, disable=not progress) as bar:
        for f in files:
            scenarios.append(read_scenario(f))
            bar.update(1)
    for sc in scenarios:
        if not sc.map.lanes:
            raise InputFileError(sc.path, "the scenario's map has no lanes")
        if not drive_tracks(sc, agents, min_track_m):
            raise InputFileError(sc.path, "no recording vehicle (metadata.sdc_id) and no vehicle track to drive")
    areas = group_areas(scenarios)
    out = Path(out)
    results = []
    for name, scs in areas:
        rng = np.random.default_rng([seed, *name.encode()])
        mdata = ScenarioMapData()
        for sc in scs:
            mdata.lanes.update({f"{sc.id}/{k}": v for k, v in sc.map.lanes.items()})
            mdata.lane_polygons.update({f"{sc.id}/{k}": v for k, v in sc.map.lane_polygons.items()})
            mdata.road_lines += sc.map.road_lines
            mdata.road_edges += sc.map.road_edges
            mdata.crosswalks += sc.map.crosswalks
        _dedupe_lanes(mdata)
        pts = np.concatenate([mdata.all_points(), *[t.xy_m[t.valid] for sc in scs for t in sc.tracks.values()]])
        shift = np.round(0.5 * (pts.min(axis=0) + pts.max(axis=0)), 1)
        location = scs[0].location
        if location in NUSCENES_MAP_ORIGINS:
            lat0, lon0 = NUSCENES_MAP_ORIGINS[location]
            lat, lon = LocalProjection(lat0, lon0).to_latlon(shift.reshape(1, 2))[0]
            georef = f"nuScenes map frame of {location}, tied to WGS84 by the devkit's map origin (approximate)"
        else:
            lat, lon = 0.0, 0.0
            georef = f"map frame of {location}; not georeferenced (lat/lon origin (0, 0) is nominal)"
        projection = LocalProjection(round(float(lat), 8), round(float(lon), 8))
        drives: list[DriveLog] = []
        for sc in scs:
            drives.extend(make_drives(sc, shift, agents, min_track_m, rng))
        if not drives:
            raise TridentnetError(f"{scs[0].path}: no track of the {name} scenarios is long enough for a drive")
        canvas = rasterise(mdata, shift, np.concatenate([d.xy_m for d in drives]), resolution_m_per_px)
        mapped = ["road"] + (["lane_marking"] if mdata.road_lines else []) + (["crosswalk"] if mdata.crosswalks else [])
        ids = ",".join(sorted(sc.id for sc in scs))
        manifest = WorldManifest(
            name=f"scenarionet-{_safe_id(name)}",
            source="scenarionet",
            origin_lat_deg=projection.origin_lat_deg,
            origin_lon_deg=projection.origin_lon_deg,
            classes_mapped=mapped,
            world_id=f"scenarionet-{_safe_id(name)}-{hashlib.sha256(ids.encode()).hexdigest()[:12]}",
            notes=(
                f"ScenarioNet scenarios ({', '.join(sorted({sc.dataset for sc in scs}))}). Local frame: {georef}, "
                f"shifted by {shift.tolist()} m. Sidewalk and vegetation are not in ScenarioNet maps and stay "
                "unknown. roads.osm: lane centre lines, coarsened and offset 0.5-3 m like real OSM."
            ),
            extra={
                "location": location,
                "map_frame_shift_m": shift.tolist(),
                "scenarios": [{"id": sc.id, "file": str(sc.path), "steps": len(sc.t_s)} for sc in scs],
                "agents": agents,
                "min_track_m": min_track_m,
                "seed": seed,
                "rear_axle_back_fraction": REAR_AXLE_BACK_FRACTION,
            },
        )
        world_dir = out if len(areas) == 1 else out / _safe_id(name)
        refuse_foreign_folder(world_dir, WORLD_FORMAT_NAME)
        osm_xml = build_osm_xml(road_lines(mdata, shift), projection, rng, source="tridentnet-scenarionet")
        write_world(world_dir, manifest, canvas.to_semantic_map(), drives, osm_xml)
        results.append(ScenarioNetImportResult(name, world_dir, len(drives), [sc.id for sc in scs]))
    return results


def _dedupe_lanes(m: ScenarioMapData) -> None:
    """Scenes of one area repeat the same lanes under the same ids: keep one copy of each."""
    seen: dict[str, str] = {}
    for key in sorted(m.lanes):
        raw_id = key.split("/", 1)[1]
        if raw_id in seen:
            m.lanes.pop(key)
            m.lane_polygons.pop(key, None)
        else:
            seen[raw_id] = key
