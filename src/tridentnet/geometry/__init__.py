"""Frames and transforms shared by every part: SE(2) poses, raster transforms, the local metric frame.

Conventions (used everywhere in tridentnet):

- **local frame**: metric, x east, y north, metres, around a reference lat/lon (see ``projection``).
- **yaw**: radians, counter-clockwise from the local x axis (east). A GPS/compass heading in degrees is
  clockwise from north: ``yaw = pi/2 - radians(heading_deg)``.
- **ego frame**: x forward, y left, metres, origin at the rear axle.
- **image / pixel frame**: (u, v) = (column, row), rows grow downwards; ego-centric images are heading-up,
  so ego +x is image up (-v) and ego +y is image left (-u).
- Transforms are 3×3 homogeneous matrices named by direction: ``world_from_ego`` maps ego points into the
  world, ``pixel_from_local`` maps local metres into pixels.
"""

from tridentnet.geometry.se2 import (
    Pose2,
    apply_transform,
    heading_deg_from_yaw,
    pixel_from_ego_matrix,
    wrap_angle,
    yaw_from_heading_deg,
)

__all__ = [
    "Pose2",
    "apply_transform",
    "heading_deg_from_yaw",
    "pixel_from_ego_matrix",
    "wrap_angle",
    "yaw_from_heading_deg",
]
