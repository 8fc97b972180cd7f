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

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from tridentnet.errors import TridentnetError
from tridentnet.model.cvae import TridentNet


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
        device: "auto" (CUDA when present), "cpu", "cuda", ...
        threads: torch CPU threads (0 = leave as is).
    """

    def __init__(self, model: TridentNet, device: str = "auto", threads: int = 0, meta: dict | None = None) -> None:
        from tridentnet.train.distributed import pick_device

        self.device = pick_device(device)
        if threads:
            torch.set_num_threads(threads)
        self.model = model.to(self.device, memory_format=torch.channels_last).eval()
        self.cfg = model.cfg
        self.meta = meta or {}

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "auto", threads: int = 0) -> TrajectoryGenerator:
        """Load a checkpoint file or a run folder (its best.pt); see ``tridentnet.train.checkpoint.load_checkpoint``."""
        from tridentnet.train.checkpoint import load_checkpoint

        model, _, meta = load_checkpoint(path)
        return cls(model, device=device, threads=threads, meta=meta)

    @property
    def horizon(self) -> int:
        return self.cfg.horizon

    def _check(self, name: str, arr: np.ndarray | None, shape: tuple[int, ...], dtype) -> np.ndarray:
        if arr is None:
            raise TridentnetError(f"{name}: required by this model ({self.cfg.plan_encoder} plan encoder)")
        a = np.asarray(arr)
        if a.shape != shape:
            raise TridentnetError(f"{name}: expected shape {shape}, got {a.shape}")
        return np.ascontiguousarray(a, dtype=dtype)

    @torch.inference_mode()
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
            semantic_crop_ids: (400, 400) uint8 class ids, heading-up, 0.2 m/px.
            plan_codes: (200, 200) uint8 codes 0/1/2 (needed by the raster plan encoder).
            route_points: (50, 6) float32 (needed by the route-points encoder).
            n_samples: samples drawn from the mixture (0 for none).
            seed: seeds the sampling (None: torch's global RNG).
        """
        c = self.cfg
        sem = self._check("semantic_crop_ids", semantic_crop_ids, (c.semantic_size_px,) * 2, np.uint8)
        batch = {"semantic": torch.from_numpy(sem)[None].to(self.device)}
        if c.plan_encoder == "raster":
            plan = self._check("plan_codes", plan_codes, (c.plan_size_px,) * 2, np.uint8)
            batch["plan"] = torch.from_numpy(plan)[None].to(self.device)
        elif c.plan_encoder == "route_points":
            rp = self._check("route_points", route_points, (c.route_points_rows, 6), np.float32)
            batch["route_points"] = torch.from_numpy(rp)[None].to(self.device)
        out = self.model.predict(batch)
        probs = out["mode_probs"][0]
        gen = torch.Generator(device=self.device).manual_seed(seed) if seed is not None else None
        samples = torch.zeros(0, c.horizon, 2, device=self.device)
        modes = torch.zeros(0, dtype=torch.int64, device=self.device)
        if n_samples > 0:
            modes = torch.multinomial(probs, n_samples, replacement=True, generator=gen)
            mu, cov = out["modes_xy"][0, modes], out["modes_cov"][0, modes]  # (n, H, 2), (n, H, 2, 2)
            noise = torch.randn(mu.shape, generator=gen, device=self.device, dtype=mu.dtype)
            samples = mu + (torch.linalg.cholesky(cov) @ noise.unsqueeze(-1)).squeeze(-1)
        np_ = lambda t: t.detach().float().cpu().numpy()  # noqa: E731
        return GenerationResult(
            best_xy_m=np_(out["best_xy"][0]),
            best_cov_m2=np_(out["best_cov"][0]),
            best_mode=int(out["best_mode"][0]),
            modes_xy_m=np_(out["modes_xy"][0]),
            modes_cov_m2=np_(out["modes_cov"][0]),
            mode_probs=np_(probs),
            samples_xy_m=np_(samples),
            samples_mode=modes.cpu().numpy(),
        )


@dataclass(frozen=True)
class PlannedFrame:
    """What :meth:`OnlinePlanner.step` returns for one frame.

    Attributes:
        result: the model's output (ego frame at the precise pose, metres).
        best_xy_local_m: (H, 2) the most likely trajectory in the world's local frame, metres.
        inputs: the model's inputs for this frame (crop, plan codes, route points).
    """

    result: GenerationResult
    best_xy_local_m: np.ndarray
    inputs: object


class OnlinePlanner:
    """A world's maps and a trained model: poses in, trajectories out, frame by frame.

    Each :meth:`step` crops the semantic map at the precise pose, keeps the OSM route to the destination up to
    date from the GPS pose, renders the global plan and runs the model — the same per-frame inputs as the dataset
    builder (:class:`tridentnet.data.frame_inputs.FrameInputs`), at the sizes the checkpoint was trained with.

    >>> planner = OnlinePlanner.from_world("demo/run", "demo/world")
    >>> planner.set_destination(goal_xy_local_m)
    >>> frame = planner.step(Pose2(x, y, yaw), gps_pose=Pose2(gx, gy, gyaw))
    >>> frame.best_xy_local_m        # (H, 2) where to drive, local metres
    """

    def __init__(self, generator: TrajectoryGenerator, semantic_map, osm_path: str | Path, projection) -> None:
        from tridentnet.data.frame_inputs import InputSpec
        from tridentnet.globalplan import GlobalPlanRenderer, Router, load_road_graph

        spec = generator.meta.get("data_spec", {})
        self.spec = InputSpec(
            semantic_size_px=int(spec.get("semantic_size_px", 400)),
            semantic_resolution_m_per_px=float(spec.get("semantic_resolution_m_per_px", 0.2)),
            plan_size_px=int(spec.get("plan_size_px", 200)),
            plan_resolution_m_per_px=float(spec.get("plan_resolution_m_per_px", 0.5)),
            route_points_each=int(spec.get("route_points_rows", 50)) // 2,
        )
        self.generator = generator
        self.semantic_map = semantic_map
        self.graph = load_road_graph(osm_path, projection=projection)
        self.router = Router(self.graph)
        self.renderer = GlobalPlanRenderer(
            self.graph, size_px=self.spec.plan_size_px, resolution_m_per_px=self.spec.plan_resolution_m_per_px
        )
        self._inputs = None

    @classmethod
    def from_world(cls, checkpoint: str | Path, world_dir: str | Path, device: str = "auto") -> OnlinePlanner:
        """Load a run folder or checkpoint and a tridentnet world folder (its semantic map and roads.osm)."""
        from tridentnet.world.format import World

        world = World(world_dir)
        gen = TrajectoryGenerator.from_checkpoint(checkpoint, device=device)
        return cls(gen, world.semantic_map, world.osm_path, world.projection)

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

    def step(self, pose, gps_pose=None, n_samples: int = 0, seed: int | None = None) -> PlannedFrame:
        """One frame: ``pose`` is the precise (map-localised) Pose2 in the local frame, ``gps_pose`` the GPS/IMU
        pose the route is followed from (None: the precise pose)."""
        if self._inputs is None:
            raise TridentnetError("online planner: call set_destination() before step()")
        frame = self._inputs.frame(pose, pose if gps_pose is None else gps_pose)
        result = self.generator.generate(frame.semantic, frame.plan, frame.route_points, n_samples=n_samples, seed=seed)
        return PlannedFrame(result, pose.to_parent(result.best_xy_m), frame)
