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
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from tridentnet.errors import InputFileError, TridentnetError, require_file
from tridentnet.geometry.projection import LocalProjection
from tridentnet.io import atomic_write_json, atomic_write_text, read_format_json, sha256_file
from tridentnet.scene.semantic_map import SemanticMap

FORMAT_NAME = "tridentnet-world"
FORMAT_VERSION = 1
DRIVE_COLUMNS = ("t_s", "x_m", "y_m", "yaw_rad", "speed_mps", "gps_x_m", "gps_y_m", "gps_yaw_rad")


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
            raise InputFileError(path, "drive log holds NaN or infinite values")
        if len(table) > 1 and np.any(np.diff(table[:, 0]) <= 0):
            raise InputFileError(path, "timestamps t_s are not strictly increasing")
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
        """``d`` is the manifest's JSON object, whose header :func:`tridentnet.io.read_format_json` checked."""
        if not isinstance(d.get("drives", []), list) or not isinstance(d.get("file_sha256", {}), dict):
            raise InputFileError(path, 'malformed manifest ("drives" must be a list, "file_sha256" an object)')
        d = dict(d)
        try:
            d["drives"] = [DriveEntry(**e) for e in d.get("drives", [])]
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
                        "drive log changed since manifest.json was written (checksum differs); "
                        "rewrite the world with write_world",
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
    root.mkdir(parents=True, exist_ok=True)
    if osm_xml is not None:
        atomic_write_text(root / manifest.osm_file, osm_xml)
    semantic_map.world_id = manifest.world_id
    semantic_map.save(root / manifest.semantic_map_file)
    entries = []
    for d in drives:
        rel = f"drives/{d.drive_id}.csv"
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
