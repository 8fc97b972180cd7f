"""The model's arguments: one frozen dataclass that rebuilds a :class:`~tridentnet.model.cvae.TridentNet` alone.

Defaults are the fast CPU model (both image encoders at 100 × 100 class fractions); the authors' sizes are
``configs/reference.yaml`` (inputs 200 × 200, FC 7,744 → 1,024).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tridentnet.config import ConfigError
from tridentnet.scene.classes import NUM_CLASSES

#: Codes of the global-plan raster (0 background, 1 road, 2 route).
NUM_PLAN_CODES = 3


def conv_output_px(size_px: int, kernels: tuple[int, ...], stride: int) -> int:
    """Side of the feature map after the unpadded conv stack (the reference's layers use no padding)."""
    for k in kernels:
        size_px = (size_px - k) // stride + 1
    return size_px


@dataclass(frozen=True)
class ModelConfig:
    """Sizes and choices of TridentNet.

    Attributes:
        horizon: H, number of future waypoints predicted.
        num_modes: K, categories of the discrete latent z.
        semantic_size_px: side of the semantic crop the model receives (the dataset's, 400).
        semantic_input_px: side after area-averaging the one-hot classes (400 must be a multiple of it).
        plan_encoder: "raster" reads the (200, 200) plan codes; "route_points" the (50, 6) structured points;
            "none" uses the semantic crop alone.
        plan_size_px: side of the plan raster the model receives (the dataset's, 200).
        plan_input_px: side after area-averaging the plan codes.
        drop_background: leave out class 0's channel (its fraction is 1 − the others', so nothing is lost).
        conv_channels, conv_kernels, conv_stride: the image encoder stack (LeakyReLU, no padding).
        image_feature_dim: width of the FC after each image encoder's flatten.
        route_points: rows of the structured route points (50) and their hidden width.
        fusion_hidden, map_code_dim: fusion MLP [features] → fusion_hidden → map_code_dim (= h_m).
        future_hidden: BiLSTM hidden size of the recognition model (its code is 4 × future_hidden).
        decoder_hidden: GRU hidden size.
        logit_bound: prior/posterior logits are mean-centred and softly bounded to ±logit_bound (at inference;
            training may anneal toward it, ``loss.logit_bound_start``). The largest p(z) it allows tends to
            1 / (1 + (K − 1) e^(−2 · logit_bound)) (0.931 for 2.5 and K = 12) as the raw logits spread.
        sigma_min_m: floor of the per-axis standard deviation (metres); σ = softplus(·) + sigma_min_m.
        rho_max: |correlation| bound, ρ = rho_max · tanh(·).
        position_mode: "absolute" emits ego-frame points; "delta" emits steps that are summed.
        step_scale_m: the decoder's position outputs are in units of this length (training sets it to the
            dataset's waypoint spacing); in "delta" mode the decoder starts out going straight ahead one
            step_scale_m per waypoint.
    """

    horizon: int = 10
    num_modes: int = 12
    num_classes: int = NUM_CLASSES
    semantic_size_px: int = 400
    semantic_input_px: int = 100
    plan_encoder: Literal["raster", "route_points", "none"] = "raster"
    plan_size_px: int = 200
    plan_input_px: int = 100
    drop_background: bool = True
    conv_channels: tuple[int, ...] = (32, 48, 64, 64)
    conv_kernels: tuple[int, ...] = (7, 5, 3, 3)
    conv_stride: int = 2
    image_feature_dim: int = 256
    route_points_rows: int = 50
    route_points_hidden: int = 128
    fusion_hidden: int = 256
    map_code_dim: int = 128
    future_hidden: int = 32
    decoder_hidden: int = 128
    logit_bound: float = 2.5
    sigma_min_m: float = 0.2
    rho_max: float = 0.95
    position_mode: Literal["absolute", "delta"] = "delta"
    step_scale_m: float = 3.0

    def __post_init__(self) -> None:
        for name in (
            "horizon",
            "num_modes",
            "num_classes",
            "image_feature_dim",
            "fusion_hidden",
            "map_code_dim",
            "future_hidden",
            "decoder_hidden",
            "route_points_rows",
            "route_points_hidden",
            "conv_stride",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be ≥ 1, got {getattr(self, name)}")
        # num_modes 1 is allowed: the single-mode control of docs/multimodality.md (a regressor with a Gaussian)
        if len(self.conv_channels) != len(self.conv_kernels) or not self.conv_channels:
            raise ConfigError(
                f"conv_channels ({len(self.conv_channels)} layers) and conv_kernels ({len(self.conv_kernels)}) "
                "must have the same, non-zero length"
            )
        for name, size, inp in (
            ("semantic", self.semantic_size_px, self.semantic_input_px),
            ("plan", self.plan_size_px, self.plan_input_px),
        ):
            if name == "plan" and self.plan_encoder != "raster":
                continue
            if inp < 1 or size % inp:
                raise ConfigError(f"{name}_input_px: {inp} must divide {name}_size_px {size} (area averaging)")
            if conv_output_px(inp, self.conv_kernels, self.conv_stride) < 1:
                raise ConfigError(f"{name}_input_px: {inp} px is too small for the conv stack {self.conv_kernels}")
        if self.logit_bound <= 0:
            raise ConfigError(f"logit_bound: must be > 0, got {self.logit_bound}")
        if self.sigma_min_m <= 0:
            raise ConfigError(f"sigma_min_m: must be > 0 (it keeps the Gaussians proper), got {self.sigma_min_m}")
        if self.step_scale_m <= 0:
            raise ConfigError(f"step_scale_m: must be > 0, got {self.step_scale_m}")
        if not 0 < self.rho_max < 1:
            raise ConfigError(f"rho_max: must be in (0, 1), got {self.rho_max}")

    @property
    def semantic_channels(self) -> int:
        return self.num_classes - (1 if self.drop_background else 0)

    @property
    def plan_channels(self) -> int:
        return NUM_PLAN_CODES - (1 if self.drop_background else 0)

    def model_inputs(self) -> dict[str, object]:
        """What the model reads (its input shapes and plan encoder), stored in checkpoints as
        ``meta["model_inputs"]``; the data's sizes and resolutions are the :class:`~tridentnet.input_spec.InputSpec`."""
        spec: dict[str, object] = {
            "horizon": self.horizon,
            "semantic_size_px": self.semantic_size_px,
            "num_classes": self.num_classes,
            "plan_encoder": self.plan_encoder,
        }
        if self.plan_encoder == "raster":
            spec["plan_size_px"] = self.plan_size_px
        if self.plan_encoder == "route_points":
            spec["route_points_rows"] = self.route_points_rows
        return spec
