"""Simple 3-D objects standing on the ground of a simulated world: parked cars, bushes and kerbs as boxes.

A box is an oriented cuboid resting on the ground plane (z = 0 of the world frame): centre (x, y), size
(length along its yaw, width, height), yaw about z, and the class a camera sees on it (cars are
``UNKNOWN`` — "other" —, bushes ``VEGETATION``, kerbs ``SIDEWALK``). :func:`place_objects` puts them on a
semantic map the way a street looks: cars along road edges clear of the drives, bushes in planted areas, kerbs
along the road side of sidewalks.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from tridentnet.geometry.se2 import apply_transform
from tridentnet.scene.classes import ROAD, SIDEWALK, UNKNOWN, VEGETATION
from tridentnet.scene.semantic_map import SemanticMap

FloatArray = npt.NDArray[np.float64]

CAR_SIZE_M = (4.5, 1.8, 1.5)
KERB_HEIGHT_M = 0.15
KERB_WIDTH_M = 0.2


@dataclass
class Boxes:
    """K oriented boxes on the ground, world frame.

    Attributes:
        centre_xy_m: (K, 2) footprint centres, world metres.
        size_m: (K, 3) length (along yaw), width, height, metres.
        yaw_rad: (K,) orientation of the length axis, radians CCW from world x.
        class_id: (K,) uint8 class seen by a camera on the box.
    """

    centre_xy_m: FloatArray
    size_m: FloatArray
    yaw_rad: FloatArray
    class_id: npt.NDArray[np.uint8]

    def __post_init__(self) -> None:
        self.centre_xy_m = np.asarray(self.centre_xy_m, np.float64).reshape(-1, 2)
        k = len(self.centre_xy_m)
        self.size_m = np.asarray(self.size_m, np.float64).reshape(k, 3)
        self.yaw_rad = np.asarray(self.yaw_rad, np.float64).reshape(k)
        self.class_id = np.asarray(self.class_id, np.uint8).reshape(k)

    @classmethod
    def empty(cls) -> Boxes:
        return cls(np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.uint8))

    def __len__(self) -> int:
        return len(self.centre_xy_m)

    def subset(self, index: npt.ArrayLike) -> Boxes:
        i = np.asarray(index)
        return Boxes(self.centre_xy_m[i], self.size_m[i], self.yaw_rad[i], self.class_id[i])

    @staticmethod
    def concat(parts: list[Boxes]) -> Boxes:
        parts = [p for p in parts if len(p)] or [Boxes.empty()]
        return Boxes(
            np.concatenate([p.centre_xy_m for p in parts]),
            np.concatenate([p.size_m for p in parts]),
            np.concatenate([p.yaw_rad for p in parts]),
            np.concatenate([p.class_id for p in parts]),
        )

    def corners_xyz_m(self) -> FloatArray:
        """(K, 8, 3) corners, world metres: the 4 bottom corners (z = 0) then the 4 top ones."""
        half = 0.5 * self.size_m[:, None, :2] * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], np.float64)
        c, s = np.cos(self.yaw_rad)[:, None], np.sin(self.yaw_rad)[:, None]
        x = self.centre_xy_m[:, None, 0] + c * half[..., 0] - s * half[..., 1]
        y = self.centre_xy_m[:, None, 1] + s * half[..., 0] + c * half[..., 1]
        bottom = np.stack([x, y, np.zeros_like(x)], axis=-1)
        top = bottom.copy()
        top[..., 2] = self.size_m[:, None, 2]
        return np.concatenate([bottom, top], axis=1)

    def bounding_radius_m(self) -> FloatArray:
        """(K,) radius of the footprint's circumscribed circle, metres."""
        return 0.5 * np.hypot(self.size_m[:, 0], self.size_m[:, 1])


def place_objects(
    semantic_map: SemanticMap,
    drive_paths_xy_m: list[FloatArray],
    rng: np.random.Generator,
    car_spacing_m: float = 25.0,
    bush_spacing_m: float = 12.0,
    clearance_m: float = 3.2,
) -> Boxes:
    """Parked cars, bushes and kerbs for a world whose ground truth is ``semantic_map`` (north-up).

    Args:
        semantic_map: the world's class map (ground truth of the ground).
        drive_paths_xy_m: each drive's (N, 2) rear-axle path, world metres; no car is parked within
            ``clearance_m`` of them.
        rng: randomness (positions, sizes).
        car_spacing_m, bush_spacing_m: about one car per this many metres of road edge / one bush per this grid.
        clearance_m: free distance kept from the drives' paths, metres.
    """
    ids = semantic_map.class_ids
    res = semantic_map.resolution_m_per_px
    local_from_pixel = semantic_map.local_from_pixel()
    road = (ids == ROAD).astype(np.uint8)
    # Distance (metres) of each pixel to the nearest drive path and to the nearest non-road pixel.
    path_mask = np.full(ids.shape, 255, np.uint8)
    for p in drive_paths_xy_m:
        uv = np.round(apply_transform(semantic_map.pixel_from_local, p)).astype(np.int32)
        if len(uv) >= 2:
            cv2.polylines(path_mask, [uv.reshape(-1, 1, 2)], False, 0, 1)
    to_path_m = cv2.distanceTransform(path_mask, cv2.DIST_L2, 5) * res
    to_edge_m = cv2.distanceTransform(road, cv2.DIST_L2, 5) * res
    to_road_m = cv2.distanceTransform(1 - road, cv2.DIST_L2, 5) * res

    def pick(mask: np.ndarray, spacing_m: float) -> np.ndarray:
        """(M, 2) pixel (u, v): at most one random pixel of ``mask`` per spacing × spacing block."""
        v, u = np.nonzero(mask)
        if len(u) == 0:
            return np.zeros((0, 2), np.int64)
        block = max(int(spacing_m / res), 1)
        key = (v // block) * (ids.shape[1] // block + 1) + u // block
        order = rng.permutation(len(u))
        _, first = np.unique(key[order], return_index=True)
        sel = order[first]
        return np.column_stack([u[sel], v[sel]])

    # Cars: centre 1.1 m inside the road edge, parallel to it, clear of every drive.
    car_w = CAR_SIZE_M[1]
    cand = (np.abs(to_edge_m - 1.1) < 0.15) & (to_path_m > clearance_m + 0.5 * car_w)
    uv = pick(cand, car_spacing_m)
    h, w = ids.shape
    uu, vv = np.clip(uv[:, 0], 1, w - 2), np.clip(uv[:, 1], 1, h - 2)  # central differences at the picks only
    normal_uv = np.column_stack(
        [to_edge_m[vv, uu + 1] - to_edge_m[vv, uu - 1], to_edge_m[vv + 1, uu] - to_edge_m[vv - 1, uu]]
    )
    # The normal is (gx, -gy) in local metres (v grows south); the edge runs along (gy, gx).
    yaw = np.arctan2(normal_uv[:, 0], normal_uv[:, 1]) if len(uv) else np.zeros(0)
    cars = Boxes(
        apply_transform(local_from_pixel, uv.astype(np.float64)),
        np.tile(CAR_SIZE_M, (len(uv), 1)),
        yaw,
        np.full(len(uv), UNKNOWN, np.uint8),
    )
    # Bushes: 1–3 m across, 0.8–3 m tall, in planted areas at least their size from the road.
    uv = pick((ids == VEGETATION) & (to_road_m > 2.5), bush_spacing_m)
    side = rng.uniform(1.0, 3.0, (len(uv), 2))
    ok = to_road_m[uv[:, 1], uv[:, 0]] > 0.5 * np.hypot(side[:, 0], side[:, 1]) + 0.5 if len(uv) else np.zeros(0, bool)
    uv, side = uv[ok], side[ok]
    bushes = Boxes(
        apply_transform(local_from_pixel, uv.astype(np.float64)),
        np.column_stack([side, rng.uniform(0.8, 3.0, len(uv))]),
        rng.uniform(0.0, np.pi, len(uv)),
        np.full(len(uv), VEGETATION, np.uint8),
    )
    return Boxes.concat([cars, bushes, _kerbs(ids, local_from_pixel, res)])


def _kerbs(ids: np.ndarray, local_from_pixel: np.ndarray, res: float) -> Boxes:
    """Kerb stones: low boxes along the straight pieces of each sidewalk's border with the road, on the
    sidewalk side."""
    sidewalk = (ids == SIDEWALK).astype(np.uint8)
    near_road = cv2.dilate((ids == ROAD).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    contours, _ = cv2.findContours(sidewalk, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    a_all, b_all = [], []
    for c in contours:
        if len(c) < 8:
            continue
        poly = cv2.approxPolyDP(c, 1.0, True).reshape(-1, 2)
        a, b = poly, np.roll(poly, -1, axis=0)
        mid = np.round(0.5 * (a + b)).astype(np.int64)
        keep = near_road[mid[:, 1], mid[:, 0]] & (np.hypot(*(b - a).T) * res >= 1.0)
        a_all.append(a[keep])
        b_all.append(b[keep])
    if not a_all or not sum(len(a) for a in a_all):
        return Boxes.empty()
    a = apply_transform(local_from_pixel, np.concatenate(a_all).astype(np.float64))
    b = apply_transform(local_from_pixel, np.concatenate(b_all).astype(np.float64))
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    return Boxes(
        0.5 * (a + b),
        np.column_stack([length, np.full(len(a), KERB_WIDTH_M), np.full(len(a), KERB_HEIGHT_M)]),
        np.arctan2(d[:, 1], d[:, 0]),
        np.full(len(a), SIDEWALK, np.uint8),
    )
