"""CommonRoad scenarios (2020a XML, read with ``commonroad-io``) → tridentnet worlds, one per recording.

What is read:

- **lanelets** → :class:`~tridentnet.world.importers.recording.MapLane`: left/right bounds, successors,
  left/right adjacency and its driving direction, line markings (``solid``, ``dashed``, their doubles and broad
  variants; ``no_marking`` and curbs are "no paint", ``unknown`` stays unknown), lanelet types (crosswalk and
  sidewalk lanelets paint those classes; intersection lanelets get no lane-change connectors) and road users
  (a lanelet only for bicycles or pedestrians is road surface but not in the road graph; one whose ``userBidirectional``
  holds a vehicle type is two-way); **stop lines** → lane marking. CommonRoad has no vegetation layer, and no
  sidewalk or crosswalk unless lanelets are typed so: those classes stay unknown;
- **dynamic obstacles** → tracks: the initial state and the trajectory's states (position, orientation,
  velocity), the rectangle's length and width; types car/taxi/priority vehicle → car, truck, bus, and the
  others by name (only car/truck/bus become drives);
- **the location's** ``<geoReference>`` (a PROJ string, e.g. MONA's ``+proj=tmerc``) gives true lat/lon; its
  vertical parts (``+geoidgrids``) are dropped. Without one, the world keeps the scenario's x/y as its local
  frame (stated in the manifest). An ``additionalTransformation`` other than the identity is refused.

**Recordings and windows.** Files named ``<recording>_<first>_T-<last>`` (``.xml`` or ``.cr.xml``) are windows of
one recording; window k starts at step ``first`` (0 for ``first`` = 1), so its times are ``(first + step) × dt``.
A track that ends at the last step of a window continues in the next one when a track that starts there lines up
with it: it starts at most one step later, within ``1 m + 1.5 × speed × dt`` of where it ended, of the same
type, with the same obstacle id where the ids run on across windows (MONA and SinD keep them). One world is
written per recording.

**Time step.** The declared ``timeStepSize`` is checked against the data: the median ratio of the
finite-difference speed (position steps / declared step) to the stored velocity, over states moving faster than
1 m/s. A ratio off 1 by more than 20 % means the step is wrong (SinD declares 0.1 s, its data fit 0.5 s): a
warning names the file and both values, and the measured step is used (snapped to a whole multiple of the
declared one when within 0.1 of it). ``dt_s`` overrides both.
"""

from __future__ import annotations

import logging
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Transformer

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.progress import progress as progress_bar
from tridentnet.world.importers.lanelet2 import load_lanelet2, to_recording_map, utm_origin_xy_from_latlon
from tridentnet.world.importers.recording import (
    AgentTrack,
    MapLane,
    Recording,
    RecordingImportResult,
    RecordingMap,
    horizontal_crs,
    write_recording_world,
)

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

WINDOW_RE = re.compile(r"^(?P<rec>.+)_(?P<first>\d+)_T-(?P<last>\d+)$")
MARKS = {
    "SOLID": "solid",
    "DASHED": "dashed",
    "SOLID_SOLID": "solid_solid",
    "DASHED_DASHED": "dashed_dashed",
    "SOLID_DASHED": "solid_dashed",
    "DASHED_SOLID": "dashed_solid",
    "BROAD_SOLID": "broad_solid",
    "BROAD_DASHED": "broad_dashed",
    "NO_MARKING": "none",
    "CURB": "none",
    "LOWERED_CURB": "none",
    "UNKNOWN": "unknown",
}
AGENT_TYPES = {"CAR": "car", "TAXI": "car", "PRIORITY_VEHICLE": "car", "TRUCK": "truck", "BUS": "bus"}
VEHICLE_USERS = {"VEHICLE", "CAR", "TRUCK", "BUS", "TAXI"}
#: A declared time step is wrong when the data's speed ratio is off 1 by more than this.
DT_TOLERANCE = 0.2


@dataclass
class CommonRoadWindow:
    """One file: its recording, window start (steps), declared step, lanes, tracks (times in steps)."""

    path: Path
    recording: str
    first_step: int
    declared_dt_s: float
    crs: str | None
    lanes: dict[str, MapLane]
    stop_lines: list[FloatArray]
    # obstacle id → (agent type, steps (N,), xy (N, 2), yaw (N,), speed (N,), length, width)
    obstacles: dict[str, tuple[str, npt.NDArray[np.int64], FloatArray, FloatArray, FloatArray, float, float]]
    last_step: int


def _enum_name(v: object) -> str:
    return str(getattr(v, "name", v)).upper()


def read_window(path: Path) -> CommonRoadWindow:
    """Read one CommonRoad file with ``commonroad-io``.

    Raises:
        InputFileError: unreadable, not CommonRoad, or an unsupported geo transformation.
    """
    from commonroad.common.file_reader import CommonRoadFileReader

    level = logging.getLogger("commonroad").level
    logging.getLogger("commonroad").setLevel(logging.ERROR)  # deprecation notes of 2020a files, per lanelet
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module="commonroad")  # e.g. "Not a valid scenario ID" of a user's file
            scenario, _ = CommonRoadFileReader(str(path)).open()
    except Exception as exc:  # the reader raises whatever its XML walk hits
        raise InputFileError(path, f"not a readable CommonRoad scenario ({type(exc).__name__}: {exc})") from exc
    finally:
        logging.getLogger("commonroad").setLevel(level)
    stem = path.name.removesuffix(".xml").removesuffix(".cr")
    m = WINDOW_RE.match(stem)
    recording, first = (m.group("rec"), int(m.group("first"))) if m else (stem, 0)
    first_step = 0 if first == 1 else first
    net = scenario.lanelet_network
    crs = None
    loc = getattr(net, "location", None) or getattr(scenario, "location", None)
    geo = getattr(loc, "geo_transformation", None)
    if geo is not None and geo.geo_reference:
        crs = str(geo.geo_reference).strip()
        if crs in ("", "0") or crs.startswith("+proj=utm +zone=0"):
            crs = None
        tx = float(geo.x_translation or 0.0)
        ty = float(geo.y_translation or 0.0)
        rot = float(geo.z_rotation or 0.0)
        scale = float(geo.scaling if geo.scaling is not None else 1.0)
        if crs is not None and (abs(tx) > 1e-9 or abs(ty) > 1e-9 or abs(rot) > 1e-12 or abs(scale - 1.0) > 1e-12):
            raise InputFileError(
                path, "unsupported additionalTransformation (translation/rotation/scaling) of the geoReference"
            )
    lanes: dict[str, MapLane] = {}
    for ll in net.lanelets:
        types = {_enum_name(t) for t in (ll.lanelet_type or ())}
        users = {_enum_name(u) for u in (ll.user_one_way or set()) | (ll.user_bidirectional or set())}
        if "CROSSWALK" in types:
            surface = "crosswalk"
        elif "SIDEWALK" in types:
            surface = "sidewalk"
        elif users and not users & (VEHICLE_USERS | {"PRIORITY_VEHICLE", "MOTORCYCLE"}):
            surface = "paved"  # bicycles / pedestrians only: road surface, not routed
        else:
            surface = "road"
        lane = MapLane(
            id=str(ll.lanelet_id),
            left_xy_m=np.asarray(ll.left_vertices, dtype=np.float64)[:, :2],
            right_xy_m=np.asarray(ll.right_vertices, dtype=np.float64)[:, :2],
            left_mark=MARKS.get(_enum_name(ll.line_marking_left_vertices), "unknown"),
            right_mark=MARKS.get(_enum_name(ll.line_marking_right_vertices), "unknown"),
            successors=[str(s) for s in ll.successor or ()],
            left_neighbor=None if ll.adj_left is None else str(ll.adj_left),
            left_same_direction=bool(ll.adj_left_same_direction),
            right_neighbor=None if ll.adj_right is None else str(ll.adj_right),
            right_same_direction=bool(ll.adj_right_same_direction),
            surface=surface,
            is_intersection="INTERSECTION" in types,
            one_way=not ({_enum_name(u) for u in ll.user_bidirectional or set()} & VEHICLE_USERS),
        )
        lanes[lane.id] = lane
    stop_lines = []
    for sl in getattr(net, "stop_lines", None) or []:
        if getattr(sl, "start", None) is not None and getattr(sl, "end", None) is not None:
            stop_lines.append(np.vstack([np.asarray(sl.start)[:2], np.asarray(sl.end)[:2]]).astype(np.float64))
    obstacles = {}
    last = 0
    for ob in scenario.dynamic_obstacles:
        states = [ob.initial_state]
        traj = getattr(getattr(ob, "prediction", None), "trajectory", None)
        if traj is not None:
            states += list(traj.state_list)
        try:
            steps = np.array([int(s.time_step) for s in states], dtype=np.int64)
            xy = np.array([np.asarray(s.position, dtype=np.float64)[:2] for s in states]).reshape(-1, 2)
            yaw = np.array([float(s.orientation) for s in states], dtype=np.float64)
            speed = np.array([abs(float(getattr(s, "velocity", np.nan) or 0.0)) for s in states], dtype=np.float64)
        except (AttributeError, TypeError, ValueError) as exc:
            raise InputFileError(path, f"obstacle {ob.obstacle_id}: a state lacks position or heading ({exc})") from exc
        shape = ob.obstacle_shape
        length = float(getattr(shape, "length", np.nan))
        width = float(getattr(shape, "width", np.nan))
        obstacles[str(ob.obstacle_id)] = (
            AGENT_TYPES.get(_enum_name(ob.obstacle_type), _enum_name(ob.obstacle_type).lower()),
            steps,
            xy,
            yaw,
            speed,
            length,
            width,
        )
        last = max(last, int(steps.max()))
    return CommonRoadWindow(path, recording, first_step, float(scenario.dt), crs, lanes, stop_lines, obstacles, last)


def speed_ratio(w: CommonRoadWindow) -> float | None:
    """Median of (finite-difference speed with the declared step) / (stored speed) over states moving faster than
    1 m/s and consecutive in steps; None when there are too few such states (fewer than 10)."""
    ratios = []
    for _, steps, xy, _, speed, _, _ in w.obstacles.values():
        if len(steps) < 2:
            continue
        ok = np.diff(steps) == 1
        fd = np.hypot(*np.diff(xy, axis=0).T) / w.declared_dt_s
        v = 0.5 * (speed[1:] + speed[:-1])
        sel = ok & (v > 1.0) & np.isfinite(v) & np.isfinite(fd)
        ratios.append(fd[sel] / v[sel])
    r = np.concatenate(ratios) if ratios else np.zeros(0)
    return float(np.median(r)) if len(r) >= 10 else None


def measured_dt_s(declared_dt_s: float, ratio: float) -> float:
    """The time step the data fit: declared × ratio, snapped to a whole multiple of the declared step when
    within 0.1 of one."""
    k = round(ratio)
    if k >= 1 and abs(ratio - k) <= 0.1:
        return round(declared_dt_s * k, 9)
    return round(declared_dt_s * ratio, 4)


def find_files(paths: list[str | Path]) -> list[Path]:
    """The CommonRoad files named, or found (``*.xml``, recursively) in the folders named, sorted."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise InputFileError(p, "CommonRoad file or folder not found")
        if p.is_dir():
            found = sorted(q for q in p.rglob("*.xml") if q.is_file())
            if not found:
                raise InputFileError(p, "no CommonRoad .xml files in this folder")
            out += found
        else:
            out.append(p)
    return sorted(set(out))


def _stitch(windows: list[CommonRoadWindow], dt_s: float) -> tuple[list[AgentTrack], int]:
    """Tracks of one recording's windows (sorted by start), stitched across borders; returns them and the number
    of joins made."""
    tracks: list[dict] = []
    used_ids: set[str] = set()
    open_ends: dict[str, dict] = {}  # obstacle id → track dict that ended at the previous window's last step
    joins = 0
    prev: CommonRoadWindow | None = None
    for w in windows:
        consecutive = prev is not None and 0 <= w.first_step - (prev.first_step + prev.last_step) <= 1
        starters = {oid: ob for oid, ob in w.obstacles.items() if ob[1][0] == 0}
        claimed: set[str] = set()
        cont: dict[str, dict] = {}
        if consecutive:
            for oid, tr in open_ends.items():
                cand = [oid] if oid in starters else []
                cand += sorted(k for k in starters if k != oid and starters[k][0] == tr["type"])
                for k in cand:
                    if k in claimed:
                        continue
                    ob = starters[k]
                    gap_s = (w.first_step + ob[1][0]) * dt_s - tr["t"][-1]
                    tol = 1.0 + 1.5 * max(tr["speed"][-1], ob[4][0], 0.0) * max(dt_s, 1e-3)
                    if -1e-6 <= gap_s <= dt_s + 1e-6 and np.hypot(*(ob[2][0] - tr["xy"][-1])) <= tol:
                        claimed.add(k)
                        cont[k] = tr
                        break
                    if k == oid:
                        break  # the same id does not line up: do not pair it with another track
        new_open: dict[str, dict] = {}
        for oid, (atype, steps, xy, yaw, speed, length, width) in sorted(w.obstacles.items()):
            t = (w.first_step + steps) * dt_s
            if oid in cont:
                tr = cont[oid]
                keep = t > tr["t"][-1] + 1e-6  # an overlapping border state is kept once
                tr["t"] = np.concatenate([tr["t"], t[keep]])
                tr["xy"] = np.vstack([tr["xy"], xy[keep]])
                tr["yaw"] = np.concatenate([tr["yaw"], yaw[keep]])
                tr["speed"] = np.concatenate([tr["speed"], speed[keep]])
                joins += 1
            else:
                tr = {
                    "id": oid if oid not in used_ids else f"{oid}w{w.first_step}",
                    "type": atype,
                    "t": t,
                    "xy": xy,
                    "yaw": yaw,
                    "speed": speed,
                    "length": length,
                    "width": width,
                    "file": w.path,
                }
                tracks.append(tr)
                used_ids.add(tr["id"])
            if steps[-1] == w.last_step:
                new_open[oid] = tr
        open_ends = new_open
        prev = w
    out = [
        AgentTrack(
            track_id=tr["id"],
            agent_type=tr["type"],
            t_s=tr["t"],
            xy_m=tr["xy"],
            yaw_rad=np.unwrap(tr["yaw"]),
            length_m=None if not np.isfinite(tr["length"]) else tr["length"],
            width_m=None if not np.isfinite(tr["width"]) else tr["width"],
            source_file=tr["file"],
        )
        for tr in tracks
    ]
    return out, joins


def read_recordings(paths: list[str | Path], dt_s: float | None = None, progress: bool = True) -> list[Recording]:
    """Read CommonRoad files/folders into one :class:`Recording` per recording (see the module docstring).

    Args:
        paths: files or folders.
        dt_s: the time step to use (seconds), overriding the declared and the measured one.
        progress: show a progress bar.
    """
    if dt_s is not None and not (np.isfinite(dt_s) and dt_s > 0):
        raise TridentnetError(f"the time step must be a positive number of seconds, got {dt_s}")
    files = find_files(paths)
    with progress_bar(files, desc="commonroad read", unit="file", disable=not progress) as bar:
        windows = [read_window(p) for p in bar]  # (the bar ends its line before an error is printed)
    by_rec: dict[str, list[CommonRoadWindow]] = {}
    for w in windows:
        by_rec.setdefault(w.recording, []).append(w)
    out = []
    for name, ws in sorted(by_rec.items()):
        ws.sort(key=lambda w: w.first_step)
        crs = {w.crs for w in ws}
        if len(crs) > 1:
            raise InputFileError(ws[0].path, f"windows of recording {name} disagree on the geoReference")
        declared = {w.declared_dt_s for w in ws}
        if len(declared) > 1:
            raise InputFileError(ws[0].path, f"windows of recording {name} declare time steps {sorted(declared)}")
        decl = declared.pop()
        ratios = [r for r in (speed_ratio(w) for w in ws) if r is not None]
        ratio = float(np.median(ratios)) if ratios else None
        measured = measured_dt_s(decl, ratio) if ratio is not None else None
        mismatch = ratio is not None and abs(ratio - 1.0) > DT_TOLERANCE
        if dt_s is not None:
            used, why = float(dt_s), "given"
        elif mismatch:
            used, why = float(measured), "measured"
            log.warning(
                "%s: declares timeStepSize %g s but its positions and stored velocities fit %g s (finite-difference "
                "speed / stored speed = %.2f, over the %d window(s) of %s); using %g s (a time step given to the "
                "import overrides it)",
                ws[0].path,
                decl,
                measured,
                ratio,
                len(ws),
                name,
                measured,
            )
        else:
            used, why = decl, "declared"
        lanes: dict[str, MapLane] = {}
        stop_lines: list[FloatArray] = []
        for w in ws:
            for k, ln in w.lanes.items():
                lanes.setdefault(k, ln)
            if not stop_lines:
                stop_lines = w.stop_lines
        if not lanes:
            raise InputFileError(ws[0].path, "no lanelets in the scenario")
        tracks, joins = _stitch(ws, used)
        rmap = RecordingMap(lanes=lanes, extra_lines=[(xy, "solid", 0.3) for xy in stop_lines])
        out.append(
            Recording(
                name=name,
                source="commonroad",
                files=[w.path for w in ws],
                map=rmap,
                tracks=tracks,
                crs=next(iter(crs)),
                dt_s=used,
                notes=f"CommonRoad recording {name} ({len(ws)} window(s)).",
                extra={
                    "dt_declared_s": decl,
                    "dt_measured_s": measured,
                    "dt_speed_ratio": ratio,
                    "dt_from": why,
                    "windows": len(ws),
                    "stitched_joins": joins,
                },
            )
        )
    return out


def lanelet2_map_for(rec: Recording, path: Path) -> RecordingMap:
    """A Lanelet2 map of the recording's place in its source frame: through the recording's CRS when it is
    georeferenced, else as a local map (Lanelet2 ``UtmProjector`` at (0, 0), as SinD's map is stored)."""
    if rec.crs is None:
        to_xy = utm_origin_xy_from_latlon
    else:
        tf = Transformer.from_crs("EPSG:4326", CRS.from_user_input(horizontal_crs(rec.crs)), always_xy=True)

        def to_xy(lat: FloatArray, lon: FloatArray) -> FloatArray:
            x, y = tf.transform(lon, lat)
            return np.column_stack([x, y])

    return to_recording_map(load_lanelet2(path, to_xy))


def import_commonroad(
    paths: list[str | Path],
    out: str | Path,
    agents: str = "vehicles",
    min_track_m: float = 20.0,
    dt_s: float | None = None,
    seed: int = 0,
    lanelet2_map: str | Path | None = None,
    progress: bool = True,
) -> list[RecordingImportResult]:
    """Import CommonRoad files/folders: one world per recording, at ``out`` (one) or ``out/<recording>``.

    ``lanelet2_map``: a Lanelet2 map of the same place to use instead of the scenarios' lanelet networks (e.g.
    SinD's own map, which has crosswalks, zebra and painted lines; read by :func:`lanelet2_map_for`).
    """
    recs = read_recordings(paths, dt_s, progress)
    if lanelet2_map is not None:
        for rec in recs:
            rec.map = lanelet2_map_for(rec, Path(lanelet2_map))
            rec.map_file = Path(lanelet2_map)
            rec.extra["lanelet2_map"] = str(lanelet2_map)
    results = []
    for rec in recs:
        world_dir = Path(out) if len(recs) == 1 else Path(out) / rec.name
        results.append(write_recording_world(rec, world_dir, agents, min_track_m, seed, progress=progress))
    return results
