"""Real LiDAR through the mapping pipeline: an Argoverse 2 sensor log's sweeps, ground surface and calibration.

AV2 ships the sweeps' points in the ego-vehicle frame, the vehicle's pose in the city frame
(``city_SE3_egovehicle.feather``), the ground-height raster of the map area and the cameras' calibration, but
(in the fixture used here) no camera images. So the pipeline runs on the real geometry with simulated labels:
each ground point is projected into the real ring cameras (real intrinsics, distortion and extrinsics), and the
noisy oracle labels it from the AV2 importer's rasterised vector map (road, lane markings, crosswalks; AV2 maps
have no sidewalk or vegetation, so everything else is "other") — the "image" pixel a point lands on sees the point
itself, so the true class under a blurred pixel is read at the point's depth along that pixel's ray.

Everything here is in AV2's city frame (metres): the built patch is a :class:`SemanticMap` whose "local" frame
is the city frame.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tridentnet.errors import InputFileError, TridentnetError, require_file
from tridentnet.geometry.se3 import SE3
from tridentnet.scene.mapping import SemanticMapper
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.build import MappingConfig, ScanStats, mapper_like
from tridentnet.sensors.calibration import read_av2_rig
from tridentnet.sensors.camera import PinholeCamera
from tridentnet.sensors.segmenter import NoisyOracleSegmenter, segmenter_confusion

FloatArray = npt.NDArray[np.float64]
RING_CAMERAS = (
    "ring_front_center",
    "ring_front_left",
    "ring_front_right",
    "ring_side_left",
    "ring_side_right",
    "ring_rear_left",
    "ring_rear_right",
)


def _read_feather(path: Path, columns: tuple[str, ...]) -> dict[str, np.ndarray]:
    import pyarrow.feather as feather

    path = require_file(path, "AV2 feather file")
    try:
        table = feather.read_table(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise InputFileError(path, f"not a readable feather file ({exc})") from None
    missing = [c for c in columns if c not in table.column_names]
    if missing:
        raise InputFileError(path, f"missing columns {', '.join(missing)}")
    return {c: np.asarray(table.column(c).to_numpy()) for c in columns}


@dataclass
class Av2Sweep:
    """One LiDAR sweep: ``timestamp_ns`` and points (N, 3) float64 in the ego-vehicle frame, metres."""

    timestamp_ns: int
    points_ego_m: FloatArray


def read_sweep(path: str | Path) -> Av2Sweep:
    """A ``sensors/lidar/<timestamp_ns>.feather`` sweep."""
    path = Path(path)
    try:
        ts = int(path.stem)
    except ValueError:
        raise InputFileError(path, "a sweep's file name must be its timestamp in nanoseconds") from None
    c = _read_feather(path, ("x", "y", "z"))
    pts = np.column_stack([c["x"], c["y"], c["z"]]).astype(np.float64)
    if not np.all(np.isfinite(pts)):
        raise InputFileError(path, "sweep holds NaN or infinite coordinates")
    return Av2Sweep(ts, pts)


class CityPoses:
    """The ego vehicle's poses ``city_from_vehicle`` over a log (``city_SE3_egovehicle.feather``)."""

    def __init__(self, path: str | Path) -> None:
        c = _read_feather(Path(path), ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m"))
        order = np.argsort(c["timestamp_ns"], kind="stable")
        self.path = Path(path)
        self.timestamp_ns = c["timestamp_ns"][order].astype(np.int64)
        self._rows = {k: c[k][order].astype(np.float64) for k in ("qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")}

    def at(self, timestamp_ns: int, max_gap_ns: int = 50_000_000) -> SE3:
        """The pose logged nearest ``timestamp_ns`` (the log is at ~200 Hz); refuses a gap over ``max_gap_ns``."""
        i = int(np.clip(np.searchsorted(self.timestamp_ns, timestamp_ns), 1, len(self.timestamp_ns) - 1))
        i = i if abs(self.timestamp_ns[i] - timestamp_ns) < abs(self.timestamp_ns[i - 1] - timestamp_ns) else i - 1
        if abs(int(self.timestamp_ns[i]) - timestamp_ns) > max_gap_ns:
            raise InputFileError(self.path, f"no pose within {max_gap_ns / 1e6:.0f} ms of sweep {timestamp_ns}")
        r = {k: float(v[i]) for k, v in self._rows.items()}
        return SE3.from_quaternion(r["qw"], r["qx"], r["qy"], r["qz"], [r["tx_m"], r["ty_m"], r["tz_m"]])


class GroundHeight:
    """The ground-height raster of an AV2 map area: ``z = H[row, col]`` at ``(col, row) = s (R xy_city + t)``
    (the log's ``___img_Sim2_city.json``; cells of 1/s metres), NaN outside it."""

    def __init__(self, npy_path: str | Path, sim2_path: str | Path) -> None:
        npy_path, sim2_path = require_file(npy_path, "ground height"), require_file(sim2_path, "Sim(2) file")
        try:
            self.height_m = np.load(npy_path, allow_pickle=False).astype(np.float32)
        except (OSError, ValueError) as exc:
            raise InputFileError(npy_path, f"not a ground-height array ({exc})") from None
        try:
            doc = json.loads(sim2_path.read_text())
            self.rotation = np.asarray(doc["R"], np.float64).reshape(2, 2)
            self.translation = np.asarray(doc["t"], np.float64).reshape(2)
            self.scale = float(doc["s"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputFileError(sim2_path, f"not an AV2 Sim(2) JSON ({exc})") from None
        if self.height_m.ndim != 2:
            raise InputFileError(npy_path, f"ground height must be a 2-D raster, got shape {self.height_m.shape}")

    def at(self, xy_city_m: FloatArray) -> npt.NDArray[np.float32]:
        """Ground z (N,) in the city frame at points (N, 2), metres; NaN outside the raster."""
        colrow = self.scale * (np.asarray(xy_city_m, np.float64) @ self.rotation.T + self.translation)
        cr = np.floor(colrow).astype(np.int64)
        h, w = self.height_m.shape
        ok = (cr[:, 0] >= 0) & (cr[:, 0] < w) & (cr[:, 1] >= 0) & (cr[:, 1] < h)
        out = np.full(len(cr), np.nan, np.float32)
        out[ok] = self.height_m[cr[ok, 1], cr[ok, 0]]
        return out


class _CityIdentity:
    """The AV2 importer's frame interface with the city frame itself as the local frame."""

    @staticmethod
    def to_local(xy_city: FloatArray) -> FloatArray:
        return np.asarray(xy_city, dtype=np.float64).reshape(-1, 2)


def city_truth_map(log_dir: Path, extra_points_city: FloatArray, resolution_m_per_px: float = 0.2) -> SemanticMap:
    """The log's vector map rasterised by the AV2 importer, in the city frame."""
    from tridentnet.world.importers.av2 import rasterise_map, read_map

    maps = sorted((log_dir / "map").glob("log_map_archive_*.json"))
    if not maps:
        raise InputFileError(log_dir, "no map/log_map_archive_*.json")
    return rasterise_map(read_map(maps[0]), _CityIdentity(), extra_points_city, resolution_m_per_px).to_semantic_map()


@dataclass
class Av2MappingResult:
    """The patch built from a log's sweeps, city frame."""

    truth: SemanticMap
    mapper: SemanticMapper
    stats: ScanStats
    ego_xy_city_m: FloatArray  # (S, 2) ego position at each sweep
    labelled_xy_city_m: FloatArray  # (P, 2) labelled ground points
    labels: npt.NDArray[np.uint8]  # (P,)
    cameras: tuple[str, ...]


def map_av2_log(
    log_dir: str | Path, config: MappingConfig | None = None, cameras: tuple[str, ...] = RING_CAMERAS
) -> Av2MappingResult:
    """Map every sweep under ``log_dir/sensors/lidar/`` (see the module docstring)."""
    log_dir = Path(log_dir)
    config = config or MappingConfig()
    sweeps = sorted((log_dir / "sensors" / "lidar").glob("*.feather"))
    if not sweeps:
        raise TridentnetError(f"{log_dir}: no LiDAR sweeps in sensors/lidar/")
    poses = CityPoses(log_dir / "city_SE3_egovehicle.feather")
    npy = sorted((log_dir / "map").glob("*_ground_height_surface____*.npy"))
    sim2 = sorted((log_dir / "map").glob("*___img_Sim2_city.json"))
    if not npy or not sim2:
        raise InputFileError(log_dir / "map", "needs the ground-height surface .npy and its ___img_Sim2_city.json")
    ground = GroundHeight(npy[0], sim2[0])
    rigs = [read_av2_rig(log_dir / "calibration", camera=c) for c in cameras]
    confusion = segmenter_confusion()
    data = [read_sweep(p) for p in sweeps]
    city_from_ego = [poses.at(s.timestamp_ns) for s in data]
    ego_xy = np.array([p.translation_m[:2] for p in city_from_ego])
    truth = city_truth_map(log_dir, np.vstack([ego_xy - config.max_range_m, ego_xy + config.max_range_m]))
    mapper = mapper_like(truth, confusion, config=config)
    stats = ScanStats()
    all_xy, all_lab = [], []
    for k, (sweep, pose) in enumerate(zip(data, city_from_ego, strict=True)):
        t0, c0 = time.perf_counter(), time.process_time()
        seg = NoisyOracleSegmenter(confusion, config.blur_sigma_px, config.error_blob_px, seed=config.seed * 1000 + k)
        pts_city = pose.transform_points(sweep.points_ego_m)
        g = ground.at(pts_city[:, :2])
        is_ground = np.abs(pts_city[:, 2] - g) <= config.ground_tolerance_m  # NaN (off the raster) is False
        near = is_ground & (np.hypot(sweep.points_ego_m[:, 0], sweep.points_ego_m[:, 1]) <= config.max_range_m)
        idx = np.flatnonzero(near)
        labels = np.full(len(idx), -1, np.int16)
        for rig in rigs:
            todo = labels < 0
            cam = PinholeCamera(rig.camera.intrinsics)
            world_from_camera = pose.compose(rig.camera.vehicle_from_camera)
            p_cam = rig.camera.vehicle_from_camera.inverse().transform_points(sweep.points_ego_m[idx[todo]])
            uv, ok = cam.project(p_cam)
            if not ok.any():
                continue
            px = np.rint(uv[ok]).astype(np.int64)
            depth = p_cam[ok, 2]

            def true_at(q: np.ndarray, cam=cam, depth=depth, world_from_camera=world_from_camera) -> np.ndarray:
                xyz = world_from_camera.transform_points(cam.back_project(q, depth))
                return truth.lookup(xyz[:, :2])

            k_ = rig.camera.intrinsics
            got = seg.label_pixels(true_at, px, (k_.height_px, k_.width_px))
            sel = np.flatnonzero(todo)[ok]
            labels[sel] = got
        keep = labels >= 0
        xy = pts_city[idx[keep], :2]
        mapper.integrate(xy, labels[keep], once_per_cell=config.once_per_cell)
        all_xy.append(xy)
        all_lab.append(labels[keep].astype(np.uint8))
        stats.add(
            ScanStats(
                1, len(pts_city), int(near.sum()), int(keep.sum()), time.perf_counter() - t0, time.process_time() - c0
            )
        )
    return Av2MappingResult(
        truth, mapper, stats, ego_xy, np.concatenate(all_xy), np.concatenate(all_lab), tuple(cameras)
    )
