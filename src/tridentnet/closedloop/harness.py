"""Closed-loop episodes: a planner at 10 Hz, a tracker, a kinematic bicycle, until the episode ends.

An episode is a drive of the world: it starts at the drive's first logged pose (at rest, or at the logged
speed) and its destination is the drive's (its last logged position, where the route goes). Each step of
``dt_s`` (0.1 s of simulated time):

1. the GPS pose is the precise pose plus the world's GPS error model (a first-order Gauss–Markov process,
   :func:`tridentnet.world.dynamics.gps_noise`, seeded per episode);
2. the planner returns H spatial waypoints (its wall-clock latency is recorded; a call longer than the step is
   a missed deadline);
3. a speed profile (:mod:`~tridentnet.closedloop.speed_profile`) gives target speeds along them, the tracker
   (pure pursuit, or LQR) gives acceleration and steering commands, and the bicycle integrates (sub-stepped).

The episode ends when the rear axle is within ``goal_radius_m`` of the destination (``reached``), farther than
``max_deviation_m`` from the expert's path (``deviated``), when it made no progress along that path for
``blocked_s`` longer than the expert's own longest stop (``blocked``), or after ``time_limit_factor`` × the
expert's duration (``timeout``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tridentnet.closedloop import metrics as cm
from tridentnet.closedloop.controllers import DEFAULT_TRACKER, LQRTracker, PurePursuit
from tridentnet.closedloop.planners import EpisodeSpec, Planner
from tridentnet.closedloop.speed_profile import SpeedLimits, speed_profile_mps
from tridentnet.closedloop.vehicle import PACIFICA, VehicleParams, VehicleState, footprint_corners_local_m, step
from tridentnet.geometry.se2 import Pose2, wrap_angle

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SimConfig:
    """Settings of the simulation (defaults: the issue's and nuPlan's).

    Attributes:
        dt_s: simulation and planning step, seconds (10 Hz).
        substeps: integration sub-steps per step.
        start_speed: "rest" or "logged" (the drive's first logged speed).
        goal_radius_m: the destination counts as reached within this distance, metres.
        max_deviation_m: farther than this from the expert path ends the episode, metres.
        blocked_s: no progress (< 0.5 m along the expert path) for this long *more than the expert's longest stop*
            ends it, seconds (the logged vehicle may wait at a red light for longer: SinD's wait up to ~25 s).
        time_limit_factor: the episode may last this many times the expert's duration.
        road_speed_mps: the road's speed limit, m/s; None: the expert's top speed in the drive (worlds carry
            no limits; their drives were generated under one).
        lat_accel_mps2, accel_mps2, brake_mps2: the speed profile's limits, m/s².
        gps_sigma_m: RMS GPS error, metres; None: drawn per episode from the world model's U(1.2, 2.5) m.
        seed: seeds the GPS errors (episode i uses seed + i).
    """

    dt_s: float = 0.1
    substeps: int = 10
    start_speed: str = "logged"
    goal_radius_m: float = 5.0
    max_deviation_m: float = 30.0
    blocked_s: float = 10.0
    time_limit_factor: float = 2.0
    road_speed_mps: float | None = None
    lat_accel_mps2: float = 2.0
    accel_mps2: float = 1.5
    brake_mps2: float = 2.5
    gps_sigma_m: float | None = None
    seed: int = 0


@dataclass
class Episode:
    """A closed-loop episode built from a drive log (see :func:`episode_from_drive`).

    Attributes:
        spec: what planners may know (destination; the log for the expert).
        start: the start pose (the first logged pose), local frame.
        start_speed_mps: the first logged speed, m/s.
        expert_yaw_rad: (N,) logged headings, radians.
        junction_s_m: arc lengths along the expert path of the route's junctions (road-graph nodes of degree
            ≥ 3 within 8 m of the path), metres.
        junction_turn: the expert's manoeuvre at each junction: "straight", "left" or "right".
        index: the episode's position in the run (seeds its GPS errors).
    """

    spec: EpisodeSpec
    start: Pose2
    start_speed_mps: float
    expert_yaw_rad: FloatArray
    junction_s_m: list[float] = field(default_factory=list)
    junction_turn: list[str] = field(default_factory=list)
    index: int = 0

    @property
    def episode_id(self) -> str:
        return self.spec.episode_id

    @property
    def expert_duration_s(self) -> float:
        return float(self.spec.expert_t_s[-1] - self.spec.expert_t_s[0])

    @property
    def expert_longest_stop_s(self) -> float:
        """The longest time the logged vehicle made less than 0.5 m of progress (waiting at a light), seconds."""
        xy, t = self.spec.expert_xy_m, self.spec.expert_t_s
        if len(t) < 2:
            return 0.0
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        moves_on = dist[-1] > dist + 0.5  # a stop the log ends with is not a wait
        if not moves_on.any():
            return 0.0
        j = np.searchsorted(dist, dist[moves_on] + 0.5, side="right")
        return float(max(np.max(t[j] - t[moves_on]), 0.0))

    @property
    def route_length_m(self) -> float:
        p = self.spec.expert_path_xy_m
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def junction_nodes_xy_m(graph) -> FloatArray:
    """Positions (J, 2) of the road graph's junctions: nodes with three or more distinct neighbours, metres."""
    a = np.concatenate([graph.edge_from, graph.edge_to])
    b = np.concatenate([graph.edge_to, graph.edge_from])
    pairs = np.unique(np.stack([a, b], 1), axis=0)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    degree = np.bincount(pairs[:, 0], minlength=graph.n_nodes)
    return graph.node_xy_m[degree >= 3]


def trim_log_to_map(log, drivable, params: VehicleParams = PACIFICA) -> tuple[object, int, int]:
    """Cut a drive that runs off the map at its start or end back to where its footprint is on the drivable area.

    A recorded world's map is clipped to the scene, and its tracks run on past the mapped road's end (MONA: the
    last ~5 m of every track, the vehicle wholly beyond the map); those poses say nothing about kerbs. When the
    middle of the rear bumper at the first pose (of the front bumper at the last pose) is off the drivable area,
    the leading (trailing) poses whose footprint is off it are cut. Poses off it anywhere else are kept (they are
    what DAC measures), also at a drive's end with its corners over a kerb beside it. The destination becomes the
    last pose kept, times restart at 0. A drive that would keep fewer than 2 poses is returned whole.

    Args:
        log: a :class:`tridentnet.world.format.DriveLog`.
        drivable: a :class:`tridentnet.closedloop.metrics.DrivableArea`.
        params: the vehicle whose footprint is tested.

    Returns:
        ``(log, poses cut at the start, poses cut at the end)``.
    """
    from dataclasses import replace

    xy = np.asarray(log.xy_m, dtype=np.float64)
    corners = footprint_corners_local_m(xy, np.asarray(log.yaw_rad), params)
    ok = np.asarray(~cm.corners_off_drivable(corners, drivable).any(axis=-1), dtype=bool)
    keep = np.flatnonzero(ok)
    if len(keep) < 2:
        return log, 0, 0
    # Only a track that runs off the map's end is cut: at its last pose the middle of the front bumper (at its
    # first, of the rear bumper) is off the drivable area. One that ends with its corners over a kerb beside it
    # (a narrow road) keeps those poses: they are what DAC measures.
    yaw = np.asarray(log.yaw_rad, dtype=np.float64)[[0, -1]]
    reach = np.array([-params.rear_length_m, params.front_length_m])
    ends = xy[[0, -1]] + reach[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], -1)
    end_off = cm.corners_off_drivable(ends, drivable)
    lo = int(keep[0]) if end_off[0] else 0
    hi = int(keep[-1]) + 1 if end_off[1] else len(ok)
    if lo == 0 and hi == len(ok):
        return log, 0, 0
    sl = slice(lo, hi)
    t = np.asarray(log.t_s, dtype=np.float64)[sl]
    cut = replace(
        log,
        t_s=t - t[0],
        xy_m=np.asarray(log.xy_m)[sl],
        yaw_rad=np.asarray(log.yaw_rad)[sl],
        speed_mps=np.asarray(log.speed_mps)[sl],
        gps_xy_m=np.asarray(log.gps_xy_m)[sl],
        gps_yaw_rad=np.asarray(log.gps_yaw_rad)[sl],
        destination_xy_m=np.asarray(log.xy_m)[hi - 1] if hi < len(ok) else np.asarray(log.destination_xy_m),
    )
    return cut, lo, len(ok) - hi


def episode_from_drive(log, index: int = 0, junctions_xy_m: FloatArray | None = None) -> Episode:
    """An episode from a :class:`tridentnet.world.format.DriveLog` (start, destination, the expert)."""
    xy = np.asarray(log.xy_m, dtype=np.float64)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-3])
    path = xy[keep]
    if len(path) < 2:
        path = np.stack([xy[0], xy[0] + [1e-3 * np.cos(log.yaw_rad[0]), 1e-3 * np.sin(log.yaw_rad[0])]])
    spec = EpisodeSpec(
        log.drive_id,
        np.asarray(log.destination_xy_m, dtype=np.float64),
        np.asarray(log.t_s, dtype=np.float64),
        xy,
        np.asarray(log.speed_mps, dtype=np.float64),
        path,
    )
    ep = Episode(
        spec,
        Pose2(float(xy[0, 0]), float(xy[0, 1]), float(log.yaw_rad[0])),
        float(log.speed_mps[0]),
        np.unwrap(np.asarray(log.yaw_rad, dtype=np.float64)),
        index=index,
    )
    if junctions_xy_m is not None and len(junctions_xy_m):
        s_path = cm.track_along_path(path, path)[0]  # arc lengths of the path's own points
        heading = np.unwrap(np.arctan2(*np.gradient(path, axis=0)[:, ::-1].T))
        for j in junctions_xy_m:
            d = np.linalg.norm(path - j, axis=1)
            i = int(np.argmin(d))
            if d[i] > 8.0 or s_path[i] < 10.0 or s_path[i] > s_path[-1] - 25.0:  # exit check needs 15 m + goal
                continue
            before = np.interp(s_path[i] - 10.0, s_path, heading)
            after = np.interp(s_path[i] + 15.0, s_path, heading)
            turn = float(wrap_angle(after - before))
            ep.junction_s_m.append(float(s_path[i]))
            ep.junction_turn.append(
                "left" if turn > np.deg2rad(30) else "right" if turn < -np.deg2rad(30) else "straight"
            )
        order = np.argsort(ep.junction_s_m)
        ep.junction_s_m = [ep.junction_s_m[i] for i in order]
        ep.junction_turn = [ep.junction_turn[i] for i in order]
    return ep


@dataclass
class EpisodeResult:
    """What one planner did in one episode: the trajectory at every step, the plans, timings, the end.

    Arrays over the N recorded steps: ``t_s``, ``xy_m`` (N, 2), ``yaw_rad``, ``speed_mps``, ``accel_mps2``,
    ``steer_rad``, ``progress_m`` / ``lateral_m`` (along / from the expert path), ``plans_xy_m`` (N, H, 2),
    ``modes`` (N,) (-1 without), ``latency_ms`` (N,); ``wall_s`` / ``cpu_s`` the loop's wall-clock and process CPU
    seconds; and ``modes_xy_m`` (N, K, H, 2) / ``mode_probs``
    (N, K) for the model planners.
    """

    planner: str
    episode_id: str
    end_reason: str
    t_s: FloatArray
    xy_m: FloatArray
    yaw_rad: FloatArray
    speed_mps: FloatArray
    accel_mps2: FloatArray
    steer_rad: FloatArray
    progress_m: FloatArray
    lateral_m: FloatArray
    plans_xy_m: FloatArray
    modes: npt.NDArray[np.int64]
    latency_ms: FloatArray
    modes_xy_m: FloatArray | None = None
    mode_probs: FloatArray | None = None
    wall_s: float = 0.0
    cpu_s: float = 0.0
    metrics: dict = field(default_factory=dict)


def _gps_errors(n: int, cfg: SimConfig, index: int) -> tuple[FloatArray, FloatArray]:
    from tridentnet.world.dynamics import gps_noise

    rng = np.random.default_rng([cfg.seed, index])
    e_xy, e_yaw = gps_noise(np.zeros((n, 2)), np.zeros(n), rng, hz=1.0 / cfg.dt_s, sigma_m=cfg.gps_sigma_m)
    return e_xy, e_yaw


def run_episode(
    episode: Episode,
    planner: Planner,
    cfg: SimConfig = SimConfig(),
    controller: PurePursuit | LQRTracker = DEFAULT_TRACKER,
    params: VehicleParams = PACIFICA,
    keep_modes: bool = False,
) -> EpisodeResult:
    """Drive one episode with one planner; see the module docstring."""
    spec = episode.spec
    road = cfg.road_speed_mps if cfg.road_speed_mps is not None else float(max(np.max(spec.expert_speed_mps), 1.0))
    limits = SpeedLimits(road, cfg.lat_accel_mps2, cfg.accel_mps2, cfg.brake_mps2)
    v0 = episode.start_speed_mps if cfg.start_speed == "logged" else 0.0
    state = VehicleState.at(episode.start.x, episode.start.y, episode.start.yaw, v0)
    t_limit = cfg.time_limit_factor * max(episode.expert_duration_s, 10.0)
    n_max = int(np.ceil(t_limit / cfg.dt_s)) + 1
    e_xy, e_yaw = _gps_errors(n_max, cfg, episode.index)
    blocked_steps = int(round((cfg.blocked_s + episode.expert_longest_stop_s) / cfg.dt_s))
    path = spec.expert_path_xy_m
    tracker = _PathTracker(path)
    s0, d0 = tracker.update(state.xy_m)
    planner.reset(spec)
    rec: dict[str, list] = {k: [] for k in ("t", "x", "y", "yaw", "v", "a", "d", "s", "lat", "plan", "mode", "ms")}
    modes_rec, probs_rec = [], []
    best_s, best_s_step = s0, 0
    end = "timeout"
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for k in range(n_max):
        t = k * cfg.dt_s
        pose = Pose2(float(state.x_m), float(state.y_m), float(state.yaw_rad))
        gps = Pose2(pose.x + float(e_xy[k, 0]), pose.y + float(e_xy[k, 1]), pose.yaw + float(e_yaw[k]))
        c0 = time.perf_counter()
        plan = planner.plan(state, pose, gps, t)
        ms = (time.perf_counter() - c0) * 1e3
        s_cur, d_cur = tracker.s, tracker.d
        for key, val in (
            ("t", t),
            ("x", float(state.x_m)),
            ("y", float(state.y_m)),
            ("yaw", float(state.yaw_rad)),
            ("v", float(state.speed_mps)),
            ("a", float(state.accel_mps2)),
            ("d", float(state.steer_rad)),
            ("s", s_cur),
            ("lat", d_cur),
            ("plan", plan.xy_local_m),
            ("ms", ms),
            ("mode", -1 if plan.mode is None else plan.mode),
        ):
            rec[key].append(val)
        if keep_modes and plan.modes_xy_local_m is not None:
            modes_rec.append(plan.modes_xy_local_m.astype(np.float32))
            probs_rec.append(plan.mode_probs.astype(np.float32))
        if np.hypot(*(state.xy_m - spec.destination_xy_m)) <= cfg.goal_radius_m:
            end = "reached"
            break
        if d_cur > cfg.max_deviation_m:
            end = "deviated"
            break
        if s_cur > best_s + 0.5:
            best_s, best_s_step = s_cur, k
        elif k - best_s_step >= blocked_steps:
            end = "blocked"
            break
        if k == n_max - 1:
            break
        path_xy = np.concatenate([state.xy_m[None], plan.xy_local_m], axis=0)
        lim = (
            limits
            if plan.speed_cap_mps is None
            else SpeedLimits(min(road, plan.speed_cap_mps), limits.lat_accel_mps2, limits.accel_mps2, limits.brake_mps2)
        )
        speeds = speed_profile_mps(path_xy, state.speed_mps, lim)
        accel, steer = controller.command(state, path_xy, speeds, params)
        state = step(state, accel, steer, cfg.dt_s, params, cfg.substeps)
        tracker.update(state.xy_m)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    arr = lambda key: np.asarray(rec[key], dtype=np.float64)  # noqa: E731
    return EpisodeResult(
        planner=planner.name,
        episode_id=spec.episode_id,
        end_reason=end,
        t_s=arr("t"),
        xy_m=np.stack([arr("x"), arr("y")], -1),
        yaw_rad=arr("yaw"),
        speed_mps=arr("v"),
        accel_mps2=arr("a"),
        steer_rad=arr("d"),
        progress_m=arr("s"),
        lateral_m=arr("lat"),
        plans_xy_m=np.stack(rec["plan"]).astype(np.float64),
        modes=np.asarray(rec["mode"], dtype=np.int64),
        latency_ms=arr("ms"),
        modes_xy_m=np.stack(modes_rec) if modes_rec else None,
        mode_probs=np.stack(probs_rec) if probs_rec else None,
        wall_s=wall,
        cpu_s=cpu,
    )


class _PathTracker:
    """Incremental :func:`tridentnet.closedloop.metrics.track_along_path` (one point at a time)."""

    def __init__(self, path_xy_m: FloatArray, window_m: float = 30.0, ahead_m: float = 100.0) -> None:
        self.projector = cm.PathProjector(path_xy_m, window_m, ahead_m)
        self.s, self.d = 0.0, 0.0
        self._first = True

    def update(self, xy_m: FloatArray) -> tuple[float, float]:
        self.s, self.d = self.projector.project(xy_m, None if self._first else self.s)
        self._first = False
        return self.s, self.d


def score_episode(
    result: EpisodeResult,
    episode: Episode,
    drivable,
    cfg: SimConfig = SimConfig(),
    params: VehicleParams = PACIFICA,
) -> dict:
    """The metrics of one episode (see :mod:`tridentnet.closedloop.metrics`), as a JSON-ready dict."""
    reached = result.end_reason == "reached"
    corners = footprint_corners_local_m(result.xy_m, result.yaw_rad, params)
    dac, off = cm.drivable_area_compliance(corners, drivable)
    lane_s = cm.lane_progress_m(result.xy_m, result.progress_m, episode.spec.expert_path_xy_m)
    ddc, back_m = cm.driving_direction_compliance(lane_s, cfg.dt_s)
    t_exp = episode.expert_duration_s
    within = result.t_s <= t_exp + 1e-9
    ego_m = float(np.max(result.progress_m[within])) if within.any() else 0.0
    if reached and result.t_s[-1] <= t_exp + 1e-9:
        ego_m = episode.route_length_m
    ep = cm.ego_progress(ego_m, episode.route_length_m)
    mp = cm.making_progress(ep)
    signals = cm.comfort_signals(result.speed_mps, result.yaw_rad, cfg.dt_s, result.accel_mps2)
    c, c_share = cm.comfort(signals)
    rc = cm.route_completion(float(np.max(result.progress_m)), episode.route_length_m, reached)
    rate, n_j = cm.routed_exit_rate(episode.junction_s_m, result.progress_m, result.lateral_m)
    per_turn = {}
    for turn in ("straight", "left", "right"):
        js = [s for s, m in zip(episode.junction_s_m, episode.junction_turn, strict=True) if m == turn]
        r_t, n_t = cm.routed_exit_rate(js, result.progress_m, result.lateral_m)
        per_turn[turn] = {"routed_exit_rate": r_t, "junctions": n_t}
    duration = float(result.t_s[-1] - result.t_s[0]) if len(result.t_s) > 1 else 0.0
    has_modes = bool(np.any(result.modes >= 0))
    out = {
        "episode": result.episode_id,
        "end_reason": result.end_reason,
        "duration_s": round(duration, 2),
        "expert_duration_s": round(t_exp, 2),
        "route_length_m": round(episode.route_length_m, 2),
        "route_completion": rc,
        "drivable_area_compliance": dac,
        "drivable_area_violation_share": float(off.mean()) if len(off) else 0.0,
        "driving_direction_compliance": ddc,
        "max_backward_progress_m": back_m,
        "making_progress": mp,
        "ego_progress": ep,
        "comfort": c,
        "comfort_time_share": c_share,
        "comfort_violations": cm.comfort_violation_shares(signals),
        "composite": cm.composite_agent_free(dac, ddc, mp, ep, c),
        "outside_route_lanes_share": cm.outside_route_lanes_share(result.lateral_m),
        "routed_exit_rate": rate,
        "junctions_reached": n_j,
        "per_manoeuvre": per_turn,
        "plan_consistency_m": cm.plan_consistency_m(list(result.plans_xy_m)),
        "mode_switches_per_min": cm.mode_switches_per_min(result.modes, duration) if has_modes else None,
        "lateral_mean_m": float(np.mean(result.lateral_m)),
        "lateral_p95_m": float(np.percentile(result.lateral_m, 95)),
        "latency_ms": {
            "p50": float(np.percentile(result.latency_ms, 50)),
            "p99": float(np.percentile(result.latency_ms, 99)),
        },
        "deadlines_missed": int(np.sum(result.latency_ms > cfg.dt_s * 1e3)),
        "wall_s": round(result.wall_s, 3),
        "cpu_s": round(result.cpu_s, 3),
        "realtime_factor": duration / result.wall_s if result.wall_s > 0 else None,
        "collisions": "N/A (no other traffic)",
        "ttc": "N/A (no other traffic)",
    }
    result.metrics = out
    return out
