"""The world format (version 1): a folder holding a road network, a semantic map and drive logs.

See ``docs/world-format.md`` for the full description. Layout::

    world/
      manifest.json          this file's schema: :class:`WorldManifest`
      roads.osm              OSM XML of the roads (any OSM file tridentnet reads: .osm, .osm.gz/.bz2, .osm.pbf)
      semantic.png/.json     global semantic map (class ids + sidecar), see ``tridentnet.scene.semantic_map``
      semantic_preview.png   colour preview
      drives/<id>.csv        one drive log per file, 10 Hz

Drive CSV columns (local frame of the manifest's origin; metres, radians, seconds)::

    t_s, x_m, y_m, yaw_rad, speed_mps, gps_x_m, gps_y_m, gps_yaw_rad

``x_m, y_m, yaw_rad`` is the precise pose (rear axle; what the semantic map localises); ``gps_*`` is the
GPS/IMU-grade pose with metres of slowly drifting noise, from which the global plan is rendered.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from tridentnet.errors import InputFileError, TridentnetError, require_file
from tridentnet.geometry.projection import LocalProjection
from tridentnet.geometry.se2 import wrap_angle
from tridentnet.io import (
    OutputLock,
    atomic_write_json,
    atomic_write_text,
    read_format_json,
    safe_name,
    safe_relative_path,
    sha256_file,
)
from tridentnet.scene.semantic_map import SemanticMap

FORMAT_NAME = "tridentnet-world"
FORMAT_VERSION = 1
DRIVE_COLUMNS = ("t_s", "x_m", "y_m", "yaw_rad", "speed_mps", "gps_x_m", "gps_y_m", "gps_yaw_rad")
#: the largest |x| or |y| of a local-frame position (poses, destinations), metres: a local tangent frame is
#: meaningless beyond a few hundred km, and a value like 1e308 is a corrupt file, not a place.
MAX_LOCAL_M = 1_000_000.0
#: the largest |speed| of a drive log, m/s (360 km/h).
MAX_SPEED_MPS = 100.0
#: pose-jump thresholds shared by the world reader and the importers (see :func:`find_pose_jumps`).
JUMP_MAX_SPEED_MPS = 45.0
JUMP_MAX_YAW_RATE_RPS = 3.0


def find_pose_jumps(
    t_s: np.ndarray,
    xy_m: np.ndarray,
    yaw_rad: np.ndarray,
    max_speed_mps: float = JUMP_MAX_SPEED_MPS,
    max_yaw_rate_rps: float = JUMP_MAX_YAW_RATE_RPS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where consecutive poses jump: a step faster than ``max_speed_mps`` (and over 0.5 m), a turn faster than
    ``max_yaw_rate_rps`` (and over 0.5 rad), or a step over 0.5 m with no time passing.

    Args:
        t_s: (N,) timestamps, seconds.
        xy_m: (N, 2) positions, metres (any planar frame).
        yaw_rad: (N,) yaw, radians (wrapped or not).
        max_speed_mps: fastest plausible step.
        max_yaw_rate_rps: fastest plausible turn.

    Returns:
        ``(jumps, dt_s, step_m, dyaw_rad)``: the indices i (k,) int64 of the jumps (between pose i and i + 1), and
        the time (s), distance (m) and absolute yaw change (rad) of every step, each (N - 1,).
    """
    if len(t_s) < 2:
        z = np.zeros(0)
        return np.zeros(0, dtype=np.int64), z, z, z
    dt = np.diff(t_s)
    step = np.hypot(*np.diff(xy_m, axis=0).T)
    dyaw = np.abs(wrap_angle(np.diff(yaw_rad)))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fast = (step > 0.5) & (step > max_speed_mps * dt)
        spin = (dyaw > 0.5) & (dyaw > max_yaw_rate_rps * dt)
    return np.flatnonzero(fast | spin | ((dt <= 0) & (step > 0.5))), dt, step, dyaw


@dataclass
class DriveLog:
    """One drive. Arrays have length N (frames, ~10 Hz); positions in the world's local frame, metres."""

    drive_id: str
    t_s: np.ndarray  # (N,) seconds from the drive's start
    xy_m: np.ndarray  # (N, 2) precise rear-axle position
    yaw_rad: np.ndarray  # (N,) precise yaw, CCW from east
    speed_mps: np.ndarray  # (N,)
    gps_xy_m: np.ndarray  # (N, 2) noisy GPS/IMU position
    gps_yaw_rad: np.ndarray  # (N,) noisy heading
    destination_xy_m: np.ndarray  # (2,) where the drive is going (routing goal)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name, arr, tail in (
            ("xy_m", self.xy_m, (2,)),
            ("yaw_rad", self.yaw_rad, ()),
            ("speed_mps", self.speed_mps, ()),
            ("gps_xy_m", self.gps_xy_m, (2,)),
            ("gps_yaw_rad", self.gps_yaw_rad, ()),
        ):
            if arr.shape != (n, *tail):
                raise ValueError(f"drive {self.drive_id}: {name} has shape {arr.shape}, expected {(n, *tail)}")

    def __len__(self) -> int:
        return len(self.t_s)

    def to_csv(self) -> str:
        table = np.column_stack([self.t_s, self.xy_m, self.yaw_rad, self.speed_mps, self.gps_xy_m, self.gps_yaw_rad])
        buf = io.StringIO()
        buf.write(",".join(DRIVE_COLUMNS) + "\n")
        np.savetxt(buf, table, fmt="%.6f", delimiter=",")
        return buf.getvalue()

    @classmethod
    def from_csv(cls, path: Path, drive_id: str, destination_xy_m: np.ndarray) -> DriveLog:
        path = require_file(path, "drive log")
        try:
            with path.open() as fh:
                header = fh.readline().strip().split(",")
                has_rows = any(line.strip() for line in fh)
        except UnicodeDecodeError as exc:
            raise InputFileError(path, f"not a text drive log ({exc})") from exc
        if tuple(header) != DRIVE_COLUMNS:
            raise InputFileError(path, f"drive log header must be {','.join(DRIVE_COLUMNS)}, got {','.join(header)}")
        if not has_rows:
            raise InputFileError(path, "drive log has no rows (only a header)")
        try:
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
        except ValueError as exc:
            raise InputFileError(path, f"malformed drive log ({exc})") from exc
        if table.shape[1] != len(DRIVE_COLUMNS):
            raise InputFileError(path, f"expected {len(DRIVE_COLUMNS)} columns, got {table.shape[1]}")
        if not np.all(np.isfinite(table)):
            bad = np.argwhere(~np.isfinite(table))[0]
            raise InputFileError(
                path, f"drive log holds NaN or infinite values (row {bad[0] + 1}, column {DRIVE_COLUMNS[bad[1]]})"
            )
        check_drive_table(path, table)
        return cls(
            drive_id,
            table[:, 0],
            table[:, 1:3],
            table[:, 3],
            table[:, 4],
            table[:, 5:7],
            table[:, 7],
            np.asarray(destination_xy_m, dtype=np.float64),
        )


def check_drive_table(path: Path, table: np.ndarray) -> None:
    """Refuse a drive log (N, 8) whose values no drive can have; messages name the row (1 = first data row).

    Checked: timestamps strictly increasing; positions (precise and GPS) within :data:`MAX_LOCAL_M` of the
    origin; |speed| at most :data:`MAX_SPEED_MPS`; no pose jump of the precise pose (:func:`find_pose_jumps`:
    a teleport or an instant turn would make the waypoints after it point anywhere).
    """
    t = table[:, 0]
    if len(table) > 1 and np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        what = "repeated" if t[i + 1] == t[i] else "going backwards"
        raise InputFileError(
            path, f"timestamps t_s are not strictly increasing ({what} at rows {i + 1}-{i + 2}: {t[i]:g}, {t[i + 1]:g})"
        )
    far = np.abs(table[:, [1, 2, 5, 6]]) > MAX_LOCAL_M
    if far.any():
        i = int(np.argwhere(far)[0][0])
        raise InputFileError(
            path,
            f"row {i + 1}: position ({table[i, 1]:.6g}, {table[i, 2]:.6g}) m (GPS ({table[i, 5]:.6g}, "
            f"{table[i, 6]:.6g})) is more than {MAX_LOCAL_M / 1000:.0f} km from the world's origin",
        )
    fast = np.abs(table[:, 4]) > MAX_SPEED_MPS
    if fast.any():
        i = int(np.flatnonzero(fast)[0])
        raise InputFileError(path, f"row {i + 1}: speed {table[i, 4]:g} m/s is over {MAX_SPEED_MPS:g} m/s")
    jumps, dt, step, dyaw = find_pose_jumps(t, table[:, 1:3], table[:, 3])
    if len(jumps):
        i = int(jumps[0])
        raise InputFileError(
            path,
            f"the pose jumps {step[i]:.1f} m / {np.degrees(dyaw[i]):.0f}° in {dt[i]:.3f} s between rows {i + 1} and "
            f"{i + 2} (t={t[i]:g} s, {t[i + 1]:g} s): not a drive (over {JUMP_MAX_SPEED_MPS:g} m/s or "
            f"{JUMP_MAX_YAW_RATE_RPS:g} rad/s); split the log there into two drives",
        )


@dataclass
class DriveEntry:
    """A drive as listed in the manifest."""

    id: str
    file: str
    destination_local_m: list[float]
    n_frames: int = 0


@dataclass
class WorldManifest:
    name: str
    source: str  # "synthetic", "av2", "lanelet2", "user", ...
    origin_lat_deg: float
    origin_lon_deg: float
    osm_file: str = "roads.osm"
    semantic_map_file: str = "semantic.png"
    drives: list[DriveEntry] = field(default_factory=list)
    #: names of the classes the source actually maps (others stay unknown), e.g. AV2 has no sidewalk.
    classes_mapped: list[str] = field(default_factory=list)
    world_id: str = ""
    #: sha256 of the OSM file and the semantic PNG, to catch files swapped in from another world.
    file_sha256: dict[str, str] = field(default_factory=dict)
    notes: str = ""
    extra: dict = field(default_factory=dict)
    format: str = FORMAT_NAME
    version: int = FORMAT_VERSION

    @property
    def projection(self) -> LocalProjection:
        return LocalProjection(self.origin_lat_deg, self.origin_lon_deg)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict, path: Path) -> WorldManifest:
        """``d`` is the manifest's JSON object, whose header :func:`tridentnet.io.read_format_json` checked.

        Every value is checked for its type and range before use (one line naming ``path`` and the key): names
        that become paths (drive ids and files, the OSM and semantic-map files) must stay inside the world
        folder, drive ids are unique, the origin is a latitude/longitude, destinations are finite local metres.
        """
        if not isinstance(d.get("drives", []), list) or not isinstance(d.get("file_sha256", {}), dict):
            raise InputFileError(path, 'malformed manifest ("drives" must be a list, "file_sha256" an object)')
        d = dict(d)
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputFileError(path, f"malformed manifest (unknown key {unknown[0]!r})")
        for key in ("name", "source", "origin_lat_deg", "origin_lon_deg"):
            if key not in d:
                raise InputFileError(path, f"malformed manifest (no {key!r})")
        for key in ("name", "source", "world_id", "notes"):
            if key in d and not isinstance(d[key], str):
                raise InputFileError(path, f'"{key}" must be a string, got {d[key]!r}')
        for key, limit in (("origin_lat_deg", 90.0), ("origin_lon_deg", 180.0)):
            v = d[key]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or abs(v) > limit:
                raise InputFileError(path, f'"{key}" must be a number of degrees in [-{limit:g}, {limit:g}], got {v!r}')
        for key in ("osm_file", "semantic_map_file"):
            if key in d:
                safe_relative_path(d[key], path, f'"{key}"')
        if not isinstance(d.get("classes_mapped", []), list) or not all(
            isinstance(c, str) for c in d.get("classes_mapped", [])
        ):
            raise InputFileError(path, '"classes_mapped" must be a list of class names')
        if not isinstance(d.get("extra", {}), dict):
            raise InputFileError(path, '"extra" must be an object')
        for rel, digest in d.get("file_sha256", {}).items():
            safe_relative_path(rel, path, '"file_sha256" key')
            if not isinstance(digest, str):
                raise InputFileError(path, f'"file_sha256" of {rel!r} must be a hex string, got {digest!r}')
        entries, seen_ids, seen_files = [], set(), set()
        for k, e in enumerate(d.get("drives", [])):
            where = f"drives[{k}]"
            if not isinstance(e, dict):
                raise InputFileError(path, f"{where} must be an object, got {e!r}")
            extra_keys = sorted(set(e) - {"id", "file", "destination_local_m", "n_frames"})
            if extra_keys or "id" not in e or "file" not in e or "destination_local_m" not in e:
                raise InputFileError(path, f"{where} must have id, file, destination_local_m (and n_frames) only")
            drive_id = safe_name(e["id"], path, f"{where} id")
            rel = safe_relative_path(e["file"], path, f"{where} file")
            if drive_id in seen_ids:
                raise InputFileError(path, f"drive id {drive_id!r} appears twice in drives")
            if rel in seen_files:
                raise InputFileError(path, f"drive file {rel!r} is listed for two drives")
            seen_ids.add(drive_id)
            seen_files.add(rel)
            dest = e["destination_local_m"]
            if (
                not isinstance(dest, list)
                or len(dest) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in dest)
                or not all(math.isfinite(v) and abs(v) <= MAX_LOCAL_M for v in dest)
            ):
                raise InputFileError(
                    path,
                    f"drive {drive_id!r}: destination_local_m must be two finite numbers of metres within "
                    f"{MAX_LOCAL_M / 1000:.0f} km of the origin, got {dest!r}",
                )
            n_frames = e.get("n_frames", 0)
            if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 0:
                raise InputFileError(path, f"drive {drive_id!r}: n_frames must be a non-negative integer")
            entries.append(DriveEntry(drive_id, rel, [float(v) for v in dest], n_frames))
        d["drives"] = entries
        try:
            return cls(**d)
        except TypeError as exc:
            raise InputFileError(path, f"malformed manifest ({exc})") from exc


def refuse_foreign_folder(root: str | Path, format_name: str) -> None:
    """Refuse to write a ``format_name`` folder over one that holds something else.

    Raises:
        TridentnetError: ``root/manifest.json`` exists and is not a ``format_name`` manifest (e.g. a world when
            writing a dataset); the message names both formats. A folder without a manifest passes.
    """
    mpath = Path(root) / "manifest.json"
    if not mpath.exists():
        return
    try:
        raw = json.loads(mpath.read_text())
        found = raw.get("format") if isinstance(raw, dict) else None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        found = None
    if found != format_name:
        what = f"a {found}" if isinstance(found, str) and found else "a manifest.json of an unknown format"
        raise TridentnetError(
            f"{root}: holds {what}, not a {format_name}; refusing to write over it (choose another folder)"
        )


class World:
    """A world folder opened for reading. The semantic map and drives load lazily."""

    def __init__(self, root: str | Path, verify: bool = True) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputFileError(self.root, "world folder not found")
        mpath = require_file(self.root / "manifest.json", "world manifest")
        raw = read_format_json(mpath, FORMAT_NAME, FORMAT_VERSION, "world manifest")
        self.manifest = WorldManifest.from_json(raw, mpath)
        self._semantic_map: SemanticMap | None = None
        require_file(self.osm_path, "OSM file")
        require_file(self.semantic_map_path, "semantic map")
        if verify:
            self.verify()

    @property
    def osm_path(self) -> Path:
        return self.root / self.manifest.osm_file

    @property
    def semantic_map_path(self) -> Path:
        return self.root / self.manifest.semantic_map_file

    @property
    def projection(self) -> LocalProjection:
        return self.manifest.projection

    def verify(self) -> None:
        """Check that the OSM file, the semantic map and the drive logs are the ones this manifest was
        written with (the files listed in ``file_sha256``; worlds written before drive logs were listed
        check only the first two)."""
        drive_files = {e.file for e in self.manifest.drives}
        for rel, expected in self.manifest.file_sha256.items():
            p = self.root / rel
            require_file(p)
            if sha256_file(p) != expected:
                if rel in drive_files:
                    raise InputFileError(
                        p,
                        "drive log changed since manifest.json was written (checksum differs); restore it, "
                        "write the world again (tridentnet world synth / world import), or, for a log you edited on "
                        f"purpose, delete its entry {rel!r} from file_sha256 in manifest.json",
                    )
                raise InputFileError(
                    p, f"does not belong to world {self.manifest.name!r} (checksum differs from manifest.json)"
                )

    def drive_sha256(self, drive_id: str) -> str:
        """SHA-256 of a drive's CSV: from the manifest when listed there (checked by :meth:`verify`), else hashed."""
        for e in self.manifest.drives:
            if e.id == drive_id:
                return self.manifest.file_sha256.get(e.file) or sha256_file(
                    require_file(self.root / e.file, "drive log")
                )
        raise TridentnetError(f"{self.root}: no drive {drive_id!r} in manifest.json")

    @property
    def semantic_map(self) -> SemanticMap:
        if self._semantic_map is None:
            smap = SemanticMap.load(self.semantic_map_path)
            if self.manifest.world_id and smap.world_id and smap.world_id != self.manifest.world_id:
                raise InputFileError(
                    self.semantic_map_path,
                    f"semantic map is from world {smap.world_id!r}, not {self.manifest.world_id!r}",
                )
            self._semantic_map = smap
        return self._semantic_map

    def drive_ids(self) -> list[str]:
        return [d.id for d in self.manifest.drives]

    def load_drive(self, drive_id: str) -> DriveLog:
        for e in self.manifest.drives:
            if e.id == drive_id:
                return DriveLog.from_csv(self.root / e.file, e.id, np.asarray(e.destination_local_m))
        raise TridentnetError(f"{self.root}: no drive {drive_id!r} in manifest.json")

    def drives(self) -> list[DriveLog]:
        return [self.load_drive(i) for i in self.drive_ids()]


def write_world(
    root: str | Path,
    manifest: WorldManifest,
    semantic_map: SemanticMap,
    drives: list[DriveLog],
    osm_xml: str | None = None,
) -> Path:
    """Write a complete world folder atomically file by file (manifest last, so a half-written world
    never has a manifest). ``osm_xml`` is the OSM text; if None, ``root/manifest.osm_file`` must exist."""
    root = Path(root)
    refuse_foreign_folder(root, FORMAT_NAME)
    with OutputLock(root, "world write"):
        refuse_foreign_folder(root, FORMAT_NAME)
        return _write_world_locked(root, manifest, semantic_map, drives, osm_xml)


def _write_world_locked(
    root: Path, manifest: WorldManifest, semantic_map: SemanticMap, drives: list[DriveLog], osm_xml: str | None
) -> Path:
    if osm_xml is not None:
        atomic_write_text(root / manifest.osm_file, osm_xml)
    semantic_map.world_id = manifest.world_id
    semantic_map.save(root / manifest.semantic_map_file)
    entries = []
    for d in drives:
        rel = f"drives/{safe_name(d.drive_id, root / 'manifest.json', 'drive id')}.csv"
        atomic_write_text(root / rel, d.to_csv())
        entries.append(DriveEntry(d.drive_id, rel, [float(v) for v in d.destination_xy_m], len(d)))
    manifest.drives = entries
    manifest.file_sha256 = {
        manifest.osm_file: sha256_file(root / manifest.osm_file),
        manifest.semantic_map_file: sha256_file(root / manifest.semantic_map_file),
        **{e.file: sha256_file(root / e.file) for e in entries},
    }
    atomic_write_json(root / "manifest.json", manifest.to_json())
    return root
