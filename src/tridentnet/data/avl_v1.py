"""The lab's v1 dataset layout (``../shared/docs/reference.md`` §2): export ours to it, import it into ours.

Layout, one folder per driving sequence (our drives)::

    <out>/<sequence>/
      poses.npy          (N, 7) float64: x, y, z, qx, qy, qz, qw (local frame, metres; z = 0, yaw about +z)
      speed.npy          (N,) float64, m/s
      semantic/<j>.png   400 × 400 BGR colour crop of frame j (the lab's colours), red 10 × 10 ego box at the centre
      routed/<j>.png     200 × 200 BGR global plan of frame j: black background, white roads, green (0, 255, 0) route
    <out>/sequences.json tridentnet's addition (optional on import): sequence order, split, horizon, spacing

Export writes every frame's pose and speed (the whole drive, so that the future of the last samples is there)
and the two images for the frames that are samples. Import reads every sequence folder (sorted by name, or in
the order of ``sequences.json``), assumes 10 Hz (``t_s = j / 10``), recomputes waypoints and manoeuvres from
the poses by the same rule as ``dataset build`` for the frames that have both images, and writes our format.

Colours → class ids: each pixel takes the class of the nearest palette colour (squared BGR distance) among
``tridentnet.scene.classes.PALETTE_RGB`` and the ego marker red (0, 0, 255). Red pixels (the ego box) take the
most common class of the non-red pixels on the one-pixel ring around the central 10 × 10 box (the class under
the vehicle's surroundings), or unknown if there is none. Plan colours → codes by nearest of black / white /
green. Not in v1 and so not in an import: the GPS pose (``gps_*`` fields are NaN) and the structured route
points (all zeros, valid 0).
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import cv2
import numpy as np

from tridentnet.data.build import STAGING_DIR, BuildConfig, DriveSamples, plan_drive_samples, shard_drive, shard_frames
from tridentnet.data.store import FORMAT_NAME as DATASET_FORMAT_NAME
from tridentnet.data.store import FORMAT_VERSION, DatasetReader, ShardWriter, is_shard_folder, write_manifest
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.io import OutputLock, atomic_write_json, safe_name
from tridentnet.progress import progress as progress_bar
from tridentnet.scene.classes import PALETTE_RGB, UNKNOWN
from tridentnet.world.format import DriveLog, refuse_foreign_folder

FORMAT = "avl-v1"
EGO_BOX_PX = 10
EGO_BOX_BGR = (0, 0, 255)
PLAN_BGR = np.array([[0, 0, 0], [255, 255, 255], [0, 255, 0]], dtype=np.uint8)  # codes 0, 1, 2
FRAME_RATE_HZ = 10.0

#: (K, 3) BGR colours of class ids 0..K-1, then the ego red as index K.
_SEMANTIC_BGR = np.array([PALETTE_RGB[c][::-1] for c in sorted(PALETTE_RGB)] + [EGO_BOX_BGR], dtype=np.int32)
_EGO_INDEX = len(PALETTE_RGB)


def poses7_from_xy_yaw(xy_m: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """(N, 7) x, y, z, qx, qy, qz, qw of planar poses (N, 2) metres and (N,) yaw radians (z = 0)."""
    n = len(yaw_rad)
    out = np.zeros((n, 7), dtype=np.float64)
    out[:, 0:2] = xy_m
    out[:, 5] = np.sin(0.5 * yaw_rad)
    out[:, 6] = np.cos(0.5 * yaw_rad)
    return out


def xy_yaw_from_poses7(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar position (N, 2) and yaw (N,) radians (about +z) from (N, 7) x, y, z, qx, qy, qz, qw."""
    qx, qy, qz, qw = poses[:, 3], poses[:, 4], poses[:, 5], poses[:, 6]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return poses[:, 0:2].astype(np.float64), yaw


def ego_box_slice(size_px: int) -> tuple[slice, slice]:
    """Rows and columns of the 10 × 10 ego box around the centre pixel (size // 2): [c - 5, c + 5)."""
    c = size_px // 2
    s = slice(c - EGO_BOX_PX // 2, c - EGO_BOX_PX // 2 + EGO_BOX_PX)
    return s, s


def semantic_to_bgr(class_ids: np.ndarray) -> np.ndarray:
    """(H, W) class ids → (H, W, 3) BGR colour crop with the red ego box at the centre."""
    lut = np.zeros((256, 3), dtype=np.uint8)
    lut[:_EGO_INDEX] = _SEMANTIC_BGR[:_EGO_INDEX]
    img = lut[class_ids]
    rows, cols = ego_box_slice(class_ids.shape[0])
    img[rows, cols] = EGO_BOX_BGR
    return img


def _nearest_index(img_bgr: np.ndarray, colours: np.ndarray) -> np.ndarray:
    """Index (H, W) of the nearest colour (K, 3) for each pixel of (H, W, 3); exact matches take a fast path."""
    packed = (img_bgr[..., 0].astype(np.int32) << 16) | (img_bgr[..., 1].astype(np.int32) << 8) | img_bgr[..., 2]
    keys = (colours[:, 0] << 16) | (colours[:, 1] << 8) | colours[:, 2]
    order = np.argsort(keys)
    pos = np.clip(np.searchsorted(keys[order], packed), 0, len(keys) - 1)
    out = order[pos]
    miss = keys[out] != packed
    if miss.any():
        px = img_bgr[miss].astype(np.int32)
        out[miss] = np.argmin(((px[:, None, :] - colours[None, :, :]) ** 2).sum(axis=2), axis=1)
    return out


def bgr_to_semantic(img_bgr: np.ndarray) -> np.ndarray:
    """(H, W, 3) BGR colour crop → (H, W) uint8 class ids (nearest palette colour; ego red → ring class)."""
    idx = _nearest_index(img_bgr, _SEMANTIC_BGR)
    red = idx == _EGO_INDEX
    if red.any():
        h = img_bgr.shape[0]
        rows, cols = ego_box_slice(h)
        r0, r1 = max(rows.start - 1, 0), min(rows.stop + 1, h)
        c0, c1 = max(cols.start - 1, 0), min(cols.stop + 1, img_bgr.shape[1])
        ring = np.ones((r1 - r0, c1 - c0), dtype=bool)
        ring[rows.start - r0 : rows.stop - r0, cols.start - c0 : cols.stop - c0] = False
        ring_idx = idx[r0:r1, c0:c1][ring]
        ring_idx = ring_idx[ring_idx != _EGO_INDEX]
        fill = int(np.bincount(ring_idx).argmax()) if len(ring_idx) else UNKNOWN
        idx[red] = fill
    return idx.astype(np.uint8)


def plan_to_bgr(codes: np.ndarray) -> np.ndarray:
    """(H, W) plan codes 0/1/2 → (H, W, 3) BGR: black, white, green."""
    return PLAN_BGR[codes]


def bgr_to_plan(img_bgr: np.ndarray) -> np.ndarray:
    """(H, W, 3) BGR global-plan image → (H, W) uint8 codes (nearest of black / white / green)."""
    return _nearest_index(img_bgr, PLAN_BGR.astype(np.int32)).astype(np.uint8)


def _png_bytes(img: np.ndarray, path: Path) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    return buf.tobytes()


def export_avl_v1(dataset_dir: str | Path, out_dir: str | Path, progress: bool = True) -> Path:
    """Write the dataset at ``dataset_dir`` in the lab's v1 layout under ``out_dir``; returns ``out_dir``."""
    reader = DatasetReader(dataset_dir)
    out = Path(out_dir)
    if (out / "manifest.json").exists():  # a dataset or a world: the avl-v1 layout has no manifest
        raise TridentnetError(
            f"{out}: holds a manifest.json (a tridentnet dataset or world), not an avl-v1 "
            "export; refusing to write over it (choose another folder)"
        )
    with OutputLock(out, "dataset export"):
        return _export_locked(reader, out, progress)


def _export_locked(reader: DatasetReader, out: Path, progress: bool) -> Path:
    m = reader.manifest
    sequences = []
    total = int(m["n_train"]) + int(m["n_test"])
    with progress_bar(total=total, unit="sample", desc="export avl-v1", disable=not progress) as bar:
        for split in ("train", "test"):
            view = reader.split(split)
            for shard in view._shards:
                sdir = reader.shard_dir(shard.drive_id)
                try:
                    with np.load(sdir / "drive.npz", allow_pickle=False) as z:
                        xy, yaw, speed = z["xy_m"], z["yaw_rad"], z["speed_mps"]
                except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
                    raise InputFileError(
                        sdir / "drive.npz", f"unreadable (truncated or corrupt) archive ({exc})"
                    ) from exc
                seq = out / shard.drive_id
                tmp = out / f".tmp-{shard.drive_id}"
                if tmp.exists():
                    shutil.rmtree(tmp)
                (tmp / "semantic").mkdir(parents=True)
                (tmp / "routed").mkdir()
                np.save(tmp / "poses.npy", poses7_from_xy_yaw(xy, yaw), allow_pickle=False)
                np.save(tmp / "speed.npy", speed.astype(np.float64), allow_pickle=False)
                for k, j in enumerate(shard.frames["frame"]):
                    p = tmp / "semantic" / f"{int(j)}.png"
                    p.write_bytes(_png_bytes(semantic_to_bgr(np.asarray(shard.arrays["semantic"][k])), p))
                    p = tmp / "routed" / f"{int(j)}.png"
                    p.write_bytes(_png_bytes(plan_to_bgr(np.asarray(shard.arrays["plan"][k])), p))
                    bar.update(1)
                if seq.exists():
                    if not (seq / "poses.npy").is_file():
                        raise TridentnetError(f"{seq}: exists and is not an avl-v1 sequence; refusing to replace it")
                    shutil.rmtree(seq)
                os.replace(tmp, seq)  # a sequence appears whole or not at all
                sequences.append({"name": shard.drive_id, "split": split, "n_frames": len(speed), "n_images": shard.n})
    index = {
        "format": FORMAT,
        "written_by": "tridentnet",
        "horizon": reader.horizon,
        "spacing_m": reader.spacing_m,
        "frame_rate_hz": FRAME_RATE_HZ,
        "sequences": sorted(sequences, key=lambda s: s["name"]),
    }
    atomic_write_json(out / "sequences.json", index)
    return out


def _read_png(path: Path, shape_hw: tuple[int, int]) -> np.ndarray:
    data = np.fromfile(path, dtype=np.uint8) if path.is_file() else None
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data is not None and data.size else None
    if img is None:
        raise InputFileError(path, "corrupt or unreadable PNG")
    if img.shape[:2] != tuple(shape_hw):
        raise InputFileError(path, f"image is {img.shape[1]}×{img.shape[0]} px, expected {shape_hw[1]}×{shape_hw[0]}")
    return img


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_png_header(path: Path, shape_hw: tuple[int, int]) -> None:
    """Cheap check (24 bytes) that ``path`` is a PNG of ``shape_hw``; the pixels are decoded when imported."""
    try:
        with path.open("rb") as fh:
            head = fh.read(24)
    except OSError as exc:
        raise InputFileError(path, f"unreadable PNG ({exc.strerror or exc})") from exc
    if len(head) < 24 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise InputFileError(path, "corrupt or unreadable PNG")
    w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if (h, w) != tuple(shape_hw):
        raise InputFileError(path, f"image is {w}×{h} px, expected {shape_hw[1]}×{shape_hw[0]}")


def rule_from_index(src_dir: str | Path) -> tuple[int, float] | None:
    """``(horizon, spacing_m)`` recorded in ``<src_dir>/sequences.json`` by :func:`export_avl_v1`, or None
    when there is no index or it does not record them."""
    index_path = Path(src_dir) / "sequences.json"
    if not index_path.is_file():
        return None
    try:
        index = json.loads(index_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(index_path, f"malformed sequence index ({exc})") from exc
    if not isinstance(index, dict) or index.get("horizon") is None or index.get("spacing_m") is None:
        return None
    h, s = index["horizon"], index["spacing_m"]
    if isinstance(h, bool) or not isinstance(h, int) or isinstance(s, bool) or not isinstance(s, int | float):
        raise InputFileError(index_path, f"horizon {h!r} / spacing_m {s!r} must be an integer and a number")
    return int(h), float(s)


def _load_sequence_arrays(seq: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        poses = np.load(seq / "poses.npy", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputFileError(seq / "poses.npy", f"unreadable array ({exc})") from exc
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise InputFileError(seq / "poses.npy", f"expected shape (N, 7) (x, y, z, qx, qy, qz, qw), got {poses.shape}")
    try:
        speed = np.load(seq / "speed.npy", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise InputFileError(seq / "speed.npy", f"missing or unreadable array ({exc})") from exc
    if speed.shape != (len(poses),):
        raise InputFileError(seq / "speed.npy", f"shape {speed.shape} does not match poses.npy ({len(poses)} poses)")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(speed))):
        raise InputFileError(seq, "poses.npy or speed.npy holds NaN or infinite values")
    return poses.astype(np.float64), speed.astype(np.float64)


def _frames_with_images(seq: Path) -> np.ndarray:
    def ids(folder: Path) -> set[int]:
        return {int(p.stem) for p in folder.glob("*.png") if p.stem.isdigit()} if folder.is_dir() else set()

    return np.array(sorted(ids(seq / "semantic") & ids(seq / "routed")), dtype=np.int64)


def import_avl_v1(src_dir: str | Path, out_dir: str | Path, cfg: BuildConfig, progress: bool = True) -> dict:
    """Read a v1-layout folder and write our dataset format to ``out_dir``; returns the manifest."""
    src = Path(src_dir)
    if not src.is_dir():
        raise InputFileError(src, "avl-v1 folder not found")
    index_path = src / "sequences.json"
    split_hint: dict[str, str] = {}
    if index_path.is_file():
        try:
            index = json.loads(index_path.read_text())
            names = [s["name"] for s in index["sequences"]]
            split_hint = {s["name"]: s.get("split") for s in index["sequences"]}
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as exc:
            raise InputFileError(index_path, f"malformed sequence index ({exc!r})") from exc
        for name in names:
            safe_name(name, index_path, "sequence name")
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise InputFileError(index_path, f"sequence {dup!r} is listed twice")
    else:
        names = sorted(p.name for p in src.iterdir() if (p / "poses.npy").is_file())
    if not names:
        raise InputFileError(src, "not an avl-v1 dataset (no <sequence>/poses.npy)")
    out = Path(out_dir)
    refuse_foreign_folder(out, DATASET_FORMAT_NAME)
    with OutputLock(out, "dataset import"):
        refuse_foreign_folder(out, DATASET_FORMAT_NAME)
        return _import_locked(src, names, split_hint, out, cfg, progress)


def _import_locked(
    src: Path, names: list[str], split_hint: dict[str, str], out: Path, cfg: BuildConfig, progress: bool
) -> dict:
    world_info = {"name": src.name, "source": FORMAT, "world_id": "", "file_sha256": {}, "n_drives": len(names)}
    fingerprint = {
        "format_version": FORMAT_VERSION,
        "import": FORMAT,
        "build": {"horizon": cfg.horizon, "spacing_m": cfg.spacing_m},
    }
    samples: dict[str, DriveSamples] = {}
    plans = []
    for index_i, name in enumerate(names):
        seq = src / name
        if not seq.is_dir():
            raise InputFileError(seq, "sequence folder listed in sequences.json not found")
        poses, speed = _load_sequence_arrays(seq)
        xy, yaw = xy_yaw_from_poses7(poses)
        n = len(poses)
        nan2 = np.full((n, 2), np.nan)
        drive = DriveLog(name, np.arange(n) / FRAME_RATE_HZ, xy, yaw, speed, nan2, np.full(n, np.nan), xy[-1])
        allowed = _frames_with_images(seq)
        samples[name] = plan_drive_samples(drive, index_i, cfg, allowed_frames=allowed)
        plans.append((seq, drive))
    n_total = sum(len(s.frames) for s in samples.values())
    if n_total == 0:
        longest = max(s.longest_future_m for s in samples.values())
        raise TridentnetError(
            f"{src}: no frame with images has {cfg.horizon} waypoints {cfg.spacing_m:g} m apart "
            f"(needs {cfg.needed_future_m:g} m of future; the longest future available is {longest:.1f} m)"
        )
    s_hw = (cfg.semantic_size_px, cfg.semantic_size_px)
    p_hw = (cfg.plan_size_px, cfg.plan_size_px)
    for seq, drive in plans:  # every image a PNG of the right size, before the output is touched
        for j in samples[drive.drive_id].frames:
            _check_png_header(seq / "semantic" / f"{int(j)}.png", s_hw)
            _check_png_header(seq / "routed" / f"{int(j)}.png", p_hw)
    for _, drive in plans:
        target = out / "shards" / drive.drive_id
        if target.exists() and not is_shard_folder(target):
            raise InputFileError(target, "is not a shard we wrote; refusing to replace it (move it away)")
    # Shards go to the staging folder; the dataset already in ``out`` is replaced only once all are written.
    staging = out / STAGING_DIR
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    with progress_bar(total=n_total, unit="sample", desc="import avl-v1", disable=not progress) as bar:
        for seq, drive in plans:
            smp = samples[drive.drive_id]
            if len(smp.frames) == 0:
                continue
            writer = ShardWriter(
                staging,
                drive.drive_id,
                smp.drive_index,
                len(smp.frames),
                cfg.horizon,
                cfg.input_spec.semantic_size_px,
                cfg.input_spec.plan_size_px,
                cfg.input_spec.route_points_each,
            )
            try:
                for k, j in enumerate(smp.frames):
                    writer.semantic[k] = bgr_to_semantic(_read_png(seq / "semantic" / f"{int(j)}.png", s_hw))
                    writer.plan[k] = bgr_to_plan(_read_png(seq / "routed" / f"{int(j)}.png", p_hw))
                    bar.update(1)
            except TridentnetError:
                shutil.rmtree(staging, ignore_errors=True)
                raise
            writer.waypoints[:] = smp.waypoints_ego_m
            writer.finish(shard_frames(drive, smp), shard_drive(drive), fingerprint)
    # All read and written: swap (the dataset is incomplete, never wrong, if interrupted here).
    shards_dir = out / "shards"
    (out / "manifest.json").unlink(missing_ok=True)
    shards_dir.mkdir(exist_ok=True)
    for old in sorted(shards_dir.iterdir()):
        if (old.name.startswith(".tmp-") and old.is_dir() and not old.is_symlink()) or is_shard_folder(old):
            shutil.rmtree(old)
    for p in sorted(staging.iterdir()):
        os.replace(p, shards_dir / p.name)
    staging.rmdir()
    extra = {
        "imported_from": {
            "format": FORMAT,
            "name": src.name,
            "frame_rate_hz": FRAME_RATE_HZ,
            "absent": ["gps pose (NaN)", "route_points (zeros, valid 0)"],
        }
    }
    drive_ids = [d.drive_id for _, d in plans]
    hint = None
    if split_hint and all(split_hint.get(d) in ("train", "test") for d in drive_ids if len(samples[d].frames)):
        hint = {s: [d for d in drive_ids if len(samples[d].frames) and split_hint[d] == s] for s in ("train", "test")}
    drives = [(d, samples[d].drive_index) for d in drive_ids]
    return write_manifest(out, cfg, world_info, drives, extra=extra, splits=hint)
