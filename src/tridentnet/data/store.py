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

Writing: :class:`ShardWriter` writes one shard (to a temporary folder, renamed into place whole, its files'
SHA-256 recorded in ``shard.json``); :func:`write_manifest` splits the drives and writes ``manifest.json`` from
the shards written. The build pipeline (``tridentnet.data.build``), the avl-v1 importer and the test fixtures
all write datasets through these two.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tridentnet import __version__
from tridentnet.batch import ROUTE_POINT_COLUMNS
from tridentnet.data.manoeuvre import MANOEUVRE_NAMES
from tridentnet.data.packed import CODECS, IMAGE_KEYS, PackedImages, pack_npy_in_place, packed_files
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.input_spec import InputSpec, input_spec_from_legacy
from tridentnet.io import atomic_write_json, atomic_write_text, read_format_json, safe_name
from tridentnet.io import sha256_file as sha256_bytes_of  # noqa: F401 - the name build.py imports

if TYPE_CHECKING:
    from tridentnet.data.build import BuildConfig

FORMAT_NAME = "tridentnet-dataset"
#: 2 stores the input spec whole (``manifest["input_spec"]``); version 1 is read through ``input_spec_from_legacy``.
FORMAT_VERSION = 2
SAMPLE_ID_STRIDE = 1_000_000
SHARD_ARRAYS = ("semantic", "plan", "route_points", "waypoints")
SHARD_FILES = ("semantic.npy", "plan.npy", "route_points.npy", "waypoints.npy", "frames.npz", "drive.npz", "shard.json")
#: the files of a shard whose images are packed (``--image-codec zlib``, :mod:`tridentnet.data.packed`).
PACKED_SHARD_FILES = (*(f for k in IMAGE_KEYS for f in packed_files(k)), *SHARD_FILES[2:])
FRAME_FIELDS = ("frame", "t_s", "pose_xy_m", "pose_yaw_rad", "gps_xy_m", "gps_yaw_rad", "speed_mps", "manoeuvre")
SPLITS = ("train", "test")


def write_npz_deterministic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an uncompressed ``.npz`` (readable by ``np.load``) with fixed zip metadata: same arrays, same bytes."""
    Path(path).write_bytes(npz_bytes(arrays))


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of an uncompressed ``.npz`` of ``arrays`` with fixed zip metadata (same arrays, same bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            arr_buf = io.BytesIO()
            np.save(arr_buf, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, arr_buf.getvalue())
    return buf.getvalue()


def shard_files_of(shard_dir: Path) -> tuple[str, ...]:
    """The files of the shard at ``shard_dir``: :data:`PACKED_SHARD_FILES` when its images are packed, else
    :data:`SHARD_FILES`."""
    packed = (Path(shard_dir) / packed_files("semantic")[0]).is_file()
    return PACKED_SHARD_FILES if packed and not (Path(shard_dir) / "semantic.npy").is_file() else SHARD_FILES


def shard_complete(shard_dir: Path, fingerprint: dict, verify: bool = True) -> bool:
    """True if ``shard_dir`` holds every file, was built with the parameters in ``fingerprint`` and (``verify``)
    every file still has the SHA-256 recorded in its ``shard.json`` (a truncated or edited shard is not
    complete: the build writes it again)."""
    files = shard_files_of(shard_dir)
    if not all((shard_dir / f).is_file() for f in files):
        return False
    try:
        meta = json.loads((shard_dir / "shard.json").read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return False
    if not isinstance(meta, dict) or meta.get("fingerprint") != fingerprint:
        return False
    if not verify:
        return True
    recorded = meta.get("sha256")
    if not isinstance(recorded, dict) or set(recorded) != {f for f in files if f != "shard.json"}:
        return False
    try:
        return all(sha256_bytes_of(shard_dir / f) == h for f, h in recorded.items())
    except OSError:
        return False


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

    def waypoints_all(self) -> np.ndarray:
        """(N, H, 2) float32 ground-truth waypoints of the whole split, ego frame metres (no images read)."""
        if not self._shards:
            return np.zeros((0, self.horizon, 2), dtype=np.float32)
        return np.concatenate([np.asarray(s.arrays["waypoints"], dtype=np.float32) for s in self._shards])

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


def _is_int(v: object, low: int = 0) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= low


def check_manifest(manifest: dict[str, Any], mpath: Path) -> None:
    """Check the values a reader uses: types, ranges, drive ids (one path component each), splits that name
    listed drives. Raises :class:`InputFileError` naming ``mpath`` and the key."""
    for key in ("horizon", "spacing_m", "splits", "drives", "n_train", "n_test"):
        if key not in manifest:
            raise InputFileError(mpath, f"manifest lacks {key!r}")
    if not _is_int(manifest["horizon"], 1) or manifest["horizon"] > 1000:
        raise InputFileError(mpath, f'"horizon" must be an integer in 1..1000, got {manifest["horizon"]!r}')
    s = manifest["spacing_m"]
    if isinstance(s, bool) or not isinstance(s, int | float) or not (0 < s < 1000):
        raise InputFileError(mpath, f'"spacing_m" must be a positive number of metres (< 1000), got {s!r}')
    for key in ("n_train", "n_test"):
        if not _is_int(manifest[key]):
            raise InputFileError(mpath, f'"{key}" must be a non-negative integer, got {manifest[key]!r}')
    drives = manifest["drives"]
    if not isinstance(drives, list) or not all(isinstance(d, dict) for d in drives):
        raise InputFileError(mpath, '"drives" must be a list of objects')
    ids = set()
    for k, d in enumerate(drives):
        drive_id = safe_name(d.get("id"), mpath, f"drives[{k}] id")
        if drive_id in ids:
            raise InputFileError(mpath, f"drive id {drive_id!r} appears twice in drives")
        ids.add(drive_id)
        if not _is_int(d.get("index")) or d["index"] >= 2**40:
            raise InputFileError(mpath, f"drives[{k}] index must be a non-negative integer, got {d.get('index')!r}")
    splits = manifest["splits"]
    if (
        not isinstance(splits, dict)
        or not all(isinstance(v, list) for v in splits.values())
        or not set(SPLITS) <= set(splits)
    ):
        raise InputFileError(mpath, '"splits" must map "train" and "test" to lists of drive ids')
    for name, members in splits.items():
        for d in members:
            if not isinstance(d, str) or d not in ids:
                raise InputFileError(mpath, f"split {name!r} names drive {d!r}, which is not in drives")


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
        check_manifest(manifest, mpath)
        self.manifest = manifest
        self.horizon = int(manifest["horizon"])
        self.spacing_m = float(manifest["spacing_m"])
        self.manoeuvre_names = tuple(manifest.get("manoeuvre_names", MANOEUVRE_NAMES))
        if "input_spec" in manifest:
            self._input_spec = InputSpec.from_dict(manifest["input_spec"], str(mpath))
        else:  # a version-1 manifest: sizes and resolutions in its images / route_points sections
            self._input_spec = input_spec_from_legacy(manifest, str(mpath))
        self._drive_index = {d["id"]: int(d["index"]) for d in manifest["drives"]}
        self._splits: dict[str, SplitView] = {}

    @property
    def input_spec(self) -> InputSpec:
        """The sizes, resolutions and layouts of this dataset's inputs (``manifest["input_spec"]``)."""
        return self._input_spec

    def shard_dir(self, drive_id: str) -> Path:
        """The folder of a drive's shard: ``shards/<id>``, or where a merged dataset (:mod:`tridentnet.data.multi`)
        says it is (``manifest["shard_paths"]``, relative to this dataset)."""
        return self.root / self.manifest.get("shard_paths", {}).get(drive_id, f"shards/{drive_id}")

    def _open_shard(self, drive_id: str) -> _Shard:
        sdir = self.shard_dir(drive_id)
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
        for key in ("waypoints", "route_points"):  # small arrays: a NaN here would surface as a NaN loss
            arr = arrays[key]
            if arr.dtype.kind != "f" or arr.ndim != 3:
                raise InputFileError(sdir / f"{key}.npy", f"expected a 3-d float array, got {arr.dtype} {arr.shape}")
            bad = ~np.isfinite(np.asarray(arr)).all(axis=(1, 2))
            if bad.any():
                raise InputFileError(
                    sdir / f"{key}.npy",
                    f"sample {int(np.flatnonzero(bad)[0])} holds NaN or infinite values (corrupt shard; rebuild it "
                    "with tridentnet dataset build)",
                )
        for key in ("semantic", "plan"):
            if arrays[key].dtype != np.uint8 or len(arrays[key].shape) != 3:
                raise InputFileError(
                    sdir / f"{key}.npy", f"expected (n, H, W) uint8, got {arrays[key].dtype} {arrays[key].shape}"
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


# ------------------------------------------------------------------------------------------------- writing
class ShardWriter:
    """Writes one drive's shard into ``<shards_dir>/.tmp-<id>-<pid>``; :meth:`finish` renames it into place.

    Fill ``semantic`` (n, S, S) u8 and ``plan`` (n, P, P) u8 (memory-mapped files), ``route_points``
    (n, 2·n_each, 6) f32 (ego frame, GPS pose) and ``waypoints`` (n, H, 2) f32 (ego frame metres), then call
    :meth:`finish` with the per-sample frame fields and the whole drive.

    Args:
        shards_dir: the folder the shard goes into (``<dataset>/shards`` or a staging folder).
        drive_id: the drive (one path component; checked).
        drive_index: its index in the world (sample ids are ``drive_index * 1_000_000 + frame``).
        n: number of samples.
        horizon: H, waypoints per sample.
        semantic_size_px, plan_size_px: image sizes S and P.
        route_points_each: route points before and after the ego.
    """

    def __init__(
        self,
        shards_dir: Path,
        drive_id: str,
        drive_index: int,
        n: int,
        horizon: int,
        semantic_size_px: int,
        plan_size_px: int,
        route_points_each: int,
        image_codec: str = "raw",
    ) -> None:
        from numpy.lib.format import open_memmap

        if image_codec not in CODECS:
            raise ValueError(f"image codec must be one of {', '.join(CODECS)}, got {image_codec!r}")
        self.image_codec = image_codec

        self.shards_dir = Path(shards_dir)
        self.drive_id = safe_name(drive_id, self.shards_dir, "drive id")
        self.drive_index = int(drive_index)
        self.tmp = self.shards_dir / f".tmp-{drive_id}-{os.getpid()}"
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir(parents=True)
        s_px, p_px = semantic_size_px, plan_size_px
        self.semantic = open_memmap(self.tmp / "semantic.npy", mode="w+", dtype=np.uint8, shape=(n, s_px, s_px))
        self.plan = open_memmap(self.tmp / "plan.npy", mode="w+", dtype=np.uint8, shape=(n, p_px, p_px))
        self.route_points = np.zeros((n, 2 * route_points_each, len(ROUTE_POINT_COLUMNS)), dtype=np.float32)
        self.waypoints = np.zeros((n, horizon, 2), dtype=np.float32)
        self.n = n

    def finish(self, frames: dict[str, np.ndarray], drive: dict[str, np.ndarray], fingerprint: dict) -> Path:
        """Write the small arrays, ``frames.npz``, ``drive.npz`` and ``shard.json`` and move the shard into
        ``<shards_dir>/<drive_id>`` (replacing an older shard of that drive). Returns the shard folder.

        Args:
            frames: per-sample fields :data:`FRAME_FIELDS`, each (n, ...) (cast to the format's dtypes).
            drive: the whole drive: ``t_s``, ``xy_m`` (N, 2), ``yaw_rad``, ``speed_mps`` (and optionally
                ``destination_xy_m`` (2,)), local metres.
            fingerprint: what the shard was built from (compared by :func:`shard_complete` on a rerun).
        """
        missing = [k for k in FRAME_FIELDS if k not in frames]
        if missing:
            raise ValueError(f"ShardWriter.finish: frames lacks {', '.join(missing)}")
        self.semantic.flush()
        self.plan.flush()
        self.semantic = self.plan = None
        tmp = self.tmp
        packed = {k: pack_npy_in_place(tmp, k) for k in IMAGE_KEYS} if self.image_codec == "zlib" else None
        np.save(tmp / "route_points.npy", self.route_points, allow_pickle=False)
        np.save(tmp / "waypoints.npy", self.waypoints.astype(np.float32), allow_pickle=False)
        dtypes = {"frame": np.int32, "speed_mps": np.float32, "manoeuvre": np.uint8}
        write_npz_deterministic(
            tmp / "frames.npz", {k: np.asarray(frames[k], dtype=dtypes.get(k, np.float64)) for k in FRAME_FIELDS}
        )
        write_npz_deterministic(tmp / "drive.npz", {k: np.asarray(v, dtype=np.float64) for k, v in drive.items()})
        meta = {
            "drive_id": self.drive_id,
            "drive_index": self.drive_index,
            "n": self.n,
            "fingerprint": fingerprint,
            "manoeuvre_counts": manoeuvre_counts(frames["manoeuvre"]),
            "sha256": {f: sha256_bytes_of(tmp / f) for f in shard_files_of(tmp) if f != "shard.json"},
            **({"packed": {k: list(v) for k, v in packed.items()}} if packed else {}),
        }
        atomic_write_text(tmp / "shard.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
        os.chmod(tmp / "shard.json", 0o644)  # readable like the arrays (mkstemp creates 0600)
        _fsync_dir_files(tmp)
        final = self.shards_dir / self.drive_id
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
        return final


def _fsync_dir_files(folder: Path) -> None:
    for p in sorted(folder.iterdir()):
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def is_shard_folder(path: Path) -> bool:
    """True for a folder we wrote as a shard (it holds ``shard.json``): the only folders a build may delete."""
    return path.is_dir() and not path.is_symlink() and (path / "shard.json").is_file()


def manoeuvre_counts(labels: np.ndarray) -> dict[str, int]:
    """Count of each manoeuvre name in ``labels`` (n,) uint8."""
    counts = np.bincount(np.asarray(labels, dtype=np.int64), minlength=len(MANOEUVRE_NAMES))
    return {name: int(counts[i]) for i, name in enumerate(MANOEUVRE_NAMES)}


def split_drives(drive_ids: list[str], n_samples: list[int], test_fraction: float, seed: int) -> dict[str, list[str]]:
    """Train/test split by drive, deterministic in ``seed``, aiming at ``test_fraction`` of the samples.

    Drives are visited in a seeded permutation; each goes to the split further below its target share of
    the total sample count (ties → train). Drives keep the world's order inside each split.
    """
    order = np.random.default_rng(seed).permutation(len(drive_ids))
    total = float(sum(n_samples))
    target = {"train": (1.0 - test_fraction) * total, "test": test_fraction * total}
    have = {"train": 0.0, "test": 0.0}
    chosen: dict[str, str] = {}
    for j in order:
        name = max(SPLITS, key=lambda s: (target[s] - have[s]) / max(target[s], 1e-9))
        chosen[drive_ids[j]] = name
        have[name] += n_samples[j]
    return {s: [d for d in drive_ids if chosen.get(d) == s] for s in SPLITS}


def write_manifest(
    out_dir: Path,
    cfg: BuildConfig,
    world_info: dict[str, Any],
    drives: list[tuple[str, int]],
    extra: dict[str, Any] | None = None,
    splits: dict[str, list[str]] | None = None,
) -> dict[str, Any]:
    """Split the drives (unless ``splits`` is given) and write ``manifest.json`` (the last file of a build).

    Sample counts, manoeuvre counts and the content hash come from the ``shard.json`` of each drive's shard
    under ``out_dir/shards`` (a drive without a shard has no samples).

    Args:
        out_dir: the dataset folder.
        cfg: the build parameters (a :class:`~tridentnet.data.build.BuildConfig`; recorded whole).
        world_info: what the dataset was built from (name, source, world_id, file hashes, n_drives).
        drives: (drive id, drive index) of every drive of the world, in the world's order.
        extra: more top-level keys (e.g. ``imported_from``).
        splits: ``{"train": [ids], "test": [ids]}`` to use instead of :func:`split_drives`.
    """
    shards_dir = Path(out_dir) / "shards"
    metas: dict[str, dict[str, Any]] = {}
    for d, _ in drives:
        p = shards_dir / d / "shard.json"
        if p.is_file():
            metas[d] = json.loads(p.read_text())
    with_samples = [d for d, _ in drives if d in metas and int(metas[d]["n"]) > 0]
    n_of = {d: int(metas[d]["n"]) if d in metas else 0 for d, _ in drives}
    if splits is None:
        splits = split_drives(with_samples, [n_of[d] for d in with_samples], cfg.test_fraction, cfg.split_seed)
    split_of = {d: s for s, ds in splits.items() for d in ds}
    content = json.dumps({d: metas[d]["sha256"] for d in with_samples}, sort_keys=True).encode()
    manoeuvres = {}
    for s in SPLITS:
        manoeuvres[s] = {
            name: int(sum(metas[d]["manoeuvre_counts"].get(name, 0) for d in splits[s])) for name in MANOEUVRE_NAMES
        }
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "created_by": f"tridentnet {__version__}",
        "horizon": cfg.horizon,
        "spacing_m": cfg.spacing_m,
        "world": world_info,
        "build": {k: v for k, v in asdict(cfg).items() if k != "input_spec"},
        "input_spec": cfg.input_spec.to_dict(),
        "images": {
            "semantic": {"pose": "precise", "dtype": "uint8", "values": "class ids (tridentnet.scene.classes)"},
            "plan": {"pose": "gps", "dtype": "uint8", "values": {"0": "background", "1": "road", "2": "route"}},
        },
        "route_points": {"columns": list(ROUTE_POINT_COLUMNS), "pose": "gps"},
        "waypoints": {
            "frame": "ego (x forward, y left, rear axle)",
            "unit": "m",
            "pose": "precise",
            "rule": "reference.md §2: densify 0.2 m up to 60 m, keep each point >= S m from the last",
        },
        "manoeuvre_names": list(MANOEUVRE_NAMES),
        "sample_id": "drive index * 1000000 + frame",
        "drives": [{"id": d, "index": i, "n_samples": n_of[d], "split": split_of.get(d)} for d, i in drives],
        "split_rule": {"by": "drive", "test_fraction": cfg.test_fraction, "seed": cfg.split_seed},
        "splits": splits,
        "n_train": int(sum(n_of[d] for d in splits["train"])),
        "n_test": int(sum(n_of[d] for d in splits["test"])),
        "manoeuvres": manoeuvres,
        "content_sha256": hashlib.sha256(content).hexdigest(),
    }
    if extra:
        manifest.update(extra)
    atomic_write_json(Path(out_dir) / "manifest.json", manifest)
    return manifest
