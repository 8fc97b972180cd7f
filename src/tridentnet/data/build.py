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

Shards are written (by :class:`tridentnet.data.store.ShardWriter`) into the staging folder ``.staging/`` of the
dataset and moved into ``shards/`` only when the whole build has succeeded, so a failing rebuild leaves the
dataset that was there whole. The manifest is written last. A rerun skips shards that are complete, still
have their recorded hashes and were built with the same parameters, world files, drive log and destination
(their fingerprint), deletes stale temporary folders, and produces the same bytes as an uninterrupted run.
The output folder is locked (:class:`tridentnet.io.OutputLock`) while a build runs.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import shutil
import signal
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from tridentnet.batch import ROUTE_POINT_COLUMNS, ROUTE_POINT_VALID
from tridentnet.data.frame_inputs import FrameInputs, plan_renderer
from tridentnet.data.manoeuvre import label_manoeuvre
from tridentnet.data.packed import CODECS
from tridentnet.data.perturbation import perturb_drive_samples
from tridentnet.data.store import (
    FORMAT_NAME,
    FORMAT_VERSION,
    ShardWriter,
    is_shard_folder,
    shard_complete,
    split_drives,
    write_manifest,
)
from tridentnet.data.waypoints import DriveFuture
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.input_spec import InputSpec
from tridentnet.io import OutputLock
from tridentnet.progress import progress as progress_bar

__all__ = ["PRESETS", "ROUTE_POINT_COLUMNS", "BuildConfig", "build_dataset", "plan_drive_samples", "resolve_config"]

#: name → (horizon H, spacing S in metres): the paper's two settings.
PRESETS: dict[str, tuple[int, float]] = {"h10s3": (10, 3.0), "h15s2": (15, 2.0)}
ROUTE_RETRY_FRAMES = 10
#: the staging folder inside a dataset: shards of a build that has not finished yet.
STAGING_DIR = ".staging"


@dataclass(frozen=True)
class BuildConfig:
    """Parameters of a dataset build (all recorded in the manifest; ``input_spec`` as ``manifest["input_spec"]``)."""

    horizon: int
    spacing_m: float
    min_speed_mps: float = 0.2
    lookahead_m: float = 60.0
    densify_step_m: float = 0.2
    input_spec: InputSpec = InputSpec()
    test_fraction: float = 1.0 / 3.0
    split_seed: int = 0
    #: keep every Nth frame of a drive as a sample (frame index % N == 0); 10 Hz neighbours are near-duplicates.
    frame_stride: int = 1
    #: how shards store the semantic crops and plans: "raw" (.npy) or "zlib" (tridentnet.data.packed).
    image_codec: str = "raw"
    #: recovery samples (tridentnet.data.perturbation): this share of each training drive's samples is rendered
    #: at a pose shifted up to ``perturb_lateral_m`` sideways and turned up to ``perturb_yaw_rad``, with targets
    #: that merge back onto the logged path over ``perturb_merge_m``; 0 = off (test drives are never perturbed).
    perturb_fraction: float = 0.0
    perturb_lateral_m: float = 1.0
    perturb_yaw_rad: float = 0.1
    perturb_merge_m: float = 20.0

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
        if not isinstance(self.input_spec, InputSpec):
            raise TridentnetError(f"input_spec must be an InputSpec, got {type(self.input_spec).__name__}")
        if isinstance(self.frame_stride, bool) or not isinstance(self.frame_stride, int) or self.frame_stride < 1:
            raise TridentnetError(f"frame stride must be a positive integer, got {self.frame_stride!r}")
        if self.image_codec not in CODECS:
            raise TridentnetError(f"image codec must be one of {', '.join(CODECS)}, got {self.image_codec!r}")
        if not 0.0 <= self.perturb_fraction <= 1.0:
            raise TridentnetError(f"perturb fraction must be in [0, 1], got {self.perturb_fraction!r}")
        for name in ("perturb_lateral_m", "perturb_yaw_rad", "perturb_merge_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0) or (name == "perturb_merge_m" and v <= 0):
                raise TridentnetError(f"{name} must be a finite number ≥ 0 (merge > 0), got {v!r}")

    def to_dict(self) -> dict:
        """The parameters as JSON-ready primitives (the shards' fingerprint; ``input_spec`` nested). Without
        perturbation its settings are left out, so datasets built before they existed stay complete."""
        d = {**asdict(self), "input_spec": self.input_spec.to_dict()}
        if self.perturb_fraction == 0.0:
            for key in ("perturb_fraction", "perturb_lateral_m", "perturb_yaw_rad", "perturb_merge_m"):
                d.pop(key)
        return d

    @property
    def semantic_size_px(self) -> int:
        """``input_spec.semantic_size_px`` (kept for the avl-v1 importer)."""
        return self.input_spec.semantic_size_px

    @property
    def plan_size_px(self) -> int:
        """``input_spec.plan_size_px`` (kept for the avl-v1 importer)."""
        return self.input_spec.plan_size_px

    @property
    def needed_future_m(self) -> float:
        """The least path length H waypoints S apart can need: H · S metres."""
        return self.horizon * self.spacing_m


def resolve_config(preset: str | None, horizon: int | None, spacing_m: float | None, **kwargs) -> BuildConfig:
    """A :class:`BuildConfig` from ``--preset`` or ``--horizon``/``--spacing`` (exactly one of the two forms)."""
    if preset is not None:
        if horizon is not None or spacing_m is not None:
            raise TridentnetError("give either a preset or a horizon and a spacing, not both")
        key = preset.lower()
        if key not in PRESETS:
            raise TridentnetError(f"unknown preset {preset!r} (choose one of {', '.join(PRESETS)})")
        horizon, spacing_m = PRESETS[key]
    elif horizon is None or spacing_m is None:
        raise TridentnetError("give a preset (h10s3, h15s2), or both a horizon H and a spacing S")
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
    staging_dir: Path,
    fingerprints: dict[str, dict],
    samples: dict[str, DriveSamples],
    perturb_drives: frozenset[str] = frozenset(),
) -> None:
    _STATE.clear()
    _STATE.update(
        world=world,
        semantic_map=world.semantic_map,
        router=router,
        renderer=plan_renderer(graph, cfg.input_spec),
        cfg=cfg,
        staging_dir=staging_dir,
        fingerprints=fingerprints,
        samples=samples,
        perturb_drives=perturb_drives,
    )


def _worker_init() -> None:
    """Pool workers: the parent handles Ctrl-C and a killed parent takes its workers along quietly."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # Linux: die with the parent instead of writing into a closed pipe (BrokenPipeError) as an orphan
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _build_shard(drive_id: str) -> tuple[str, int]:
    """Render and write the shard of one drive (in a worker); returns (drive_id, n)."""
    st = _STATE
    cfg: BuildConfig = st["cfg"]
    smp: DriveSamples = st["samples"][drive_id]
    drive = st["world"].load_drive(drive_id)
    n = len(smp.frames)
    writer = ShardWriter(
        st["staging_dir"],
        drive_id,
        smp.drive_index,
        n,
        cfg.horizon,
        cfg.input_spec.semantic_size_px,
        cfg.input_spec.plan_size_px,
        cfg.input_spec.route_points_each,
        image_codec=cfg.image_codec,
    )
    inputs = FrameInputs(st["semantic_map"], st["router"], st["renderer"], drive.destination_xy_m, cfg.input_spec)
    frames = shard_frames(drive, smp)
    waypoints = smp.waypoints_ego_m
    if drive_id in st["perturb_drives"] and n:
        pert = perturb_drive_samples(
            drive.xy_m,
            drive.yaw_rad,
            smp.frames,
            smp.waypoints_ego_m,
            fraction=cfg.perturb_fraction,
            lateral_m=cfg.perturb_lateral_m,
            yaw_max_rad=cfg.perturb_yaw_rad,
            merge_m=cfg.perturb_merge_m,
            seed=(cfg.split_seed, smp.drive_index),
            densify_step_m=cfg.densify_step_m,
            lookahead_m=cfg.lookahead_m,
            spacing_m=cfg.spacing_m,
        )
        # the GPS pose moves with the precise one (its error stays the logged frame's)
        frames["gps_xy_m"] = frames["gps_xy_m"] + (pert.pose_xy_m - frames["pose_xy_m"])
        frames["gps_yaw_rad"] = frames["gps_yaw_rad"] + pert.yaw_rad
        frames["pose_xy_m"], frames["pose_yaw_rad"] = pert.pose_xy_m, pert.pose_yaw_rad
        waypoints = pert.waypoints_ego_m
    for k, i in enumerate(smp.frames):
        i = int(i)
        pose = Pose2(
            float(frames["pose_xy_m"][k, 0]), float(frames["pose_xy_m"][k, 1]), float(frames["pose_yaw_rad"][k])
        )
        gps = Pose2(float(frames["gps_xy_m"][k, 0]), float(frames["gps_xy_m"][k, 1]), float(frames["gps_yaw_rad"][k]))
        inputs.semantic(pose, out=writer.semantic[k])
        writer.plan[k], writer.route_points[k], _ = inputs.plan(gps, frame_index=i)
    writer.waypoints[:] = waypoints
    writer.finish(frames, shard_drive(drive), st["fingerprints"][drive_id])
    return drive_id, n


def shard_frames(drive, smp: DriveSamples) -> dict[str, np.ndarray]:
    """The per-sample fields of ``frames.npz`` for the samples ``smp`` of ``drive`` (a DriveLog)."""
    f = smp.frames
    return {
        "frame": f,
        "t_s": drive.t_s[f],
        "pose_xy_m": drive.xy_m[f],
        "pose_yaw_rad": drive.yaw_rad[f],
        "gps_xy_m": drive.gps_xy_m[f],
        "gps_yaw_rad": drive.gps_yaw_rad[f],
        "speed_mps": drive.speed_mps[f],
        "manoeuvre": smp.manoeuvre,
    }


def shard_drive(drive) -> dict[str, np.ndarray]:
    """The whole-drive arrays of ``drive.npz`` (a DriveLog): t_s, xy_m, yaw_rad, speed_mps, destination_xy_m."""
    return {
        "t_s": drive.t_s,
        "xy_m": drive.xy_m,
        "yaw_rad": drive.yaw_rad,
        "speed_mps": drive.speed_mps,
        "destination_xy_m": drive.destination_xy_m,
    }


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
        out_dir: the dataset folder to create or resume (locked while the build runs).
        cfg: build parameters.
        workers: worker processes (a pool over drives); None → min(2, CPUs). 1 builds in this process.
        progress: show a tqdm bar (stderr).
    """
    from tridentnet.world.format import refuse_foreign_folder

    out_dir = Path(out_dir)
    refuse_foreign_folder(out_dir, FORMAT_NAME)
    with OutputLock(out_dir, "dataset build"):
        return _build_locked(Path(world_dir), out_dir, cfg, workers, progress)


def _build_locked(world_dir: Path, out_dir: Path, cfg: BuildConfig, workers: int | None, progress: bool) -> dict:
    from tridentnet.globalplan import Router, load_road_graph
    from tridentnet.world.format import World, refuse_foreign_folder

    world = World(world_dir)
    refuse_foreign_folder(out_dir, FORMAT_NAME)  # again, now that no other writer can change it
    wm = world.manifest
    world_info = {
        "name": wm.name,
        "source": wm.source,
        "world_id": wm.world_id,
        "file_sha256": dict(sorted(wm.file_sha256.items())),
        "n_drives": len(wm.drives),
    }
    # A shard depends on the world's OSM file and semantic map and on its own drive log and destination.
    drive_files = {e.file for e in wm.drives}
    base_world = dict(
        world_info, file_sha256={k: v for k, v in world_info["file_sha256"].items() if k not in drive_files}
    )
    base_fingerprint = {"format_version": FORMAT_VERSION, "build": cfg.to_dict(), "world": base_world}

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
    check_destinations(world, router, [d for d in drive_ids if len(samples[d].frames)])

    destinations = {e.id: [float(v) for v in e.destination_local_m] for e in wm.drives}
    fingerprints = {
        d: dict(base_fingerprint, drive_sha256=world.drive_sha256(d), destination_local_m=destinations[d])
        for d in drive_ids
    }
    shards_dir = out_dir / "shards"
    staging_dir = out_dir / STAGING_DIR
    with_samples = [d for d in drive_ids if len(samples[d].frames) > 0]
    for d in with_samples:
        if (shards_dir / d).exists() and not is_shard_folder(shards_dir / d):
            raise InputFileError(shards_dir / d, "is not a shard we wrote; refusing to replace it (move it away)")
    shards_dir.mkdir(parents=True, exist_ok=True)
    staging_dir.mkdir(exist_ok=True)
    for folder in (shards_dir, staging_dir):  # our own temporary folders of an interrupted build (we hold the lock)
        for stale in folder.glob(".tmp-*"):
            if stale.is_dir() and not stale.is_symlink():
                shutil.rmtree(stale, ignore_errors=True)
    live = {d for d in with_samples if shard_complete(shards_dir / d, fingerprints[d])}
    staged = {d for d in with_samples if d not in live and shard_complete(staging_dir / d, fingerprints[d])}
    todo = [d for d in with_samples if d not in live and d not in staged]
    done_n = n_total - sum(len(samples[d].frames) for d in todo)

    perturb_drives: frozenset[str] = frozenset()
    split = None
    if cfg.perturb_fraction > 0:  # training drives only: the split the manifest will record (same rule, same counts)
        split = split_drives(with_samples, [len(samples[d].frames) for d in with_samples], cfg.test_fraction,
                             cfg.split_seed)  # fmt: skip
        perturb_drives = frozenset(split["train"])
    if todo:
        _init_state(world, graph, router, cfg, staging_dir, fingerprints, samples, perturb_drives)
        n_workers = min(workers or min(2, os.cpu_count() or 1), len(todo))
        bar = progress_bar(total=n_total, initial=done_n, unit="sample", desc="dataset build", disable=not progress)
        try:
            if n_workers <= 1:
                for d in todo:
                    _, n = _build_shard(d)
                    bar.update(n)
            else:
                ctx = multiprocessing.get_context("fork")
                # Ctrl-C while the workers are forked would land in the interpreter's after-fork hooks and print
                # an "Exception ignored" traceback: hold SIGINT until the pool exists, then it interrupts cleanly.
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
                try:
                    pool = ctx.Pool(n_workers, initializer=_worker_init)
                finally:
                    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
                with pool:
                    for _, n in pool.imap_unordered(_build_shard, todo):
                        bar.update(n)
        finally:
            bar.close()
            _STATE.clear()
        staged.update(todo)

    where = {d: (staging_dir if d in staged else shards_dir) / d for d in with_samples}
    try:
        check_routes_found(world, where, n_total)
    except TridentnetError:
        shutil.rmtree(staging_dir, ignore_errors=True)  # a build that cannot succeed; the old dataset stays whole
        raise
    if staged or not (out_dir / "manifest.json").is_file():
        # The swap: from here the folder is not a dataset until the manifest is rewritten; an interruption
        # resumes (the shards moved are complete and match their fingerprints).
        (out_dir / "manifest.json").unlink(missing_ok=True)
        for d in sorted(staged):
            if (shards_dir / d).exists():
                shutil.rmtree(shards_dir / d)
            os.replace(staging_dir / d, shards_dir / d)
    for p in sorted(shards_dir.iterdir()):
        # A shard of an earlier build with other drives; only folders that are shards (shard.json) are ours.
        if p.name not in with_samples and not p.name.startswith(".") and is_shard_folder(p):
            shutil.rmtree(p)
    manifest = write_manifest(out_dir, cfg, world_info, [(d, samples[d].drive_index) for d in drive_ids], splits=split)
    shutil.rmtree(staging_dir, ignore_errors=True)
    return manifest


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


def check_destinations(world, router, drive_ids: list[str]) -> None:
    """Refuse a drive whose destination no route can reach (farther than the snap radius from every road)
    although the drive itself starts on a road.

    Raises:
        InputFileError: naming the world's ``manifest.json``, the drive and the distance to the nearest road
            (without this, the drive's samples would silently get roads-only plans).
    """
    for e in world.manifest.drives:
        if e.id not in drive_ids:
            continue
        try:
            router.snap(np.asarray(e.destination_local_m, dtype=np.float64), what="destination")
        except TridentnetError as exc:
            start = world.load_drive(e.id).xy_m[0]
            try:
                router.snap(start)
            except TridentnetError:
                continue  # the drive itself is off the roads: the roads are at fault (check_routes_found says so)
            x, y = e.destination_local_m
            raise InputFileError(
                world.root / "manifest.json",
                f"drive {e.id!r}: destination_local_m ({x:.6g}, {y:.6g}) m cannot be routed to ({exc}); "
                f"is it in this world's local frame?",
            ) from None


def check_routes_found(world, shard_dirs: dict[str, Path], n_total: int) -> None:
    """Fail when fewer than :data:`MIN_ROUTED_FRACTION` of the built samples have a route (any valid point).

    Args:
        world: the :class:`~tridentnet.world.format.World`.
        shard_dirs: drive id → its shard folder (in ``shards/`` or the staging folder).
        n_total: the number of samples built.

    Raises:
        InputFileError: naming ``manifest.json`` when most drives' destinations lie off the roads (the routes
            fail at the goal), else naming the OSM file.
    """
    routed = 0
    for sdir in shard_dirs.values():
        rp = np.load(sdir / "route_points.npy", mmap_mode="r", allow_pickle=False)
        routed += int(np.count_nonzero(np.asarray(rp[:, :, ROUTE_POINT_VALID]).max(axis=1, initial=0.0) > 0))
    if n_total and routed < MIN_ROUTED_FRACTION * n_total:
        raise InputFileError(
            world.osm_path,
            f"only {routed} of {n_total} samples got a route to their destination (the rest have roads-only "
            f"plans and no route points); the drives do not follow the roads of {world.manifest.osm_file} "
            "(another place?); no manifest written",
        )
