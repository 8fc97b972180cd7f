"""Closed-loop metrics of one episode, after nuPlan's where nuPlan has one (pure numpy).

Every function takes the simulated trajectory at the simulation rate (arrays over N steps) and returns plain
floats. The reference path is the **expert's** logged path of the episode (the lane of the route as the world
draws it): worlds hold no lane graph with directions, so "the route's lane" and "the lane's direction" are the
expert's path and its direction of travel.

- ``route_completion``: the share of the expert path's length covered (1 when the destination was reached).
- ``drivable_area_compliance`` (nuPlan DAC): 0 if any footprint corner is ever 0.3 m or more from the nearest
  drivable pixel (road, lane marking, crosswalk, and the map's unknown holes inside them: see
  :class:`DrivableArea`) of the world's true map (:meth:`DrivableArea.from_world`), else 1.
- ``driving_direction_compliance`` (nuPlan DDC): the largest backward progress along the lane over 1 s windows
  (each step's displacement along the path's local direction, :func:`lane_progress_m`); < 2 m → 1, < 6 m → 0.5,
  else 0.
- ``ego_progress`` (nuPlan EP, floor 2 m): progress along the expert path made within the expert's duration,
  over the expert's: ``min(1, max(ego, 2) / max(expert, 2))``; ``making_progress`` (MP) is 1 if EP ≥ 0.2.
- ``comfort`` (nuPlan C): 1 if longitudinal acceleration, lateral acceleration, yaw rate, yaw acceleration,
  longitudinal jerk and jerk stay within nuPlan's bounds for the whole episode; ``comfort_time_share`` is the
  share of steps within all bounds. Derivatives by a Savitzky–Golay filter (7 samples, order 2), as nuPlan
  smooths its ego states before differentiating.
- ``composite_agent_free`` = DAC · DDC · MP · (5·EP + 2·C) / 7: nuPlan's closed-loop score without the terms that
  need other traffic (no collisions, TTC) or speed limits; **not** comparable with published nuPlan scores.
- ``outside_route_lanes_share``: share of steps farther than half a lane (1.75 m) from the expert path.
- ``routed_exit_rate``: of the junctions of the route the vehicle reached, the share it left by the routed exit
  (it got 15 m past the junction along the expert path within 3.5 m of it).
- ``plan_consistency_m``: mean displacement between successive plans where they overlap; ``mode_switches_per_min``.
- ``lateral_mean_m`` / ``lateral_p95_m``: distance from the expert path.

Collision and time-to-collision metrics are N/A: the worlds have no other traffic.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from tridentnet.geometry.se2 import apply_transform
from tridentnet.scene.classes import DRIVABLE_CLASSES, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap

FloatArray = npt.NDArray[np.float64]

#: nuPlan's DAC tolerance, metres.
DAC_TOLERANCE_M = 0.3
#: nuPlan's DDC thresholds (metres of backward progress over the window) and window, seconds.
DDC_COMPLIANCE_M, DDC_VIOLATION_M, DDC_WINDOW_S = 2.0, 6.0, 1.0
#: nuPlan's EP floor (metres) and MP threshold.
EP_FLOOR_M, MP_THRESHOLD = 2.0, 0.2
#: Half a 3.5 m lane, metres.
HALF_LANE_M = 1.75


@dataclass(frozen=True)
class ComfortBounds:
    """nuPlan's comfort bounds (``ego_is_comfortable``)."""

    lon_accel_min_mps2: float = -4.05
    lon_accel_max_mps2: float = 2.40
    lat_accel_mps2: float = 4.89
    yaw_rate_radps: float = 0.95
    yaw_accel_radps2: float = 1.93
    lon_jerk_mps3: float = 4.13
    jerk_mps3: float = 8.37


#: nuPlan's bounds.
NUPLAN_COMFORT = ComfortBounds()


# ---- progress along a path -----------------------------------------------------------------------------------
class PathProjector:
    """Projections onto one polyline (M ≥ 2, 2), searched within a window along it (segments precomputed).

    The window reaches ``window_m`` back and ``ahead_m`` ahead of ``near_s_m``, far enough ahead to pick the path
    up again after a detour. Within it the point chosen minimises the distance plus ``jump_cost`` per metre of
    arc length beyond 10 m from ``near_s_m``: continuity wins unless another part of the path is clearly nearer,
    so an out-and-back path is followed leg by leg and a cut corner does not jump ahead.

    Args:
        path_xy_m: (M, 2) the path, metres.
        window_m: how far back along the path from ``near_s_m`` to search, metres.
        ahead_m: how far ahead, metres (None: ``window_m``).
        jump_cost: metres of distance a metre of jump along the path costs.
    """

    def __init__(
        self, path_xy_m: npt.ArrayLike, window_m: float = 30.0, ahead_m: float | None = None, jump_cost: float = 0.05
    ) -> None:
        path = np.asarray(path_xy_m, dtype=np.float64)
        self.a = path[:-1]
        self.ab = np.diff(path, axis=0)
        self.l2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self.cum = np.concatenate([[0.0], np.cumsum(np.sqrt(self.l2))])
        self.window_m = window_m
        self.ahead_m = window_m if ahead_m is None else ahead_m
        self.jump_cost = jump_cost

    def project(self, xy_m: npt.ArrayLike, near_s_m: float | None = None) -> tuple[float, float]:
        """(arc length, distance) of the nearest point to ``xy_m`` (2,) within the window around ``near_s_m``
        (the whole path when None), metres."""
        q = np.asarray(xy_m, dtype=np.float64)
        lo, hi = 0, len(self.ab)
        if near_s_m is not None:
            lo = max(0, int(np.searchsorted(self.cum, near_s_m - self.window_m, side="right")) - 1)
            hi = min(len(self.ab), int(np.searchsorted(self.cum, near_s_m + self.ahead_m, side="left")) + 1)
            hi = max(hi, lo + 1)
        a, ab = self.a[lo:hi], self.ab[lo:hi]
        t = np.clip(((q[0] - a[:, 0]) * ab[:, 0] + (q[1] - a[:, 1]) * ab[:, 1]) / self.l2[lo:hi], 0.0, 1.0)
        d = np.hypot(a[:, 0] + t * ab[:, 0] - q[0], a[:, 1] + t * ab[:, 1] - q[1])
        s = self.cum[lo:hi] + t * np.sqrt(self.l2[lo:hi])
        cost = d if near_s_m is None else d + self.jump_cost * np.maximum(np.abs(s - near_s_m) - 10.0, 0.0)
        k = int(np.argmin(cost))
        return float(s[k]), float(d[k])

    def tangent_at(self, s_m: npt.ArrayLike) -> FloatArray:
        """Unit tangents (..., 2) of the path at arc lengths ``s_m`` (...,)."""
        j = np.clip(np.searchsorted(self.cum, np.asarray(s_m, dtype=np.float64), side="right") - 1, 0, len(self.ab) - 1)
        return self.ab[j] / np.sqrt(self.l2[j])[..., None]


def lane_progress_m(xy_m: npt.ArrayLike, progress_m: npt.ArrayLike, path_xy_m: npt.ArrayLike) -> FloatArray:
    """Cumulative progress (N,) along the lane's direction: each step's displacement projected on the path's
    tangent where the vehicle is (nuPlan's DDC measures progress along the lane the ego is in), metres.

    Unlike the arc length of the projection, this does not jump when the projection moves between parts of the
    path (e.g. the legs of a turning circle); driving against the path's direction makes it fall.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    if len(xy) < 2:
        return np.zeros(len(xy))
    tangent = PathProjector(path_xy_m).tangent_at(np.asarray(progress_m, dtype=np.float64)[1:])
    step = np.sum(np.diff(xy, axis=0) * tangent, axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])


def track_along_path(
    xy_m: npt.ArrayLike, path_xy_m: npt.ArrayLike, window_m: float = 30.0, start_s_m: float | None = None
) -> tuple[FloatArray, FloatArray]:
    """Follow points (N, 2) along a polyline (M, 2): arc length (N,) and distance (N,) of each point's projection.

    Each projection searches only the part of the path within ``window_m`` of the previous one (the first
    searches it all, or the window around ``start_s_m`` when given), so a path that comes back near itself (a
    loop, an out-and-back) is followed, not jumped.

    Args:
        xy_m: (N, 2) positions, metres.
        path_xy_m: (M ≥ 2, 2) the path, metres (same frame).
        window_m: search half-window along the path, metres.
        start_s_m: where to search first (None: everywhere).

    Returns:
        ``(s_m, d_m)``: arc lengths and distances, metres.
    """
    p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    proj = PathProjector(path_xy_m, window_m)
    s_out, d_out = np.zeros(len(p)), np.zeros(len(p))
    s_prev = start_s_m
    for i, q in enumerate(p):
        s_prev, d_out[i] = proj.project(q, s_prev)
        s_out[i] = s_prev
    return s_out, d_out


# ---- the metrics -----------------------------------------------------------------------------------------------
def route_completion(max_progress_m: float, route_length_m: float, reached: bool) -> float:
    """Share of the route covered, 0 … 1 (1 when the destination was reached)."""
    if reached:
        return 1.0
    return float(np.clip(max_progress_m / max(route_length_m, 1e-9), 0.0, 1.0))


@dataclass(frozen=True)
class DrivableArea:
    """The drivable area of a world as a raster on the semantic map's pixels.

    Attributes:
        mask: (H, W) bool, True where drivable.
        pixel_from_local: (3, 3) local metres → pixel (u, v), the semantic map's.
        resolution_m_per_px: metres per pixel.
    """

    mask: npt.NDArray[np.bool_]
    pixel_from_local: FloatArray
    resolution_m_per_px: float

    @classmethod
    def from_semantic_map(cls, semantic_map: SemanticMap, fill_holes_m: float = 2.0) -> DrivableArea:
        """Road, lane marking and crosswalk pixels, plus the map's unknown holes inside them.

        An automatic semantic map has holes (unknown pixels: unobserved, e.g. occluded) inside the road; they
        are not a kerb. Unknown pixels that a morphological closing of the drivable pixels with a square of half-side
        ``fill_holes_m`` covers count as drivable; sidewalk, vegetation and the map's outside never do.
        """
        lut = np.zeros(256, dtype=bool)
        lut[list(DRIVABLE_CLASSES)] = True
        drivable = lut[semantic_map.class_ids]  # a lookup table: ~10× faster than np.isin on a 10⁸-pixel map
        if fill_holes_m > 0:
            import cv2

            r = max(int(round(fill_holes_m / semantic_map.resolution_m_per_px)), 1)
            kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
            closed = cv2.morphologyEx(drivable.view(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
            drivable |= closed & (semantic_map.class_ids == UNKNOWN)
        return cls(
            drivable, np.asarray(semantic_map.pixel_from_local, dtype=np.float64), semantic_map.resolution_m_per_px
        )

    @classmethod
    def from_world(cls, world) -> tuple[DrivableArea, str]:
        """The drivable area DAC is judged on in a world, and where it came from (one line for the report).

        nuPlan judges DAC on its map's true polygons. A synthetic world's semantic map is its true geometry *plus*
        the noise of an automatically built map (blobs of wrong labels, some of them sidewalk or vegetation on
        the road, worn paint; ``world synth``), which is what the model sees but not where the kerbs are: there
        the logged drives themselves left the "drivable area" in 5 of the campus's 7 test drives, over blobs.
        For a synthetic world whose generator version, preset and seed are in its manifest, the true geometry
        is drawn again without the noise (deterministic; the map's frame and size are checked) and DAC is
        judged on it. Any other world (imported vector maps: no mapping noise) uses its semantic map.

        Args:
            world: a :class:`tridentnet.world.format.World`.

        Returns:
            ``(area, source)``.
        """
        smap = world.semantic_map
        truth = _synthetic_truth_map(world)
        if truth is not None:
            extra = world.manifest.extra
            return (
                cls.from_semantic_map(truth),
                f"true geometry of the synthetic world (preset {extra['preset']}, seed {extra['seed']}, "
                "drawn again without mapping noise)",
            )
        return cls.from_semantic_map(smap), "the world's semantic map"


def _synthetic_truth_map(world) -> SemanticMap | None:
    """The noise-free semantic map of a synthetic world (None: not synthetic, or not reproducible here)."""
    from tridentnet.world.synth import _rng, true_road_network
    from tridentnet.world.synth.semantic_raster import rasterize

    regenerated = true_road_network(world)
    if regenerated is None:
        return None
    net, p, seed = regenerated
    truth = rasterize(net, p, _rng(seed, 2), world.manifest.world_id, noise=False)
    smap = world.semantic_map
    same_frame = truth.class_ids.shape == smap.class_ids.shape and np.allclose(
        truth.pixel_from_local, smap.pixel_from_local
    )
    return truth if same_frame else None


def corners_off_drivable(
    corners_xy_m: npt.ArrayLike, drivable: DrivableArea, tolerance_m: float = DAC_TOLERANCE_M
) -> npt.NDArray[np.bool_]:
    """Whether each footprint corner is ``tolerance_m`` or more from every drivable pixel.

    A corner complies when a drivable pixel's centre lies within ``tolerance_m`` plus half a pixel of it (the
    pixel's edge within the tolerance); outside the map nothing is drivable.

    Args:
        corners_xy_m: (..., 2) corners, local metres.
        drivable: the world's drivable area.
        tolerance_m: nuPlan's ``max_violation_threshold``, metres.

    Returns:
        (...) bool, True where a corner violates.
    """
    pts = np.asarray(corners_xy_m, dtype=np.float64)
    uv = apply_transform(drivable.pixel_from_local, pts.reshape(-1, 2))
    r_px = tolerance_m / drivable.resolution_m_per_px + 0.5
    reach = int(np.ceil(r_px)) + 1
    du, dv = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1))
    offsets = np.stack([du.ravel(), dv.ravel()], -1)
    base = np.rint(uv).astype(np.int64)
    cand = base[:, None, :] + offsets[None]  # (P, O, 2)
    near = np.hypot(cand[..., 0] - uv[:, None, 0], cand[..., 1] - uv[:, None, 1]) <= r_px
    h, w = drivable.mask.shape
    inside = (cand[..., 0] >= 0) & (cand[..., 0] < w) & (cand[..., 1] >= 0) & (cand[..., 1] < h)
    ok = np.zeros(cand.shape[:2], dtype=bool)
    ok[inside] = drivable.mask[cand[..., 1][inside], cand[..., 0][inside]]
    return ~(ok & near).any(axis=1).reshape(pts.shape[:-1])


def drivable_area_compliance(
    corners_xy_m: npt.ArrayLike, drivable: DrivableArea, tolerance_m: float = DAC_TOLERANCE_M
) -> tuple[float, npt.NDArray[np.bool_]]:
    """nuPlan's DAC over an episode: (1.0 or 0.0, (N,) bool per step: some corner off the drivable area).

    Args:
        corners_xy_m: (N, 4, 2) footprint corners per step, local metres.
    """
    off = corners_off_drivable(corners_xy_m, drivable, tolerance_m).any(axis=-1)
    return (0.0 if off.any() else 1.0), off


def driving_direction_compliance(
    progress_m: npt.ArrayLike,
    dt_s: float,
    window_s: float = DDC_WINDOW_S,
    compliance_m: float = DDC_COMPLIANCE_M,
    violation_m: float = DDC_VIOLATION_M,
) -> tuple[float, float]:
    """nuPlan's DDC: (score 1 / 0.5 / 0, the largest backward progress over any ``window_s`` window, metres).

    Args:
        progress_m: (N,) arc length along the lane at each step, metres.
        dt_s: step, seconds.
    """
    s = np.asarray(progress_m, dtype=np.float64)
    k = max(int(round(window_s / dt_s)), 1)
    if len(s) < 2:
        return 1.0, 0.0
    k = min(k, len(s) - 1)
    back = float(max(0.0, np.max(s[:-k] - s[k:])))
    score = 1.0 if back < compliance_m else (0.5 if back < violation_m else 0.0)
    return score, back


def ego_progress(ego_progress_m: float, expert_progress_m: float, floor_m: float = EP_FLOOR_M) -> float:
    """nuPlan's EP: ``min(1, max(ego, floor) / max(expert, floor))``."""
    return float(min(1.0, max(ego_progress_m, floor_m) / max(expert_progress_m, floor_m)))


def making_progress(ep: float, threshold: float = MP_THRESHOLD) -> float:
    """nuPlan's MP: 1 if the ego progress ratio is at least ``threshold``."""
    return 1.0 if ep >= threshold else 0.0


def _derivative(x: FloatArray, dt_s: float, order: int, window: int = 7) -> FloatArray:
    if len(x) < 3:
        return np.zeros_like(x)
    w = min(window, len(x) if len(x) % 2 else len(x) - 1)
    return savgol_filter(x, window_length=w, polyorder=min(2, w - 1), deriv=order, delta=dt_s, mode="interp")


def comfort_signals(
    speed_mps: npt.ArrayLike, yaw_rad: npt.ArrayLike, dt_s: float, accel_mps2: npt.ArrayLike | None = None
) -> dict[str, FloatArray]:
    """The signals nuPlan bounds, (N,) each: lon_accel, lat_accel, yaw_rate, yaw_accel, lon_jerk, jerk.

    Args:
        speed_mps: (N,) forward speed, m/s.
        yaw_rad: (N,) unwrapped heading, radians.
        dt_s: step, seconds.
        accel_mps2: (N,) longitudinal acceleration if known (the actuator's), else differentiated from speed.
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    psi = np.unwrap(np.asarray(yaw_rad, dtype=np.float64))
    a_lon = _derivative(v, dt_s, 1) if accel_mps2 is None else np.asarray(accel_mps2, dtype=np.float64)
    yaw_rate = _derivative(psi, dt_s, 1)
    yaw_accel = _derivative(psi, dt_s, 2)
    a_lat = v * yaw_rate
    lon_jerk = _derivative(a_lon, dt_s, 1)
    jerk = _derivative(np.hypot(a_lon, a_lat), dt_s, 1)
    return {
        "lon_accel": a_lon,
        "lat_accel": a_lat,
        "yaw_rate": yaw_rate,
        "yaw_accel": yaw_accel,
        "lon_jerk": lon_jerk,
        "jerk": jerk,
    }


def within_comfort_bounds(
    signals: dict[str, FloatArray], bounds: ComfortBounds = NUPLAN_COMFORT
) -> dict[str, npt.NDArray[np.bool_]]:
    """Per signal of :func:`comfort_signals`, (N,) bool: within nuPlan's bound at that step."""
    b = bounds
    return {
        "lon_accel": (signals["lon_accel"] >= b.lon_accel_min_mps2) & (signals["lon_accel"] <= b.lon_accel_max_mps2),
        "lat_accel": np.abs(signals["lat_accel"]) <= b.lat_accel_mps2,
        "yaw_rate": np.abs(signals["yaw_rate"]) <= b.yaw_rate_radps,
        "yaw_accel": np.abs(signals["yaw_accel"]) <= b.yaw_accel_radps2,
        "lon_jerk": np.abs(signals["lon_jerk"]) <= b.lon_jerk_mps3,
        "jerk": np.abs(signals["jerk"]) <= b.jerk_mps3,
    }


def comfort(signals: dict[str, FloatArray], bounds: ComfortBounds = NUPLAN_COMFORT) -> tuple[float, float]:
    """(nuPlan's C: 1 if every signal is within its bound at every step, the share of steps within all bounds)."""
    ok = np.logical_and.reduce(list(within_comfort_bounds(signals, bounds).values()))
    if len(ok) == 0:
        return 1.0, 1.0
    return (1.0 if ok.all() else 0.0), float(ok.mean())


def comfort_violation_shares(signals: dict[str, FloatArray], bounds: ComfortBounds = NUPLAN_COMFORT) -> dict:
    """Share of steps (0 … 1) outside its bound, per signal that leaves it at least once (which bound C fails on)."""
    out = {}
    for name, ok in within_comfort_bounds(signals, bounds).items():
        if len(ok) and not ok.all():
            out[name] = round(float(1.0 - ok.mean()), 4)
    return out


def composite_agent_free(dac: float, ddc: float, mp: float, ep: float, c: float) -> float:
    """DAC · DDC · MP · (5·EP + 2·C) / 7 (nuPlan's score without collisions, TTC and speed limits)."""
    return float(dac * ddc * mp * (5.0 * ep + 2.0 * c) / 7.0)


def outside_route_lanes_share(lateral_m: npt.ArrayLike, half_lane_m: float = HALF_LANE_M) -> float:
    """Share of steps farther than ``half_lane_m`` from the route's lane (the expert path)."""
    d = np.asarray(lateral_m, dtype=np.float64)
    return float(np.mean(d > half_lane_m)) if len(d) else 0.0


def routed_exit_rate(
    junction_s_m: Sequence[float],
    progress_m: npt.ArrayLike,
    lateral_m: npt.ArrayLike,
    exit_m: float = 15.0,
    approach_m: float = 5.0,
    lane_m: float = 3.5,
) -> tuple[float | None, int]:
    """At the route's junctions, the share left by the routed exit: (rate or None if none reached, n reached).

    A junction at arc length s_j (along the expert path) counts once the vehicle got within ``approach_m`` of
    it; it was left by the routed exit if the vehicle later got to s_j + ``exit_m`` within ``lane_m`` of the path.
    """
    s = np.asarray(progress_m, dtype=np.float64)
    d = np.asarray(lateral_m, dtype=np.float64)
    reached = ok = 0
    for sj in junction_s_m:
        if not np.any((s >= sj - approach_m) & (d <= lane_m)):
            continue
        reached += 1
        ok += bool(np.any((s >= sj + exit_m) & (d <= lane_m)))
    return (ok / reached if reached else None), reached


def plan_consistency_m(plans_xy_m: Sequence[npt.ArrayLike]) -> float | None:
    """Mean displacement between successive plans where they overlap, metres (None with fewer than two).

    For each pair, every point of the newer plan whose projection onto the older plan (a polyline, local
    frame) falls strictly inside it contributes its distance to it.
    """
    vals = []
    for old, new in zip(plans_xy_m[:-1], plans_xy_m[1:], strict=True):
        old, new = np.asarray(old, dtype=np.float64), np.asarray(new, dtype=np.float64)
        if len(old) < 2 or len(new) == 0:
            continue
        a, ab = old[:-1], np.diff(old, axis=0)
        l2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
        t_raw = np.sum((new[:, None] - a[None]) * ab[None], axis=2) / l2[None]
        t = np.clip(t_raw, 0.0, 1.0)
        d = np.linalg.norm(new[:, None] - (a[None] + t[..., None] * ab[None]), axis=2)
        j = np.argmin(d, axis=1)
        tj = t_raw[np.arange(len(new)), j]
        inside = ~(((j == len(ab) - 1) & (tj > 1.0)) | ((j == 0) & (tj < 0.0)))
        if inside.any():
            vals.append(float(d[np.arange(len(new)), j][inside].mean()))
    return float(np.mean(vals)) if vals else None


def mode_switches_per_min(modes: npt.ArrayLike, duration_s: float) -> float | None:
    """How often the chosen mode changes between successive plans, per minute (None without modes)."""
    m = np.asarray(modes)
    if len(m) < 2 or duration_s <= 0:
        return None
    return float(np.count_nonzero(np.diff(m)) / (duration_s / 60.0))
