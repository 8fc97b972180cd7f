"""SE(3) rigid transforms for sensor calibration (camera, LiDAR, vehicle) and 3-D points.

Names follow ``a_from_b`` (``vehicle_from_lidar`` maps LiDAR-frame points into the vehicle frame), as AV2's
``egovehicle_SE3_sensor`` does. Rotations come from and go to quaternions through
``scipy.spatial.transform.Rotation``; quaternions are written scalar first, ``(qw, qx, qy, qz)``, as AV2 stores
them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from tridentnet.geometry.se2 import Pose2

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SE3:
    """A rigid transform ``parent_from_child``: ``p_parent = rotation @ p_child + translation_m``.

    Attributes:
        rotation: (3, 3) orthonormal rotation matrix, det +1.
        translation_m: (3,) translation, metres, in the parent frame.
    """

    rotation: FloatArray
    translation_m: FloatArray

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation_m, dtype=np.float64).reshape(-1)
        if r.shape != (3, 3) or t.shape != (3,):
            raise ValueError(f"SE3 needs a (3, 3) rotation and a (3,) translation, got {r.shape} and {t.shape}")
        if not (np.allclose(r @ r.T, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0):
            raise ValueError("SE3 rotation must be orthonormal with determinant +1")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation_m", t)

    @classmethod
    def identity(cls) -> SE3:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_quaternion(cls, qw: float, qx: float, qy: float, qz: float, translation_m: npt.ArrayLike) -> SE3:
        """From a unit quaternion (scalar first; normalised here) and a translation (3,) in metres."""
        q = np.array([qx, qy, qz, qw], dtype=np.float64)
        if not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
            raise ValueError("quaternion must be finite and non-zero")
        return cls(Rotation.from_quat(q / np.linalg.norm(q)).as_matrix(), np.asarray(translation_m, np.float64))

    @classmethod
    def from_euler_deg(cls, roll_deg: float, pitch_deg: float, yaw_deg: float, translation_m: npt.ArrayLike) -> SE3:
        """Intrinsic yaw (about z), then pitch (about the new y), then roll (about the new x), degrees."""
        r = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True).as_matrix()
        return cls(r, np.asarray(translation_m, np.float64))

    @classmethod
    def from_pose2(cls, pose: Pose2, z_m: float = 0.0) -> SE3:
        """The planar pose ``parent_from_body`` (x, y, yaw) lifted to 3-D at height ``z_m``."""
        c, s = np.cos(pose.yaw), np.sin(pose.yaw)
        return cls(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([pose.x, pose.y, z_m]))

    @classmethod
    def from_matrix(cls, matrix: npt.ArrayLike) -> SE3:
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError(f"expected a 4x4 homogeneous transform, got shape {m.shape}")
        return cls(m[:3, :3], m[:3, 3])

    def matrix(self) -> FloatArray:
        """(4, 4) homogeneous ``parent_from_child``."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation_m
        return m

    def quaternion_wxyz(self) -> FloatArray:
        """(4,) unit quaternion, scalar first, with qw >= 0."""
        x, y, z, w = Rotation.from_matrix(self.rotation).as_quat()
        q = np.array([w, x, y, z])
        return -q if q[0] < 0 else q

    def inverse(self) -> SE3:
        """``child_from_parent``."""
        rt = self.rotation.T
        return SE3(rt, -rt @ self.translation_m)

    def compose(self, other: SE3) -> SE3:
        """``self ∘ other``: if self is a_from_b and other is b_from_c, the result is a_from_c."""
        return SE3(self.rotation @ other.rotation, self.rotation @ other.translation_m + self.translation_m)

    def transform_points(self, points_xyz_m: npt.ArrayLike) -> FloatArray:
        """Points (..., 3) in the child frame → the parent frame, metres, float64."""
        p = np.asarray(points_xyz_m, dtype=np.float64)
        if p.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {p.shape}")
        return p @ self.rotation.T + self.translation_m

    def transform_directions(self, directions_xyz: npt.ArrayLike) -> FloatArray:
        """Direction vectors (..., 3) in the child frame → the parent frame (rotation only)."""
        return np.asarray(directions_xyz, dtype=np.float64) @ self.rotation.T

    def yaw_rad(self) -> float:
        """Heading of the child's x axis in the parent's xy plane, radians CCW from the parent's x axis."""
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))

    def to_pose2(self) -> Pose2:
        """Drop height, roll and pitch: the planar pose (x, y, yaw) of the child in the parent."""
        return Pose2(float(self.translation_m[0]), float(self.translation_m[1]), self.yaw_rad())
