"""The dataset format (version 1) and :class:`DatasetReader` (see ``docs/dataset-format.md``).

Layout::

    dataset/
      manifest.json                 written last: a folder without it is not (yet) a dataset
      shards/<drive_id>/            one folder per drive, written to shards/.tmp-<drive_id>-* then renamed
        semantic.npy                (n, 400, 400) uint8 class ids, heading-up, 0.2 m/px, precise pose
        plan.npy                    (n, 200, 200) uint8 codes 0 background / 1 road / 2 route, 0.5 m/px, GPS pose
        route_points.npy            (n, 50, 6) float32 (x_m, y_m ego frame, valid, crossing, signal, stop), GPS pose
        waypoints.npy               (n, H, 2) float32, ego frame (x forward, y left) metres, precise pose
        frames.npz                  per sample: frame (n,) int32, t_s, pose_xy_m (n, 2), pose_yaw_rad, gps_xy_m,
                                    gps_yaw_rad, speed_mps, manoeuvre (n,) uint8
        drive.npz                   the whole drive (N frames): t_s, xy_m (N, 2), yaw_rad, speed_mps
        shard.json                  drive id and index, n, build parameters (the shard's fingerprint)

Every ``.npy`` is plain ``np.save`` output (memory-mappable); ``.npz`` files are written with fixed zip
timestamps so identical inputs give identical bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tridentnet.data.manoeuvre import MANOEUVRE_NAMES
from tridentnet.data.packed import IMAGE_KEYS, PackedImages, packed_files
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.io import read_format_json

FORMAT_NAME = "tridentnet-dataset"
FORMAT_VERSION = 1
SAMPLE_ID_STRIDE = 1_000_000
SHARD_ARRAYS = ("semantic", "plan", "route_points", "waypoints")
SHARD_FILES = ("semantic.npy", "plan.npy", "route_points.npy", "waypoints.npy", "frames.npz", "drive.npz", "shard.json")
#: the files of a shard whose images are packed (``--image-codec zlib``, :mod:`tridentnet.data.packed`).
PACKED_SHARD_FILES = (*(f for k in IMAGE_KEYS for f in packed_files(k)), *SHARD_FILES[2:])
FRAME_FIELDS = ("frame", "t_s", "pose_xy_m", "pose_yaw_rad", "gps_xy_m", "gps_yaw_rad", "speed_mps", "manoeuvre")
SPLITS = ("train", "test")


def write_npz_deterministic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an uncompressed ``.npz`` (readable by ``np.load``) with fixed zip metadata: same arrays, same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            arr_buf = io.BytesIO()
            np.save(arr_buf, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, arr_buf.getvalue())
    Path(path).write_bytes(buf.getvalue())


def sha256_bytes_of(path: Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def shard_files_of(shard_dir: Path) -> tuple[str, ...]:
    """The files of the shard at ``shard_dir``: :data:`PACKED_SHARD_FILES` when its images are packed, else
    :data:`SHARD_FILES`."""
    packed = (Path(shard_dir) / packed_files("semantic")[0]).is_file()
    return PACKED_SHARD_FILES if packed and not (Path(shard_dir) / "semantic.npy").is_file() else SHARD_FILES


def shard_complete(shard_dir: Path, fingerprint: dict) -> bool:
    """True if ``shard_dir`` holds every file and was built with the parameters in ``fingerprint``."""
    if not all((shard_dir / f).is_file() for f in shard_files_of(shard_dir)):
        return False
    try:
        meta = json.loads((shard_dir / "shard.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return False
    return meta.get("fingerprint") == fingerprint


def sample_ids_for(drive_index: int, frames: np.ndarray) -> np.ndarray:
    """Stable sample ids (n,) int64: ``drive_index * 1_000_000 + frame``."""
    return np.int64(drive_index) * SAMPLE_ID_STRIDE + np.asarray(frames, dtype=np.int64)


@dataclass
class _Shard:
    drive_id: str
    drive_index: int
    arrays: dict[str, np.ndarray]  # memory-mapped (n, ...) arrays
    frames: dict[str, np.ndarray]

    @property
    def n(self) -> int:
        return int(len(self.frames["frame"]))


class SplitView:
    """The samples of one split, over memory-mapped shards (in the manifest's drive order)."""

    def __init__(self, name: str, shards: list[_Shard], horizon: int) -> None:
        self.name = name
        self.horizon = horizon
        self._shards = shards
        counts = np.array([s.n for s in shards], dtype=np.int64)
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        self._shard_of = np.repeat(np.arange(len(shards), dtype=np.int64), counts)
        self._local = np.arange(int(self._starts[-1]), dtype=np.int64) - self._starts[self._shard_of]

        def cat(key: str, dtype, shape_tail=()) -> np.ndarray:
            if not shards:
                return np.zeros((0, *shape_tail), dtype=dtype)
            return np.concatenate([np.asarray(s.frames[key], dtype=dtype) for s in shards])

        self.manoeuvre = cat("manoeuvre", np.uint8)
        self.speed_mps = cat("speed_mps", np.float32)
        self.frame = cat("frame", np.int64)
        self.sample_ids = (
            np.concatenate([sample_ids_for(s.drive_index, s.frames["frame"]) for s in shards])
            if shards
            else np.zeros(0, dtype=np.int64)
        )
        self.drive_ids = [s.drive_id for s in shards]

    def __len__(self) -> int:
        return int(self._starts[-1])

    def frames(self, key: str) -> np.ndarray:
        """A per-sample field of ``frames.npz`` (e.g. ``"pose_xy_m"``) over the whole split, (N, ...)."""
        if not self._shards:
            return np.zeros(0)
        return np.concatenate([np.asarray(s.frames[key]) for s in self._shards])

    def get(self, indices) -> dict[str, np.ndarray]:
        """Samples at ``indices`` (B,) (ints in [0, len)) as a dict of numpy arrays, in the order given.

        Keys: "semantic" (B, 400, 400) u8, "plan" (B, 200, 200) u8, "route_points" (B, 50, 6) f32,
        "waypoints" (B, H, 2) f32, "manoeuvre" (B,) u8, "speed_mps" (B,) f32, "sample_id" (B,) int64.
        """
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        n = len(self)
        if idx.size and (idx.min() < -n or idx.max() >= n):
            raise IndexError(f"sample index out of range for split {self.name!r} of {n} samples")
        idx = np.where(idx < 0, idx + n, idx)
        shard_of = self._shard_of[idx]
        local = self._local[idx]
        out: dict[str, np.ndarray] = {}
        for key in SHARD_ARRAYS:
            ref = self._shards[0].arrays[key] if self._shards else None
            tail = ref.shape[1:] if ref is not None else ()
            dst = np.empty((len(idx), *tail), dtype=ref.dtype if ref is not None else np.float32)
            for si in np.unique(shard_of):
                sel = np.flatnonzero(shard_of == si)
                dst[sel] = self._shards[int(si)].arrays[key][local[sel]]
            out[key] = dst
        out["manoeuvre"] = self.manoeuvre[idx]
        out["speed_mps"] = self.speed_mps[idx]
        out["sample_id"] = self.sample_ids[idx]
        return out


class DatasetReader:
    """A dataset folder opened for reading; validates the manifest and the shards it lists.

    Args:
        path: the dataset folder (holding ``manifest.json`` and ``shards/``).
    """

    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        mpath = self.root / "manifest.json"
        if not self.root.is_dir():
            raise InputFileError(self.root, "dataset folder not found")
        if not mpath.is_file():
            raise InputFileError(self.root, "not a tridentnet dataset (no manifest.json; was the build interrupted?)")
        manifest = read_format_json(mpath, FORMAT_NAME, FORMAT_VERSION, "dataset manifest")
        for key in ("horizon", "spacing_m", "splits", "drives"):
            if key not in manifest:
                raise InputFileError(mpath, f"manifest lacks {key!r}")
        self.manifest = manifest
        self.horizon = int(manifest["horizon"])
        self.spacing_m = float(manifest["spacing_m"])
        self.manoeuvre_names = tuple(manifest.get("manoeuvre_names", MANOEUVRE_NAMES))
        self._drive_index = {d["id"]: int(d["index"]) for d in manifest["drives"]}
        self._splits: dict[str, SplitView] = {}

    def _open_shard(self, drive_id: str) -> _Shard:
        # a merged dataset (tridentnet.data.multi) says where each drive's shard is
        sdir = self.root / self.manifest.get("shard_paths", {}).get(drive_id, f"shards/{drive_id}")
        files = shard_files_of(sdir)
        for f in files:
            if not (sdir / f).is_file():
                raise InputFileError(sdir / f, "shard file missing (dataset incomplete; rebuild to resume)")
        arrays = {}
        if files is PACKED_SHARD_FILES:
            try:
                shapes = json.loads((sdir / "shard.json").read_text())["packed"]
                for key in IMAGE_KEYS:
                    arrays[key] = PackedImages(sdir, key, tuple(shapes[key]))
            except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
                raise InputFileError(sdir / "shard.json", f"lacks the packed image shapes ({exc})") from exc
        for key in SHARD_ARRAYS:
            if key in arrays:
                continue
            try:
                arrays[key] = np.load(sdir / f"{key}.npy", mmap_mode="r", allow_pickle=False)
            except ValueError as exc:
                raise InputFileError(sdir / f"{key}.npy", f"unreadable array ({exc})") from exc
        try:
            with np.load(sdir / "frames.npz", allow_pickle=False) as z:
                frames = {k: z[k] for k in z.files}
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
            raise InputFileError(sdir / "frames.npz", f"unreadable (truncated or corrupt) archive ({exc})") from exc
        missing = [f for f in FRAME_FIELDS if f not in frames]
        if missing:
            raise InputFileError(sdir / "frames.npz", f"lacks {', '.join(missing)}")
        n = len(frames["frame"])
        for key, arr in arrays.items():
            if arr.shape[0] != n:
                raise InputFileError(sdir / f"{key}.npy", f"has {arr.shape[0]} samples, frames.npz has {n}")
        if arrays["waypoints"].shape[1:] != (self.horizon, 2):
            raise InputFileError(
                sdir / "waypoints.npy", f"shape {arrays['waypoints'].shape} does not match horizon {self.horizon}"
            )
        return _Shard(drive_id, self._drive_index[drive_id], arrays, frames)

    def split(self, name: str) -> SplitView:
        """The :class:`SplitView` of ``"train"`` or ``"test"``."""
        if name not in self.manifest["splits"]:
            raise TridentnetError(f"{self.root}: no split {name!r} (has {', '.join(self.manifest['splits'])})")
        if name not in self._splits:
            shards = [self._open_shard(d) for d in self.manifest["splits"][name]]
            self._splits[name] = SplitView(name, shards, self.horizon)
        return self._splits[name]

    def info(self) -> dict:
        """The summary of ``tridentnet dataset info``."""
        m = self.manifest
        return {
            "n_train": int(m["n_train"]),
            "n_test": int(m["n_test"]),
            "horizon": self.horizon,
            "spacing_m": self.spacing_m,
            "train_drives": list(m["splits"]["train"]),
            "test_drives": list(m["splits"]["test"]),
            "manoeuvres": m["manoeuvres"],
        }
