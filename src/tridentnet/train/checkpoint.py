"""Checkpoints, training side: writing them atomically, and loading one with its :class:`TrainConfig`.

The format and the reading are in :mod:`tridentnet.model.checkpoint` (which inference and evaluation use);
``read_checkpoint``, ``check_compatible`` and ``checkpoint_path`` are re-exported here for the training loop.
A run folder holds ``checkpoints/last.pt`` (end of the latest epoch) and ``checkpoints/best.pt`` (lowest
validation ``ade_full_m`` so far).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch
from torch import nn

from tridentnet import __version__
from tridentnet.config import ConfigError, from_dict, to_dict
from tridentnet.errors import InputFileError
from tridentnet.input_spec import InputSpec
from tridentnet.io import atomic_write_bytes
from tridentnet.model.checkpoint import (
    FORMAT_NAME,
    FORMAT_VERSION,
    check_compatible,
    checkpoint_path,
    load_model,
    load_model_state,
    read_checkpoint,
)
from tridentnet.model.cvae import TridentNet
from tridentnet.train.config import TrainConfig

__all__ = [
    "check_compatible",
    "check_resume_model",
    "checkpoint_path",
    "load_checkpoint",
    "load_model_state",
    "read_checkpoint",
    "save_checkpoint",
    "unwrap",
]


def unwrap(model: nn.Module) -> nn.Module:
    """The bare model inside a DistributedDataParallel (or compiled) wrapper."""
    while hasattr(model, "module"):
        model = model.module
    return getattr(model, "_orig_mod", model)


def save_checkpoint(
    path: str | Path, model: nn.Module, cfg: TrainConfig, meta: dict[str, Any], training: dict[str, Any] | None = None
) -> Path:
    """Write a checkpoint atomically (serialise in memory, tmp file, fsync, rename).

    Args:
        path: the ``.pt`` file.
        model: the model (a DDP wrapper is unwrapped).
        cfg: the resolved run configuration.
        meta: at least ``"input_spec"`` (an :class:`InputSpec` or its dict) and ``"dataset"`` (horizon, spacing_m,
            content_sha256); epoch, step and validation metrics as known.
        training: the resume state (last.pt only).
    """
    spec = meta["input_spec"]
    meta = {
        **meta,
        "input_spec": spec.to_dict() if isinstance(spec, InputSpec) else InputSpec.from_dict(spec).to_dict(),
    }
    payload = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "config": to_dict(cfg),
        "model_state": {k: v.detach().cpu() for k, v in unwrap(model).state_dict().items()},
        "meta": {**meta, "tridentnet_version": __version__, "model_inputs": cfg.model.model_inputs()},
    }
    if training is not None:
        payload["training"] = training
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def check_resume_model(stored_config: dict[str, Any], cfg: TrainConfig, path: str | Path) -> None:
    """Refuse overrides that change the model of a run being resumed (its weights would not fit).

    Args:
        stored_config: the checkpoint's ``config`` dict.
        cfg: the resolved configuration (stored config plus overrides).
        path: the checkpoint (named in the error).
    """
    before, after = stored_config.get("model", {}), to_dict(cfg.model)
    changed = [k for k in after if k in before and before[k] != after[k]]
    if changed:
        k = changed[0]
        raise InputFileError(
            path,
            f"cannot resume with model.{k} changed ({before[k]!r} → {after[k]!r}): the run's weights are for the "
            "stored model; resume without changing model settings, or train a new run into another folder",
        )


def load_checkpoint(
    path_or_run_dir: str | Path, which: str = "best", device: str | torch.device = "cpu"
) -> tuple[TridentNet, TrainConfig, dict[str, Any]]:
    """Rebuild the model of a checkpoint (or of a run folder: its best.pt, else last.pt), in eval mode, with its
    typed training configuration.

    Returns:
        (model, config, meta); ``meta["input_spec"]`` and ``meta["dataset"]`` say what data it was trained on.
    """
    payload = read_checkpoint(path_or_run_dir, which)
    try:
        cfg = from_dict(TrainConfig, payload["config"])
    except ConfigError as exc:
        raise InputFileError(payload["path"], f"stored config is invalid ({exc})") from None
    loaded = load_model(path_or_run_dir, which, device, payload=payload)
    return loaded.model, cfg, loaded.meta
