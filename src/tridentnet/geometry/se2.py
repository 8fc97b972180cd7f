"""SE(2) poses and 3×3 homogeneous transforms (see ``tridentnet.geometry`` for the frame conventions)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def wrap_angle(angle_rad: float | FloatArray) -> float | FloatArray:
    """Wrap angles (radians, scalar or array) to [-pi, pi)."""
    if isinstance(angle_rad, np.ndarray):
        return (angle_rad + np.pi) % (2.0 * np.pi) - np.pi
    return (float(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_heading_deg(heading_deg: float) -> float:
    """Compass heading (degrees, clockwise from north) → yaw (radians, CCW from east), wrapped."""
    return float(wrap_angle(math.pi / 2.0 - math.radians(heading_deg)))


def heading_deg_from_yaw(yaw_rad: float) -> float:
    """Yaw (radians, CCW from east) → compass heading in degrees, in [0, 360)."""
    return float((90.0 - math.degrees(yaw_rad)) % 360.0)


@dataclass(frozen=True, slots=True)
class Pose2:
    """A pose in SE(2): position (metres) and yaw (radians) of a body frame in a parent frame.

    ``Pose2(x, y, yaw)`` of the ego in the local frame is ``local_from_ego``.
    """

    x: float
    y: float
    yaw: float

    @property
    def xy(self) -> FloatArray:
        """Position, shape (2,), metres."""
        return np.array([self.x, self.y], dtype=np.float64)

    def matrix(self) -> FloatArray:
        """``parent_from_body`` as a 3×3 homogeneous matrix."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]], dtype=np.float64)

    def inverse_matrix(self) -> FloatArray:
        """``body_from_parent`` as a 3×3 homogeneous matrix."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array(
            [[c, s, -(c * self.x + s * self.y)], [-s, c, s * self.x - c * self.y], [0.0, 0.0, 1.0]],
            dtype=np.float64,
        )

    def inverse(self) -> Pose2:
        m = self.inverse_matrix()
        return Pose2(float(m[0, 2]), float(m[1, 2]), float(wrap_angle(-self.yaw)))

    def compose(self, other: Pose2) -> Pose2:
        """``self ∘ other``: if self is a_from_b and other is b_from_c, the result is a_from_c."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            float(wrap_angle(self.yaw + other.yaw)),
        )

    def to_body(self, points_parent: npt.ArrayLike) -> FloatArray:
        """Points (..., 2) in the parent frame → the body frame (e.g. local → ego)."""
        return apply_transform(self.inverse_matrix(), points_parent)

    def to_parent(self, points_body: npt.ArrayLike) -> FloatArray:
        """Points (..., 2) in the body frame → the parent frame (e.g. ego → local)."""
        return apply_transform(self.matrix(), points_body)


def apply_transform(matrix: npt.ArrayLike, points: npt.ArrayLike) -> FloatArray:
    """Apply a 3×3 homogeneous 2-D transform to points of shape (..., 2); returns float64 (..., 2)."""
    m = np.asarray(matrix, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    if m.shape != (3, 3):
        raise ValueError(f"transform must be 3x3, got shape {m.shape}")
    if p.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., 2), got {p.shape}")
    return p @ m[:2, :2].T + m[:2, 2]


def pixel_from_ego_matrix(resolution_m_per_px: float, ego_pixel_uv: tuple[float, float]) -> FloatArray:
    """3×3 ``pixel_from_ego`` of a heading-up ego-centric image.

    Ego +x (forward) points up the image (-v), ego +y (left) points left (-u); the ego origin lands on
    ``ego_pixel_uv`` = (column, row), in pixel-centre coordinates (pixel (i, j) covers [i-0.5, i+0.5)).

    Args:
        resolution_m_per_px: metres per pixel.
        ego_pixel_uv: (u, v) of the ego origin, pixels.
    """
    k = 1.0 / resolution_m_per_px
    u0, v0 = ego_pixel_uv
    return np.array([[0.0, -k, u0], [-k, 0.0, v0], [0.0, 0.0, 1.0]], dtype=np.float64)
