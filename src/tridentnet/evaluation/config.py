"""The evaluation's settings: one frozen :class:`EvalConfig`, loaded like training's (YAML file ← ``--set``).

>>> cfg = resolve_eval_config("eval.yaml", ["batch_size=64", "robustness_samples=0"])
>>> evaluate_run("runs/h10s3", "data/h10s3", cfg, out_path="metrics.json")
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tridentnet.config import ConfigError, apply_overrides, from_dict, load_yaml
from tridentnet.evaluation.baselines import DEFAULT_LANE_OFFSET_M
from tridentnet.evaluation.robustness import DEFAULT_PERTURBATIONS, Perturbation

#: the largest batch_size accepted: a batch of 400 × 400 crops this large is already about 1 GB.
MAX_BATCH_SIZE = 4096
#: the largest |lane_offset_m| accepted, metres: a lane is a few metres wide; beyond this it is not a baseline.
MAX_LANE_OFFSET_M = 10.0


@dataclass(frozen=True)
class EvalConfig:
    """How ``tridentnet evaluate`` (and :func:`~tridentnet.evaluation.runner.evaluate_model`) scores a model.

    Attributes:
        split: the dataset split to evaluate ("test" or "train").
        batch_size: samples per model call.
        device: "auto" (CUDA when present), "cpu", "cuda", "cuda:N".
        lane_offset_m: route following drives this many metres right of the OSM line.
        max_samples: evaluate at most this many samples, evenly spaced (None: all).
        robustness_samples: each perturbation runs on at most this many samples, evenly spaced (0: no robustness).
        perturbations: the robustness perturbations (calibration error, moved ego reference).
        timing_frames: frames timed at batch 1 for ``inference_ms_per_frame`` (0: not timed).
        model_name: the table's row name (None: "TridentNet-H{H}-S{S}").
        title: caption of the Markdown table (empty: the dataset, split and size).
        progress: tqdm bars on stderr.
    """

    split: str = "test"
    batch_size: int = 32
    device: str = "auto"
    lane_offset_m: float = DEFAULT_LANE_OFFSET_M
    max_samples: int | None = None
    robustness_samples: int = 1000
    perturbations: tuple[Perturbation, ...] = DEFAULT_PERTURBATIONS
    timing_frames: int = 20
    model_name: str | None = None
    title: str = ""
    progress: bool = True

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ConfigError(f"batch_size: must be ≥ 1, got {self.batch_size}")
        if self.batch_size > MAX_BATCH_SIZE:  # bounded before anything is allocated from it
            raise ConfigError(f"batch_size: must be ≤ {MAX_BATCH_SIZE}, got {self.batch_size}")
        if not abs(self.lane_offset_m) <= MAX_LANE_OFFSET_M:  # the baseline's path sizes derive from it
            raise ConfigError(
                f"lane_offset_m: must be within ±{MAX_LANE_OFFSET_M:g} m of the OSM line, got {self.lane_offset_m}"
            )
        if self.max_samples is not None and self.max_samples < 1:
            raise ConfigError(f"max_samples: must be ≥ 1 (or null for all), got {self.max_samples}")
        if self.robustness_samples < 0:
            raise ConfigError(f"robustness_samples: must be ≥ 0, got {self.robustness_samples}")
        if self.timing_frames < 0:
            raise ConfigError(f"timing_frames: must be ≥ 0, got {self.timing_frames}")
        if self.device != "auto" and self.device != "cpu" and not self.device.startswith("cuda"):
            raise ConfigError(f"device: {self.device!r} is not 'auto', 'cpu', 'cuda' or 'cuda:N'")
        names = [p.name for p in self.perturbations]
        if len(set(names)) != len(names):
            raise ConfigError(f"perturbations: names must be unique, got {names}")

    @property
    def active_perturbations(self) -> tuple[Perturbation, ...]:
        """The perturbations to run (none when ``robustness_samples`` is 0)."""
        return self.perturbations if self.robustness_samples > 0 else ()


def resolve_eval_config(config: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> EvalConfig:
    """The evaluation's configuration: defaults ← a YAML file ← ``key=value`` overrides (``--set``)."""
    cfg = from_dict(EvalConfig, {}) if config is None else load_yaml(EvalConfig, config)
    return apply_overrides(cfg, overrides)
