"""INTERACTION dataset recordings (track CSVs + the scene's Lanelet2 map) → a tridentnet world.

What is read:

- ``vehicle_tracks_*.csv`` (10 Hz): ``track_id, frame_id, timestamp_ms, agent_type, x, y, vx, vy, psi_rad,
  length, width``; ``x, y`` are the box centre in the scene's metric frame, ``psi_rad`` the heading. Agent types
  ``car`` and ``truck``/``bus`` (the dataset also has ``pedestrian/bicycle``, never a drive). Every CSV given is a
  recording of the same scene; drive ids are ``<map>_<csv>-<track_id>``;
- the scene's Lanelet2 map (read by :func:`tridentnet.world.importers.lanelet2.load_lanelet2`, then
  :func:`~tridentnet.world.importers.lanelet2.to_recording_map`): its lat/lon are not places on Earth but the
  scene's x/y projected as the INTERACTION tools do it, UTM around lat/lon (0, 0) (zone 31, minus the UTM
  coordinates of (0, 0)); the same projection brings them back to the tracks' frame (the tracks lie 0.5 m
  from the lanelet centre lines this way, 0.8 m with a transverse Mercator at (0, 0)).

The world's local frame is the scene's x/y (not georeferenced; stated in the manifest). ``roads.osm`` is made
from the lanelets' successors (shared nodes, or ends within 1 m) and same-direction neighbours.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from tridentnet.errors import InputFileError, require_file
from tridentnet.world.importers.lanelet2 import load_lanelet2, to_recording_map
from tridentnet.world.importers.lanelet2 import utm_origin_xy_from_latlon as xy_from_latlon
from tridentnet.world.importers.recording import (
    AgentTrack,
    Recording,
    RecordingImportResult,
    write_recording_world,
)

FloatArray = npt.NDArray[np.float64]

COLUMNS = ("track_id", "frame_id", "timestamp_ms", "agent_type", "x", "y", "vx", "vy", "psi_rad", "length", "width")
AGENT_TYPES = {"car": "car", "truck": "truck", "bus": "bus", "truck_bus": "truck"}


def read_tracks(path: str | Path) -> list[AgentTrack]:
    """The tracks of one INTERACTION CSV (every agent type), sorted by track id.

    Raises:
        InputFileError: unreadable, missing columns, non-numeric values (one line naming the file).
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    path = require_file(path, "INTERACTION track CSV")
    try:
        table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(strings_can_be_null=False))
    except (pa.ArrowInvalid, UnicodeDecodeError, OSError) as exc:
        raise InputFileError(path, f"not a readable CSV ({exc})") from exc
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise InputFileError(path, f"not an INTERACTION track file: missing columns {', '.join(missing)}")
    if table.num_rows == 0:
        raise InputFileError(path, "no rows")
    cols = {}
    for c in COLUMNS:
        col = table.column(c)
        if c == "agent_type":
            cols[c] = np.asarray(col.to_pylist(), dtype=object)
            continue
        try:
            cols[c] = np.asarray(col.cast(pa.float64()).to_numpy(zero_copy_only=False), dtype=np.float64)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
            raise InputFileError(path, f"column {c} is not numeric ({exc})") from exc
    ids = cols["track_id"]
    if not np.isfinite(ids).all():
        raise InputFileError(path, "track_id holds empty or NaN values")
    tracks = []
    for tid in np.unique(ids):
        sel = np.flatnonzero(ids == tid)  # file order: a time that goes back is an error, not re-sorted
        tid_s = str(int(tid)) if float(tid).is_integer() else str(tid)
        atype = str(cols["agent_type"][sel[0]])
        length = float(np.nanmedian(cols["length"][sel])) if np.isfinite(cols["length"][sel]).any() else None
        width = float(np.nanmedian(cols["width"][sel])) if np.isfinite(cols["width"][sel]).any() else None
        tracks.append(
            AgentTrack(
                track_id=f"{path.stem}-{tid_s}",
                agent_type=AGENT_TYPES.get(atype, atype.replace("/", "_")),
                t_s=cols["timestamp_ms"][sel] / 1000.0,
                xy_m=np.column_stack([cols["x"][sel], cols["y"][sel]]),
                yaw_rad=cols["psi_rad"][sel],
                length_m=length,
                width_m=width,
                source_file=path,
            )
        )
    return tracks


def import_interaction(
    tracks_csv: list[str | Path],
    map_path: str | Path,
    out: str | Path,
    agents: str = "vehicles",
    min_track_m: float = 20.0,
    seed: int = 0,
    progress: bool = True,
) -> RecordingImportResult:
    """Import INTERACTION track CSVs recorded on the scene of ``map_path`` as one world at ``out``."""
    map_path = Path(map_path)
    lmap = load_lanelet2(map_path, xy_from_latlon)
    files = [require_file(p, "INTERACTION track CSV") for p in map(Path, tracks_csv)]
    tracks = [tr for p in files for tr in read_tracks(p)]
    dts = np.concatenate([np.diff(tr.t_s) for tr in tracks if len(tr.t_s) > 1] or [np.zeros(0)])
    rec = Recording(
        name=map_path.stem,
        source="interaction",
        files=[*files, map_path],
        map_file=map_path,
        map=to_recording_map(lmap),
        tracks=tracks,
        crs=None,
        dt_s=round(float(np.median(dts)), 6) if len(dts) else None,
        notes=f"INTERACTION scene {map_path.stem} (research use, non-commercial); Lanelet2 map.",
        extra={"map_file": str(map_path), "track_files": [str(p) for p in files], "n_lanelets": len(lmap.lanelets)},
    )
    return write_recording_world(rec, out, agents, min_track_m, seed, progress=progress)
