"""The shared core of the recording importers: a recorded map and its agent tracks → a format-v1 world.

Each importer (CommonRoad, INTERACTION, ...) reads its format into the plain dataclasses below, in the
recording's own metric frame (its *source frame*), and calls :func:`write_recording_world`, which does the rest
the same way for every source:

- **frames**: :class:`SourceFrame` takes source metres to true lat/lon when the recording is georeferenced (a
  pyproj CRS, e.g. MONA's ``+proj=tmerc``), then to the world's local transverse Mercator frame around the
  centre of the data (yaw turned by the grid convergence). A recording without a georeference keeps its own
  x/y as the world's local frame, with the origin at (0°, 0°); the manifest says so
  (``extra.frame = "local"``), and ``roads.osm``'s lat/lon are then that frame's, not places on Earth;
- **semantic map** (0.2 m/px): road from the drivable lanes (and any road areas), crosswalks, sidewalks and
  vegetation where the map has them, painted lines from the lanes' typed line markings. ``classes_mapped``
  lists only the classes the map really provides: a class it lacks stays unknown, never guessed;
- **roads.osm** from the lane graph (centre lines joined at successors, lane-change connectors between
  same-direction neighbours outside intersections; ``importers/osm_export.py``);
- **drives** from the tracks: with ``agents="vehicles"`` every car/truck/bus track (and the recording's ego when
  it has one), with ``agents="ego"`` the ego only; parked vehicles (never more than ``PARKED_RADIUS_M`` from
  their mean position) and tracks with less than ``min_track_m`` of path are skipped. Box centres are moved back
  to the rear axle when the vehicle length is known (``REAR_AXLE_BEHIND_CENTRE``: 0.3 × length for cars,
  0.25 × length for trucks and buses, whose rear overhangs are longer; a 4.7 m car's rear axle lies 1.4 m
  behind its centre). Each track is split at pose jumps, resampled to 10 Hz, given GPS/IMU-grade noise
  (:func:`tridentnet.world.dynamics.gps_noise`, seeded per drive by ``seed`` and the drive id), and its
  destination is its last pose.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError
from scipy.interpolate import Akima1DInterpolator

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.polyline import polyline_length_m
from tridentnet.geometry.projection import LocalProjection
from tridentnet.progress import progress as progress_bar
from tridentnet.scene import classes
from tridentnet.world import dynamics
from tridentnet.world.format import FORMAT_NAME as WORLD_FORMAT_NAME
from tridentnet.world.format import DriveLog, WorldManifest, find_pose_jumps, refuse_foreign_folder, write_world
from tridentnet.world.importers.osm_export import build_osm_xml, centre_line, lane_graph_lines
from tridentnet.world.importers.raster import MapCanvas, offset_polyline

log = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]

#: Agent types that become drives with ``agents="vehicles"``.
VEHICLE_TYPES = ("car", "truck", "bus")
#: How far behind the box centre the rear axle lies, as a fraction of the vehicle's length.
REAR_AXLE_BEHIND_CENTRE = {"car": 0.3, "truck": 0.25, "bus": 0.25}
#: A track that never leaves a circle of this radius (m) around its mean position is a parked vehicle.
PARKED_RADIUS_M = 2.0
#: roads.osm is lane-level here: its OSM-like displacement (``osm_export``) is halved to 0.25–1.5 m, because the
#: full 1.5–2 m shift moves a lane's centre line onto its neighbour's and routes start on the wrong lane.
OSM_OFFSET_SCALE = 0.5
#: Line-marking kinds of :class:`MapLane` (source formats map their own names onto these).
MARK_KINDS = (
    "solid",
    "dashed",
    "solid_solid",
    "dashed_dashed",
    "solid_dashed",
    "dashed_solid",
    "broad_solid",
    "broad_dashed",
    "none",
    "unknown",
)
MARK_WIDTH_M = 0.15
BROAD_MARK_WIDTH_M = 0.3
DOUBLE_OFFSET_M = 0.15
#: Lane surfaces, each painted as its class: ``road`` lanes are driven (road graph, drives), ``paved`` ones (bicycle
#: lanes, shoulders) are road surface but not routed.
SURFACES = {"road": classes.ROAD, "paved": classes.ROAD, "crosswalk": classes.CROSSWALK, "sidewalk": classes.SIDEWALK}


# ----------------------------------------------------------------------------------------------------------
# The recording


@dataclass
class MapLane:
    """One lane (a lanelet / lane segment) in the source frame.

    Attributes:
        id: the source's id.
        left_xy_m: (M, 2) left bound, source-frame metres, in the lane's direction.
        right_xy_m: (K, 2) right bound, same direction.
        left_mark: line marking of the left bound, one of :data:`MARK_KINDS`.
        right_mark: likewise for the right bound.
        successors: ids of the lanes that follow it.
        left_neighbor: id of the lane to its left, if any; ``left_same_direction`` whether it runs the same way.
        right_neighbor: likewise to the right.
        surface: ``road`` (vehicles drive on it), ``paved`` (road surface, not routed), ``crosswalk``, ``sidewalk``,
            or ``other`` (not painted).
        is_intersection: the lane lies inside an intersection (no lane-change connectors there).
        one_way: False when vehicles drive it both ways.
    """

    id: str
    left_xy_m: FloatArray
    right_xy_m: FloatArray
    left_mark: str = "unknown"
    right_mark: str = "unknown"
    successors: list[str] = field(default_factory=list)
    left_neighbor: str | None = None
    left_same_direction: bool = False
    right_neighbor: str | None = None
    right_same_direction: bool = False
    surface: str = "road"
    is_intersection: bool = False
    one_way: bool = True

    @property
    def polygon_xy_m(self) -> FloatArray:
        """(M + K, 2) outline: the left bound, then the right bound backwards."""
        return np.vstack([self.left_xy_m, self.right_xy_m[::-1]])


@dataclass
class RecordingMap:
    """The recording's map in the source frame. ``None`` for an optional layer means the map does not hold it
    (its class stays unknown); an empty list means it holds the layer and there is none of it here."""

    lanes: dict[str, MapLane] = field(default_factory=dict)
    road_areas_xy_m: list[FloatArray] = field(default_factory=list)
    crosswalks_xy_m: list[FloatArray] | None = None
    sidewalks_xy_m: list[FloatArray] | None = None
    vegetation_xy_m: list[FloatArray] | None = None
    #: (M, 2) painted lines outside the lanes' bounds (e.g. stop lines) with their kind and width (m).
    extra_lines: list[tuple[FloatArray, str, float]] = field(default_factory=list)
    #: (dash, gap) lengths of dashed lines, metres (German towns 3 / 6 m, US 3 / 9 m).
    dash_m: tuple[float, float] = (3.0, 6.0)

    def all_points_xy_m(self) -> FloatArray:
        pts = [p for ln in self.lanes.values() for p in (ln.left_xy_m, ln.right_xy_m)]
        for layer in (self.road_areas_xy_m, self.crosswalks_xy_m, self.sidewalks_xy_m, self.vegetation_xy_m):
            pts += list(layer or [])
        return np.concatenate(pts) if pts else np.zeros((0, 2))

    def classes_mapped(self) -> list[str]:
        """The class names this map really provides (in class-id order)."""
        out = []
        if any(ln.surface in ("road", "paved") for ln in self.lanes.values()) or self.road_areas_xy_m:
            out.append("road")
        marks = [m for ln in self.lanes.values() for m in (ln.left_mark, ln.right_mark)]
        if any(m != "unknown" for m in marks) or self.extra_lines:
            out.append("lane_marking")
        if self.crosswalks_xy_m is not None or any(ln.surface == "crosswalk" for ln in self.lanes.values()):
            out.append("crosswalk")
        if self.sidewalks_xy_m is not None or any(ln.surface == "sidewalk" for ln in self.lanes.values()):
            out.append("sidewalk")
        if self.vegetation_xy_m is not None:
            out.append("vegetation")
        return out


@dataclass
class AgentTrack:
    """One recorded road user, at its source rate.

    Attributes:
        track_id: the source's id (unique within the recording).
        agent_type: ``car``, ``truck``, ``bus``, ``motorcycle``, ``bicycle``, ``pedestrian`` or ``other``.
        t_s: (N,) seconds on the recording's clock, strictly increasing.
        xy_m: (N, 2) source-frame metres: the box centre, or the rear axle when ``rear_axle`` is True.
        yaw_rad: (N,) heading, radians CCW from the source frame's x axis.
        length_m: vehicle length, metres, when known (then box centres are moved to the rear axle).
        width_m: vehicle width, metres, when known.
        is_ego: the recording vehicle itself.
        rear_axle: ``xy_m`` already is the rear axle (e.g. an ego pose).
        source_file: the file it was read from (named in errors).
    """

    track_id: str
    agent_type: str
    t_s: FloatArray
    xy_m: FloatArray
    yaw_rad: FloatArray
    length_m: float | None = None
    width_m: float | None = None
    is_ego: bool = False
    rear_axle: bool = False
    source_file: Path | None = None


@dataclass
class Recording:
    """A map and the tracks recorded on it, in one source frame.

    Attributes:
        name: the recording's name (drive ids start with it), e.g. ``C-DEU_MONAEast-2``.
        source: the world's ``source`` (``commonroad``, ``interaction``, ...).
        files: the files it was read from.
        map: the map.
        tracks: every track, of every type (selection happens when the world is written).
        crs: a pyproj CRS (PROJ string, WKT or EPSG code) of the source frame, or None when not georeferenced.
        dt_s: the time step used, seconds.
        notes: a sentence for the manifest (licence, what the map lacks).
        extra: more facts for the manifest's ``extra``.
    """

    name: str
    source: str
    files: list[Path]
    map: RecordingMap
    tracks: list[AgentTrack]
    crs: str | None = None
    dt_s: float | None = None
    notes: str = ""
    extra: dict = field(default_factory=dict)
    #: the map's file when it is not ``files[0]`` (named in map errors)
    map_file: Path | None = None


# ----------------------------------------------------------------------------------------------------------
# Frames


def horizontal_crs(text: str) -> str:
    """A PROJ string without its vertical parts (``+geoidgrids``, ``+vunits``, ``+geoid_crs``): poses are 2-D,
    and the geoid grids they name are data files PROJ would have to download."""
    return " ".join(re.sub(r"\+(geoidgrids|vunits|geoid_crs)=\S+", "", text).split())


class SourceFrame:
    """Source-frame metres → the world's local frame (and lat/lon).

    Args:
        crs: the source frame's CRS, or None (not georeferenced: the local frame *is* the source frame, with
            the origin at lat/lon (0, 0)).
        centre_xy_m: (2,) a point at the centre of the data, source metres (the local frame's origin when
            georeferenced).
        where: the file to name when the CRS cannot be used.
    """

    def __init__(self, crs: str | None, centre_xy_m: npt.ArrayLike, where: Path | str = "") -> None:
        self.crs = crs
        if crs is None:
            self.projection = LocalProjection(0.0, 0.0)
            self.rotation_rad = 0.0
            self._to_ll = None
            return
        try:
            self._to_ll = Transformer.from_crs(CRS.from_user_input(horizontal_crs(crs)), "EPSG:4326", always_xy=True)
        except CRSError as exc:
            raise InputFileError(where, f"cannot use the georeference {crs!r} ({exc})") from exc
        c = np.asarray(centre_xy_m, dtype=np.float64).reshape(1, 2)
        lat, lon = self.to_latlon(c)[0]
        if not (np.isfinite(lat) and np.isfinite(lon)):
            raise InputFileError(where, f"the georeference {crs!r} gives no lat/lon at the data")
        self.projection = LocalProjection(round(float(lat), 7), round(float(lon), 7))
        a, b = self.to_local(np.vstack([c, c + [100.0, 0.0]]))
        self.rotation_rad = float(np.arctan2(b[1] - a[1], b[0] - a[0]))

    @property
    def georeferenced(self) -> bool:
        return self.crs is not None

    def to_latlon(self, xy_m: npt.ArrayLike) -> FloatArray:
        """(N, 2) source metres → (N, 2) (lat, lon) degrees."""
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if self._to_ll is None:
            return self.projection.to_latlon(xy)
        lon, lat = self._to_ll.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([lat, lon])

    def to_local(self, xy_m: npt.ArrayLike) -> FloatArray:
        """(N, 2) source metres → (N, 2) local metres (point by point)."""
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if self._to_ll is None or len(xy) == 0:
            return xy.copy()
        ll = self.to_latlon(xy)
        return self.projection.to_local(ll[:, 0], ll[:, 1])

    def yaw_to_local(self, yaw_rad: npt.ArrayLike) -> FloatArray:
        return np.asarray(yaw_rad, dtype=np.float64) + self.rotation_rad


# ----------------------------------------------------------------------------------------------------------
# Tracks → drives


def check_track(tr: AgentTrack) -> None:
    """Refuse a track with NaN/infinite values, mismatched lengths or time that does not increase.

    Raises:
        InputFileError: naming the track's file and the track.
    """
    where = tr.source_file or Path(tr.track_id)
    n = len(tr.t_s)
    if tr.xy_m.shape != (n, 2) or tr.yaw_rad.shape != (n,):
        raise InputFileError(where, f"track {tr.track_id}: {n} times but positions {tr.xy_m.shape}")
    if not (np.all(np.isfinite(tr.t_s)) and np.all(np.isfinite(tr.xy_m)) and np.all(np.isfinite(tr.yaw_rad))):
        raise InputFileError(where, f"track {tr.track_id}: NaN or infinite time, position or heading")
    if n > 1 and np.any(np.diff(tr.t_s) <= 0):
        i = int(np.flatnonzero(np.diff(tr.t_s) <= 0)[0])
        raise InputFileError(
            where, f"track {tr.track_id}: time does not increase ({tr.t_s[i]:.3f} s then {tr.t_s[i + 1]:.3f} s)"
        )


def is_parked(xy_m: FloatArray) -> bool:
    """True when every position lies within :data:`PARKED_RADIUS_M` of the mean position."""
    return bool(np.max(np.hypot(*(xy_m - xy_m.mean(axis=0)).T)) <= PARKED_RADIUS_M)


def rear_axle_xy_m(tr: AgentTrack) -> FloatArray:
    """(N, 2) rear-axle positions: the box centres moved back along the heading by
    :data:`REAR_AXLE_BEHIND_CENTRE` × length (as they are when the length is unknown or ``rear_axle`` is set)."""
    if tr.rear_axle or tr.length_m is None or not np.isfinite(tr.length_m) or tr.length_m <= 0:
        return tr.xy_m.copy()
    back = REAR_AXLE_BEHIND_CENTRE.get(tr.agent_type, 0.3) * float(tr.length_m)
    return tr.xy_m - back * np.column_stack([np.cos(tr.yaw_rad), np.sin(tr.yaw_rad)])


def split_at_jumps(
    t_s: FloatArray,
    xy_m: FloatArray,
    yaw_rad: FloatArray,
    name: str,
    max_gap_s: float = 0.5,
    max_speed_mps: float = 45.0,
    max_yaw_rate_rps: float = 3.0,
) -> list[slice]:
    """Split a track where its poses jump: a time gap over ``max_gap_s``, a step faster than
    ``max_speed_mps`` (and over 0.5 m), or a turn faster than ``max_yaw_rate_rps`` (and over 0.5 rad).
    Each split is logged (a warning of the ``tridentnet`` logger) naming the time. Returns slices of the kept
    parts."""
    n = len(t_s)
    if n < 2:
        return [slice(0, n)]
    jumps, dt, step, dyaw = find_pose_jumps(t_s, xy_m, yaw_rad, max_speed_mps, max_yaw_rate_rps)
    cuts = np.union1d(jumps, np.flatnonzero(dt > max_gap_s)).astype(np.int64)
    for i in cuts:
        log.warning(
            "%s: pose jumps %.1f m / %.0f° in %.3f s between t=%.2f s and t=%.2f s; the drive is split there",
            name,
            step[i],
            np.degrees(dyaw[i]),
            dt[i],
            t_s[i],
            t_s[i + 1],
        )
    bounds = [0, *(cuts + 1).tolist(), n]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def resample_track(
    t_s: FloatArray, xy_m: FloatArray, yaw_rad: FloatArray, hz: float = 10.0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Resample poses to ``hz``; duplicate timestamps dropped. Positions: linear where the source is at least as
    dense as the output, else (sparse sources such as SinD's 0.5 s steps, four points at least) the modified Akima
    piecewise cubic (``makima``, per axis: through every source point, no overshoot or backward step where a
    vehicle stops), which cuts the corners of turns far less than straight segments between 0.5 s steps do (a
    10 m-radius turn at 5 m/s: 2 cm off the circle instead of 8 cm). Yaw: linear, unwrapped.

    Returns ``t_s`` (K,) from 0, ``xy_m`` (K, 2), ``yaw_rad`` (K,), ``speed_mps`` (K,) (central differences of
    the resampled positions).
    """
    keep = np.concatenate([[True], np.diff(t_s) > 1e-6])
    t, xy, yaw = t_s[keep], xy_m[keep], np.unwrap(yaw_rad[keep])
    n = int(np.floor((t[-1] - t[0]) * hz + 1e-9)) + 1
    t_out = t[0] + np.arange(n) / hz
    if len(t) >= 4 and float(np.median(np.diff(t))) > 1.5 / hz:
        xy_out = Akima1DInterpolator(t, xy, axis=0, method="makima")(np.clip(t_out, t[0], t[-1]))
    else:
        xy_out = np.column_stack([np.interp(t_out, t, xy[:, 0]), np.interp(t_out, t, xy[:, 1])])
    yaw_out = np.interp(t_out, t, yaw)
    speed = np.linalg.norm(np.gradient(xy_out, 1.0 / hz, axis=0), axis=1) if n >= 2 else np.zeros(n)
    return t_out - t_out[0], xy_out, yaw_out, speed


def safe_id(s: str) -> str:
    """``s`` with every character other than letters, digits, ``_ . -`` replaced by ``_`` (a file name)."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", s)


def drive_rng(seed: int, drive_id: str) -> np.random.Generator:
    """The GPS-noise generator of one drive: fixed by ``seed`` and the drive's id, not by the import order."""
    return np.random.default_rng([seed, int.from_bytes(hashlib.sha256(drive_id.encode()).digest()[:8], "little")])


def track_to_drives(
    tr: AgentTrack,
    frame: SourceFrame,
    name: str,
    seed: int,
    min_drive_s: float = 3.0,
    min_drive_m: float = 5.0,
    start_times: dict[str, float] | None = None,
) -> list[DriveLog]:
    """The drives of one track: split at pose jumps, resampled to 10 Hz, moved to the local frame, given
    GPS-grade noise; destination = the last pose. Parts shorter than ``min_drive_s`` or ``min_drive_m`` are
    dropped (with a warning when a split made them). ``tr.xy_m`` must already be rear-axle positions.
    ``start_times`` (if given) receives each drive's start on the recording's clock (s), by drive id."""
    drives = []
    label = f"{name} track {tr.track_id}"
    parts = split_at_jumps(tr.t_s, tr.xy_m, tr.yaw_rad, label)
    for k, sl in enumerate(parts):
        if sl.stop - sl.start < 2:
            continue
        t, xy_s, yaw_s, speed = resample_track(tr.t_s[sl], tr.xy_m[sl], tr.yaw_rad[sl])
        length = polyline_length_m(xy_s)
        if t[-1] < min_drive_s or length < min_drive_m:
            if len(parts) > 1:
                log.warning(
                    "%s: part %d (%.1f s, %.1f m) is too short for a drive and is dropped", label, k, t[-1], length
                )
            continue
        xy = frame.to_local(xy_s)
        yaw = frame.yaw_to_local(yaw_s)
        did = safe_id(f"{name}_{tr.track_id}" + (f"_p{k}" if len(parts) > 1 else ""))
        gps_xy, gps_yaw = dynamics.gps_noise(xy, yaw, drive_rng(seed, did))
        drives.append(DriveLog(did, t, xy, yaw, speed, gps_xy, gps_yaw, xy[-1].copy()))
        if start_times is not None:
            start_times[did] = round(float(tr.t_s[sl][0]), 6)
    return drives


@dataclass
class TrackSelection:
    """Which tracks became drives, and why the others did not (counts by reason)."""

    used: list[AgentTrack]
    skipped: Counter


def select_tracks(tracks: list[AgentTrack], agents: str, min_track_m: float) -> TrackSelection:
    """The tracks that become drives (see the module docstring); ``agents`` is ``vehicles`` or ``ego``."""
    if agents not in ("vehicles", "ego"):
        raise TridentnetError(f"agents must be 'vehicles' or 'ego', got {agents!r}")
    used, skipped = [], Counter()
    for tr in tracks:
        if agents == "ego" and not tr.is_ego:
            skipped["not the ego"] += 1
        elif not tr.is_ego and tr.agent_type not in VEHICLE_TYPES:
            skipped[f"type {tr.agent_type}"] += 1
        elif len(tr.t_s) < 2 or is_parked(tr.xy_m):
            skipped["parked"] += 1
        elif not tr.is_ego and polyline_length_m(tr.xy_m) < min_track_m:
            skipped[f"shorter than {min_track_m:g} m"] += 1
        else:
            used.append(tr)
    return TrackSelection(used, skipped)


# ----------------------------------------------------------------------------------------------------------
# Map → semantic raster and road graph


def mark_lines(kind: str) -> list[tuple[float, bool, bool]]:
    """Painted lines of a line-marking kind as (sideways offset m, dashed, broad); [] for none/unknown.
    Double lines lie ±:data:`DOUBLE_OFFSET_M` apart, the first word of the kind on the left."""
    parts = kind.split("_")
    if parts[0] == "broad" and len(parts) == 2:
        return [(0.0, parts[1] == "dashed", True)]
    if kind in ("solid", "dashed"):
        return [(0.0, kind == "dashed", False)]
    if len(parts) == 2 and all(p in ("solid", "dashed") for p in parts):
        return [(DOUBLE_OFFSET_M, parts[0] == "dashed", False), (-DOUBLE_OFFSET_M, parts[1] == "dashed", False)]
    return []


def rasterise_recording_map(
    m: RecordingMap,
    frame: SourceFrame,
    extra_points_local_m: FloatArray,
    resolution_m_per_px: float = 0.2,
    margin_m: float = 20.0,
) -> MapCanvas:
    """The semantic map: vegetation, sidewalks, road (drivable lanes and road areas), crosswalks, then painted
    lines, later layers on top; extent = the map's points, ``extra_points_local_m`` (poses) and ``margin_m``."""
    lanes = [m.lanes[k] for k in sorted(m.lanes)]
    pts = np.concatenate([frame.to_local(m.all_points_xy_m()), extra_points_local_m.reshape(-1, 2)])
    if len(pts) == 0:
        raise TridentnetError("the recording has no map points and no poses: nothing to draw")
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    canvas = MapCanvas(lo[0], lo[1], hi[0], hi[1], resolution_m_per_px)

    def local(polys: list[FloatArray] | None) -> list[FloatArray]:
        return [frame.to_local(p) for p in (polys or [])]

    canvas.fill_polygons(local(m.vegetation_xy_m), classes.VEGETATION)
    layers = {"sidewalk": m.sidewalks_xy_m, "road": m.road_areas_xy_m, "crosswalk": m.crosswalks_xy_m}
    for surface, areas in layers.items():
        kinds = ("road", "paved") if surface == "road" else (surface,)
        polys = [frame.to_local(ln.polygon_xy_m) for ln in lanes if ln.surface in kinds] + local(areas)
        canvas.fill_polygons(polys, SURFACES[surface])
    drawn: set[bytes] = set()
    lines = [(b, k, None) for ln in lanes for b, k in ((ln.left_xy_m, ln.left_mark), (ln.right_xy_m, ln.right_mark))]
    lines += [(xy, k, w) for xy, k, w in m.extra_lines]
    for bound, kind, width in lines:
        key = np.round(bound, 2).tobytes()  # a bound shared by two lanes is drawn once
        rkey = np.round(bound[::-1], 2).tobytes()
        paint = mark_lines(kind)
        if not paint or key in drawn or rkey in drawn:
            continue
        drawn.add(key)
        xy = frame.to_local(bound)
        for off, dashed, broad in paint:
            w = width if width is not None else (BROAD_MARK_WIDTH_M if broad else MARK_WIDTH_M)
            canvas.draw_polyline(
                offset_polyline(xy, off) if off else xy, classes.LANE_MARKING, w, m.dash_m if dashed else None
            )
    return canvas


def recording_road_lines(m: RecordingMap, frame: SourceFrame) -> list:
    """Road lines (for :func:`build_osm_xml`): the centre lines of the road lanes joined at successors, and
    lane-change connectors between same-direction neighbours outside intersections."""
    centre = {
        lid: frame.to_local(centre_line(ln.left_xy_m, ln.right_xy_m))
        for lid, ln in m.lanes.items()
        if ln.surface == "road" and len(ln.left_xy_m) >= 2 and len(ln.right_xy_m) >= 2
    }
    succ = {lid: m.lanes[lid].successors for lid in centre}
    pairs = []
    for lid in centre:
        ln = m.lanes[lid]
        for nb, same in ((ln.left_neighbor, ln.left_same_direction), (ln.right_neighbor, ln.right_same_direction)):
            if same and nb in centre and not ln.is_intersection and not m.lanes[nb].is_intersection:
                pairs.append((lid, nb))
    return lane_graph_lines(centre, succ, {lid: m.lanes[lid].one_way for lid in centre}, pairs)


# ----------------------------------------------------------------------------------------------------------
# Writing the world


@dataclass
class RecordingImportResult:
    """What :func:`write_recording_world` wrote."""

    name: str
    path: Path
    n_drives: int
    drive_lengths_m: list[float]
    hours: float
    classes_mapped: list[str]
    skipped: dict[str, int]

    @property
    def km(self) -> float:
        return sum(self.drive_lengths_m) / 1000.0


def write_recording_world(
    rec: Recording,
    out: str | Path,
    agents: str = "vehicles",
    min_track_m: float = 20.0,
    seed: int = 0,
    resolution_m_per_px: float = 0.2,
    progress: bool = True,
) -> RecordingImportResult:
    """Write ``rec`` as a format-v1 world at ``out`` (see the module docstring for every rule).

    Args:
        rec: the recording (source frame).
        out: the world folder.
        agents: ``vehicles`` (every car/truck/bus track and the ego) or ``ego`` (the recording's ego only).
        min_track_m: minimum path length of a non-ego track, metres.
        seed: seeds the GPS noise (per drive) and the OSM offsets.
        resolution_m_per_px: semantic map resolution.
        progress: show a progress bar.

    Raises:
        InputFileError: no lanes in the map, no track fit to drive, or a malformed track (NaN, non-increasing
            time) — naming the file.
    """
    first = rec.files[0] if rec.files else Path(rec.name)
    road_lanes = [ln for ln in rec.map.lanes.values() if ln.surface == "road"]
    if not road_lanes:
        raise InputFileError(rec.map_file or first, "no drivable lanes (lanelets) in the map")
    for tr in rec.tracks:
        check_track(tr)
    sel = select_tracks(rec.tracks, agents, min_track_m)
    if not sel.used:
        what = "no ego track" if agents == "ego" else "no moving vehicle (car/truck/bus) track"
        detail = ", ".join(f"{n} {why}" for why, n in sorted(sel.skipped.items())) or "no tracks at all"
        raise InputFileError(first, f"{what} to drive ({detail})")
    all_xy = np.concatenate([rec.map.all_points_xy_m(), *[tr.xy_m for tr in sel.used]])
    frame = SourceFrame(rec.crs, 0.5 * (all_xy.min(axis=0) + all_xy.max(axis=0)), first)
    drives: list[DriveLog] = []
    start_times: dict[str, float] = {}
    with progress_bar(sel.used, desc=f"{rec.source} drives", unit="track", disable=not progress) as bar:
        for tr in bar:
            moved = AgentTrack(**{**tr.__dict__, "xy_m": rear_axle_xy_m(tr), "rear_axle": True})
            drives.extend(track_to_drives(moved, frame, rec.name, seed, start_times=start_times))
    if not drives:
        raise InputFileError(first, "no track long enough for a drive (3 s and 5 m after splitting at jumps)")
    canvas = rasterise_recording_map(rec.map, frame, np.concatenate([d.xy_m for d in drives]), resolution_m_per_px)
    osm_xml = build_osm_xml(
        recording_road_lines(rec.map, frame),
        frame.projection,
        np.random.default_rng([seed, *rec.name.encode()]),
        source=f"tridentnet-{rec.source}",
        offset_scale=OSM_OFFSET_SCALE,
    )
    mapped = rec.map.classes_mapped()
    digest = hashlib.sha256("\n".join(sorted(p.name for p in rec.files)).encode()).hexdigest()[:12]
    types = Counter(tr.agent_type for tr in sel.used)
    hours = sum(float(d.t_s[-1]) for d in drives) / 3600.0
    manifest = WorldManifest(
        name=f"{rec.source}-{safe_id(rec.name).lower()}",
        source=rec.source,
        origin_lat_deg=frame.projection.origin_lat_deg,
        origin_lon_deg=frame.projection.origin_lon_deg,
        classes_mapped=mapped,
        world_id=f"{rec.source}-{safe_id(rec.name)}-{digest}-seed{seed}",
        notes=(
            f"{rec.notes} Classes the map lacks stay unknown. roads.osm: lane centre lines, coarsened and offset "
            "0.5-3 m like real OSM. Drives: recorded tracks (box centres moved to the rear axle), GPS noise "
            "simulated."
        ).strip(),
        extra={
            "frame": "georeferenced" if frame.georeferenced else "local",
            "frame_note": (
                f"source CRS {horizontal_crs(rec.crs)}; lat/lon are true WGS84"
                if frame.georeferenced
                else "not georeferenced: the local frame is the recording's own x/y (metres) with its origin "
                "at lat/lon (0, 0); lat/lon in roads.osm are that frame's, not places on Earth"
            ),
            "local_from_source_rotation_rad": frame.rotation_rad,
            "dt_s": rec.dt_s,
            "files": [str(p) for p in rec.files],
            "agents": agents,
            "min_track_m": min_track_m,
            "seed": seed,
            "tracks_used_by_type": dict(sorted(types.items())),
            "tracks_skipped": dict(sorted(sel.skipped.items())),
            "rear_axle_behind_centre_fraction": REAR_AXLE_BEHIND_CENTRE,
            # drive id → its first pose's time on the recording's clock (s), for splits by time in a recording
            "drive_start_s": start_times,
            **rec.extra,
        },
    )
    refuse_foreign_folder(out, WORLD_FORMAT_NAME)
    write_world(out, manifest, canvas.to_semantic_map(), drives, osm_xml)
    return RecordingImportResult(
        rec.name, Path(out), len(drives), [polyline_length_m(d.xy_m) for d in drives], hours, mapped, dict(sel.skipped)
    )


def group_into_areas(boxes: list[tuple[FloatArray, FloatArray]], link_m: float) -> list[list[int]]:
    """Group axis-aligned boxes into areas: two boxes whose gap is under ``link_m`` on both axes share an area,
    and so, transitively, do their neighbours.

    Args:
        boxes: (min_xy (2,), max_xy (2,)) per item, metres in one frame.
        link_m: the largest gap (metres) that still joins two boxes.

    Returns:
        The items' indices per area, areas ordered west to east (by their boxes' least x).
    """
    group = list(range(len(boxes)))
    changed = True
    while changed:
        changed = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                gap = np.maximum(boxes[i][0] - boxes[j][1], boxes[j][0] - boxes[i][1])
                if group[i] != group[j] and np.all(gap < link_m):
                    old, new = max(group[i], group[j]), min(group[i], group[j])
                    group = [new if g == old else g for g in group]
                    changed = True
    members: dict[int, list[int]] = {}
    for i, g in enumerate(group):
        members.setdefault(g, []).append(i)
    return sorted(members.values(), key=lambda idx: min(boxes[i][0][0] for i in idx))
