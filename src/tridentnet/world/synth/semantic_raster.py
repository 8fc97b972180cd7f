"""The global semantic map of a synthetic world, drawn from its true geometry, plus automatic-map noise.

Drawn with OpenCV (``fillPoly``, ``polylines``, ``circle``; 1/8-pixel fixed point) directly into one
(H, W) uint8 raster of class ids (``tridentnet.scene.classes``) at 0.2 m/px, north-up, in this order:
vegetation patches and verges, sidewalks (with gaps), road surface (streets, junction areas, the roundabout
ring, turning bulbs), the roundabout's planted island, painted lines (dashed centre/lane lines, solid edge
lines, stop lines; some streets unmarked), zebra crosswalks at intersections; then the noise of a map built
automatically from camera segmentation: blobs of wrong labels and worn (missing) stretches of paint.
"""

from __future__ import annotations

import cv2
import numpy as np

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, ROAD, SIDEWALK, UNKNOWN, VEGETATION
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.world.synth.drives import BULB_RADIUS_M, RING_APPROACH_TRIM_M, RING_ARC_TRIM_M, uturn_centre
from tridentnet.world.synth.presets import SynthPreset
from tridentnet.world.synth.road_network import RoadNetwork, offset_polyline

#: how far before a turning bulb the road widens into it (the kerb's chamfer), metres.
BULB_NECK_M = 5.0

RESOLUTION_M_PER_PX = 0.2
_SHIFT = 3  # OpenCV fixed-point bits
_ONE = 1 << _SHIFT
DASH_M, GAP_M = 3.0, 6.0
LINE_WIDTH_M = 0.2
CROSSWALK_FROM_STOP_M = 1.5  # crosswalk's far edge is this much inside the stop line
CROSSWALK_DEPTH_M = 3.0


class _Canvas:
    """A north-up raster and its local-metres → pixel mapping."""

    def __init__(self, x_min: float, y_max: float, w: int, h: int, res: float) -> None:
        self.x_min, self.y_max, self.res = x_min, y_max, res
        self.img = np.zeros((h, w), dtype=np.uint8)

    def px(self, xy_m: np.ndarray) -> np.ndarray:
        """(K, 2) local metres → (K, 2) int32 fixed-point pixel coordinates."""
        u = (xy_m[:, 0] - self.x_min) / self.res
        v = (self.y_max - xy_m[:, 1]) / self.res
        return np.round(np.column_stack([u, v]) * _ONE).astype(np.int32)

    def thick(self, width_m: float) -> int:
        return max(int(round(width_m / self.res)), 1)

    def polyline(self, xy_m: np.ndarray, cls: int, width_m: float) -> None:
        if len(xy_m) >= 2:
            cv2.polylines(self.img, [self.px(xy_m)], False, int(cls), self.thick(width_m), cv2.LINE_8, _SHIFT)

    def polylines(self, lines: list[np.ndarray], cls: int, width_m: float) -> None:
        lines = [self.px(p) for p in lines if len(p) >= 2]
        if lines:
            cv2.polylines(self.img, lines, False, int(cls), self.thick(width_m), cv2.LINE_8, _SHIFT)

    def fill(self, polys: list[np.ndarray], cls: int) -> None:
        if polys:
            cv2.fillPoly(self.img, [self.px(p) for p in polys], int(cls), cv2.LINE_8, _SHIFT)

    def disk(self, c_xy_m: np.ndarray, r_m: float, cls: int) -> None:
        c = self.px(np.asarray(c_xy_m, dtype=np.float64)[None, :])[0]
        cv2.circle(
            self.img, (int(c[0]), int(c[1])), int(round(r_m / self.res * _ONE)), int(cls), -1, cv2.LINE_8, _SHIFT
        )


def map_extent(net: RoadNetwork, margin_m: float, res: float = RESOLUTION_M_PER_PX) -> tuple[float, float, int, int]:
    """(x_min, y_max, width_px, height_px) of a north-up map covering the roads plus ``margin_m``."""
    x0, y0, x1, y1 = net.bounds_m
    x_min = float(np.floor(x0 - margin_m))
    y_max = float(np.ceil(y1 + margin_m))
    w = int(np.ceil((x1 + margin_m - x_min) / res)) + 1
    h = int(np.ceil((y_max - (y0 - margin_m)) / res)) + 1
    return x_min, y_max, w, h


def rasterize(
    net: RoadNetwork, preset: SynthPreset, rng: np.random.Generator, world_id: str = "", noise: bool = True
) -> SemanticMap:
    """The semantic map of ``net`` (true geometry, plus automatic-map noise unless ``noise`` is False),
    deterministic in ``rng``."""
    x_min, y_max, w, h = map_extent(net, preset.map_margin_m)
    cv = _Canvas(x_min, y_max, w, h, RESOLUTION_M_PER_PX)
    area_km2 = (w * h) * RESOLUTION_M_PER_PX**2 / 1e6
    x_max, y_min = x_min + w * RESOLUTION_M_PER_PX, y_max - h * RESOLUTION_M_PER_PX
    _vegetation_patches(cv, rng, int(round(260 * area_km2)), (x_min, y_min, x_max, y_max))
    road_margin = {r.id: 0.5 for r in net.roads}
    # Verges (planted strips) and sidewalks with gaps, under the road surface.
    for r in net.roads:
        verge = float(rng.uniform(0.3, 2.0))
        road_margin[r.id] = verge
        if rng.random() < 0.5:
            cv.polyline(r.centre_xy_m, VEGETATION, r.width_m + 2 * verge)
        sw = float(rng.uniform(1.5, 2.5))
        for side in (1.0, -1.0):
            if r.kind == "ring" and side > 0:
                continue  # no sidewalk on the island side
            if rng.random() < 0.1:
                continue  # a side without sidewalk
            off = offset_polyline(r.centre_xy_m, side * (0.5 * r.width_m + verge + 0.5 * sw))
            cv.polylines(_with_gaps(off, rng, p_gap=0.15), SIDEWALK, sw)
    dead_ends = _dead_end_bulbs(net)
    necks = [_bulb_neck(c, u, hw) for c, u, hw in dead_ends]
    for c, _, _ in dead_ends:
        cv.disk(c, BULB_RADIUS_M + 2.5, SIDEWALK)
    # Road surface.
    for r in net.roads:
        extra = 1.0 if r.kind == "ring" else 0.0
        cv.polyline(r.centre_xy_m, ROAD, r.width_m + extra)
    cv.fill([_junction_area(net, j.id) for j in net.junctions if j.kind in ("intersection", "ring")], ROAD)
    for c, _, _ in dead_ends:
        cv.disk(c, BULB_RADIUS_M, ROAD)
    cv.fill(necks, ROAD)
    if net.roundabout is not None:
        rb = net.roundabout
        cv.disk(rb.centre_xy_m, rb.radius_m - 0.5 * rb.lane_width_m - 0.5, VEGETATION)
    # Painted lines.
    dashed, solid, stop_lines = [], [], []
    for r in net.roads:
        if not r.marked:
            continue
        s = arc_length_m(r.centre_xy_m)
        s_a = _paint_trim(net, r.start) + 1.0
        s_b = s[-1] - _paint_trim(net, r.end) - 1.0
        if s_b - s_a < 4.0:
            continue
        centre = _cut(r.centre_xy_m, s, s_a, s_b)
        half = 0.5 * r.width_m - 0.3
        solid += [offset_polyline(centre, half), offset_polyline(centre, -half)]
        if r.kind != "ring" and r.lanes == 2:
            dashed += _dashes(centre, rng)
    for j in net.junctions:
        if j.kind != "intersection" or j.control == "none":
            continue
        for rid in net.incident_roads(j.id):
            r = net.roads[rid]
            arrive = r.end == j.id  # the centre line runs towards j
            if r.oneway and not arrive:
                continue
            c = r.centre_xy_m if arrive else r.centre_xy_m[::-1]
            s = arc_length_m(c)
            p, u = _point_dir(c, s, s[-1] - net.trim_m[j.id] + 0.3)
            right = np.array([u[1], -u[0]])
            inner = 0.0 if not r.oneway else -0.5 * r.width_m + 0.2
            stop_lines.append(np.array([p + right * inner, p + right * (0.5 * r.width_m - 0.2)]))
    cv.polylines(solid, LANE_MARKING, LINE_WIDTH_M)
    cv.polylines(dashed, LANE_MARKING, LINE_WIDTH_M)
    cv.polylines(stop_lines, LANE_MARKING, 0.4)
    # Zebra crosswalks.
    stripes = []
    for j in net.junctions:
        if j.kind != "intersection" or not j.crosswalks:
            continue
        for rid in net.incident_roads(j.id):
            r = net.roads[rid]
            c = r.centre_xy_m if r.end == j.id else r.centre_xy_m[::-1]
            s = arc_length_m(c)
            s_far = s[-1] - net.trim_m[j.id] + CROSSWALK_FROM_STOP_M + 0.5
            if s_far < 10.0:
                continue
            p, u = _point_dir(c, s, s_far + 0.5 * CROSSWALK_DEPTH_M)
            n = np.array([-u[1], u[0]])
            for off in np.arange(-0.5 * r.width_m + 0.4, 0.5 * r.width_m - 0.2, 1.1):
                q = p + n * off
                stripes.append(np.array([q - u * 1.5, q + u * 1.5, q + u * 1.5 + n * 0.55, q - u * 1.5 + n * 0.55]))
    cv.fill(stripes, CROSSWALK)
    if noise:
        _noise(cv, rng, area_km2)
    return SemanticMap.north_up(cv.img, x_min, y_max, RESOLUTION_M_PER_PX, world_id)


def _junction_area(net: RoadNetwork, j_id: int) -> np.ndarray:
    """(K, 2) convex polygon of a junction's paved area: the hull of its arms' cross-sections, taken just
    beyond where the lanes stop (intersections) or where the turn paths join the ring (ring nodes)."""
    j = net.junctions[j_id]
    pts = [j.xy_m]
    for rid in net.incident_roads(j_id):
        r = net.roads[rid]
        if j.kind == "intersection":
            at = net.trim_m[j_id] + 0.5
        else:
            at = RING_ARC_TRIM_M + 1.5 if r.kind == "ring" else RING_APPROACH_TRIM_M + 1.5
        ends = []
        if r.end == j_id:
            ends.append(r.centre_xy_m)
        if r.start == j_id:
            ends.append(r.centre_xy_m[::-1])
        for c in ends:
            s = arc_length_m(c)
            p, u = _point_dir(c, s, s[-1] - at)
            n = np.array([-u[1], u[0]])
            half = 0.5 * r.width_m + (0.5 if r.kind == "ring" else 0.0)
            pts += [p + n * half, p - n * half]
    hull = cv2.convexHull(np.array(pts, dtype=np.float32).reshape(-1, 1, 2)).reshape(-1, 2)
    return hull.astype(np.float64)


def _paint_trim(net: RoadNetwork, j: int) -> float:
    kind = net.junctions[j].kind
    if kind == "intersection":
        return net.trim_m[j]
    if kind == "ring":
        return 10.0
    return BULB_RADIUS_M + 2.0 + BULB_NECK_M


def _dead_end_bulbs(net: RoadNetwork) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Per dead end: the bulb's centre (2,), the road's unit direction into it (2,), the road's half-width (m)."""
    out = []
    for j in net.junctions:
        if j.kind != "dead_end":
            continue
        r = net.roads[net.incident_roads(j.id)[0]]
        c = r.centre_xy_m if r.end == j.id else r.centre_xy_m[::-1]
        d = c[-1] - c[-5]
        u = d / max(float(np.hypot(*d)), 1e-9)
        out.append((uturn_centre(c[-1], float(np.arctan2(d[1], d[0]))), u, 0.5 * r.width_m))
    return out


def _bulb_neck(centre_xy_m: np.ndarray, u_in: np.ndarray, half_width_m: float) -> np.ndarray:
    """(4, 2) paved chamfer where a road of this half-width meets its turning bulb (a kerb's rounded corner).

    From the road's edges BULB_NECK_M before they meet the bulb's circle, to the circle's points 2.5 m further out
    to each side: a vehicle leaving the U-turn loop does not clip the concave corner between road and bulb.
    """
    n = np.array([-u_in[1], u_in[0]])
    meet = float(np.sqrt(max(BULB_RADIUS_M**2 - half_width_m**2, 0.0)))  # edge meets circle, metres back
    wide = half_width_m + 2.5
    back = float(np.sqrt(max(BULB_RADIUS_M**2 - wide**2, 0.0)))
    pts = [(meet + BULB_NECK_M, half_width_m), (back, wide), (back, -wide), (meet + BULB_NECK_M, -half_width_m)]
    return np.array([centre_xy_m - a * u_in + b * n for a, b in pts])


def _cut(p: np.ndarray, s: np.ndarray, s0: float, s1: float) -> np.ndarray:
    inner = (s > s0) & (s < s1)
    a = np.array([np.interp(s0, s, p[:, 0]), np.interp(s0, s, p[:, 1])])
    b = np.array([np.interp(s1, s, p[:, 0]), np.interp(s1, s, p[:, 1])])
    return np.vstack([a, p[inner], b])


def _point_dir(c: np.ndarray, s: np.ndarray, at: float) -> tuple[np.ndarray, np.ndarray]:
    at = float(np.clip(at, 0.0, s[-1]))
    p = np.array([np.interp(at, s, c[:, 0]), np.interp(at, s, c[:, 1])])
    i = int(np.clip(np.searchsorted(s, at), 1, len(s) - 1))
    u = c[i] - c[i - 1]
    return p, u / max(np.hypot(*u), 1e-9)


def _dashes(centre: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    s = arc_length_m(centre)
    out = []
    start = float(rng.uniform(0.0, DASH_M + GAP_M))
    while start + DASH_M <= s[-1]:
        if rng.random() > 0.08:  # some dashes have worn away entirely
            out.append(_cut(centre, s, start, start + DASH_M))
        start += DASH_M + GAP_M
    return out


def _with_gaps(p: np.ndarray, rng: np.random.Generator, p_gap: float) -> list[np.ndarray]:
    """Split a polyline into 10–40 m chunks and drop some (driveways, unfinished sidewalk)."""
    s = arc_length_m(p)
    out, a = [], 0.0
    while a < s[-1]:
        b = min(a + float(rng.uniform(10.0, 40.0)), s[-1])
        if rng.random() > p_gap:
            out.append(_cut(p, s, a, b))
        a = b + (float(rng.uniform(3.0, 8.0)) if rng.random() < p_gap else 0.0)
    return out


def _vegetation_patches(cv: _Canvas, rng: np.random.Generator, n: int, box: tuple[float, float, float, float]):
    polys = []
    for _ in range(n):
        c = np.array([rng.uniform(box[0], box[2]), rng.uniform(box[1], box[3])])
        k = int(rng.integers(6, 11))
        ang = np.sort(rng.uniform(0.0, 2 * np.pi, k))
        rad = rng.uniform(10.0, 45.0) * rng.uniform(0.6, 1.0, k)
        polys.append(c + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    cv.fill(polys, VEGETATION)


def _noise(cv: _Canvas, rng: np.random.Generator, area_km2: float) -> None:
    """Blobs of wrong labels and worn paint, as an automatically built map has."""
    img = cv.img
    h, w = img.shape
    n_blobs = int(round(1500 * area_km2))
    classes = np.array([UNKNOWN, ROAD, SIDEWALK, VEGETATION], dtype=np.uint8)
    us = rng.uniform(0, w, n_blobs)
    vs = rng.uniform(0, h, n_blobs)
    ax = rng.uniform(0.3, 2.0, (n_blobs, 2)) / cv.res
    rot = rng.uniform(0.0, 180.0, n_blobs)
    cls = classes[rng.integers(0, len(classes), n_blobs)]
    for i in range(n_blobs):
        cv2.ellipse(
            img,
            (int(us[i]), int(vs[i])),
            (int(ax[i, 0]) + 1, int(ax[i, 1]) + 1),
            float(rot[i]),
            0.0,
            360.0,
            int(cls[i]),
            -1,
            cv2.LINE_8,
        )
    # Worn paint: disks around random painted pixels where paint turns back into road.
    for target, density in ((LANE_MARKING, 600), (CROSSWALK, 60)):
        flat = np.flatnonzero(img.reshape(-1) == target)
        if len(flat) == 0:
            continue
        n = min(int(round(density * area_km2)), len(flat))
        picks = np.sort(flat[rng.choice(len(flat), n, replace=False)])
        radii = rng.uniform(0.5, 3.0, n) / cv.res
        for p, r in zip(picks, radii, strict=True):
            v, u = divmod(int(p), w)
            rr = int(np.ceil(r))
            v0, v1, u0, u1 = max(v - rr, 0), min(v + rr + 1, h), max(u - rr, 0), min(u + rr + 1, w)
            sub = img[v0:v1, u0:u1]
            yy, xx = np.mgrid[v0:v1, u0:u1]
            mask = ((yy - v) ** 2 + (xx - u) ** 2 <= r * r) & (sub == target)
            sub[mask] = ROAD
