"""Sensor calibration: pinhole intrinsics and the camera ↔ LiDAR ↔ vehicle extrinsics of a rig.

Frames are those of :mod:`tridentnet.sensors` (vehicle x forward / y left / z up; camera optical x right /
y down / z forward). A rig reads from YAML (``format: tridentnet-rig``)::

    format: tridentnet-rig
    version: 1
    camera:
      name: front                       # optional
      width_px: 640
      height_px: 360
      fx_px: 320.0
      fy_px: 320.0
      cx_px: 319.5                      # optional, default (width - 1) / 2
      cy_px: 179.5                      # optional, default (height - 1) / 2
      distortion: [0.0, 0.0, 0.0]       # optional radial k1, k2, k3 (as AV2 and OpenCV define them)
      translation_m: [1.6, 0.0, 1.5]    # the camera's optical centre in the vehicle frame
      rotation_rpy_deg: [0.0, 8.0, 0.0] # roll, pitch (positive looks down), yaw of the camera's body frame
                                        # (x along the optical axis, y left, z up) in the vehicle frame
      # or quaternion_wxyz: [qw, qx, qy, qz] of the optical frame → vehicle (AV2's egovehicle_SE3_sensor)
    lidar:
      name: top
      translation_m: [1.2, 0.0, 1.9]
      rotation_rpy_deg: [0.0, 0.0, 0.0] # or quaternion_wxyz

Every problem is one line naming the file and the key (``rig.yaml: camera.fx_px: must be a positive number``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tridentnet.errors import InputFileError, require_file
from tridentnet.geometry.se3 import SE3

FloatArray = npt.NDArray[np.float64]
FORMAT_NAME = "tridentnet-rig"
FORMAT_VERSION = 1

#: optical (x right, y down, z forward) → camera body (x forward, y left, z up).
BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class PinholeIntrinsics:
    """A pinhole camera with optional radial distortion.

    Attributes:
        width_px, height_px: image size, pixels.
        fx_px, fy_px: focal lengths, pixels.
        cx_px, cy_px: principal point, pixels (pixel centres at integers).
        distortion: radial coefficients (k1, k2, k3) of ``x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶)``; all zero for an
            ideal pinhole.
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    distortion: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def camera_matrix(self) -> FloatArray:
        """(3, 3) K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(k != 0.0 for k in self.distortion)

    @property
    def opencv_distortion(self) -> FloatArray:
        """(5,) OpenCV's (k1, k2, p1, p2, k3)."""
        k1, k2, k3 = self.distortion
        return np.array([k1, k2, 0.0, 0.0, k3])

    def scaled(self, factor: float) -> PinholeIntrinsics:
        """The same camera at ``factor`` times the resolution (e.g. 0.5 renders a quarter of the pixels)."""
        w, h = max(int(round(self.width_px * factor)), 1), max(int(round(self.height_px * factor)), 1)
        sx, sy = w / self.width_px, h / self.height_px
        return replace(
            self,
            width_px=w,
            height_px=h,
            fx_px=self.fx_px * sx,
            fy_px=self.fy_px * sy,
            cx_px=(self.cx_px + 0.5) * sx - 0.5,
            cy_px=(self.cy_px + 0.5) * sy - 0.5,
        )


@dataclass(frozen=True)
class CameraCalibration:
    """A camera: intrinsics and ``vehicle_from_camera`` (optical frame → vehicle frame)."""

    name: str
    intrinsics: PinholeIntrinsics
    vehicle_from_camera: SE3


@dataclass(frozen=True)
class LidarCalibration:
    """A LiDAR: ``vehicle_from_lidar`` (LiDAR frame, x forward / y left / z up → vehicle frame)."""

    name: str
    vehicle_from_lidar: SE3


@dataclass(frozen=True)
class Rig:
    """One camera and one LiDAR on a vehicle."""

    camera: CameraCalibration
    lidar: LidarCalibration

    @property
    def camera_from_lidar(self) -> SE3:
        return self.camera.vehicle_from_camera.inverse().compose(self.lidar.vehicle_from_lidar)


def camera_pose_from_rpy(rpy_deg: npt.ArrayLike, translation_m: npt.ArrayLike) -> SE3:
    """``vehicle_from_camera`` (optical frame) of a camera whose body frame (x along the optical axis, y left,
    z up) has roll, pitch (positive looks down), yaw ``rpy_deg`` in the vehicle frame."""
    body = SE3.from_euler_deg(*np.asarray(rpy_deg, dtype=np.float64), translation_m)
    return SE3(body.rotation @ BODY_FROM_OPTICAL, body.translation_m)


def default_rig() -> Rig:
    """A VLP-16-like LiDAR on the roof (1.9 m up, above the middle of the car) and a forward camera behind the
    windscreen (1.5 m up, 90° horizontal field of view, 1280 × 720 px, pitched 8° down)."""
    intr = PinholeIntrinsics(1280, 720, 640.0, 640.0, 639.5, 359.5)
    cam = CameraCalibration("front", intr, camera_pose_from_rpy([0.0, 8.0, 0.0], [1.6, 0.0, 1.5]))
    lidar = LidarCalibration("top", SE3.from_euler_deg(0.0, 0.0, 0.0, [1.2, 0.0, 1.9]))
    return Rig(cam, lidar)


# ----------------------------------------------------------------------------------------------------------
# YAML


class _Reader:
    """Typed access to a YAML mapping with one-line errors naming the file and the dotted key."""

    def __init__(self, path: Path, data: Any, prefix: str = "") -> None:
        self.path, self.prefix = path, prefix
        if not isinstance(data, dict):
            raise InputFileError(path, f"{prefix or 'rig'}: must be a mapping")
        self.data = data
        self.used: set[str] = set()

    def fail(self, key: str, problem: str) -> InputFileError:
        return InputFileError(self.path, f"{self.prefix}{key}: {problem}")

    def sub(self, key: str) -> _Reader:
        if key not in self.data:
            raise self.fail(key, "missing")
        self.used.add(key)
        return _Reader(self.path, self.data[key], f"{self.prefix}{key}.")

    def has(self, key: str) -> bool:
        return key in self.data

    def number(self, key: str, default: float | None = None, positive: bool = False) -> float:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "missing")
            return default
        self.used.add(key)
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.fail(key, f"must be a number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(key, f"must be a positive number, got {v!r}")
        return float(v)

    def integer(self, key: str) -> int:
        v = self.number(key, positive=True)
        if v != int(v):
            raise self.fail(key, f"must be a positive integer, got {self.data[key]!r}")
        return int(v)

    def vector(self, key: str, n: int, default: list[float] | None = None) -> FloatArray:
        if key not in self.data:
            if default is None:
                raise self.fail(key, "missing")
            return np.asarray(default, dtype=np.float64)
        self.used.add(key)
        v = self.data[key]
        ok = isinstance(v, list) and len(v) == n
        ok = ok and all(not isinstance(x, bool) and isinstance(x, int | float) and np.isfinite(x) for x in v)
        if not ok:
            raise self.fail(key, f"must be a list of {n} numbers, got {v!r}")
        return np.asarray(v, dtype=np.float64)

    def text(self, key: str, default: str) -> str:
        if key not in self.data:
            return default
        self.used.add(key)
        v = self.data[key]
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"must be a non-empty string, got {v!r}")
        return v

    def finish(self) -> None:
        extra = sorted(str(k) for k in self.data if k not in self.used)
        if extra:
            raise self.fail(extra[0], "unknown key")

    def pose(self, camera: bool) -> SE3:
        t = self.vector("translation_m", 3)
        if self.has("quaternion_wxyz") and self.has("rotation_rpy_deg"):
            raise self.fail("quaternion_wxyz", "give either quaternion_wxyz or rotation_rpy_deg, not both")
        if self.has("quaternion_wxyz"):
            q = self.vector("quaternion_wxyz", 4)
            if np.linalg.norm(q) < 1e-9:
                raise self.fail("quaternion_wxyz", "must be a non-zero quaternion")
            return SE3.from_quaternion(*q, t)
        rpy = self.vector("rotation_rpy_deg", 3, [0.0, 0.0, 0.0])
        return camera_pose_from_rpy(rpy, t) if camera else SE3.from_euler_deg(*rpy, t)


def load_rig(path: str | Path) -> Rig:
    """Read and validate a rig YAML file (see the module docstring)."""
    import yaml

    path = require_file(path, "rig calibration")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f"not valid YAML ({str(exc).splitlines()[0]})") from None
    top = _Reader(path, data)
    fmt = top.text("format", "")
    if fmt != FORMAT_NAME:
        raise top.fail("format", f"must be {FORMAT_NAME!r}, got {fmt or None!r}")
    version = top.integer("version") if top.has("version") else FORMAT_VERSION
    if version > FORMAT_VERSION:
        raise top.fail("version", f"{version} is newer than this tridentnet (reads up to {FORMAT_VERSION})")
    cam = top.sub("camera")
    w, h = cam.integer("width_px"), cam.integer("height_px")
    dist = cam.vector("distortion", 3, [0.0, 0.0, 0.0])
    intr = PinholeIntrinsics(
        w,
        h,
        cam.number("fx_px", positive=True),
        cam.number("fy_px", positive=True),
        cam.number("cx_px", (w - 1) / 2.0),
        cam.number("cy_px", (h - 1) / 2.0),
        (float(dist[0]), float(dist[1]), float(dist[2])),
    )
    camera = CameraCalibration(cam.text("name", "camera"), intr, cam.pose(camera=True))
    cam.finish()
    lid = top.sub("lidar")
    lidar = LidarCalibration(lid.text("name", "lidar"), lid.pose(camera=False))
    lid.finish()
    top.finish()
    return Rig(camera, lidar)


def rig_to_yaml(rig: Rig) -> str:
    """The YAML text of ``rig`` (quaternions), which :func:`load_rig` reads back."""
    import yaml

    def pose(p: SE3) -> dict:
        return {"translation_m": [float(v) for v in p.translation_m], "quaternion_wxyz": p.quaternion_wxyz().tolist()}

    i = rig.camera.intrinsics
    doc = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "camera": {
            "name": rig.camera.name,
            "width_px": i.width_px,
            "height_px": i.height_px,
            "fx_px": i.fx_px,
            "fy_px": i.fy_px,
            "cx_px": i.cx_px,
            "cy_px": i.cy_px,
            "distortion": list(i.distortion),
            **pose(rig.camera.vehicle_from_camera),
        },
        "lidar": {"name": rig.lidar.name, **pose(rig.lidar.vehicle_from_lidar)},
    }
    return yaml.safe_dump(doc, sort_keys=False)


# ----------------------------------------------------------------------------------------------------------
# Argoverse 2


def _read_feather_rows(path: Path, columns: tuple[str, ...]) -> dict[str, dict[str, float]]:
    import pyarrow.feather as feather

    path = require_file(path, "AV2 calibration file")
    try:
        table = feather.read_table(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise InputFileError(path, f"not a readable feather file ({exc})") from None
    missing = [c for c in ("sensor_name", *columns) if c not in table.column_names]
    if missing:
        raise InputFileError(path, f"missing columns {', '.join(missing)}")
    d = table.to_pydict()
    return {str(n): {c: float(d[c][i]) for c in columns} for i, n in enumerate(d["sensor_name"])}


def read_av2_rig(calibration_dir: str | Path, camera: str = "ring_front_center", lidar: str = "up_lidar") -> Rig:
    """A rig from an AV2 log's ``calibration/egovehicle_SE3_sensor.feather`` and ``intrinsics.feather``.

    AV2's camera frames are optical (x right, y down, z forward) and its distortion is radial (k1, k2, k3), as
    here; ``egovehicle_SE3_sensor`` is the sensor → vehicle transform (``vehicle_from_sensor``).
    """
    root = Path(calibration_dir)
    ext_path = root / "egovehicle_SE3_sensor.feather"
    poses = _read_feather_rows(ext_path, ("qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m"))
    intr_path = root / "intrinsics.feather"
    intr = _read_feather_rows(
        intr_path, ("fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "k3", "height_px", "width_px")
    )
    for name, table, where in ((camera, poses, ext_path), (lidar, poses, ext_path), (camera, intr, intr_path)):
        if name not in table:
            raise InputFileError(where, f"no sensor {name!r} (has {', '.join(sorted(table))})")

    def se3(row: dict[str, float]) -> SE3:
        return SE3.from_quaternion(row["qw"], row["qx"], row["qy"], row["qz"], [row["tx_m"], row["ty_m"], row["tz_m"]])

    c = intr[camera]
    k = PinholeIntrinsics(
        int(c["width_px"]),
        int(c["height_px"]),
        c["fx_px"],
        c["fy_px"],
        c["cx_px"],
        c["cy_px"],
        (c["k1"], c["k2"], c["k3"]),
    )
    return Rig(CameraCalibration(camera, k, se3(poses[camera])), LidarCalibration(lidar, se3(poses[lidar])))
