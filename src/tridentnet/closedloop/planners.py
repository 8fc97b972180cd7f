"""The planners the harness drives with, all behind one small interface.

Every 0.1 s of simulated time a planner gets the vehicle's precise pose (the map-localised pose the semantic
crop is taken at) and its GPS pose (the precise pose plus the world's GPS-noise model,
:func:`tridentnet.world.dynamics.gps_noise`), and returns a :class:`Plan`: H spatial waypoints in the local
frame (and, for the model, all K modes with their probabilities).

- :class:`TridentNetPlanner`: the trained model through :class:`tridentnet.inference.OnlinePlanner` (crop at
  the simulated pose, route from the simulated GPS pose, the model's most likely mode z*).
- :class:`RefinedPlanner`: the model's z*, moved sideways where its footprint would cross the crop's road edge
  (:mod:`tridentnet.refinement`; reads only the crop the model read).
- :class:`BestOfModesPlanner`: the same model's K modes, each rolled out briefly through the same tracker and
  vehicle, scored with the closed-loop metrics (drivable area, direction, progress along the GPS route, comfort;
  PDM-style), the best executed. Shows what the mixture is worth beyond z*.
- :class:`ExpertPlanner`: replays the logged drive (the ceiling): the logged path ahead, at the logged speed
  (with a gentle correction that keeps the vehicle level with the log).
- :class:`RouteFollowingPlanner`: the OSM route as seen from the GPS pose, half a lane to the right (the
  open-loop baseline of ``tridentnet.evaluation.baselines``).
- :class:`ConstantHeadingPlanner`: straight ahead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from tridentnet.closedloop.controllers import DEFAULT_TRACKER, LQRTracker, PurePursuit, interp_rows, project_onto_path
from tridentnet.closedloop.metrics import NUPLAN_COMFORT, ComfortBounds, corners_off_drivable
from tridentnet.closedloop.speed_profile import DEFAULT_LIMITS, SpeedLimits, arc_lengths_m, speed_profile_mps
from tridentnet.closedloop.vehicle import PACIFICA, VehicleParams, VehicleState, footprint_corners_local_m, step
from tridentnet.geometry.se2 import Pose2

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Plan:
    """One planner output.

    Attributes:
        xy_local_m: (H, 2) waypoints ahead of the vehicle, local metres (spatial; no timing).
        speed_cap_mps: an extra speed cap for the profile (the expert's logged speed), m/s; None: none.
        modes_xy_local_m: (K, H, 2) every mode's waypoints (model planners), local metres.
        mode_probs: (K,) p(z | m).
        mode: the executed mode's index.
    """

    xy_local_m: FloatArray
    speed_cap_mps: float | None = None
    modes_xy_local_m: FloatArray | None = None
    mode_probs: FloatArray | None = None
    mode: int | None = None


@dataclass(frozen=True)
class EpisodeSpec:
    """What a planner may know of an episode: its destination, and (the expert only) the log.

    Attributes:
        episode_id: the drive id.
        destination_xy_m: (2,) the goal, local metres.
        expert_t_s: (N,) logged times, seconds.
        expert_xy_m: (N, 2) logged rear-axle positions, local metres.
        expert_speed_mps: (N,) logged speeds, m/s.
        expert_path_xy_m: (M, 2) the logged path with standstill duplicates removed, local metres.
    """

    episode_id: str
    destination_xy_m: FloatArray
    expert_t_s: FloatArray
    expert_xy_m: FloatArray
    expert_speed_mps: FloatArray
    expert_path_xy_m: FloatArray


class Planner(Protocol):
    name: str

    def reset(self, episode: EpisodeSpec) -> None: ...

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan: ...


# ---- baselines -------------------------------------------------------------------------------------------------
@dataclass
class ConstantHeadingPlanner:
    """Straight ahead: waypoint i at (S·i, 0) in the ego frame."""

    horizon: int = 10
    spacing_m: float = 3.0
    name: str = "constant_heading"

    def reset(self, episode: EpisodeSpec) -> None:
        pass

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        ego = np.stack([self.spacing_m * np.arange(1, self.horizon + 1), np.zeros(self.horizon)], -1)
        return Plan(pose.to_parent(ego))


@dataclass
class ExpertPlanner:
    """Log replay through the same tracker: the logged path ahead and the logged speed.

    The speed cap is ``v_log(t) + k (s_log(t) − s_ego)`` (k = ``catch_up_per_s``), so the vehicle stops where
    the expert stopped and stays level with the log.
    """

    horizon: int = 10
    spacing_m: float = 3.0
    catch_up_per_s: float = 0.5
    name: str = "expert"
    _ep: EpisodeSpec | None = field(default=None, init=False, repr=False)
    _s_path: FloatArray | None = field(default=None, init=False, repr=False)
    _s_log: FloatArray | None = field(default=None, init=False, repr=False)
    _s_ego: float = field(default=0.0, init=False, repr=False)

    def reset(self, episode: EpisodeSpec) -> None:
        from tridentnet.closedloop.metrics import track_along_path

        self._ep = episode
        self._s_path = arc_lengths_m(episode.expert_path_xy_m)
        self._s_log = track_along_path(episode.expert_xy_m, episode.expert_path_xy_m)[0]
        self._s_ego = 0.0

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        ep, s_path = self._ep, self._s_path
        assert ep is not None and s_path is not None and self._s_log is not None, "reset() first"
        # Project within a window around the last progress (the path may come back near itself).
        lo = int(np.searchsorted(s_path, self._s_ego - 10.0))
        hi = int(np.searchsorted(s_path, self._s_ego + 30.0)) + 2
        seg = ep.expert_path_xy_m[max(lo - 1, 0) : hi]
        s_local, _ = project_onto_path(pose.xy, seg)
        self._s_ego = float(s_path[max(lo - 1, 0)] + s_local)
        s_ahead = self._s_ego + self.spacing_m * np.arange(1, self.horizon + 1)
        extend = np.maximum(s_ahead - s_path[-1], 0.0)
        xy = interp_rows(np.minimum(s_ahead, s_path[-1]), s_path, ep.expert_path_xy_m)
        tail = ep.expert_path_xy_m[-1] - ep.expert_path_xy_m[-2]
        xy = xy + extend[:, None] * tail / max(float(np.linalg.norm(tail)), 1e-9)
        v_log = float(np.interp(t_s, ep.expert_t_s, ep.expert_speed_mps))
        s_log = float(np.interp(t_s, ep.expert_t_s, self._s_log))
        cap = max(0.0, v_log + self.catch_up_per_s * (s_log - self._s_ego))
        return Plan(xy, speed_cap_mps=cap)


class RouteFollowingPlanner:
    """The OSM route from the GPS pose, half a lane right of the centre line, resampled every S metres.

    The route is kept up to date from the GPS pose as the model's is (:class:`tridentnet.globalplan.Replanner`,
    route points laid out by ``input_spec``, the model's when there is one); the waypoints, in the GPS ego frame,
    are taken as the vehicle's own ego frame (all the vehicle knows), as in the open-loop baseline. Without a
    route: straight ahead.
    """

    name = "route_following"

    def __init__(self, router, horizon: int = 10, spacing_m: float = 3.0, input_spec=None) -> None:
        from tridentnet.input_spec import InputSpec

        self.input_spec = input_spec or InputSpec()
        self.router = router
        self.horizon = horizon
        self.spacing_m = spacing_m
        self._replanner = None

    def reset(self, episode: EpisodeSpec) -> None:
        from tridentnet.globalplan import Replanner

        self._replanner = Replanner(
            self.router, episode.destination_xy_m, max_deviation_m=self.input_spec.reroute_distance_m
        )

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        from tridentnet.errors import TridentnetError
        from tridentnet.evaluation.baselines import route_following_one
        from tridentnet.globalplan import route_points_ego

        xy = None
        try:
            route = self._replanner.update(gps_pose)
            spec = self.input_spec
            points = route_points_ego(
                route,
                gps_pose,
                spec.route_points_each,
                spec.route_points_spacing_m,
                progress_m=self._replanner.progress_m,
            )
            xy = route_following_one(points, self.horizon, self.spacing_m)
        except TridentnetError:  # no road within the snap radius of the GPS pose
            xy = None
        if xy is None:
            xy = np.stack([self.spacing_m * np.arange(1, self.horizon + 1), np.zeros(self.horizon)], -1)
        return Plan(pose.to_parent(xy))


# ---- the model --------------------------------------------------------------------------------------------------
class TridentNetPlanner:
    """The trained model through :class:`tridentnet.inference.OnlinePlanner`: most likely mode z*.

    Args:
        online: an OnlinePlanner of the episode's world.
    """

    name = "tridentnet"

    def __init__(self, online) -> None:
        self.online = online
        self.last_route_points: np.ndarray | None = None
        self.last_frame = None  # the last PlannedFrame (its inputs and the model's result)

    @classmethod
    def from_run(
        cls, run: str | Path, world_dir: str | Path, threads: int = 0, backend: str = "torch"
    ) -> TridentNetPlanner:
        """The planner of a run in a world; ``backend`` "torch" or "onnx" (``threads`` its intra-op threads)."""
        from tridentnet.inference import OnlinePlanner

        online = OnlinePlanner.from_world(run, world_dir, device="cpu", backend=backend, threads=threads)
        if threads and backend == "torch":
            import torch

            torch.set_num_threads(threads)
        return cls(online)

    @property
    def horizon(self) -> int:
        return int(self.online.generator.horizon)

    def reset(self, episode: EpisodeSpec) -> None:
        self.online.set_destination(episode.destination_xy_m)

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        frame = self.online.step(pose, gps_pose=gps_pose)
        r = frame.result
        self.last_frame = frame
        self.last_route_points = getattr(frame.inputs, "route_points", None)
        modes = pose.to_parent(np.asarray(r.modes_xy_m, dtype=np.float64))
        return Plan(
            np.asarray(frame.best_xy_local_m, dtype=np.float64),
            modes_xy_local_m=modes,
            mode_probs=np.asarray(r.mode_probs, dtype=np.float64),
            mode=int(r.best_mode),
        )


class RefinedPlanner:
    """The model's z* refined on the drivable area of the crop it read (:func:`tridentnet.refinement.
    refine_plan_on_drivable`): waypoints move sideways only where the footprint would come within
    ``config.margin_m`` of the road's edge; elsewhere the plan is z* unchanged.

    Attributes:
        last_refined: the last step's :class:`tridentnet.refinement.RefinedPlan`.
    """

    name = "tridentnet_refined"

    def __init__(self, model_planner: TridentNetPlanner, config=None) -> None:
        from tridentnet.refinement import RefineConfig

        self.model = model_planner
        self.config = config or RefineConfig()
        self.last_refined = None

    def reset(self, episode: EpisodeSpec) -> None:
        self.model.reset(episode)

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        from tridentnet.refinement import refine_plan_on_drivable

        base = self.model.plan(state, pose, gps_pose, t_s)
        frame = self.model.last_frame
        refined = refine_plan_on_drivable(
            frame.result.best_xy_m, frame.inputs.semantic, self.model.online.spec, self.config
        )
        self.last_refined = refined
        return Plan(
            pose.to_parent(refined.xy_ego_m),
            modes_xy_local_m=base.modes_xy_local_m,
            mode_probs=base.mode_probs,
            mode=base.mode,
        )


@dataclass(frozen=True)
class RolloutConfig:
    """How :class:`BestOfModesPlanner` simulates each mode: ``horizon_s`` at ``dt_s`` steps."""

    horizon_s: float = 3.0
    dt_s: float = 0.2
    substeps: int = 2


class BestOfModesPlanner:
    """PDM-style selection among the model's K modes.

    Each mode's path is tracked from the current state for ``rollout.horizon_s`` by the same controller, speed
    profile and vehicle (all modes at once, vectorised) and scored like an episode:
    ``DAC · DDC · (5 · progress / best progress + 2 · comfort) / 7``, with DAC from the footprint on the semantic
    map, DDC from backward motion along the GPS route, progress along the GPS route (the structured route
    points the model reads) and comfort from nuPlan's acceleration and yaw-rate bounds. Ties go to the more
    probable mode.
    """

    name = "best_of_modes"

    def __init__(
        self,
        model_planner: TridentNetPlanner,
        drivable,
        limits: SpeedLimits = DEFAULT_LIMITS,
        controller: PurePursuit | LQRTracker = DEFAULT_TRACKER,
        params: VehicleParams = PACIFICA,
        rollout: RolloutConfig | None = None,
        bounds: ComfortBounds = NUPLAN_COMFORT,
    ) -> None:
        self.model = model_planner
        self.drivable = drivable
        self.limits = limits
        self.controller = controller
        self.params = params
        self.rollout = rollout or RolloutConfig()
        self.bounds = bounds
        self.last_scores: FloatArray | None = None

    def reset(self, episode: EpisodeSpec) -> None:
        self.model.reset(episode)

    def plan(self, state: VehicleState, pose: Pose2, gps_pose: Pose2, t_s: float) -> Plan:
        base = self.model.plan(state, pose, gps_pose, t_s)
        modes, probs = base.modes_xy_local_m, base.mode_probs
        k = len(modes)
        scores = self.score_modes(state, modes, gps_pose, self.model.last_route_points)
        self.last_scores = scores
        best = int(np.argmax(scores + 1e-3 * probs))
        return Plan(modes[best], modes_xy_local_m=modes, mode_probs=probs, mode=best if k else None)

    def score_modes(
        self, state: VehicleState, modes_xy_m: FloatArray, gps_pose: Pose2, route_points: np.ndarray | None
    ) -> FloatArray:
        """Scores (K,) of the modes' rollouts, 0 … 1 (see the class docstring)."""
        k = len(modes_xy_m)
        sim = state.broadcast((k,))
        start = np.broadcast_to(state.xy_m, (k, 1, 2))
        paths = np.concatenate([start, modes_xy_m], axis=1)
        speeds = speed_profile_mps(paths, np.broadcast_to(state.speed_mps, (k,)), self.limits)
        n = max(int(round(self.rollout.horizon_s / self.rollout.dt_s)), 1)
        off = np.zeros(k, dtype=bool)
        comfy = np.ones(k, dtype=bool)
        xy_hist = [sim.xy_m]
        b = self.bounds
        for _ in range(n):
            accel, steer = self.controller.command(sim, paths, speeds, self.params)
            sim = step(sim, accel, steer, self.rollout.dt_s, self.params, self.rollout.substeps)
            corners = footprint_corners_local_m(sim.xy_m, sim.yaw_rad, self.params)
            off |= corners_off_drivable(corners, self.drivable).any(axis=-1)
            yaw_rate = sim.speed_mps * np.tan(sim.steer_rad) / self.params.wheelbase_m
            comfy &= (
                (sim.accel_mps2 >= b.lon_accel_min_mps2)
                & (sim.accel_mps2 <= b.lon_accel_max_mps2)
                & (np.abs(yaw_rate) <= b.yaw_rate_radps)
                & (np.abs(sim.speed_mps * yaw_rate) <= b.lat_accel_mps2)
            )
            xy_hist.append(sim.xy_m)
        progress = np.zeros(k)
        ddc = np.ones(k)
        route = _route_local(route_points, gps_pose)
        if route is not None:
            hist = np.stack(xy_hist, axis=1)  # (K, n + 1, 2)
            s, _ = project_onto_path(hist, np.broadcast_to(route, (k, n + 1, *route.shape)))
            progress = np.maximum(s[:, -1] - s[:, 0], 0.0)
            back = np.max(np.maximum.accumulate(s, axis=1) - s, axis=1)
            ddc = np.where(back < 2.0, 1.0, np.where(back < 6.0, 0.5, 0.0))
        else:
            progress = np.linalg.norm(xy_hist[-1] - xy_hist[0], axis=-1)
        rel = progress / max(float(progress.max()), 1e-6)
        return (~off) * ddc * (5.0 * rel + 2.0 * comfy) / 7.0


def _route_local(route_points: np.ndarray | None, gps_pose: Pose2) -> FloatArray | None:
    """The valid route points (rows with valid = 1) of the model's input, GPS ego frame → local metres."""
    if route_points is None:
        return None
    rp = np.asarray(route_points, dtype=np.float64)
    pts = rp[rp[:, 2] > 0.5, :2]
    if len(pts) < 2:
        return None
    return gps_pose.to_parent(pts)
