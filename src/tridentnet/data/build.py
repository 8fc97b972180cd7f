"""Build a dataset from a world: waypoints, global plans, local crops and manoeuvre labels per frame.

For every frame of every drive with speed > ``min_speed_mps`` and enough future for H waypoints by the
rule of :mod:`tridentnet.data.waypoints`, one sample:

- ``waypoints`` from the precise pose (ego frame, metres);
- ``semantic``: the 400 × 400, 0.2 m/px heading-up crop of the world's semantic map at the precise pose;
- ``plan``: the global-plan codes rendered from the noisy GPS pose with the route to the drive's destination;
- ``route_points``: the structured route points from the GPS pose;
- ``manoeuvre``: the label of :mod:`tridentnet.data.manoeuvre` over the future up to the last waypoint.

Per-frame inputs come from :class:`tridentnet.data.frame_inputs.FrameInputs` (shared with online inference).
Routing (``tridentnet.globalplan.Replanner``): one route per drive from the GPS pose of its first sample frame
to its destination, followed as the vehicle moves (progress tracked along it); when the GPS pose is farther
than ``reroute_distance_m`` from the route, a new route is computed from there. If routing fails (e.g. the GPS
pose is farther than the snap radius from any road), that frame's plan shows the roads only and its route
points are all invalid (zeros), and routing is retried 1 s (10 frames) later.

Shards are written per drive to ``shards/.tmp-<id>-<pid>`` and renamed into place; the manifest is written
last. A rerun skips shards that are complete and built with the same parameters and world (their
fingerprint), deletes stale temporary folders, and produces the same bytes as an uninterrupted run.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tridentnet import __version__
from tridentnet.data.frame_inputs import FrameInputs, InputSpec
from tridentnet.data.manoeuvre import MANOEUVRE_NAMES, label_manoeuvre
from tridentnet.data.packed import CODECS, IMAGE_KEYS, pack_npy_in_place
from tridentnet.data.store import (
    FORMAT_NAME,
    FORMAT_VERSION,
    SPLITS,
    sha256_bytes_of,
    shard_complete,
    shard_files_of,
    write_npz_deterministic,
)
from tridentnet.data.waypoints import DriveFuture
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.io import atomic_write_json, atomic_write_text

#: name → (horizon H, spacing S in metres): the paper's two settings.
PRESETS: dict[str, tuple[int, float]] = {"h10s3": (10, 3.0), "h15s2": (15, 2.0)}
ROUTE_POINT_COLUMNS = ("x_m", "y_m", "valid", "crossing", "signal", "stop")
ROUTE_RETRY_FRAMES = 10


@dataclass(frozen=True)
class BuildConfig:
    """Parameters of a dataset build (all recorded in the manifest)."""

    horizon: int
    spacing_m: float
    min_speed_mps: float = 0.2
    lookahead_m: float = 60.0
    densify_step_m: float = 0.2
    semantic_size_px: int = 400
    semantic_resolution_m_per_px: float = 0.2
    plan_size_px: int = 200
    plan_resolution_m_per_px: float = 0.5
    route_points_each: int = 25
    route_points_spacing_m: float = 2.0
    reroute_distance_m: float = 15.0
    test_fraction: float = 1.0 / 3.0
    split_seed: int = 0
    #: keep every Nth frame of a drive as a sample (frame index % N == 0); 10 Hz neighbours are near-duplicates.
    frame_stride: int = 1
    #: how shards store the semantic crops and plans: "raw" (.npy) or "zlib" (tridentnet.data.packed).
    image_codec: str = "raw"

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise TridentnetError(f"horizon must be a positive integer, got {self.horizon!r}")
        if not (math.isfinite(self.spacing_m) and self.spacing_m > 0):
            raise TridentnetError(f"spacing must be a positive number of metres, got {self.spacing_m!r}")
        if self.spacing_m < self.densify_step_m - 1e-9:
            raise TridentnetError(
                f"spacing {self.spacing_m:g} m is below the {self.densify_step_m:g} m densification step of the "
                f"waypoint rule (waypoints could be no closer than {self.densify_step_m:g} m); use S >= "
                f"{self.densify_step_m:g}"
            )
        if isinstance(self.split_seed, bool) or not isinstance(self.split_seed, int) or self.split_seed < 0:
            raise TridentnetError(f"split seed must be a non-negative integer, got {self.split_seed!r}")
        if not 0.0 < self.test_fraction < 1.0:
            raise TridentnetError(f"test fraction must be in (0, 1), got {self.test_fraction}")
        if isinstance(self.frame_stride, bool) or not isinstance(self.frame_stride, int) or self.frame_stride < 1:
            raise TridentnetError(f"frame stride must be a positive integer, got {self.frame_stride!r}")
        if self.image_codec not in CODECS:
            raise TridentnetError(f"image codec must be one of {', '.join(CODECS)}, got {self.image_codec!r}")

    def input_spec(self) -> InputSpec:
        """The per-frame input sizes of this build (shared with online inference)."""
        return InputSpec(
            self.semantic_size_px,
            self.semantic_resolution_m_per_px,
            self.plan_size_px,
            self.plan_resolution_m_per_px,
            self.route_points_each,
            self.route_points_spacing_m,
            self.reroute_distance_m,
            ROUTE_RETRY_FRAMES,
        )

    @property
    def needed_future_m(self) -> float:
        """The least path length H waypoints S apart can need: H · S metres."""
        return self.horizon * self.spacing_m


def resolve_config(preset: str | None, horizon: int | None, spacing_m: float | None, **kwargs) -> BuildConfig:
    """A :class:`BuildConfig` from ``--preset`` or ``--horizon``/``--spacing`` (exactly one of the two forms)."""
    if preset is not None:
        if horizon is not None or spacing_m is not None:
            raise TridentnetError("give either --preset or --horizon and --spacing, not both")
        key = preset.lower()
        if key not in PRESETS:
            raise TridentnetError(f"unknown preset {preset!r} (choose one of {', '.join(PRESETS)})")
        horizon, spacing_m = PRESETS[key]
    elif horizon is None or spacing_m is None:
        raise TridentnetError("give --preset h10s3|h15s2, or both --horizon H and --spacing S")
    return BuildConfig(horizon=int(horizon), spacing_m=float(spacing_m), **kwargs)


@dataclass
class DriveSamples:
    """The samples of one drive before rendering: frame indices (n,), waypoints (n, H, 2), manoeuvres (n,)."""

    drive_id: str
    drive_index: int
    frames: np.ndarray
    waypoints_ego_m: np.ndarray
    manoeuvre: np.ndarray
    longest_future_m: float


def plan_drive_samples(
    drive, drive_index: int, cfg: BuildConfig, allowed_frames: np.ndarray | None = None
) -> DriveSamples:
    """Which frames of ``drive`` (a :class:`~tridentnet.world.format.DriveLog`) become samples, their
    waypoints and manoeuvre labels (cheap: no images). ``allowed_frames`` (k,) restricts the candidates
    (e.g. to the frames an imported sequence has images for)."""
    future = DriveFuture(drive.xy_m, drive.yaw_rad, cfg.densify_step_m, cfg.lookahead_m)
    moving = np.flatnonzero(np.asarray(drive.speed_mps) > cfg.min_speed_mps)
    if cfg.frame_stride > 1:
        moving = moving[moving % cfg.frame_stride == 0]
    if allowed_frames is not None:
        moving = np.intersect1d(moving, np.asarray(allowed_frames, dtype=np.int64))
    remaining = np.minimum(future.remaining_m(), cfg.lookahead_m)
    longest = float(remaining[moving].max()) if len(moving) else 0.0
    frames, wps, labels = [], [], []
    for i in moving:
        if remaining[i] < cfg.needed_future_m - 1e-9:
            continue
        out = future.waypoints(int(i), cfg.horizon, cfg.spacing_m)
        if out is None:
            continue
        xy_ego, kept = out
        s_rel, _, yaw = future.densified(int(i))
        last = int(kept[-1])
        frames.append(int(i))
        wps.append(xy_ego)
        labels.append(label_manoeuvre(s_rel[: last + 1], yaw[: last + 1]))
    n = len(frames)
    return DriveSamples(
        drive.drive_id,
        drive_index,
        np.asarray(frames, dtype=np.int32),
        np.asarray(wps, dtype=np.float32).reshape(n, cfg.horizon, 2),
        np.asarray(labels, dtype=np.uint8),
        longest,
    )


# State shared with worker processes (set before forking; read-only in workers).
_STATE: dict = {}


def _init_state(
    world,
    graph,
    router,
    cfg: BuildConfig,
    out_dir: Path,
    fingerprints: dict[str, dict],
    samples: dict[str, DriveSamples],
) -> None:
    from tridentnet.globalplan import GlobalPlanRenderer

    _STATE.clear()
    _STATE.update(
        world=world,
        semantic_map=world.semantic_map,
        router=router,
        renderer=GlobalPlanRenderer(graph, size_px=cfg.plan_size_px, resolution_m_per_px=cfg.plan_resolution_m_per_px),
        cfg=cfg,
        out_dir=out_dir,
        fingerprints=fingerprints,
        samples=samples,
    )


def _build_shard(drive_id: str) -> tuple[str, int]:
    """Render and write the shard of one drive (in a worker); returns (drive_id, n)."""
    st = _STATE
    cfg: BuildConfig = st["cfg"]
    smp: DriveSamples = st["samples"][drive_id]
    drive = st["world"].load_drive(drive_id)
    n = len(smp.frames)
    writer = ShardWriter(st["out_dir"] / "shards", drive_id, n, cfg)
    inputs = FrameInputs(st["semantic_map"], st["router"], st["renderer"], drive.destination_xy_m, cfg.input_spec())
    for k, i in enumerate(smp.frames):
        i = int(i)
        pose = Pose2(float(drive.xy_m[i, 0]), float(drive.xy_m[i, 1]), float(drive.yaw_rad[i]))
        gps = Pose2(float(drive.gps_xy_m[i, 0]), float(drive.gps_xy_m[i, 1]), float(drive.gps_yaw_rad[i]))
        inputs.semantic(pose, out=writer.semantic[k])
        writer.plan[k], writer.route_points[k], _ = inputs.plan(gps, frame_index=i)
    writer.finish(drive, smp, st["fingerprints"][drive_id])
    return drive_id, n


class ShardWriter:
    """Writes one drive's shard into ``shards/.tmp-<id>-<pid>``; :meth:`finish` renames it into place.

    Fill ``semantic`` (n, S, S) u8 and ``plan`` (n, P, P) u8 (memory-mapped files) and ``route_points``
    (n, 2·n_each, 6) f32, then call :meth:`finish`.
    """

    def __init__(self, shards_dir: Path, drive_id: str, n: int, cfg: BuildConfig) -> None:
        from numpy.lib.format import open_memmap

        self.shards_dir = Path(shards_dir)
        self.drive_id = drive_id
        self.image_codec = cfg.image_codec
        self.tmp = self.shards_dir / f".tmp-{drive_id}-{os.getpid()}"
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir(parents=True)
        s_px, p_px = cfg.semantic_size_px, cfg.plan_size_px
        self.semantic = open_memmap(self.tmp / "semantic.npy", mode="w+", dtype=np.uint8, shape=(n, s_px, s_px))
        self.plan = open_memmap(self.tmp / "plan.npy", mode="w+", dtype=np.uint8, shape=(n, p_px, p_px))
        self.route_points = np.zeros((n, 2 * cfg.route_points_each, len(ROUTE_POINT_COLUMNS)), dtype=np.float32)

    def finish(self, drive, smp: DriveSamples, fingerprint: dict) -> None:
        """Write the small arrays and ``shard.json`` and move the shard into ``shards/<drive_id>``."""
        self.semantic.flush()
        self.plan.flush()
        self.semantic = self.plan = None
        tmp, f = self.tmp, smp.frames
        packed = {k: pack_npy_in_place(tmp, k) for k in IMAGE_KEYS} if self.image_codec == "zlib" else None
        np.save(tmp / "route_points.npy", self.route_points, allow_pickle=False)
        np.save(tmp / "waypoints.npy", smp.waypoints_ego_m.astype(np.float32), allow_pickle=False)
        write_npz_deterministic(
            tmp / "frames.npz",
            {
                "frame": f.astype(np.int32),
                "t_s": drive.t_s[f].astype(np.float64),
                "pose_xy_m": drive.xy_m[f].astype(np.float64),
                "pose_yaw_rad": drive.yaw_rad[f].astype(np.float64),
                "gps_xy_m": drive.gps_xy_m[f].astype(np.float64),
                "gps_yaw_rad": drive.gps_yaw_rad[f].astype(np.float64),
                "speed_mps": drive.speed_mps[f].astype(np.float32),
                "manoeuvre": smp.manoeuvre.astype(np.uint8),
            },
        )
        write_npz_deterministic(
            tmp / "drive.npz",
            {
                "t_s": drive.t_s.astype(np.float64),
                "xy_m": drive.xy_m.astype(np.float64),
                "yaw_rad": drive.yaw_rad.astype(np.float64),
                "speed_mps": drive.speed_mps.astype(np.float64),
                "destination_xy_m": np.asarray(drive.destination_xy_m, dtype=np.float64),
            },
        )
        _finish_shard(
            tmp,
            self.shards_dir / self.drive_id,
            {
                "drive_id": self.drive_id,
                "drive_index": smp.drive_index,
                "n": len(f),
                "fingerprint": fingerprint,
                "manoeuvre_counts": manoeuvre_counts(smp.manoeuvre),
                **({"packed": {k: list(v) for k, v in packed.items()}} if packed else {}),
            },
        )


def _fsync_dir_files(folder: Path) -> None:
    for p in sorted(folder.iterdir()):
        fd = os.open(p, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _finish_shard(tmp: Path, final: Path, meta: dict) -> None:
    """Hash the shard's files into ``shard.json``, fsync, and rename the temp folder into place."""
    meta = dict(meta)
    meta["sha256"] = {f: sha256_bytes_of(tmp / f) for f in shard_files_of(tmp) if f != "shard.json"}
    atomic_write_text(tmp / "shard.json", json.dumps(meta, indent=2, sort_keys=True) + "\n")
    os.chmod(tmp / "shard.json", 0o644)  # readable like the arrays (mkstemp creates 0600)
    _fsync_dir_files(tmp)
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)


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


def build_dataset(
    world_dir: str | Path,
    out_dir: str | Path,
    cfg: BuildConfig,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Build (or resume building) the dataset of ``world_dir`` into ``out_dir``; returns the manifest.

    Args:
        world_dir: a world folder (``tridentnet.world.format``).
        out_dir: the dataset folder to create or resume.
        cfg: build parameters.
        workers: worker processes (a pool over drives); None → min(2, CPUs). 1 builds in this process.
        progress: show a tqdm bar (stderr).
    """
    from tridentnet.globalplan import Router, load_road_graph
    from tridentnet.world.format import World, refuse_foreign_folder

    world = World(world_dir)
    out_dir = Path(out_dir)
    refuse_foreign_folder(out_dir, FORMAT_NAME)
    wm = world.manifest
    world_info = {
        "name": wm.name,
        "source": wm.source,
        "world_id": wm.world_id,
        "file_sha256": dict(sorted(wm.file_sha256.items())),
        "n_drives": len(wm.drives),
    }
    # A shard depends on the world's OSM file and semantic map and on its own drive log (not the others').
    drive_files = {e.file for e in wm.drives}
    base_world = dict(
        world_info, file_sha256={k: v for k, v in world_info["file_sha256"].items() if k not in drive_files}
    )
    base_fingerprint = {"format_version": FORMAT_VERSION, "build": asdict(cfg), "world": base_world}

    drive_ids = world.drive_ids()
    samples: dict[str, DriveSamples] = {}
    pose_xy = []
    for index, drive_id in enumerate(drive_ids):
        drive = world.load_drive(drive_id)
        pose_xy.append(drive.xy_m)
        samples[drive_id] = plan_drive_samples(drive, index, cfg)
    n_total = sum(len(s.frames) for s in samples.values())
    if n_total == 0:
        longest = max((s.longest_future_m for s in samples.values()), default=0.0)
        limit = f" (look-ahead limit {cfg.lookahead_m:g} m)" if longest >= cfg.lookahead_m - 1e-6 else ""
        if longest < cfg.needed_future_m - 1e-9:
            raise TridentnetError(
                f"horizon {cfg.horizon} × spacing {cfg.spacing_m:g} m needs {cfg.needed_future_m:g} m of future; "
                f"the longest future available is {longest:.1f} m{limit}"
            )
        raise TridentnetError(
            f"no frame of any drive in {world.root} has {cfg.horizon} waypoints {cfg.spacing_m:g} m apart "
            f"(straight line) within the {cfg.lookahead_m:g} m look-ahead; the longest future available is "
            f"{longest:.1f} m{limit}, and curves make the straight-line steps shorter than the path"
        )
    graph = load_road_graph(world.osm_path, projection=world.projection)
    router = Router(graph)
    check_world_extents(world, graph, router.snap_radius_m, np.concatenate(pose_xy))

    fingerprints = {d: dict(base_fingerprint, drive_sha256=world.drive_sha256(d)) for d in drive_ids}
    out_dir.mkdir(parents=True, exist_ok=True)
    shards_dir = out_dir / "shards"
    shards_dir.mkdir(exist_ok=True)
    for stale in shards_dir.glob(".tmp-*"):  # our own temporary folders of an interrupted build
        if stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)
    with_samples = [d for d in drive_ids if len(samples[d].frames) > 0]
    todo = [d for d in with_samples if not shard_complete(shards_dir / d, fingerprints[d])]
    done_n = n_total - sum(len(samples[d].frames) for d in todo)

    for p in sorted(shards_dir.iterdir()):
        # A shard of an earlier build with other drives; only folders that are shards (shard.json) are ours.
        if p.is_dir() and p.name not in with_samples and (p / "shard.json").is_file():
            shutil.rmtree(p)
    if todo:
        (out_dir / "manifest.json").unlink(missing_ok=True)  # not a dataset again until the manifest is rewritten
        _init_state(world, graph, router, cfg, out_dir, fingerprints, samples)
        n_workers = min(workers or min(2, os.cpu_count() or 1), len(todo))
        bar = tqdm(
            total=n_total, initial=done_n, unit="sample", desc="dataset build", disable=not progress, dynamic_ncols=True
        )
        try:
            if n_workers <= 1:
                for d in todo:
                    _, n = _build_shard(d)
                    bar.update(n)
            else:
                ctx = multiprocessing.get_context("fork")
                with ctx.Pool(n_workers) as pool:
                    for _, n in pool.imap_unordered(_build_shard, todo):
                        bar.update(n)
        finally:
            bar.close()
            _STATE.clear()

    check_routes_found(world, shards_dir, with_samples, n_total)
    return write_manifest(out_dir, cfg, world_info, drive_ids, samples)


#: a world whose drives lie this much (fraction of poses) outside its road graph or semantic map is refused.
MIN_POSES_INSIDE = 0.5
#: a build where fewer than this fraction of the samples got a route fails (roads.osm is not these drives').
MIN_ROUTED_FRACTION = 0.5


def _fmt_box(box: tuple[float, float, float, float]) -> str:
    return f"x {box[0]:.0f}..{box[2]:.0f} m, y {box[1]:.0f}..{box[3]:.0f} m"


def _fraction_inside(xy_m: np.ndarray, box: tuple[float, float, float, float]) -> float:
    inside = (xy_m[:, 0] >= box[0]) & (xy_m[:, 0] <= box[2]) & (xy_m[:, 1] >= box[1]) & (xy_m[:, 1] <= box[3])
    return float(inside.mean()) if len(xy_m) else 1.0


def check_world_extents(world, graph, snap_radius_m: float, pose_xy_m: np.ndarray) -> None:
    """Refuse a world whose OSM file or semantic map is not of the place its drives are in.

    Args:
        world: the :class:`~tridentnet.world.format.World`.
        graph: its road graph (``tridentnet.globalplan.RoadGraph``), local metres.
        snap_radius_m: how far from a road routing still snaps, metres (the road box is grown by it).
        pose_xy_m: (N, 2) precise poses of all drives, local metres.

    Raises:
        InputFileError: fewer than half of the poses lie in the road graph's box (grown by the snap radius)
            or in the semantic map's box; the message names the file and both boxes.
    """
    if len(pose_xy_m) == 0:
        return
    poses_box = (
        float(pose_xy_m[:, 0].min()),
        float(pose_xy_m[:, 1].min()),
        float(pose_xy_m[:, 0].max()),
        float(pose_xy_m[:, 1].max()),
    )
    pts = graph.point_xy_m if len(graph.point_xy_m) else graph.node_xy_m
    r = snap_radius_m
    road_box = (
        float(pts[:, 0].min()) - r,
        float(pts[:, 1].min()) - r,
        float(pts[:, 0].max()) + r,
        float(pts[:, 1].max()) + r,
    )
    frac = _fraction_inside(pose_xy_m, road_box)
    if frac < MIN_POSES_INSIDE:
        raise InputFileError(
            world.osm_path,
            f"roads are not where the drives are: only {frac:.0%} of the drive poses lie within {r:g} m of the "
            f"roads' extent ({_fmt_box(road_box)}; drives {_fmt_box(poses_box)}); is {world.manifest.osm_file} "
            "from another place?",
        )
    map_box = world.semantic_map.extent_local_m()
    frac = _fraction_inside(pose_xy_m, map_box)
    if frac < MIN_POSES_INSIDE:
        raise InputFileError(
            world.semantic_map_path,
            f"semantic map does not cover the drives: only {frac:.0%} of the drive poses lie in its extent "
            f"({_fmt_box(map_box)}; drives {_fmt_box(poses_box)}); is {world.manifest.semantic_map_file} from "
            "another place?",
        )


def check_routes_found(world, shards_dir: Path, drive_ids: list[str], n_total: int) -> None:
    """Fail when fewer than :data:`MIN_ROUTED_FRACTION` of the built samples have a route (any valid point)."""
    routed = 0
    for d in drive_ids:
        rp = np.load(shards_dir / d / "route_points.npy", mmap_mode="r", allow_pickle=False)
        valid = ROUTE_POINT_COLUMNS.index("valid")
        routed += int(np.count_nonzero(np.asarray(rp[:, :, valid]).max(axis=1, initial=0.0) > 0))
    if n_total and routed < MIN_ROUTED_FRACTION * n_total:
        raise InputFileError(
            world.osm_path,
            f"only {routed} of {n_total} samples got a route to their destination (the rest have roads-only "
            f"plans and no route points); the drives do not follow the roads of {world.manifest.osm_file} "
            "(another place, or destinations off the roads?); no manifest written",
        )


def write_manifest(
    out_dir: Path,
    cfg: BuildConfig,
    world_info: dict,
    drive_ids: list[str],
    samples: dict[str, DriveSamples],
    extra: dict | None = None,
    splits: dict[str, list[str]] | None = None,
) -> dict:
    """Split the drives (unless ``splits`` is given), gather the shards' hashes and write ``manifest.json``
    (the last file of a build)."""
    shards_dir = out_dir / "shards"
    with_samples = [d for d in drive_ids if len(samples[d].frames) > 0]
    counts = [len(samples[d].frames) for d in with_samples]
    if splits is None:
        splits = split_drives(with_samples, counts, cfg.test_fraction, cfg.split_seed)
    split_of = {d: s for s, ds in splits.items() for d in ds}
    shard_sha = {}
    for d in with_samples:
        meta = json.loads((shards_dir / d / "shard.json").read_text())
        shard_sha[d] = meta["sha256"]
    content = json.dumps(shard_sha, sort_keys=True).encode()
    manoeuvres = {}
    for s in SPLITS:
        labels = np.concatenate([samples[d].manoeuvre for d in splits[s]] or [np.zeros(0, np.uint8)])
        manoeuvres[s] = manoeuvre_counts(labels)
    manifest = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "created_by": f"tridentnet {__version__}",
        "horizon": cfg.horizon,
        "spacing_m": cfg.spacing_m,
        "world": world_info,
        "build": asdict(cfg),
        "images": {
            "semantic": {
                "shape_hw": [cfg.semantic_size_px] * 2,
                "resolution_m_per_px": cfg.semantic_resolution_m_per_px,
                "ego_pixel_uv": [cfg.semantic_size_px // 2] * 2,
                "pose": "precise",
                "dtype": "uint8",
                "values": "class ids (tridentnet.scene.classes)",
            },
            "plan": {
                "shape_hw": [cfg.plan_size_px] * 2,
                "resolution_m_per_px": cfg.plan_resolution_m_per_px,
                "ego_pixel_uv": [cfg.plan_size_px // 2] * 2,
                "pose": "gps",
                "dtype": "uint8",
                "values": {"0": "background", "1": "road", "2": "route"},
            },
        },
        "route_points": {
            "n_each": cfg.route_points_each,
            "spacing_m": cfg.route_points_spacing_m,
            "columns": list(ROUTE_POINT_COLUMNS),
            "pose": "gps",
        },
        "waypoints": {
            "frame": "ego (x forward, y left, rear axle)",
            "unit": "m",
            "pose": "precise",
            "rule": "reference.md §2: densify 0.2 m up to 60 m, keep each point >= S m from the last",
        },
        "manoeuvre_names": list(MANOEUVRE_NAMES),
        "sample_id": "drive index * 1000000 + frame",
        "drives": [
            {"id": d, "index": samples[d].drive_index, "n_samples": len(samples[d].frames), "split": split_of.get(d)}
            for d in drive_ids
        ],
        "split_rule": {"by": "drive", "test_fraction": cfg.test_fraction, "seed": cfg.split_seed},
        "splits": splits,
        "n_train": int(sum(len(samples[d].frames) for d in splits["train"])),
        "n_test": int(sum(len(samples[d].frames) for d in splits["test"])),
        "manoeuvres": manoeuvres,
        "content_sha256": hashlib.sha256(content).hexdigest(),
    }
    if extra:
        manifest.update(extra)
    atomic_write_json(out_dir / "manifest.json", manifest)
    return manifest
