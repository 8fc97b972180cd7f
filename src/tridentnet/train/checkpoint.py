"""Checkpoints: self-describing, atomic, and loadable with ``torch.load(..., weights_only=True)``.

A checkpoint is a dict of tensors and primitives only::

    format "tridentnet-checkpoint", version 1
    config        the resolved TrainConfig as nested dicts (rebuilds the model: config["model"])
    model_state   the model's state_dict
    meta          data_spec (horizon, spacing_m, image sizes and resolutions, dataset content hash),
                  input_spec (what the model reads), epoch, step, val metrics, tridentnet version
    training      (last.pt only) optimizer, scheduler, AMP scaler, RNG states, history, best metric

A run folder holds ``checkpoints/last.pt`` (end of the latest epoch) and ``checkpoints/best.pt`` (lowest
validation ADE so far).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import torch
from torch import nn

from tridentnet import __version__
from tridentnet.config import ConfigError, from_dict, to_dict
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.io import atomic_write_bytes
from tridentnet.model.cvae import TridentNet
from tridentnet.train.config import TrainConfig

FORMAT_NAME = "tridentnet-checkpoint"
FORMAT_VERSION = 1


def unwrap(model: nn.Module) -> nn.Module:
    """The bare model inside a DistributedDataParallel (or compiled) wrapper."""
    while hasattr(model, "module"):
        model = model.module
    return getattr(model, "_orig_mod", model)


def save_checkpoint(
    path: str | Path, model: nn.Module, cfg: TrainConfig, meta: dict[str, Any], training: dict[str, Any] | None = None
) -> Path:
    """Write a checkpoint atomically (serialise in memory, tmp file, fsync, rename)."""
    payload = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "config": to_dict(cfg),
        "model_state": {k: v.detach().cpu() for k, v in unwrap(model).state_dict().items()},
        "meta": {**meta, "tridentnet_version": __version__, "input_spec": cfg.model.input_spec()},
    }
    if training is not None:
        payload["training"] = training
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(path, buf.getvalue())
    return Path(path)


def checkpoint_path(path_or_run_dir: str | Path, which: str = "best") -> Path:
    """A checkpoint file, or ``RUN/checkpoints/<which>.pt`` (falling back to last.pt) for a run folder."""
    p = Path(path_or_run_dir)
    if p.is_dir():
        for cand in (p / "checkpoints" / f"{which}.pt", p / "checkpoints" / "last.pt", p / f"{which}.pt"):
            if cand.is_file():
                return cand
        raise InputFileError(p, "no checkpoint in this folder (expected checkpoints/best.pt or checkpoints/last.pt)")
    if not p.is_file():
        raise InputFileError(p, "checkpoint not found")
    return p


def read_checkpoint(path_or_run_dir: str | Path, which: str = "best") -> dict[str, Any]:
    """The raw checkpoint dict (weights_only: a checkpoint cannot run code)."""
    p = checkpoint_path(path_or_run_dir, which)
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file for the user
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise InputFileError(p, f"not a loadable checkpoint ({type(exc).__name__}: {first})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
        raise InputFileError(p, f"not a {FORMAT_NAME} file")
    if int(payload.get("version", -1)) > FORMAT_VERSION:
        raise InputFileError(p, f"checkpoint version {payload['version']} is newer than this tridentnet")
    payload["path"] = str(p)
    return payload


def load_model_state(model: nn.Module, state: Any, path: str | Path) -> None:
    """Load ``state`` into ``model``; any missing, unexpected or wrongly shaped tensor is one line naming ``path``."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputFileError(path, "checkpoint has no model_state of tensors")
    expected = model.state_dict()
    wrong = [k for k, v in state.items() if k in expected and tuple(v.shape) != tuple(expected[k].shape)]
    if wrong:
        k = wrong[0]
        raise InputFileError(
            path,
            f"tensor {k} has shape {tuple(state[k].shape)}, the model needs {tuple(expected[k].shape)} "
            f"({len(wrong)} tensor(s) do not fit the stored model arguments)",
        )
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise InputFileError(
            path,
            f"weights do not fit the stored model arguments (missing {missing[:3]}, unexpected {unexpected[:3]})",
        )


def check_resume_model(stored_config: dict[str, Any], cfg: Any, path: str | Path) -> None:
    """Refuse overrides that change the model of a run being resumed (its weights would not fit).

    Args:
        stored_config: the checkpoint's ``config`` dict.
        cfg: the resolved :class:`TrainConfig` (stored config plus overrides).
        path: the checkpoint (named in the error).
    """
    from tridentnet.config import to_dict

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
    """Rebuild the model of a checkpoint (or of a run folder: its best.pt, else last.pt), in eval mode.

    Returns:
        (model, config, meta); ``meta["data_spec"]`` says what dataset it was trained on.
    """
    payload = read_checkpoint(path_or_run_dir, which)
    try:
        cfg = from_dict(TrainConfig, payload["config"])
    except ConfigError as exc:
        raise InputFileError(payload["path"], f"stored config is invalid ({exc})") from None
    model = TridentNet(cfg.model)
    load_model_state(model, payload.get("model_state"), payload["path"])
    model.to(device).eval()
    meta = dict(payload["meta"])
    meta["path"] = payload["path"]
    return model, cfg, meta


#: data_spec keys a model depends on, by which plan encoder it uses (None: always).
_SPEC_KEYS: tuple[tuple[str, str | None], ...] = (
    ("horizon", None),
    ("spacing_m", None),
    ("semantic_size_px", None),
    ("semantic_resolution_m_per_px", None),
    ("plan_size_px", "raster"),
    ("plan_resolution_m_per_px", "raster"),
    ("route_points_rows", "route_points"),
)


def check_compatible(meta: dict[str, Any], data_spec: dict[str, Any], where: str = "dataset") -> None:
    """Refuse a checkpoint whose horizon, spacing or inputs differ from the dataset's, naming each difference.

    Args:
        meta: the checkpoint's meta (from :func:`load_checkpoint`).
        data_spec: :func:`tridentnet.train.torch_data.dataset_spec` of the dataset.
        where: how to name the dataset in the message (its path).
    """
    trained = meta.get("data_spec", {})
    plan_encoder = meta.get("input_spec", {}).get("plan_encoder", "raster")
    diffs = []
    for key, needs in _SPEC_KEYS:
        if needs is not None and needs != plan_encoder:
            continue
        a, b = trained.get(key), data_spec.get(key)
        if a is None or b is None:
            continue
        if (abs(float(a) - float(b)) > 1e-9) if isinstance(a, float) or isinstance(b, float) else a != b:
            diffs.append(f"{key} {a} (checkpoint) vs {b} ({where})")
    if diffs:
        raise TridentnetError(f"{meta.get('path', 'checkpoint')}: does not match {where}: " + "; ".join(diffs))
