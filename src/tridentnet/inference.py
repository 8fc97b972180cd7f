"""The deployable API: load a trained TridentNet once, generate trajectories frame by frame.

>>> gen = TrajectoryGenerator.from_checkpoint("runs/h10s3")          # a run folder or a .pt file
>>> result = gen.generate(semantic_crop_ids, plan_codes)              # (400, 400) u8, (200, 200) u8
>>> result.best_xy_m          # (H, 2) ego metres, the most likely mode z* = argmax p(z|m)
>>> result.samples_xy_m       # (n_samples, H, 2) drawn from the full mixture p(y|m)

:class:`OnlinePlanner` goes one step further: a world's maps (semantic map + OSM roads) and a destination;
poses in, trajectories out, with the same per-frame inputs as the dataset builder.

Frames and units: ego frame (x forward, y left, rear axle), metres; images heading-up with the ego at pixel
(size // 2, size // 2), as in the dataset.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from tridentnet.batch import MODE_PROBS, MODES_COV_M2, MODES_XY_M, ROUTE_POINT_COLUMNS, ModelBatch
from tridentnet.data.frame_inputs import Frame
from tridentnet.device import pick_device
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2, yaw_from_heading_deg
from tridentnet.input_spec import InputSpec
from tridentnet.model.cvae import TridentNet

if TYPE_CHECKING:
    from tridentnet.data.frame_inputs import FrameInputs
    from tridentnet.geometry.projection import LocalProjection
    from tridentnet.refinement import RefineConfig, RefinedPlan
    from tridentnet.scene.semantic_map import SemanticMap


@dataclass(frozen=True)
class GenerationResult:
    """The trajectories of one frame.

    Attributes:
        best_xy_m: (H, 2) waypoints of the most likely mode, ego metres.
        best_cov_m2: (H, 2, 2) their covariances, m².
        best_mode: index of that mode.
        modes_xy_m: (K, H, 2) every mode's waypoints.
        modes_cov_m2: (K, H, 2, 2) every mode's covariances.
        mode_probs: (K,) p(z | m), summing to 1.
        samples_xy_m: (n_samples, H, 2) samples of the mixture: z ~ p(z|m), then y_t ~ N(μ_t, Σ_t) per step.
        samples_mode: (n_samples,) the mode of each sample.
    """

    best_xy_m: np.ndarray
    best_cov_m2: np.ndarray
    best_mode: int
    modes_xy_m: np.ndarray
    modes_cov_m2: np.ndarray
    mode_probs: np.ndarray
    samples_xy_m: np.ndarray
    samples_mode: np.ndarray


class TrajectoryGenerator:
    """A trained model ready for inference (eval mode, ``torch.inference_mode()``).

    Args:
        model: a TridentNet.
        input_spec: the inputs it reads (the spec of the data it was trained on).
        device: "auto" (CUDA when present), "cpu", "cuda", ...
        threads: torch CPU threads (0 = leave as is; onnxruntime: intra-op threads, default 2).
        meta: the checkpoint's meta, kept for reference.
        backend: "torch", or "onnx" (onnxruntime on the CPU, from ``onnx_path``).
        onnx_path: the model's ONNX export (see :mod:`tridentnet.deploy.onnx_export`), for ``backend="onnx"``.
    """

    def __init__(
        self,
        model: TridentNet,
        input_spec: InputSpec,
        device: str = "auto",
        threads: int = 0,
        meta: dict[str, Any] | None = None,
        backend: str = "torch",
        onnx_path: str | Path | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise TridentnetError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        self.backend = backend
        self.device = pick_device("cpu" if backend == "onnx" else device)
        if threads:
            torch.set_num_threads(threads)
        self.model = model.to(self.device, memory_format=torch.channels_last).eval()
        self.cfg = model.cfg
        self.input_spec = input_spec
        self.meta = meta or {}
        self.onnx = None
        if backend == "onnx":
            from tridentnet.deploy.onnx_runtime import OnnxTridentNet

            if onnx_path is None:
                raise TridentnetError("backend 'onnx': needs onnx_path (from_checkpoint exports one)")
            self.onnx = OnnxTridentNet(onnx_path, self.cfg, threads=threads or 2)

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str = "auto", threads: int = 0, backend: str = "torch"
    ) -> TrajectoryGenerator:
        """Load a checkpoint file or a run folder (its best.pt); see :func:`tridentnet.model.checkpoint.load_model`.

        ``backend="onnx"`` runs the model in onnxruntime on the CPU (``threads`` intra-op threads, default 2),
        from ``<checkpoint stem>-<sha256>.onnx`` beside the checkpoint: reused when it matches the checkpoint's
        hash, else exported now (atomically); see :mod:`tridentnet.deploy.onnx_export`.
        """
        from tridentnet.model.checkpoint import load_model

        if backend not in BACKENDS:
            raise TridentnetError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        loaded = load_model(path)
        onnx_path = None
        if backend == "onnx":
            from tridentnet.deploy.onnx_export import ensure_export

            onnx_path = ensure_export(loaded.path)
        return cls(
            loaded.model,
            loaded.input_spec,
            device=device,
            threads=threads,
            meta=loaded.meta,
            backend=backend,
            onnx_path=onnx_path,
        )

    @property
    def horizon(self) -> int:
        """H, the number of waypoints generated."""
        return self.cfg.horizon

    def _check(self, name: str, arr: np.ndarray | None, shape: tuple[int, ...], dtype: type) -> np.ndarray:
        if arr is None:
            raise TridentnetError(f"{name}: required by this model ({self.cfg.plan_encoder} plan encoder)")
        a = np.asarray(arr)
        if a.shape != shape:
            raise TridentnetError(f"{name}: expected shape {shape}, got {a.shape}")
        return np.ascontiguousarray(a, dtype=dtype)

    def mixture(
        self, semantic: np.ndarray, plan: np.ndarray | None = None, route_points: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """The model's mixture for a batch, on this generator's backend.

        Args:
            semantic: (B, S, S) uint8 class ids; plan (B, P, P) uint8 codes; route_points (B, R, 6) float32.

        Returns:
            ``MODES_XY_M`` (B, K, H, 2) ego metres, ``MODES_COV_M2`` (B, K, H, 2, 2) m², ``MODE_PROBS`` (B, K),
            float32 (the keys of :mod:`tridentnet.batch`).
        """
        if self.onnx is not None:
            return self.onnx.run(semantic, plan, route_points)
        batch: ModelBatch = {"semantic": torch.from_numpy(semantic).to(self.device)}
        if plan is not None:
            batch["plan"] = torch.from_numpy(plan).to(self.device)
        if route_points is not None:
            batch["route_points"] = torch.from_numpy(route_points).to(self.device)
        with torch.inference_mode():
            out = self.model.predict(batch)
        return {k: out[k].detach().float().cpu().numpy() for k in (MODES_XY_M, MODES_COV_M2, MODE_PROBS)}

    def generate_batch(
        self,
        semantic_crop_ids: np.ndarray,
        plan_codes: np.ndarray | None = None,
        route_points: np.ndarray | None = None,
        n_samples: int = 20,
        seed: int | None = None,
    ) -> list[GenerationResult]:
        """Trajectories for B frames in one model call (e.g. B vehicles at once).

        Args:
            semantic_crop_ids: (B, S, S) uint8 class ids, heading-up, at ``input_spec``'s size, resolution, ego pixel.
            plan_codes: (B, P, P) uint8 codes 0/1/2 (needed by the raster plan encoder).
            route_points: (B, R, 6) float32 (needed by the route-points encoder).
            n_samples: samples drawn from each frame's mixture (0 for none), in numpy.
            seed: seeds the sampling (None: fresh entropy); frame b uses the stream ``[seed, b]``.
        """
        c, spec = self.cfg, self.input_spec
        sem = np.asarray(semantic_crop_ids)
        if sem.ndim != 3:
            raise TridentnetError(f"semantic_crop_ids: expected a batch (B, S, S), got shape {sem.shape}")
        b = len(sem)
        sem = self._check("semantic_crop_ids", sem, (b, spec.semantic_size_px, spec.semantic_size_px), np.uint8)
        plan = rp = None
        if c.plan_encoder == "raster":
            plan = self._check("plan_codes", plan_codes, (b, spec.plan_size_px, spec.plan_size_px), np.uint8)
        elif c.plan_encoder == "route_points":
            rp_shape = (b, spec.route_points_rows, len(ROUTE_POINT_COLUMNS))
            rp = self._check("route_points", route_points, rp_shape, np.float32)
        out = self.mixture(sem, plan, rp)
        return [
            _result(out[MODES_XY_M][i], out[MODES_COV_M2][i], out[MODE_PROBS][i], n_samples, seed, i) for i in range(b)
        ]

    def generate(
        self,
        semantic_crop_ids: np.ndarray,
        plan_codes: np.ndarray | None = None,
        route_points: np.ndarray | None = None,
        n_samples: int = 20,
        seed: int | None = None,
    ) -> GenerationResult:
        """Trajectories for one frame.

        Args:
            semantic_crop_ids: (S, S) uint8 class ids, heading-up, at ``input_spec``'s size, resolution, ego pixel.
            plan_codes: (P, P) uint8 codes 0/1/2 (needed by the raster plan encoder).
            route_points: (R, 6) float32 (needed by the route-points encoder).
            n_samples: samples drawn from the mixture (0 for none), in numpy (the same on either backend).
            seed: seeds the sampling (None: fresh entropy).
        """
        c, spec = self.cfg, self.input_spec
        # one frame's shapes are checked here, so that a message names them rather than the batch of one
        sem = self._check("semantic_crop_ids", semantic_crop_ids, (spec.semantic_size_px,) * 2, np.uint8)
        plan = rp = None
        if c.plan_encoder == "raster":
            plan = self._check("plan_codes", plan_codes, (spec.plan_size_px,) * 2, np.uint8)[None]
        elif c.plan_encoder == "route_points":
            rp_shape = (spec.route_points_rows, len(ROUTE_POINT_COLUMNS))
            rp = self._check("route_points", route_points, rp_shape, np.float32)[None]
        return self.generate_batch(sem[None], plan, rp, n_samples=n_samples, seed=seed)[0]


#: Inference backends of :class:`TrajectoryGenerator`.
BACKENDS: tuple[str, ...] = ("torch", "onnx")


def _result(
    modes_xy: np.ndarray, modes_cov: np.ndarray, probs: np.ndarray, n_samples: int, seed: int | None, stream: int
) -> GenerationResult:
    """One frame's :class:`GenerationResult` from its mixture: z* = argmax p(z|m), samples drawn in numpy.

    Args:
        modes_xy: (K, H, 2) ego metres; modes_cov: (K, H, 2, 2) m²; probs: (K,) p(z | m).
        stream: the frame's index in its batch (its own random stream under ``seed``).
    """
    best = int(np.argmax(probs))
    H = modes_xy.shape[1]
    samples = np.zeros((0, H, 2), dtype=np.float32)
    modes = np.zeros(0, dtype=np.int64)
    if n_samples > 0:
        rng = np.random.default_rng(None if seed is None else [int(seed), int(stream)])
        p = probs.astype(np.float64)
        modes = rng.choice(len(p), size=n_samples, p=p / p.sum()).astype(np.int64)
        chol = np.linalg.cholesky(modes_cov[modes].astype(np.float64))  # (n, H, 2, 2)
        noise = rng.standard_normal((n_samples, H, 2, 1))
        samples = (modes_xy[modes] + (chol @ noise)[..., 0]).astype(np.float32)
    return GenerationResult(
        best_xy_m=modes_xy[best],
        best_cov_m2=modes_cov[best],
        best_mode=best,
        modes_xy_m=modes_xy,
        modes_cov_m2=modes_cov,
        mode_probs=probs,
        samples_xy_m=samples,
        samples_mode=modes,
    )


@dataclass(frozen=True)
class PlannedFrame:
    """What :meth:`OnlinePlanner.step` returns for one frame.

    Attributes:
        result: the model's output (ego frame at the precise pose, metres).
        best_xy_local_m: (H, 2) the trajectory to drive in the world's local frame, metres: the most likely mode,
            refined on the crop's drivable area when the planner refines (``refined``).
        inputs: the model's inputs for this frame (crop, plan codes, route points).
        refined: the refinement of the most likely mode (:class:`tridentnet.refinement.RefinedPlan`, ego frame),
            None when the planner does not refine.
    """

    result: GenerationResult
    best_xy_local_m: np.ndarray
    inputs: Frame
    refined: RefinedPlan | None = None


class OnlinePlanner:
    """A world's maps and a trained model: poses in, trajectories out, frame by frame.

    Each :meth:`step` crops the semantic map at the precise pose, keeps the OSM route to the destination up to
    date from the GPS pose, renders the global plan and runs the model — the same per-frame inputs as the dataset
    builder (:class:`tridentnet.data.frame_inputs.FrameInputs`), made to the checkpoint's input spec (sizes,
    resolutions, ego pixels, route-point layout and the replanning rule of the data it was trained on).

    >>> planner = OnlinePlanner.from_world("demo/run", "demo/world")
    >>> planner.set_destination(goal_xy_local_m)
    >>> frame = planner.step(Pose2(x, y, yaw), gps_pose=Pose2(gx, gy, gyaw))
    >>> frame.best_xy_local_m        # (H, 2) where to drive, local metres

    ``refine`` (a :class:`tridentnet.refinement.RefineConfig`): the most likely mode is refined on the drivable
    area of the crop the model read (waypoints moved sideways where the footprint would come within the config's
    margin of the road's edge; ``docs/closed-loop.md``) before it is returned as ``best_xy_local_m``; the model's
    own output stays in ``result``.
    """

    def __init__(
        self,
        generator: TrajectoryGenerator,
        semantic_map: SemanticMap,
        osm_path: str | Path,
        projection: LocalProjection,
        refine: RefineConfig | None = None,
    ) -> None:
        from tridentnet.data.frame_inputs import plan_renderer
        from tridentnet.globalplan import Router, load_road_graph

        self.spec = generator.input_spec
        self.generator = generator
        self.semantic_map = semantic_map
        self.graph = load_road_graph(osm_path, projection=projection)
        self.router = Router(self.graph)
        self.renderer = plan_renderer(self.graph, self.spec)
        self.refine = refine
        self._inputs: FrameInputs | None = None

    @classmethod
    def from_world(
        cls,
        checkpoint: str | Path,
        world_dir: str | Path,
        device: str = "auto",
        backend: str = "torch",
        threads: int = 0,
        refine: RefineConfig | None = None,
    ) -> OnlinePlanner:
        """Load a run folder or checkpoint and a tridentnet world folder (its semantic map and roads.osm).

        ``backend``/``threads``: see :meth:`TrajectoryGenerator.from_checkpoint` ("torch" or "onnx"); ``refine``:
        see the class docstring.
        """
        from tridentnet.world.format import World

        world = World(world_dir)
        gen = TrajectoryGenerator.from_checkpoint(checkpoint, device=device, threads=threads, backend=backend)
        return cls(gen, world.semantic_map, world.osm_path, world.projection, refine=refine)

    def _refined(self, result: GenerationResult, semantic: np.ndarray) -> RefinedPlan | None:
        """The most likely mode refined on the crop's drivable area (None when this planner does not refine)."""
        if self.refine is None:
            return None
        from tridentnet.refinement import refine_plan_on_drivable

        return refine_plan_on_drivable(result.best_xy_m, semantic, self.spec, self.refine)

    def set_destination(self, destination_xy_local_m: np.ndarray) -> None:
        """Set (or change) the goal, local metres (``graph.projection.to_local(lat, lon)`` converts a GPS goal)."""
        from tridentnet.data.frame_inputs import FrameInputs

        self._inputs = FrameInputs(
            self.semantic_map,
            self.router,
            self.renderer,
            np.asarray(destination_xy_local_m, dtype=np.float64),
            self.spec,
        )

    def step(
        self, pose: Pose2, gps_pose: Pose2 | None = None, n_samples: int = 0, seed: int | None = None
    ) -> PlannedFrame:
        """One frame: ``pose`` is the precise (map-localised) Pose2 in the local frame, ``gps_pose`` the GPS/IMU
        pose the route is followed from (None: the precise pose)."""
        if self._inputs is None:
            raise TridentnetError("online planner: call set_destination() before step()")
        frame = self._inputs.frame(pose, pose if gps_pose is None else gps_pose)
        result = self.generator.generate(frame.semantic, frame.plan, frame.route_points, n_samples=n_samples, seed=seed)
        refined = self._refined(result, frame.semantic)
        best = result.best_xy_m if refined is None else refined.xy_ego_m
        return PlannedFrame(result, pose.to_parent(best), frame, refined)

    # ------------------------------------------------------------------ what a vehicle has (additive API)
    def set_destination_latlon(self, latitude_deg: float, longitude_deg: float, vehicle_id: str = "ego") -> None:
        """Set (or change) a vehicle's goal from a GPS destination (WGS84 degrees).

        ``vehicle_id`` "ego" is the vehicle of :meth:`step`; any other id adds (or re-targets) a vehicle planned by
        :meth:`plan_batch`, each with its own route and replanning state.
        """
        from tridentnet.data.frame_inputs import FrameInputs

        lat, lon = float(latitude_deg), float(longitude_deg)
        if not (np.isfinite(lat) and np.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise TridentnetError(f"destination ({latitude_deg}, {longitude_deg}): not a valid latitude/longitude")
        goal_xy_m = self.graph.projection.to_local(lat, lon)
        if vehicle_id == "ego":
            self.set_destination(goal_xy_m)
            return
        self._fleet()[vehicle_id] = FrameInputs(self.semantic_map, self.router, self.renderer, goal_xy_m, self.spec)

    def _fleet(self) -> dict:
        if not hasattr(self, "_vehicles"):
            self._vehicles: dict = {}
            self._last_stamp_s: dict[str, float] = {}
        return self._vehicles

    def _vehicle_inputs(self, vehicle_id: str) -> FrameInputs:
        inputs = self._inputs if vehicle_id == "ego" else self._fleet().get(vehicle_id)
        if inputs is None:
            raise TridentnetError(f"online planner: vehicle {vehicle_id!r} has no destination (set_destination_latlon)")
        return inputs

    def gps_pose(self, fix: GnssFix, fallback_yaw_rad: float) -> Pose2:
        """A GNSS fix as a pose in the world's local frame (yaw from the fix's heading, else ``fallback_yaw_rad``)."""
        xy = self.graph.projection.to_local(fix.latitude_deg, fix.longitude_deg)
        yaw = fallback_yaw_rad if not np.isfinite(fix.heading_deg) else yaw_from_heading_deg(fix.heading_deg)
        return Pose2(float(xy[0]), float(xy[1]), float(yaw))

    def plan(self, observation: VehicleObservation, n_samples: int = 0, seed: int | None = None) -> PlanStep:
        """One vehicle's planner step (see :meth:`plan_batch`)."""
        return self.plan_batch([observation], n_samples=n_samples, seed=seed)[0]

    def plan_batch(
        self, observations: Sequence[VehicleObservation], n_samples: int = 0, seed: int | None = None
    ) -> list[PlanStep]:
        """One planner step for each of several vehicles, with one model call for all of them.

        For each observation: crop the semantic map at the map-localised pose; follow (or recompute, when the GNSS
        pose is more than ``spec.reroute_distance_m`` off it) the route to the vehicle's destination from the GNSS
        pose; render the global plan; then run the model on the batch and move each trajectory into the local
        frame. A fix older than ``max_fix_age_s`` than the observation (or none) routes from the localised pose.

        Raises:
            TridentnetError: an unknown vehicle, a non-finite pose, or a stamp earlier than that vehicle's last.
        """
        if not observations:
            return []
        self._fleet()  # per-vehicle state (made on first use)
        t0 = time.perf_counter()
        frames, gps_poses, states = [], [], []
        crop_s = route_s = 0.0
        for ob in observations:
            inputs = self._vehicle_inputs(ob.vehicle_id)
            pose = ob.pose_local
            if not all(np.isfinite([pose.x, pose.y, pose.yaw, ob.stamp_s])):
                raise TridentnetError(f"vehicle {ob.vehicle_id!r} at t={ob.stamp_s}: pose or stamp is not finite")
            last = self._last_stamp_s.get(ob.vehicle_id)
            if last is not None and ob.stamp_s < last:
                raise TridentnetError(
                    f"vehicle {ob.vehicle_id!r}: stamp {ob.stamp_s:.3f} s is earlier than the last one ({last:.3f} s)"
                )
            self._last_stamp_s[ob.vehicle_id] = ob.stamp_s
            fix_ok = ob.fix is not None and not (abs(ob.stamp_s - ob.fix.stamp_s) > self.max_fix_age_s)
            gps = self.gps_pose(ob.fix, pose.yaw) if fix_ok else pose
            ta = time.perf_counter()
            plan, points, routed = inputs.plan(gps)
            tb = time.perf_counter()
            semantic = inputs.semantic(pose)
            crop_s += time.perf_counter() - tb
            route_s += tb - ta
            frames.append(Frame(semantic, plan, points, routed))
            gps_poses.append(gps)
            states.append((inputs.replanner.replanned, inputs.replanner.n_replans))
        t1 = time.perf_counter()
        results = self.generator.generate_batch(
            np.stack([f.semantic for f in frames]),
            np.stack([f.plan for f in frames]),
            np.stack([f.route_points for f in frames]),
            n_samples=n_samples,
            seed=seed,
        )
        t2 = time.perf_counter()
        steps = []
        for ob, frame, gps, (replanned, n_replans), res in zip(
            observations, frames, gps_poses, states, results, strict=True
        ):
            pose = ob.pose_local
            refined = self._refined(res, frame.semantic)
            steps.append(
                PlanStep(
                    vehicle_id=ob.vehicle_id,
                    stamp_s=ob.stamp_s,
                    result=res,
                    best_xy_local_m=pose.to_parent(res.best_xy_m if refined is None else refined.xy_ego_m),
                    modes_xy_local_m=pose.to_parent(res.modes_xy_m),
                    gps_pose_local=gps,
                    routed=frame.routed,
                    replanned=replanned,
                    n_replans=n_replans,
                    inputs=frame,
                    stage_ms={},
                    refined=refined,
                )
            )
        t3 = time.perf_counter()
        stage_ms = {
            "crop": crop_s * 1e3,
            "route_and_plan": route_s * 1e3,
            "model": (t2 - t1) * 1e3,
            "result": (t3 - t2) * 1e3,  # the refinement included, when the planner refines
            "total": (t3 - t0) * 1e3,
        }
        for s in steps:
            s.stage_ms.update(stage_ms)
        return steps

    #: A GNSS fix older (or newer) than this, relative to the observation's stamp, is not used for routing (s).
    max_fix_age_s: float = 1.0


@dataclass(frozen=True)
class GnssFix:
    """A GNSS fix as a receiver gives it.

    Attributes:
        latitude_deg, longitude_deg: WGS84 position, degrees.
        heading_deg: compass heading (degrees clockwise from north) of a dual-antenna/INS receiver; NaN when the
            receiver gives none (``sensor_msgs/NavSatFix`` has none): the localised pose's yaw is used.
        stamp_s: time of the fix, seconds (the same clock as the observations').
    """

    latitude_deg: float
    longitude_deg: float
    heading_deg: float = float("nan")
    stamp_s: float = 0.0


@dataclass(frozen=True)
class VehicleObservation:
    """What a vehicle knows at one instant.

    Attributes:
        stamp_s: time of the observation, seconds (e.g. the odometry message's header stamp).
        pose_local: the map-localised rear-axle pose in the world's local frame (x east, y north, yaw CCW from
            east), metres / radians; the semantic crop is taken here and the trajectory starts here.
        fix: the latest GNSS fix (the route is followed from it, as the dataset's plans are); None: from the pose.
        vehicle_id: which vehicle ("ego" is the one of :meth:`OnlinePlanner.step`).
    """

    stamp_s: float
    pose_local: Pose2
    fix: GnssFix | None = None
    vehicle_id: str = "ego"


@dataclass(frozen=True)
class PlanStep:
    """What :meth:`OnlinePlanner.plan_batch` returns for one vehicle.

    Attributes:
        vehicle_id, stamp_s: from the observation.
        result: the model's output (ego frame at the localised pose, metres).
        best_xy_local_m: (H, 2) the trajectory to drive in the world's local frame, metres: the most likely mode,
            refined when the planner refines (``refined``).
        modes_xy_local_m: (K, H, 2) every mode in the local frame (probabilities in ``result.mode_probs``).
        gps_pose_local: the pose the route was followed from (the fix's, or the localised pose).
        routed: whether a route to the destination was available (else the plan shows roads only).
        replanned: whether this step computed a new route; n_replans: routes computed so far for the vehicle.
        inputs: the model's inputs (crop, plan codes, route points).
        stage_ms: wall time of the batch's stages, milliseconds: "crop", "route_and_plan" (route advance or
            replan, plan render, route points), "model", "result" (the refinement included), "total".
        refined: the most likely mode's refinement (ego frame), None when the planner does not refine.
    """

    vehicle_id: str
    stamp_s: float
    result: GenerationResult
    best_xy_local_m: np.ndarray
    modes_xy_local_m: np.ndarray
    gps_pose_local: Pose2
    routed: bool
    replanned: bool
    n_replans: int
    inputs: Frame
    stage_ms: dict[str, float]
    refined: RefinedPlan | None = None
