"""The training configuration: sections ``model``, ``loss``, ``data``, ``train``, ``log`` (frozen dataclasses).

Shipped presets live in ``tridentnet/configs/*.yaml`` (``default``, ``quick``, ``reference``, ``modes``); a YAML
file holds any subset of the keys, the rest take the defaults below. The run folder's ``config.yaml`` is the
resolved configuration.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

from tridentnet.config import ConfigError, apply_overrides, from_dict, load_yaml
from tridentnet.errors import TridentnetError
from tridentnet.model.config import ModelConfig
from tridentnet.model.loss import LossConfig


@dataclass(frozen=True)
class DataConfig:
    """Which samples train and validate.

    Attributes:
        val_split: "holdout" validates on the last ``val_fraction`` of the train split's drives (the test split
            stays unseen); "test" validates on the dataset's test split.
        val_fraction: share of train drives held out (at least one drive) when val_split is "holdout".
        max_train_samples: use only the first N training samples (after the holdout); None = all.
        max_val_samples: validate on at most N samples (evenly spaced); None = all.
        num_workers: DataLoader worker processes (0 = load in the training process; best on 2 cores).
        route_dropout_p: probability that a training sample's route is hidden (the roads-only plan raster, no
            valid route points; :mod:`tridentnet.evaluation.route_conditions`). Validation stays as built.
        route_shift_p: probability that a training sample's (shown) route is shifted, a stale plan.
        route_shift_m: radius of that shift, metres (uniform in a disk, ego frame).
        manoeuvre_balance: α of manoeuvre-balanced sampling: each epoch draws as many training samples as there
            are, with replacement, sample i with probability ∝ n(m_i)^−α (n(m) the training samples of
            manoeuvre m: straight, left, right, U-turn, curve), so manoeuvre m takes a share ∝ n(m)^(1−α) of
            the epoch; 0 = every sample once per epoch (shuffled), 1 = every manoeuvre equally often.
        alternatives: the training batches carry each sample's alternative futures at junctions (the paths into
            the other legal exits, :mod:`tridentnet.data.alternatives`; ``tridentnet dataset alternatives`` writes
            them beside the dataset), for ``loss.alt_wta_weight`` and ``loss.alt_prior_weight``.
    """

    val_split: Literal["holdout", "test"] = "holdout"
    val_fraction: float = 0.1
    max_train_samples: int | None = None
    max_val_samples: int | None = None
    num_workers: int = 0
    route_dropout_p: float = 0.0
    route_shift_p: float = 0.0
    route_shift_m: float = 0.0
    manoeuvre_balance: float = 0.0
    alternatives: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.manoeuvre_balance <= 1:
            raise ConfigError(f"manoeuvre_balance: must be in [0, 1], got {self.manoeuvre_balance}")
        for name in ("route_dropout_p", "route_shift_p"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"{name}: must be in [0, 1], got {getattr(self, name)}")
        if not 0 <= self.route_shift_m <= 50:
            raise ConfigError(f"route_shift_m: must be in [0, 50] metres, got {self.route_shift_m}")
        if not 0 < self.val_fraction < 1:
            raise ConfigError(f"val_fraction: must be in (0, 1), got {self.val_fraction}")
        for name in ("max_train_samples", "max_val_samples"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise ConfigError(f"{name}: must be ≥ 1 or null, got {v}")
        if self.num_workers < 0:
            raise ConfigError(f"num_workers: must be ≥ 0, got {self.num_workers}")


@dataclass(frozen=True)
class OptimConfig:
    """Optimisation and run control.

    Attributes:
        epochs: passes over the training samples.
        batch_size: samples per optimizer step per process (DDP: per rank).
        lr: peak learning rate of AdamW.
        weight_decay: AdamW decoupled weight decay.
        schedule: "onecycle" (warm-up then cosine decay to lr/1000, per step), "cosine" (per step, no
            warm-up) or "constant".
        warmup_fraction: share of the steps spent warming up (onecycle).
        grad_clip_norm: clip the global gradient norm; None = off.
        seed: seeds the weights, the shuffles and every RNG.
        device: "auto" (CUDA when present), "cpu", "cuda" or "cuda:N".
        amp: mixed precision for the image encoders (their convolutions and FCs; the rest stays float32), on
            by default: bfloat16 (float16 where CUDA lacks it) on CUDA, bfloat16 on a CPU that computes it
            natively (AVX-512 BF16 or AMX: 1.65x faster training steps on this project's 2-core machine,
            docs/model-and-training.md); float32 on other CPUs.
        threads: torch intra-op threads on the CPU; 0 = leave torch's default.
        max_steps_per_epoch: cut each epoch short (smoke tests); None = full epochs.
    """

    epochs: int = 10
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    schedule: Literal["onecycle", "cosine", "constant"] = "onecycle"
    warmup_fraction: float = 0.1
    grad_clip_norm: float | None = 5.0
    seed: int = 0
    device: str = "auto"
    amp: bool = True
    threads: int = 2
    max_steps_per_epoch: int | None = None

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ConfigError(f"epochs: must be ≥ 1, got {self.epochs}")
        if not 1 <= self.batch_size <= 65536:  # bounded: a batch is allocated from it
            raise ConfigError(f"batch_size: must be ≥ 1 and ≤ 65536, got {self.batch_size}")
        if self.lr <= 0:
            raise ConfigError(f"lr: must be > 0, got {self.lr}")
        if not 0 <= self.warmup_fraction < 1:
            raise ConfigError(f"warmup_fraction: must be in [0, 1), got {self.warmup_fraction}")
        if self.device != "auto" and self.device != "cpu" and not self.device.startswith("cuda"):
            raise ConfigError(f"device: {self.device!r} is not 'auto', 'cpu', 'cuda' or 'cuda:N'")
        if self.threads < 0:
            raise ConfigError(f"threads: must be ≥ 0, got {self.threads}")
        if not 0 <= self.seed < 2**32:
            raise ConfigError(f"seed: must be an integer in [0, 2**32), got {self.seed}")
        if self.max_steps_per_epoch is not None and self.max_steps_per_epoch < 1:
            raise ConfigError(f"max_steps_per_epoch: must be ≥ 1 or null, got {self.max_steps_per_epoch}")
        if self.grad_clip_norm is not None and self.grad_clip_norm <= 0:
            raise ConfigError(f"grad_clip_norm: must be > 0 or null, got {self.grad_clip_norm}")
        if self.weight_decay < 0:
            raise ConfigError(f"weight_decay: must be ≥ 0, got {self.weight_decay}")


@dataclass(frozen=True)
class LogConfig:
    """What a run writes besides its checkpoints.

    Attributes:
        progress: a tqdm bar with the live loss (stderr, rank 0).
        tensorboard: event files under RUN/tensorboard.
        plot: RUN/loss_curves.png after every epoch.
        every_steps: log the training terms to TensorBoard every N steps.
    """

    progress: bool = True
    tensorboard: bool = True
    plot: bool = True
    every_steps: int = 10

    def __post_init__(self) -> None:
        if self.every_steps < 1:
            raise ConfigError(f"every_steps: must be ≥ 1, got {self.every_steps}")


@dataclass(frozen=True)
class TrainConfig:
    """The whole configuration of a training run."""

    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)
    train: OptimConfig = field(default_factory=OptimConfig)
    log: LogConfig = field(default_factory=LogConfig)


def preset_path(name: str) -> Path:
    """Path of a shipped preset (``default``, ``quick``, ``reference``)."""
    p = Path(str(resources.files("tridentnet") / "configs" / f"{name}.yaml"))
    if not p.is_file():
        known = sorted(q.stem for q in p.parent.glob("*.yaml"))
        raise TridentnetError(f"no config preset {name!r} (presets: {', '.join(known)})")
    return p


def resolve_config(config: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """The configuration of a run: defaults ← a YAML file (path, or a preset name) ← ``--set`` overrides."""
    if config is None:
        cfg = from_dict(TrainConfig, {})
    else:
        p = Path(config)
        if not p.exists() and p.suffix == "" and "/" not in str(config):
            p = preset_path(str(config))
        cfg = load_yaml(TrainConfig, p)
    return apply_overrides(cfg, overrides)
