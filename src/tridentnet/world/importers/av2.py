"""Argoverse 2 → tridentnet world: sensor logs or motion-forecasting scenarios with their vector maps.

Inputs (``PATH``):

- a sensor log folder: ``city_SE3_egovehicle.feather`` + ``map/log_map_archive_*____<CITY>_city_*.json``;
- a motion-forecasting scenario folder: ``scenario_<id>.parquet`` + ``log_map_archive_<id>.json``;
- a folder holding any number of either (searched recursively): one world per city, every log a drive source.

Frames. The AV2 city frame is metric: UTM (WGS84, the city's zone) minus the UTM coordinates of the city's
origin (``CITY_ORIGINS``). The world's local frame is tridentnet's transverse Mercator around a point at the
centre of the data, so city xy → UTM → lat/lon → local is applied point by point (pyproj), and yaw is turned by
the UTM grid convergence (a constant rotation across a log's few hundred metres; its scale error 3e-4 and
rotation ~0.65° at PIT are thereby removed). The lat/lon written in ``roads.osm`` are true WGS84, so a user's
real OSM extract (``--osm``) lies where the roads are.

The ego-vehicle frame of AV2 has its origin at the rear axle, as tridentnet's drives do. Other vehicles' tracks
(scenario ``--tracks all``) are box centres (about 1.4 m ahead of the rear axle): they are used as they are.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pyproj import Transformer

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.polyline import polyline_length_m
from tridentnet.geometry.projection import LocalProjection
from tridentnet.io import atomic_write_bytes
from tridentnet.progress import progress as progress_bar
from tridentnet.scene import classes
from tridentnet.world.format import FORMAT_NAME as WORLD_FORMAT_NAME
from tridentnet.world.format import DriveLog, WorldManifest, refuse_foreign_folder, write_world
from tridentnet.world.importers.osm_export import build_osm_xml, centre_line, lane_graph_lines
from tridentnet.world.importers.raster import MapCanvas, offset_polyline
from tridentnet.world.importers.recording import AgentTrack, group_into_areas, track_to_drives

FloatArray = npt.NDArray[np.float64]

#: city → (origin latitude, origin longitude, UTM zone (north)), as the AV2 tools relate the city frame to UTM.
CITY_ORIGINS: dict[str, tuple[float, float, int]] = {
    "ATX": (30.27464237939507, -97.7404457407424, 14),
    "DTW": (42.29993066912924, -83.17555750783717, 17),
    "MIA": (25.77452579915163, -80.19656914449405, 17),
    "PAO": (37.416065, -122.13571963362166, 10),
    "PIT": (40.44177902989321, -80.01294377242584, 17),
    "WDC": (38.889377, -77.0355047439081, 18),
}

#: The ``city`` column of a motion-forecasting parquet spells the city in full, in lower case (the sensor logs'
#: map file names use the codes above). Dearborn is the Detroit-area city the ``DTW`` logs were recorded in.
CITY_CODE_FROM_NAME: dict[str, str] = {
    "austin": "ATX",
    "dearborn": "DTW",
    "miami": "MIA",
    "palo-alto": "PAO",
    "pittsburgh": "PIT",
    "washington-dc": "WDC",
}


def city_code(name: str) -> str | None:
    """The AV2 city code (``PIT``) of a city as the data names it: a code or a forecasting full name
    (``pittsburgh``, any case); None when it is neither."""
    if name.upper() in CITY_ORIGINS:
        return name.upper()
    return CITY_CODE_FROM_NAME.get(name.strip().lower())


SENSOR_POSES = "city_SE3_egovehicle.feather"
POSE_COLUMNS = ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")
SCENARIO_COLUMNS = (
    "track_id",
    "object_type",
    "timestep",
    "position_x",
    "position_y",
    "heading",
    "velocity_x",
    "velocity_y",
)
#: object types of a forecasting scenario that may serve as ego drives with ``--tracks all``.
VEHICLE_TYPES = ("vehicle", "bus")
#: Lane types that go into the road graph (BIKE lanes do not).
ROAD_LANE_TYPES = ("VEHICLE", "BUS")

# Painted lines: width and US dash pattern (3 m dash, 9 m gap).
MARK_WIDTH_M = 0.2
DASH_M = (3.0, 9.0)
DOUBLE_OFFSET_M = 0.2

CLASSES_MAPPED = ["road", "lane_marking", "crosswalk"]


# ----------------------------------------------------------------------------------------------------------
# Reading


@dataclass
class Av2Lane:
    """A lane segment; boundaries (M, 2) in the city frame, metres, in the lane's direction."""

    id: str
    left_city: FloatArray
    right_city: FloatArray
    left_mark: str
    right_mark: str
    lane_type: str
    is_intersection: bool
    successors: list[str]
    left_neighbor_id: str | None
    right_neighbor_id: str | None


@dataclass
class Av2Map:
    """The vector map of one log, city frame (metres)."""

    drivable_areas_city: dict[str, FloatArray] = field(default_factory=dict)  # id → (M, 2) polygon
    lanes: dict[str, Av2Lane] = field(default_factory=dict)
    crossings_city: dict[str, FloatArray] = field(default_factory=dict)  # id → (4, 2) polygon

    def merge(self, other: Av2Map) -> None:
        self.drivable_areas_city.update(other.drivable_areas_city)
        self.lanes.update(other.lanes)
        self.crossings_city.update(other.crossings_city)

    def all_points_city(self) -> FloatArray:
        pts = list(self.drivable_areas_city.values()) + list(self.crossings_city.values())
        pts += [p for ln in self.lanes.values() for p in (ln.left_city, ln.right_city)]
        return np.concatenate(pts) if pts else np.zeros((0, 2))


@dataclass
class Av2Track:
    """A trajectory in the city frame at its source rate: t_s (N,) s, xy_city (N, 2) m, yaw_city (N,) rad."""

    name: str
    t_s: FloatArray
    xy_city: FloatArray
    yaw_city: FloatArray


@dataclass
class Av2Log:
    """One sensor log or scenario: its map file, city and the tracks that may become drives."""

    log_id: str
    kind: str  # "sensor" or "scenario"
    folder: Path
    map_path: Path
    city: str
    tracks: list[Av2Track]


def _xy(points: list[dict], where: Path) -> FloatArray:
    try:
        xy = np.array([[float(p["x"]), float(p["y"])] for p in points], dtype=np.float64).reshape(-1, 2)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(where, f"malformed point list in the vector map ({exc})") from exc
    _check_city_xy(xy, where, "vector map point")
    return xy


#: the largest |x| or |y| of an AV2 city-frame coordinate we accept, metres (city frames span tens of km).
MAX_CITY_M = 1_000_000.0


def _check_city_xy(xy: FloatArray, where: Path, what: str, *extra: FloatArray) -> None:
    """Refuse NaN, infinite or absurd (> 1000 km) city-frame values in ``xy`` (N, 2) and ``extra`` (N,)."""
    bad = ~(np.abs(xy) <= MAX_CITY_M).all(axis=1)
    for e in extra:
        bad |= ~np.isfinite(e)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputFileError(
            where, f"{what} {i}: ({xy[i, 0]:.6g}, {xy[i, 1]:.6g}) m is NaN, infinite or over {MAX_CITY_M:g} m"
        )


def read_map(path: Path) -> Av2Map:
    """Read a ``log_map_archive_*.json`` vector map (city frame)."""
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not a readable JSON vector map ({exc})") from exc
    if not isinstance(raw, dict) or "lane_segments" not in raw:
        raise InputFileError(path, "not an AV2 vector map (no 'lane_segments')")
    m = Av2Map()
    for key, da in (raw.get("drivable_areas") or {}).items():
        poly = _xy(da.get("area_boundary", []), path)
        if len(poly) >= 3:
            m.drivable_areas_city[str(key)] = poly
    if not m.drivable_areas_city:
        raise InputFileError(path, "vector map has no drivable areas")
    for key, ls in raw["lane_segments"].items():
        try:
            m.lanes[str(key)] = Av2Lane(
                id=str(key),
                left_city=_xy(ls["left_lane_boundary"], path),
                right_city=_xy(ls["right_lane_boundary"], path),
                left_mark=str(ls.get("left_lane_mark_type", "UNKNOWN")),
                right_mark=str(ls.get("right_lane_mark_type", "UNKNOWN")),
                lane_type=str(ls.get("lane_type", "VEHICLE")),
                is_intersection=bool(ls.get("is_intersection", False)),
                successors=[str(s) for s in ls.get("successors", [])],
                left_neighbor_id=None if ls.get("left_neighbor_id") is None else str(ls["left_neighbor_id"]),
                right_neighbor_id=None if ls.get("right_neighbor_id") is None else str(ls["right_neighbor_id"]),
            )
        except KeyError as exc:
            raise InputFileError(path, f"lane segment {key} lacks {exc}") from exc
    for key, pc in (raw.get("pedestrian_crossings") or {}).items():
        e1, e2 = _xy(pc.get("edge1", []), path), _xy(pc.get("edge2", []), path)
        if len(e1) == 2 and len(e2) == 2:
            m.crossings_city[str(key)] = np.vstack([e1[0], e1[1], e2[1], e2[0]])
    return m


def _city_from_map_name(path: Path) -> str | None:
    match = re.search(r"____([A-Z]{3})_city_", path.name)
    return match.group(1) if match else None


def yaw_from_quaternion(qw: FloatArray, qx: FloatArray, qy: FloatArray, qz: FloatArray) -> FloatArray:
    """Yaw (rotation about z, radians) of unit quaternions (scalar first), ZYX convention."""
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _read_sensor_log(folder: Path) -> Av2Log:
    import pyarrow.feather as feather

    pose_path = folder / SENSOR_POSES
    maps = sorted((folder / "map").glob("log_map_archive_*.json"))
    if not maps:
        raise InputFileError(
            folder, f"AV2 sensor log without a vector map (no map/log_map_archive_*.json beside {SENSOR_POSES})"
        )
    city = _city_from_map_name(maps[0])
    if city is None:
        raise InputFileError(maps[0], "cannot tell the city from the map's name (expected ____<CITY>_city_)")
    try:
        table = feather.read_table(pose_path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise InputFileError(pose_path, f"not a readable feather file ({exc})") from exc
    missing = [c for c in POSE_COLUMNS if c not in table.column_names]
    if missing:
        raise InputFileError(pose_path, f"missing columns {', '.join(missing)}")
    col = {
        c: np.asarray(table.column(c).to_numpy(), dtype=np.float64 if c != "timestamp_ns" else np.int64)
        for c in POSE_COLUMNS
    }
    order = np.argsort(col["timestamp_ns"], kind="stable")
    ts = col["timestamp_ns"][order]
    t_s = (ts - ts[0]).astype(np.float64) * 1e-9
    xy = np.column_stack([col["tx_m"][order], col["ty_m"][order]])
    quat = [col[c][order] for c in ("qw", "qx", "qy", "qz")]
    _check_city_xy(xy, pose_path, "pose (sorted by time)", *quat)
    yaw = yaw_from_quaternion(*quat)
    return Av2Log(folder.name, "sensor", folder, maps[0], city, [Av2Track("AV", t_s, xy, yaw)])


def _read_scenario(folder: Path, parquet_path: Path, tracks: str, min_track_m: float) -> Av2Log:
    import pyarrow.parquet as pq

    maps = sorted(folder.glob("log_map_archive_*.json"))
    if not maps:
        raise InputFileError(
            folder, f"AV2 scenario without a vector map (no log_map_archive_*.json beside {parquet_path.name})"
        )
    try:
        table = pq.read_table(parquet_path)
    except Exception as exc:
        raise InputFileError(parquet_path, f"not a readable parquet file ({exc})") from exc
    missing = [c for c in (*SCENARIO_COLUMNS, "city") if c not in table.column_names]
    if missing:
        raise InputFileError(parquet_path, f"missing columns {', '.join(missing)}")
    cities = set(table.column("city").to_pylist())
    if len(cities) != 1:
        raise InputFileError(parquet_path, f"expected one city, found {sorted(map(str, cities))}")
    city_name = str(cities.pop())
    city = city_code(city_name)
    if city is None:
        known = ", ".join([*CITY_CODE_FROM_NAME, *CITY_ORIGINS])
        raise InputFileError(parquet_path, f"unknown AV2 city {city_name!r} in the 'city' column (known: {known})")
    track_id = np.asarray(table.column("track_id").to_pylist(), dtype=object)
    obj_type = np.asarray(table.column("object_type").to_pylist(), dtype=object)
    step = np.asarray(table.column("timestep").to_numpy(), dtype=np.int64)
    x = np.asarray(table.column("position_x").to_numpy(), dtype=np.float64)
    y = np.asarray(table.column("position_y").to_numpy(), dtype=np.float64)
    heading = np.asarray(table.column("heading").to_numpy(), dtype=np.float64)
    _check_city_xy(np.column_stack([x, y]), parquet_path, "row", heading)
    out: list[Av2Track] = []
    for tid in sorted(set(track_id.tolist()), key=lambda t: (t != "AV", str(t))):
        sel = track_id == tid
        if tid != "AV" and (tracks != "all" or obj_type[sel][0] not in VEHICLE_TYPES):
            continue
        o = np.argsort(step[sel], kind="stable")
        xy = np.column_stack([x[sel][o], y[sel][o]])
        if tid != "AV" and polyline_length_m(xy) < min_track_m:
            continue
        out.append(Av2Track(str(tid), step[sel][o] * 0.1, xy, heading[sel][o]))
    scenario_id = parquet_path.stem.removeprefix("scenario_")
    return Av2Log(scenario_id, "scenario", folder, maps[0], city, out)


def find_logs(path: str | Path, tracks: str = "ego", min_track_m: float = 20.0) -> list[Av2Log]:
    """All AV2 sensor logs / scenarios at or under ``path`` (sorted by folder), with their tracks read.

    Raises:
        InputFileError: ``path`` is missing, or holds neither layout (the message names what is missing).
    """
    root = Path(path)
    if not root.exists():
        raise InputFileError(root, "AV2 folder not found")
    if not root.is_dir():
        raise InputFileError(root, "expected an AV2 log or scenario folder, got a file")
    folders: list[tuple[Path, str, Path | None]] = []
    for candidate in sorted([root, *[p for p in root.rglob("*") if p.is_dir()]]):
        if (candidate / SENSOR_POSES).is_file():
            folders.append((candidate, "sensor", None))
        else:
            for pq_path in sorted(candidate.glob("scenario_*.parquet")):
                folders.append((candidate, "scenario", pq_path))
    if not folders:
        raise InputFileError(
            root,
            f"not an AV2 folder: no {SENSOR_POSES} (+ map/log_map_archive_*.json, a sensor log) and no "
            "scenario_*.parquet (+ log_map_archive_*.json, a forecasting scenario) in it or below it",
        )
    logs = []
    for folder, kind, pq_path in folders:
        if kind == "sensor":
            logs.append(_read_sensor_log(folder))
        else:
            logs.append(_read_scenario(folder, pq_path, tracks, min_track_m))
    for log in logs:
        if log.city not in CITY_ORIGINS:
            raise InputFileError(log.map_path, f"unknown AV2 city {log.city!r} (known: {', '.join(CITY_ORIGINS)})")
    return logs


# ----------------------------------------------------------------------------------------------------------
# Frames


class CityFrame:
    """City frame (metres) of an AV2 city → lat/lon → the world's local frame around ``centre_city_xy``."""

    def __init__(self, city: str, centre_city_xy: FloatArray) -> None:
        lat0, lon0, zone = CITY_ORIGINS[city]
        utm = f"+proj=utm +zone={zone} +datum=WGS84 +units=m +no_defs"
        self._to_utm = Transformer.from_crs("EPSG:4326", utm, always_xy=True)
        self._from_utm = Transformer.from_crs(utm, "EPSG:4326", always_xy=True)
        e0, n0 = self._to_utm.transform(lon0, lat0)
        self.origin_utm = np.array([e0, n0], dtype=np.float64)
        lat_c, lon_c = self.city_to_latlon(np.asarray(centre_city_xy, dtype=np.float64).reshape(1, 2))[0]
        self.projection = LocalProjection(round(float(lat_c), 7), round(float(lon_c), 7))
        # Rotation of the city axes in the local frame (grid convergence), from a 100 m east step.
        c = np.asarray(centre_city_xy, dtype=np.float64).reshape(1, 2)
        a, b = self.to_local(np.vstack([c, c + [100.0, 0.0]]))
        self.rotation_rad = float(np.arctan2(b[1] - a[1], b[0] - a[0]))

    def city_to_latlon(self, xy_city: FloatArray) -> FloatArray:
        """(N, 2) city metres → (N, 2) (lat, lon) degrees."""
        utm = np.asarray(xy_city, dtype=np.float64).reshape(-1, 2) + self.origin_utm
        lon, lat = self._from_utm.transform(utm[:, 0], utm[:, 1])
        return np.column_stack([lat, lon])

    def to_local(self, xy_city: FloatArray) -> FloatArray:
        """(N, 2) city metres → (N, 2) local metres (exact, point by point)."""
        xy = np.asarray(xy_city, dtype=np.float64).reshape(-1, 2)
        if len(xy) == 0:
            return xy.copy()
        ll = self.city_to_latlon(xy)
        return self.projection.to_local(ll[:, 0], ll[:, 1])

    def yaw_to_local(self, yaw_city: FloatArray) -> FloatArray:
        return np.asarray(yaw_city, dtype=np.float64) + self.rotation_rad


# ----------------------------------------------------------------------------------------------------------
# Drives


def make_drives(log: Av2Log, frame: CityFrame, seed: int) -> list[DriveLog]:
    """The drives of a log: each track through :func:`~tridentnet.world.importers.recording.track_to_drives`
    (split at pose jumps, resampled to 10 Hz, moved to the local frame, GPS-grade noise seeded by ``seed`` and
    the drive id; destination = its last pose). AV2 poses are used as they are (the ego's are rear-axle poses)."""
    drives = []
    for tr in log.tracks:
        track = AgentTrack(tr.name, "car", tr.t_s, tr.xy_city, tr.yaw_city, rear_axle=True, source_file=log.folder)
        drives.extend(track_to_drives(track, frame, log.log_id, seed))
    return drives


# ----------------------------------------------------------------------------------------------------------
# Semantic map and road graph


def mark_patterns(mark_type: str) -> list[tuple[float, tuple[float, float] | None]]:
    """Painted lines of an AV2 lane-mark type as (sideways offset m, dash pattern or None for solid).

    ``DASHED_*`` one dashed line; ``SOLID_*`` one solid; ``DOUBLE_SOLID_*`` / ``DOUBLE_DASH_*`` two lines
    ±0.2 m apart; ``DASH_SOLID_*`` / ``SOLID_DASH_*`` a dashed and a solid line (the first word on the left);
    ``NONE`` / ``UNKNOWN`` nothing.
    """
    t = mark_type.upper()
    if t.startswith(("NONE", "UNKNOWN")) or not t:
        return []
    if t.startswith("DOUBLE_SOLID"):
        return [(DOUBLE_OFFSET_M, None), (-DOUBLE_OFFSET_M, None)]
    if t.startswith("DOUBLE_DASH"):
        return [(DOUBLE_OFFSET_M, DASH_M), (-DOUBLE_OFFSET_M, DASH_M)]
    if t.startswith("DASH_SOLID"):
        return [(DOUBLE_OFFSET_M, DASH_M), (-DOUBLE_OFFSET_M, None)]
    if t.startswith("SOLID_DASH"):
        return [(DOUBLE_OFFSET_M, None), (-DOUBLE_OFFSET_M, DASH_M)]
    if t.startswith("DASHED"):
        return [(0.0, DASH_M)]
    if t.startswith("SOLID"):
        return [(0.0, None)]
    return []


def rasterise_map(
    m: Av2Map,
    frame: CityFrame,
    extra_points_local: FloatArray,
    resolution_m_per_px: float = 0.2,
    margin_m: float = 20.0,
) -> MapCanvas:
    """Road from drivable areas, crosswalks from pedestrian crossings, lane markings from lane boundaries."""
    da = [frame.to_local(p) for _, p in sorted(m.drivable_areas_city.items())]
    cw = [frame.to_local(p) for _, p in sorted(m.crossings_city.items())]
    lanes = sorted(m.lanes.items())
    pts = np.concatenate([*da, *cw, extra_points_local.reshape(-1, 2)])
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    canvas = MapCanvas(lo[0], lo[1], hi[0], hi[1], resolution_m_per_px)
    canvas.fill_polygons(da, classes.ROAD)
    canvas.fill_polygons(cw, classes.CROSSWALK)
    drawn: set[bytes] = set()
    for _, ln in lanes:
        for bound, mark in ((ln.left_city, ln.left_mark), (ln.right_city, ln.right_mark)):
            key = np.round(bound, 2).tobytes()  # a boundary shared by two lanes is drawn once
            if key in drawn or key[::-1] in drawn:
                continue
            drawn.add(key)
            xy = frame.to_local(bound)
            for off, dash in mark_patterns(mark):
                canvas.draw_polyline(offset_polyline(xy, off) if off else xy, classes.LANE_MARKING, MARK_WIDTH_M, dash)
    return canvas


def road_lines(m: Av2Map, frame: CityFrame) -> list:
    """Road lines (for :func:`build_osm_xml`) from the lane graph: vehicle and bus lanes, their successors,
    and lane-change connectors between same-direction neighbours outside intersections."""
    centre: dict[str, FloatArray] = {}
    for lid, ln in m.lanes.items():
        if ln.lane_type in ROAD_LANE_TYPES and len(ln.left_city) >= 2 and len(ln.right_city) >= 2:
            centre[lid] = frame.to_local(centre_line(ln.left_city, ln.right_city))
    succ = {lid: m.lanes[lid].successors for lid in centre}

    def direction(lid: str) -> FloatArray:
        v = centre[lid][-1] - centre[lid][0]
        return v / max(float(np.linalg.norm(v)), 1e-9)

    pairs = []
    for lid in centre:
        ln = m.lanes[lid]
        for nb in (ln.left_neighbor_id, ln.right_neighbor_id):
            if (
                nb in centre
                and not ln.is_intersection
                and not m.lanes[nb].is_intersection
                and float(direction(lid) @ direction(nb)) > 0.7
            ):
                pairs.append((lid, nb))
    return lane_graph_lines(centre, succ, dict.fromkeys(centre, True), pairs)


# ----------------------------------------------------------------------------------------------------------
# Import


#: Logs of one city whose extents (map and tracks) come within this distance share a world.
AREA_LINK_M = 200.0


def group_areas(logs: list[Av2Log]) -> list[tuple[str, str, list[Av2Log]]]:
    """Group logs into worlds: by city, then by area (single linkage of their extents within ``AREA_LINK_M``).

    Returns (world name, city, logs) triples; the name is the city, or ``<CITY>-<k>`` when a city has several
    areas (numbered west to east in the city frame).
    """
    out = []
    by_city: dict[str, list[Av2Log]] = {}
    for log in logs:
        by_city.setdefault(log.city, []).append(log)
    for city, city_logs in sorted(by_city.items()):
        boxes = []
        for log in city_logs:
            pts = np.concatenate([read_map(log.map_path).all_points_city(), *[t.xy_city for t in log.tracks]])
            boxes.append((pts.min(axis=0), pts.max(axis=0)))
        ordered = group_into_areas(boxes, AREA_LINK_M)
        for k, idx in enumerate(ordered, start=1):
            name = city if len(ordered) == 1 else f"{city}-{k}"
            out.append((name, city, [city_logs[i] for i in idx]))
    return out


@dataclass
class Av2ImportResult:
    city: str
    path: Path
    n_drives: int
    drive_lengths_m: list[float]


def import_av2(
    path: str | Path,
    out: str | Path,
    osm: str | Path | None = None,
    tracks: str = "ego",
    seed: int = 0,
    resolution_m_per_px: float = 0.2,
    min_track_m: float = 20.0,
    progress: bool = True,
) -> list[Av2ImportResult]:
    """Import AV2 logs/scenarios at ``path`` into one world per city.

    One world per city — or per area of a city, when its logs lie so far apart that one 0.2 m/px raster would
    exceed :data:`~tridentnet.world.importers.raster.MAX_MAP_PIXELS`: logs whose extents come within
    ``AREA_LINK_M`` of each other share a world. Output layout: a single world is written to ``out``; several
    to ``out/<CITY>`` (or ``out/<CITY>-<k>``, k = 1, 2, ... west to east, for the areas of a city).

    Args:
        path: a sensor-log folder, a scenario folder, or a folder holding several.
        out: output folder.
        osm: a real OSM extract to use as ``roads.osm`` instead of the one made from the lane graph (copied; it
            is in WGS84, and the world's local frame is true lat/lon, so it lines up).
        tracks: ``ego`` (the AV only) or ``all`` (also every vehicle track of a scenario that moves at least
            ``min_track_m``).
        seed: seeds the GPS noise and the OSM offsets.
        resolution_m_per_px: semantic map resolution.
        min_track_m: minimum path length of a non-ego track, metres.
        progress: show a progress bar.
    """
    if tracks not in ("ego", "all"):
        raise TridentnetError(f"tracks must be 'ego' or 'all', got {tracks!r}")
    osm_path = Path(osm) if osm is not None else None
    if osm_path is not None and not osm_path.is_file():
        raise InputFileError(osm_path, "OSM file not found")
    logs = find_logs(path, tracks, min_track_m)
    areas = group_areas(logs)
    out = Path(out)
    results = []
    bar = progress_bar(total=len(logs), desc="av2 import", unit="log", disable=not progress)
    for name, city, city_logs in areas:
        rng = np.random.default_rng([seed, *name.encode()])
        vmap = Av2Map()
        for log in city_logs:
            vmap.merge(read_map(log.map_path))
        track_pts = [tr.xy_city for log in city_logs for tr in log.tracks]
        all_pts = np.concatenate([vmap.all_points_city(), *track_pts])
        centre = 0.5 * (all_pts.min(axis=0) + all_pts.max(axis=0))
        frame = CityFrame(city, centre)
        drives: list[DriveLog] = []
        for log in city_logs:
            drives.extend(make_drives(log, frame, seed))
            bar.update(1)
        if not drives:
            raise TridentnetError(f"{path}: no drive long enough in the {city} logs")
        pose_pts = np.concatenate([d.xy_m for d in drives])
        canvas = rasterise_map(vmap, frame, pose_pts, resolution_m_per_px)
        ids = ",".join(sorted(log.log_id for log in city_logs))
        world_id = f"av2-{name}-{hashlib.sha256(ids.encode()).hexdigest()[:12]}"
        world_dir = out if len(areas) == 1 else out / name
        manifest = WorldManifest(
            name=f"av2-{name.lower()}",
            source="av2",
            origin_lat_deg=frame.projection.origin_lat_deg,
            origin_lon_deg=frame.projection.origin_lon_deg,
            classes_mapped=list(CLASSES_MAPPED),
            world_id=world_id,
            notes=(
                "Argoverse 2 (CC BY-NC-SA 4.0). Sidewalk and vegetation are not in AV2 vector maps and stay "
                "unknown. roads.osm: "
                + (
                    "a user's OSM extract."
                    if osm_path
                    else "lane centre lines, coarsened and offset 0.5-3 m like real OSM."
                )
            ),
            extra={
                "city": city,
                "logs": [{"id": log.log_id, "kind": log.kind, "folder": str(log.folder)} for log in city_logs],
                "tracks": tracks,
                "seed": seed,
                "local_from_city_rotation_rad": frame.rotation_rad,
            },
        )
        refuse_foreign_folder(world_dir, WORLD_FORMAT_NAME)  # before roads.osm is copied in
        osm_xml = None
        if osm_path is not None:
            suffix = "".join(osm_path.suffixes[-2:]) if osm_path.name.endswith((".bz2", ".gz")) else osm_path.suffix
            manifest.osm_file = "roads" + (suffix or ".osm")
            atomic_write_bytes(world_dir / manifest.osm_file, osm_path.read_bytes())
        else:
            osm_xml = build_osm_xml(road_lines(vmap, frame), frame.projection, rng, source="tridentnet-av2")
        write_world(world_dir, manifest, canvas.to_semantic_map(), drives, osm_xml)
        lengths = [polyline_length_m(d.xy_m) for d in drives]
        results.append(Av2ImportResult(city, world_dir, len(drives), lengths))
    bar.close()
    return results
