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

**World.** The scenarios of one location area become one world through the shared core of the recording
importers (:mod:`tridentnet.world.importers.recording`, which also states the rules for drives: parked vehicles
skipped, box centres moved to the rear axle, split at pose jumps, 10 Hz, GPS noise, destination = last pose).
nuScenes map frames are tied to WGS84 by a transverse Mercator on the devkit's map origins
(``NUSCENES_MAP_ORIGINS``, nuscenes-devkit issue 144), as the devkit itself does with a flat local frame: lat/lon
are approximate (metres), distances exact. Other locations are not georeferenced (the core's local frame).

**Drives.** ``--agents ego`` takes the recording vehicle (``metadata.sdc_id``, whose pose is already its rear
axle, as nuScenes' ego frame); ``vehicles`` (default) adds every ``VEHICLE`` track (car, truck or bus by its
dataset subtype) that moves at least ``--min-track-m``. A track's valid steps are cut into runs at invalid steps.

**Semantic map** (0.2 m/px): lane polygons → road, and every lane a ``LANE_WIDTH_M`` band along its centre line
(nuScenes lane connectors have no polygon); road lines (``ROAD_LINE_*``) → lane marking, broken lines dashed
(3 m / 9 m); crosswalk polygons → crosswalk when the scenarios hold any (else unknown); road edges draw nothing.
Sidewalk and vegetation are not in ScenarioNet maps and stay unknown. ``roads.osm`` comes from the lane centre
lines, successors joined where a lane starts within ``JOIN_M`` of another's end in about its direction.
"""

from __future__ import annotations

import importlib
import pickle
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.se2 import wrap_angle
from tridentnet.progress import progress as progress_bar
from tridentnet.world.importers.raster import offset_polyline
from tridentnet.world.importers.recording import (
    AgentTrack,
    MapLane,
    Recording,
    RecordingImportResult,
    RecordingMap,
    group_into_areas,
    safe_id,
    write_recording_world,
)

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
        subtype: the dataset's own type (``metadata.type``, e.g. ``vehicle.truck``), or "".
    """

    id: str
    type: str
    xy_m: FloatArray
    yaw_rad: FloatArray
    valid: npt.NDArray[np.bool_]
    length_m: float
    subtype: str = ""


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
        md = tr.get("metadata") if isinstance(tr.get("metadata"), dict) else {}
        tracks[tid] = ScenarioTrack(
            tid, str(tr.get("type", "")).upper(), pos, yaw, valid, length, str(md.get("type", "") or "")
        )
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
# Scenario → recording (the shared core of recording importers writes the world)


def agent_type(tr: ScenarioTrack) -> str:
    """The core's agent type of a ScenarioNet track: ``VEHICLE`` → car, truck or bus by its dataset subtype
    (nuScenes ``vehicle.truck``, ``vehicle.bus.rigid``, ...); pedestrians, cyclists and objects → other."""
    if tr.type != "VEHICLE":
        return "pedestrian" if tr.type == "PEDESTRIAN" else "other"
    sub = tr.subtype.lower()
    if "bus" in sub:
        return "bus"
    if "truck" in sub or "trailer" in sub or "construction" in sub:
        return "truck"
    return "car"


def _runs(valid: npt.NDArray[np.bool_]) -> list[slice]:
    """Maximal runs of True in ``valid`` (N,)."""
    v = np.concatenate([[False], valid, [False]]).astype(np.int8)
    d = np.diff(v)
    return [slice(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)]


def scenario_tracks(sc: Scenario) -> list[AgentTrack]:
    """The core's tracks of one scenario: one per run of valid steps (a track with gaps gives several, ``_r<k>``);
    the SDC is the ego and already its rear axle; ids are ``<scenario>_<track>`` (the SDC ``<scenario>_sdc``)."""
    out = []
    for tid, tr in sc.tracks.items():
        runs = [r for r in _runs(tr.valid) if r.stop - r.start >= 2]
        is_sdc = tid == sc.sdc_id
        for k, run in enumerate(runs):
            name = f"{sc.id}_{'sdc' if is_sdc else tid[:12]}" + (f"_r{k}" if len(runs) > 1 else "")
            out.append(
                AgentTrack(
                    track_id=name,
                    agent_type="car" if is_sdc else agent_type(tr),
                    t_s=sc.t_s[run].copy(),
                    xy_m=tr.xy_m[run].copy(),
                    yaw_rad=tr.yaw_rad[run].copy(),
                    length_m=None if not np.isfinite(tr.length_m) else tr.length_m,
                    is_ego=is_sdc,
                    rear_axle=is_sdc,
                    source_file=sc.path,
                )
            )
    return out


def scenario_map(m: ScenarioMapData) -> RecordingMap:
    """The core's map: lane surfaces from the lane polygons (as road areas) and, for every lane, a band
    ``LANE_WIDTH_M`` wide along its centre line (which paints road where a lane has no polygon, e.g. nuScenes
    lane connectors, and whose middle is the lane's centre line in ``roads.osm``), successors by
    :func:`lane_successors`; road lines as painted lines (broken → dashed); crosswalks when the scenarios hold
    any (else the class stays unknown)."""
    lanes = {}
    routed = {k: v for k, v in m.lanes.items() if float(np.sum(np.hypot(*np.diff(v, axis=0).T))) > 0.1}
    succ = lane_successors(routed)
    for lid, c in routed.items():
        half = 0.5 * LANE_WIDTH_M
        left, right = offset_polyline(c, half), offset_polyline(c, -half)
        lanes[lid] = MapLane(lid, left, right, "unknown", "unknown", successors=succ[lid])
    lines = [(xy, "dashed" if "BROKEN" in t else "solid", MARK_WIDTH_M) for t, xy in m.road_lines if len(xy) >= 2]
    return RecordingMap(
        lanes=lanes,
        road_areas_xy_m=list(m.lane_polygons.values()),
        crosswalks_xy_m=list(m.crosswalks) if m.crosswalks else None,
        extra_lines=lines,
        dash_m=DASH_M,
    )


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


# ----------------------------------------------------------------------------------------------------------
# Import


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
        ordered = group_into_areas(boxes, AREA_LINK_M)
        for k, idx in enumerate(ordered, start=1):
            out.append((loc if len(ordered) == 1 else f"{loc}-{k}", [scs[i] for i in idx]))
    return out


def area_crs(location: str) -> str | None:
    """A transverse Mercator CRS on the nuScenes devkit's map origin of ``location`` (None elsewhere): the
    devkit relates its map frame to WGS84 by such a flat local frame, so lat/lon are approximate (metres)."""
    if location not in NUSCENES_MAP_ORIGINS:
        return None
    lat, lon = NUSCENES_MAP_ORIGINS[location]
    return f"+proj=tmerc +lat_0={lat!r} +lon_0={lon!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"


def import_scenarionet(
    paths: list[str | Path],
    out: str | Path,
    agents: str = "vehicles",
    min_track_m: float = 20.0,
    seed: int = 0,
    resolution_m_per_px: float = 0.2,
    progress: bool = True,
) -> list[RecordingImportResult]:
    """Import ScenarioNet scenarios into one world per location area (through
    :func:`~tridentnet.world.importers.recording.write_recording_world`).

    A single world is written to ``out``; several to ``out/<location>`` (or ``out/<location>-<k>``).

    Args:
        paths: scenario pickles or folders holding them.
        out: output folder.
        agents: ``ego`` (the recording vehicle only) or ``vehicles`` (also every moving car/truck/bus track).
        min_track_m: minimum path length of a non-ego track, metres.
        seed: seeds the GPS noise and the OSM offsets.
        resolution_m_per_px: semantic map resolution.
        progress: show progress bars.
    """
    if agents not in ("ego", "vehicles"):
        raise TridentnetError(f"agents must be 'ego' or 'vehicles', got {agents!r}")
    files = find_scenarios(list(paths))
    scenarios = []
    with progress_bar(total=len(files), desc="scenarionet read", unit="scenario", disable=not progress) as bar:
        for f in files:
            scenarios.append(read_scenario(f))
            bar.update(1)
    for sc in scenarios:
        if not sc.map.lanes:
            raise InputFileError(sc.path, "the scenario's map has no lanes")
    areas = group_areas(scenarios)
    out = Path(out)
    results = []
    for name, scs in areas:
        mdata = ScenarioMapData()
        seen: set[str] = set()
        for sc in scs:  # scenes of one area repeat the same lanes under the same ids: keep one copy of each
            for k, v in sc.map.lanes.items():
                if k not in seen:
                    seen.add(k)
                    mdata.lanes[k] = v
                    if k in sc.map.lane_polygons:
                        mdata.lane_polygons[k] = sc.map.lane_polygons[k]
            mdata.road_lines += sc.map.road_lines
            mdata.road_edges += sc.map.road_edges
            mdata.crosswalks += sc.map.crosswalks
        crs = area_crs(scs[0].location)
        georef = (
            "nuScenes map frame, tied to WGS84 by a transverse Mercator on the devkit's map origin (approximate)"
            if crs
            else "not georeferenced"
        )
        rec = Recording(
            name=safe_id(name),
            source="scenarionet",
            files=[sc.path for sc in scs],
            map=scenario_map(mdata),
            tracks=[t for sc in scs for t in scenario_tracks(sc)],
            crs=crs,
            dt_s=float(np.median(np.diff(scs[0].t_s))) if len(scs[0].t_s) > 1 else None,
            notes=(
                f"ScenarioNet scenarios ({', '.join(sorted({sc.dataset for sc in scs}))}) at {scs[0].location}; "
                f"{georef}. Sidewalk and vegetation are not in ScenarioNet maps."
            ),
            extra={
                "location": scs[0].location,
                "scenarios": [{"id": sc.id, "file": str(sc.path), "steps": len(sc.t_s)} for sc in scs],
            },
        )
        world_dir = out if len(areas) == 1 else out / safe_id(name)
        results.append(write_recording_world(rec, world_dir, agents, min_track_m, seed, resolution_m_per_px, progress))
    return results
