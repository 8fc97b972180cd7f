"""The mapping pipeline: LiDAR scans labelled through the camera's segmentation → the world's semantic map.

Per scan (one per drive frame, keyframes at least ``min_travel_m`` apart):

1. the LiDAR sweeps (simulated: :class:`~tridentnet.sensors.lidar.SpinningLidar` against the ground and the
   world's boxes; real: a logged sweep) → points in the vehicle frame;
2. ground / non-ground: points within ``ground_tolerance_m`` of the ground height (known, or a RANSAC plane fit);
3. the camera image (simulated: :meth:`~tridentnet.sensors.camera.PinholeCamera.render_classes`) goes through the
   segmenter; each ground point within ``max_range_m`` is projected into it and takes the label under it —
   points outside the camera's view, or labelled "other", keep no label;
4. the labelled points, placed by the vehicle's pose (``world_from_vehicle``), update the per-cell counts of
   :class:`~tridentnet.scene.mapping.SemanticMapper` (the confusion-matrix Bayes update); each cell then takes its
   most probable class among those with spatial support (``MappingConfig.min_support``).

:func:`build_map` runs this over a world's drives and writes ``MAP/semantic.png`` (+ ``.json`` sidecar, preview)
on the world's own grid, ``MAP/confidence.png`` (the posterior probability of each cell's class × 255, 0 where
nothing was seen) and ``MAP/manifest.json``. Each drive's counts are saved to ``MAP/partial/<drive>.npz`` as
soon as it is done, so an interrupted build resumes, and the final map is their sum — exact and independent of
the order (integer counts add).
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.geometry.se3 import SE3
from tridentnet.io import atomic_write_bytes, atomic_write_json, read_format_json
from tridentnet.progress import progress as progress_bar
from tridentnet.scene.classes import colorize
from tridentnet.scene.mapping import SemanticMapper
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.calibration import Rig, default_rig, rig_to_yaml
from tridentnet.sensors.camera import CameraView, PinholeCamera
from tridentnet.sensors.lidar import LidarModel, SpinningLidar
from tridentnet.sensors.objects import Boxes, place_objects
from tridentnet.sensors.segmenter import NoisyOracleSegmenter, Segmenter, segmenter_confusion, street_class_prior
from tridentnet.world.format import DriveLog, World, refuse_foreign_folder

FloatArray = npt.NDArray[np.float64]
FORMAT_NAME = "tridentnet-sensor-map"
FORMAT_VERSION = 1
PIPELINE_VERSION = 1


@dataclass(frozen=True)
class MappingConfig:
    """Settings of the pipeline.

    Attributes:
        max_range_m: ground points farther from the LiDAR are not mapped, metres.
        ground_tolerance_m: a point is ground when within this of the ground height, metres.
        min_travel_m: a frame is scanned only when the vehicle moved this far since the last scan, metres
            (a stopped car adds no new view).
        scan_stride: use every n-th frame at most (1: all, 10 Hz).
        blur_sigma_px, error_blob_px: the default noisy segmenter's border blur and error-blob size, pixels.
        once_per_cell: a scan adds each (cell, label) once (its points in one cell see the same pixels, so
            their labels are not independent observations).
        support_px, min_support: the map's spatial support rule (:class:`~tridentnet.scene.mapping.SemanticMapper`):
            a cell takes the most probable class observed at least ``min_support`` times in the
            ``support_px`` × ``support_px`` cells around it (5 cells = 1 m at 0.2 m/px). 8 is two of the default
            segmenter's error blobs: an 8 px blob spans ``8 / (fx · azimuth step)`` ≈ 3.6 points of one ring at any
            range (1 / 640 rad per pixel, 0.2° between points). 0: no support rule.
        seed: randomness of objects, LiDAR noise and segmenter errors.
    """

    max_range_m: float = 15.0
    ground_tolerance_m: float = 0.25
    min_travel_m: float = 0.5
    scan_stride: int = 1
    blur_sigma_px: float = 1.0
    error_blob_px: int = 8
    once_per_cell: bool = False
    support_px: int = 5
    min_support: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        if self.max_range_m <= 0 or self.ground_tolerance_m <= 0 or self.min_travel_m < 0 or self.scan_stride < 1:
            raise TridentnetError(
                "mapping settings: need max_range_m > 0, ground_tolerance_m > 0, min_travel_m >= 0, scan_stride >= 1"
            )
        if self.support_px < 1 or self.support_px % 2 == 0 or self.support_px > 513 or self.min_support < 0:
            raise TridentnetError("mapping settings: need an odd support_px in [1, 513] and min_support >= 0")


@dataclass
class ScanStats:
    """Counts over the scans a pipeline processed; ``seconds`` wall-clock and ``cpu_seconds`` CPU time of the
    process that ran them (on a shared machine the wall clock includes waiting for a core)."""

    scans: int = 0
    points: int = 0
    ground_points: int = 0
    labelled_points: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0

    def add(self, other: ScanStats) -> None:
        for k in ("scans", "points", "ground_points", "labelled_points"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        self.seconds += other.seconds
        self.cpu_seconds += other.cpu_seconds


@dataclass
class SimScene:
    """A simulated world: the true class map of the flat ground (z = ``ground_z_m``) and the boxes on it."""

    truth: SemanticMap
    boxes: Boxes = field(default_factory=Boxes.empty)
    ground_z_m: float = 0.0

    def __post_init__(self) -> None:
        self._tree = cKDTree(self.boxes.centre_xy_m) if len(self.boxes) else None
        self._max_r = float(self.boxes.bounding_radius_m().max()) if len(self.boxes) else 0.0

    def boxes_near(self, xy_m: FloatArray, radius_m: float) -> Boxes:
        """The boxes whose footprint may reach within ``radius_m`` of ``xy_m`` (2,)."""
        if self._tree is None:
            return self.boxes
        return self.boxes.subset(np.array(self._tree.query_ball_point(xy_m, radius_m + self._max_r), dtype=np.int64))


def fit_ground_plane(
    points_xyz_m: FloatArray, rng: np.random.Generator, iterations: int = 60, tolerance_m: float = 0.15
) -> FloatArray:
    """RANSAC plane ``(a, b, c, d)`` with ``a x + b y + c z + d = 0``, unit normal pointing up, through the most
    points within ``tolerance_m`` (only near-horizontal planes, normal within 20° of z); refined by least squares
    on its inliers. Points (N, 3), metres."""
    p = np.asarray(points_xyz_m, dtype=np.float64)
    if len(p) < 3:
        raise ValueError("a plane fit needs at least 3 points")
    tri = p[rng.integers(0, len(p), (iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n[ok] /= norm[ok, None]
    n *= np.sign(n[:, 2:3] + 1e-12)
    ok &= n[:, 2] > np.cos(np.deg2rad(20.0))
    if not ok.any():
        raise ValueError("no near-horizontal plane in the points")
    n, tri = n[ok], tri[ok]
    d = -(n * tri[:, 0]).sum(axis=1)
    sub = p[rng.choice(len(p), min(len(p), 4000), replace=False)]
    score = (np.abs(sub @ n.T + d) < tolerance_m).sum(axis=0)
    best = int(score.argmax())
    inl = p[np.abs(p @ n[best] + d[best]) < tolerance_m]
    c = inl.mean(axis=0)
    normal = np.linalg.svd(inl - c, full_matrices=False)[2][-1]
    normal *= np.sign(normal[2])
    return np.array([*normal, -normal @ c])


class ScanPipeline:
    """Labels and integrates scans for one rig, LiDAR model and segmenter."""

    def __init__(
        self,
        rig: Rig | None = None,
        lidar_model: LidarModel | None = None,
        segmenter: Segmenter | None = None,
        config: MappingConfig | None = None,
    ) -> None:
        self.rig = rig or default_rig()
        self.config = config or MappingConfig()
        self.lidar = SpinningLidar(lidar_model)
        self.camera = PinholeCamera(self.rig.camera.intrinsics)
        c = self.config
        self.segmenter = segmenter or NoisyOracleSegmenter(
            blur_sigma_px=c.blur_sigma_px, error_blob_px=c.error_blob_px, seed=c.seed
        )
        self._camera_from_vehicle = self.rig.camera.vehicle_from_camera.inverse()

    def label_points(self, points_vehicle_m: FloatArray, view: CameraView) -> npt.NDArray[np.int16]:
        """Points (N, 3) in the vehicle frame → the segmenter's label under each in the camera image of
        ``view`` (N,), -1 where the point is outside the camera's view. "Other" (``UNKNOWN``) is a label like any:
        ground that is none of the map's classes (a car park, a building's forecourt) stays unknown in the map."""
        uv, ok = self.camera.project(self._camera_from_vehicle.transform_points(points_vehicle_m))
        out = np.full(len(points_vehicle_m), -1, np.int16)
        if ok.any():
            px = np.rint(uv[ok]).astype(np.int64)
            k = self.camera.intrinsics
            if isinstance(self.segmenter, NoisyOracleSegmenter):  # labels only where points land
                out[ok] = self.segmenter.label_pixels(view.classes_at, px, (k.height_px, k.width_px))
            else:
                image = view.camera.render_classes(
                    view.world_from_camera, view.semantic_map, None, view.ground_z_m, view.max_distance_m
                )
                if view.box_layer is not None:
                    image = np.where(view.box_layer >= 0, view.box_layer, image).astype(np.uint8)
                labels = self.segmenter.label_image(
                    image if self.segmenter.input_kind == "class_ids" else colorize(image)
                )
                out[ok] = labels[px[:, 1], px[:, 0]]
        return out

    def integrate(
        self,
        mapper: SemanticMapper,
        points_vehicle_m: FloatArray,
        ground: npt.NDArray[np.bool_],
        view: CameraView,
        world_from_vehicle: SE3,
    ) -> ScanStats:
        """Label the ground points within range and add them to ``mapper``; returns this scan's counts."""
        lidar_xy = self.rig.lidar.vehicle_from_lidar.translation_m[:2]
        near = ground & (np.hypot(*(points_vehicle_m[:, :2] - lidar_xy).T) <= self.config.max_range_m)
        pts = points_vehicle_m[near]
        labels = self.label_points(pts, view)
        keep = labels >= 0
        xy_world = world_from_vehicle.transform_points(pts[keep])[:, :2]
        mapper.integrate(xy_world, labels[keep], once_per_cell=self.config.once_per_cell)
        return ScanStats(1, len(points_vehicle_m), int(near.sum()), int(keep.sum()))

    def simulate_scan(
        self, scene: SimScene, mapper: SemanticMapper, pose: Pose2, rng: np.random.Generator
    ) -> ScanStats:
        """Sweep the LiDAR and take a camera image at ``pose`` (rear axle, world frame) in ``scene``; integrate."""
        t0, c0 = time.perf_counter(), time.process_time()
        world_from_vehicle = SE3.from_pose2(pose, scene.ground_z_m)
        reach = self.config.max_range_m + 10.0
        boxes = scene.boxes_near(world_from_vehicle.translation_m[:2], reach)
        world_from_lidar = world_from_vehicle.compose(self.rig.lidar.vehicle_from_lidar)
        scan = self.lidar.scan(world_from_lidar, boxes, rng, scene.ground_z_m)
        pts = self.rig.lidar.vehicle_from_lidar.transform_points(scan.points_xyz_m)
        ground = np.abs(pts[:, 2]) <= self.config.ground_tolerance_m  # flat ground: z = 0 in the vehicle frame
        world_from_camera = world_from_vehicle.compose(self.rig.camera.vehicle_from_camera)
        view = self.camera.view(world_from_camera, scene.truth, boxes, scene.ground_z_m, reach)
        stats = self.integrate(mapper, pts, ground, view, world_from_vehicle)
        stats.seconds = time.perf_counter() - t0
        stats.cpu_seconds = time.process_time() - c0
        return stats


def keyframes(drive: DriveLog, min_travel_m: float, stride: int = 1) -> npt.NDArray[np.int64]:
    """Frame indices to scan: every ``stride``-th frame, skipping those less than ``min_travel_m`` from the
    previous scan."""
    out, last = [], None
    for i in range(0, len(drive), stride):
        if last is None or np.hypot(*(drive.xy_m[i] - drive.xy_m[last])) >= min_travel_m:
            out.append(i)
            last = i
    return np.asarray(out, dtype=np.int64)


def mapper_like(
    smap: SemanticMap,
    confusion: np.ndarray | None = None,
    prior: np.ndarray | None = None,
    config: MappingConfig | None = None,
) -> SemanticMapper:
    """A :class:`SemanticMapper` on exactly the grid of the north-up map ``smap``, with the street-scene
    ``prior`` (default :func:`~tridentnet.sensors.segmenter.street_class_prior`; "other" included) and the
    spatial support rule of ``config`` (default :class:`MappingConfig`'s)."""
    config = config or MappingConfig()
    m = smap.pixel_from_local
    if abs(m[0, 1]) > 1e-12 or abs(m[1, 0]) > 1e-12 or m[0, 0] <= 0 or m[1, 1] >= 0:
        raise TridentnetError("the world's semantic map is not north-up; the mapper builds north-up maps only")
    res = smap.resolution_m_per_px
    x0, y_max = -m[0, 2] / m[0, 0], m[1, 2] / -m[1, 1]
    h, w = smap.shape_hw
    eps = 1e-6 * res
    mapper = SemanticMapper(
        x0,
        y_max - (h - 1) * res + eps,
        x0 + (w - 1) * res - eps,
        y_max,
        res,
        confusion=confusion,
        prior=street_class_prior() if prior is None else prior,
        support_px=config.support_px,
        min_support=config.min_support,
    )
    if mapper.shape_hw != (h, w) or not np.allclose(mapper.pixel_from_local, m, atol=1e-9):
        raise TridentnetError("could not reproduce the world's map grid")
    return mapper


def _stable_int(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def _map_drive(
    scene: SimScene,
    d: DriveLog,
    pipeline_for: Callable[[int], ScanPipeline],
    confusion: np.ndarray,
    frames: npt.NDArray[np.int64],
    seed: int,
    on_scan: Callable[[], None] | None = None,
) -> tuple[SemanticMapper, ScanStats]:
    """One drive's counts: its own pipeline (``pipeline_for(seed)``) and random stream, nothing shared."""
    drive_seed = _stable_int(f"{seed}/{d.drive_id}")
    pipe = pipeline_for(drive_seed)
    rng = np.random.default_rng([seed, drive_seed])
    mine = mapper_like(scene.truth, confusion, config=pipe.config)
    ds = ScanStats()
    for i in frames:
        ds.add(pipe.simulate_scan(scene, mine, Pose2(*d.xy_m[i], float(d.yaw_rad[i])), rng))
        if on_scan is not None:
            on_scan()
    return mine, ds


#: What forked workers read (set by :func:`map_drives` just before it forks them).
_FORK_JOB: tuple | None = None


def _map_drive_in_worker(k: int) -> tuple[int, dict[int, np.ndarray], ScanStats]:
    assert _FORK_JOB is not None
    scene, drives, pipeline_for, confusion, frames, seed = _FORK_JOB
    mine, ds = _map_drive(scene, drives[k], pipeline_for, confusion, frames[drives[k].drive_id], seed)
    return k, mine.tiles, ds


def map_drives(
    scene: SimScene,
    drives: Sequence[DriveLog],
    pipeline_for: Callable[[int], ScanPipeline],
    confusion: np.ndarray,
    on_drive_done: Callable[[DriveLog, SemanticMapper, ScanStats], None] | None = None,
    cached: Callable[[DriveLog], SemanticMapper | None] | None = None,
    progress: bool = True,
    seed: int = 0,
    workers: int = 1,
) -> tuple[SemanticMapper, ScanStats]:
    """Map ``drives`` through ``scene``; each drive gets its own pipeline (``pipeline_for(seed)``) and random
    stream, so its counts do not depend on the other drives. Returns the merged mapper and the scan counts.

    ``workers`` > 1 maps that many drives at once in forked processes (where the platform forks; serially
    elsewhere); the counts are integers and add exactly, so the map is the same bytes whatever ``workers``.
    """
    global _FORK_JOB
    cfg = pipeline_for(0).config
    total = mapper_like(scene.truth, confusion, config=cfg)
    stats = ScanStats()
    frames = {d.drive_id: keyframes(d, cfg.min_travel_m, cfg.scan_stride) for d in drives}
    bar = progress_bar(
        total=int(sum(len(f) for f in frames.values())), desc="map build", unit="scan", disable=not progress
    )
    todo: list[int] = []
    for k, d in enumerate(drives):
        mine = cached(d) if cached is not None else None
        if mine is None:
            todo.append(k)
        else:
            bar.update(len(frames[d.drive_id]))
            total.merge(mine)

    def finish(d: DriveLog, mine: SemanticMapper, ds: ScanStats) -> None:
        stats.add(ds)
        if on_drive_done is not None:
            on_drive_done(d, mine, ds)
        total.merge(mine)

    if workers > 1 and len(todo) > 1 and "fork" in multiprocessing.get_all_start_methods():
        _FORK_JOB = (scene, drives, pipeline_for, confusion, frames, seed)
        try:
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
                longest_first = sorted(todo, key=lambda k: -len(frames[drives[k].drive_id]))
                for fut in as_completed([pool.submit(_map_drive_in_worker, k) for k in longest_first]):
                    k, tiles, ds = fut.result()
                    mine = mapper_like(scene.truth, confusion, config=cfg)
                    mine.tiles = tiles
                    bar.update(len(frames[drives[k].drive_id]))
                    finish(drives[k], mine, ds)
        finally:
            _FORK_JOB = None
    else:
        for k in todo:
            d = drives[k]
            mine, ds = _map_drive(scene, d, pipeline_for, confusion, frames[d.drive_id], seed, lambda: bar.update(1))
            finish(d, mine, ds)
    bar.close()
    return total, stats


def default_workers() -> int:
    """Drives mapped at once by default: ``min(2, CPUs)``."""
    return max(1, min(2, os.cpu_count() or 1))


def scene_for_world(truth: SemanticMap, drives: Sequence[DriveLog], seed: int) -> SimScene:
    """The simulated scene of a world: its map as the ground's truth and objects placed on it."""
    rng = np.random.default_rng([seed, 7])
    return SimScene(truth, place_objects(truth, [d.xy_m for d in drives], rng))


def oracle_pipelines(
    rig: Rig | None, lidar_model: LidarModel | None, config: MappingConfig, confusion: np.ndarray
) -> Callable[[int], ScanPipeline]:
    """``seed → ScanPipeline`` with the default noisy oracle segmenter drawing from ``confusion``."""

    def make(seed: int) -> ScanPipeline:
        seg = NoisyOracleSegmenter(confusion, config.blur_sigma_px, config.error_blob_px, seed=seed)
        return ScanPipeline(rig, lidar_model, seg, config)

    return make


def sensor_map(
    truth: SemanticMap,
    drives: Sequence[DriveLog],
    config: MappingConfig | None = None,
    rig: Rig | None = None,
    lidar_model: LidarModel | None = None,
    progress: bool = True,
    workers: int | None = None,
) -> tuple[SemanticMap, SemanticMapper, ScanStats]:
    """The map the sensors build of a world whose true ground is ``truth`` along ``drives`` (in memory), mapping
    ``workers`` drives at once (default :func:`default_workers`; the result does not depend on it)."""
    config = config or MappingConfig()
    confusion = segmenter_confusion()
    scene = scene_for_world(truth, drives, config.seed)
    pipeline_for = oracle_pipelines(rig, lidar_model, config, confusion)
    workers = default_workers() if workers is None else workers
    mapper, stats = map_drives(
        scene, drives, pipeline_for, confusion, progress=progress, seed=config.seed, workers=workers
    )
    return mapper.to_semantic_map(), mapper, stats


@dataclass
class BuildResult:
    out_dir: Path
    semantic_map: SemanticMap
    confidence: npt.NDArray[np.uint8]
    mapper: SemanticMapper
    stats: ScanStats
    drives_built: list[str]
    drives_resumed: list[str]


def _fingerprint(world: World, drive_id: str, config: MappingConfig, rig: Rig, lidar: LidarModel) -> str:
    doc = json.dumps(
        {
            "pipeline": PIPELINE_VERSION,
            "world_id": world.manifest.world_id,
            "map_sha256": world.manifest.file_sha256.get(world.manifest.semantic_map_file, ""),
            "drive": world.drive_sha256(drive_id),
            "config": asdict(config),
            "rig": rig_to_yaml(rig),
            "lidar": asdict(lidar),
        },
        sort_keys=True,
    )
    return hashlib.sha256(doc.encode()).hexdigest()


def build_map(
    world_dir: str | Path,
    out_dir: str | Path,
    drive_ids: Sequence[str] | None = None,
    rig: Rig | None = None,
    lidar_model: LidarModel | None = None,
    config: MappingConfig | None = None,
    progress: bool = True,
    workers: int | None = None,
) -> BuildResult:
    """Map a world's drives with the simulated sensors and write ``out_dir`` (see the module docstring).

    Args:
        world_dir: a world folder; its semantic map is the ground's truth, on whose grid the new map is built.
        out_dir: the map folder to write (created; resumes from ``partial/`` when the settings match).
        drive_ids: drives to map (default all).
        rig, lidar_model, config: sensors and settings (defaults: :func:`default_rig`, VLP-16, :class:`MappingConfig`).
        workers: drives mapped at once (default :func:`default_workers`; the map does not depend on it).
    """
    world = World(world_dir)
    rig = rig or default_rig()
    lidar_model = lidar_model or LidarModel()
    config = config or MappingConfig()
    known = world.drive_ids()
    ids = list(known) if not drive_ids else list(drive_ids)
    unknown = [d for d in ids if d not in known]
    if unknown:
        raise TridentnetError(f"{world.root}: no drive {unknown[0]!r} (drives: {', '.join(known)})")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise TridentnetError(f"{out}: exists and is not a folder")
    refuse_foreign_folder(out, FORMAT_NAME)
    drives = [world.load_drive(d) for d in ids]
    truth = world.semantic_map
    scene = scene_for_world(truth, world.drives(), config.seed)
    confusion = segmenter_confusion()
    partial = out / "partial"
    built: list[str] = []
    resumed: list[str] = []

    def cached(d: DriveLog) -> SemanticMapper | None:
        side = partial / f"{d.drive_id}.json"
        if not side.exists() or not (partial / f"{d.drive_id}.npz").exists():
            return None
        try:
            doc = read_format_json(side, "tridentnet-partial-map", 1, "partial map")
        except InputFileError:
            return None
        if doc.get("fingerprint") != _fingerprint(world, d.drive_id, config, rig, lidar_model):
            return None
        m = mapper_like(truth, confusion, config=config)
        m.load_counts(partial / f"{d.drive_id}.npz")
        resumed.append(d.drive_id)
        return m

    def done(d: DriveLog, m: SemanticMapper, s: ScanStats) -> None:
        m.save_counts(partial / f"{d.drive_id}.npz")
        atomic_write_json(
            partial / f"{d.drive_id}.json",
            {
                "format": "tridentnet-partial-map",
                "version": 1,
                "drive_id": d.drive_id,
                "fingerprint": _fingerprint(world, d.drive_id, config, rig, lidar_model),
                "stats": asdict(s),
            },
        )
        built.append(d.drive_id)

    out.mkdir(parents=True, exist_ok=True)
    pipeline_for = oracle_pipelines(rig, lidar_model, config, confusion)
    workers = default_workers() if workers is None else workers
    mapper, stats = map_drives(scene, drives, pipeline_for, confusion, done, cached, progress, config.seed, workers)
    smap = write_map(out, mapper, world.manifest.world_id)
    _, conf = mapper.class_and_confidence()
    atomic_write_json(
        out / "manifest.json",
        {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "world": str(Path(world_dir).resolve()),
            "world_id": world.manifest.world_id,
            "drives": ids,
            "layers": {"classes": "semantic.png", "confidence": "confidence.png"},
            "config": asdict(config),
            "lidar": asdict(lidar_model),
            "rig": rig_to_yaml(rig),
            "stats": {
                **asdict(stats),
                "observed_cells": mapper.observed_cells(),
                "count_memory_bytes": mapper.memory_bytes(),
                "drives_built": built,
                "drives_resumed": resumed,
            },
        },
    )
    return BuildResult(out, smap, conf, mapper, stats, built, resumed)


def write_map(out_dir: Path, mapper: SemanticMapper, world_id: str) -> SemanticMap:
    """Write ``semantic.png`` (+ sidecar, preview) and ``confidence.png`` of ``mapper`` into ``out_dir``."""
    ids, conf = mapper.class_and_confidence()
    smap = SemanticMap(ids, mapper.pixel_from_local.copy(), mapper.resolution_m_per_px, world_id)
    smap.save(out_dir / "semantic.png")
    ok, buf = cv2.imencode(".png", conf)
    if not ok:
        raise RuntimeError("could not encode confidence.png")
    atomic_write_bytes(out_dir / "confidence.png", buf.tobytes())
    return smap
