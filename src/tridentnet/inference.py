"""The deployable API: load a trained TridentNet once, generate trajectories frame by frame.

>>> gen = TrajectoryGenerator.from_checkpoint("runs/h10s3")          # a run folder or a .pt file
>>> result = gen.generate(semantic_crop_ids, plan_codes)              # (S, S) u8, (P, P) u8 (gen.input_spec)
>>> result.best_xy_m          # (H, 2) ego metres, the most likely mode z* = argmax p(z|m)
>>> result.samples_xy_m       # (n_samples, H, 2) drawn from the full mixture p(y|m)

:class:`OnlinePlanner` goes one step further: a world's maps (semantic map + OSM roads) and a destination;
poses in, trajectories out, with the same per-frame inputs as the dataset builder.

Frames and units: ego frame (x forward, y left, rear axle), metres; images heading-up with sizes, resolutions and
ego pixels of the checkpoint's :class:`~tridentnet.input_spec.InputSpec` (the data it was trained on). Names of
the outputs follow :mod:`tridentnet.batch`. Nothing here imports training code.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from tridentnet.batch import (
    BEST_COV_M2,
    BEST_MODE,
    BEST_XY_M,
    MODE_PROBS,
    MODES_COV_M2,
    MODES_XY_M,
    ROUTE_POINT_COLUMNS,
    ModelBatch,
)
from tridentnet.device import pick_device
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.input_spec import InputSpec
from tridentnet.model.cvae import TridentNet

if TYPE_CHECKING:
    from tridentnet.data.frame_inputs import Frame, FrameInputs
    from tridentnet.geometry.projection import LocalProjection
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
        threads: torch CPU threads (0 = leave as is).
        meta: the checkpoint's meta, kept for reference.
    """

    def __init__(
        self,
        model: TridentNet,
        input_spec: InputSpec,
        device: str = "auto",
        threads: int = 0,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.device = pick_device(device)
        if threads:
            torch.set_num_threads(threads)
        self.model = model.to(self.device, memory_format=torch.channels_last).eval()
        self.cfg = model.cfg
        self.input_spec = input_spec
        self.meta = meta or {}

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "auto", threads: int = 0) -> TrajectoryGenerator:
        """Load a checkpoint file or a run folder (its best.pt); see :func:`tridentnet.model.checkpoint.load_model`."""
        from tridentnet.model.checkpoint import load_model

        loaded = load_model(path)
        return cls(loaded.model, loaded.input_spec, device=device, threads=threads, meta=loaded.meta)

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
            semantic_crop_ids: (S, S) uint8 class ids, heading-up, at ``input_spec``'s size, resolution, ego pixel.
            plan_codes: (P, P) uint8 codes 0/1/2 (needed by the raster plan encoder).
            route_points: (R, 6) float32 (needed by the route-points encoder).
            n_samples: samples drawn from the mixture (0 for none).
            seed: seeds the sampling (None: torch's global RNG).
        """
        c, spec = self.cfg, self.input_spec
        sem = self._check("semantic_crop_ids", semantic_crop_ids, (spec.semantic_size_px,) * 2, np.uint8)
        batch: ModelBatch = {"semantic": torch.from_numpy(sem)[None].to(self.device)}
        if c.plan_encoder == "raster":
            plan = self._check("plan_codes", plan_codes, (spec.plan_size_px,) * 2, np.uint8)
            batch["plan"] = torch.from_numpy(plan)[None].to(self.device)
        elif c.plan_encoder == "route_points":
            rp_shape = (spec.route_points_rows, len(ROUTE_POINT_COLUMNS))
            rp = self._check("route_points", route_points, rp_shape, np.float32)
            batch["route_points"] = torch.from_numpy(rp)[None].to(self.device)
        out = self.model.predict(batch)
        probs = out[MODE_PROBS][0]
        gen = torch.Generator(device=self.device).manual_seed(seed) if seed is not None else None
        samples = torch.zeros(0, c.horizon, 2, device=self.device)
        modes = torch.zeros(0, dtype=torch.int64, device=self.device)
        if n_samples > 0:
            modes = torch.multinomial(probs, n_samples, replacement=True, generator=gen)
            mu, cov = out[MODES_XY_M][0, modes], out[MODES_COV_M2][0, modes]  # (n, H, 2), (n, H, 2, 2)
            noise = torch.randn(mu.shape, generator=gen, device=self.device, dtype=mu.dtype)
            samples = mu + (torch.linalg.cholesky(cov) @ noise.unsqueeze(-1)).squeeze(-1)
        np_ = lambda t: t.detach().float().cpu().numpy()  # noqa: E731
        return GenerationResult(
            best_xy_m=np_(out[BEST_XY_M][0]),
            best_cov_m2=np_(out[BEST_COV_M2][0]),
            best_mode=int(out[BEST_MODE][0]),
            modes_xy_m=np_(out[MODES_XY_M][0]),
            modes_cov_m2=np_(out[MODES_COV_M2][0]),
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
    inputs: Frame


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
    """

    def __init__(
        self,
        generator: TrajectoryGenerator,
        semantic_map: SemanticMap,
        osm_path: str | Path,
        projection: LocalProjection,
    ) -> None:
        from tridentnet.data.frame_inputs import plan_renderer
        from tridentnet.globalplan import Router, load_road_graph

        self.spec = generator.input_spec
        self.generator = generator
        self.semantic_map = semantic_map
        self.graph = load_road_graph(osm_path, projection=projection)
        self.router = Router(self.graph)
        self.renderer = plan_renderer(self.graph, self.spec)
        self._inputs: FrameInputs | None = None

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

    def step(
        self, pose: Pose2, gps_pose: Pose2 | None = None, n_samples: int = 0, seed: int | None = None
    ) -> PlannedFrame:
        """One frame: ``pose`` is the precise (map-localised) Pose2 in the local frame, ``gps_pose`` the GPS/IMU
        pose the route is followed from (None: the precise pose)."""
        if self._inputs is None:
            raise TridentnetError("online planner: call set_destination() before step()")
        frame = self._inputs.frame(pose, pose if gps_pose is None else gps_pose)
        result = self.generator.generate(frame.semantic, frame.plan, frame.route_points, n_samples=n_samples, seed=seed)
        return PlannedFrame(result, pose.to_parent(result.best_xy_m), frame)
