"""Checkpoints, read side: self-describing files that rebuild a :class:`TridentNet` alone.

A checkpoint (written by :func:`tridentnet.train.checkpoint.save_checkpoint`, atomically) is a dict of tensors
and primitives only, loadable with ``torch.load(..., weights_only=True)``::

    format "tridentnet-checkpoint", version 2
    config        the resolved training config as nested dicts (config["model"] rebuilds the model)
    model_state   the model's state_dict
    meta          input_spec    the InputSpec of the data it was trained on (tridentnet.input_spec), whole
                  dataset       horizon, spacing_m, content_sha256 of that dataset
                  model_inputs  what the model reads (ModelConfig.model_inputs())
                  epoch, step, val metrics, data_dir, tridentnet_version
    training      (last.pt only) optimizer, scheduler, AMP scaler, RNG states, history, best metric

Version-1 checkpoints (a flat ``meta["data_spec"]`` with the image sizes, and the model's inputs under
``meta["input_spec"]``) are converted on reading by :func:`read_checkpoint`, through
:func:`tridentnet.input_spec.input_spec_from_legacy`.

This module imports no training code: inference and evaluation load models through it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from tridentnet.config import ConfigError, from_dict
from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.input_spec import InputSpec, input_spec_from_legacy
from tridentnet.model.config import ModelConfig
from tridentnet.model.cvae import TridentNet

FORMAT_NAME = "tridentnet-checkpoint"
FORMAT_VERSION = 2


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


def _upgrade_meta_v1(meta: dict[str, Any], where: str) -> dict[str, Any]:
    """A version-1 ``meta`` in the version-2 layout (see the module doc)."""
    meta = dict(meta)
    data_spec = dict(meta.pop("data_spec", {}) or {})
    meta["model_inputs"] = meta.pop("input_spec", {}) or {}
    meta["input_spec"] = input_spec_from_legacy(data_spec, where).to_dict()
    meta["dataset"] = {k: data_spec[k] for k in ("horizon", "spacing_m", "content_sha256") if k in data_spec}
    return meta


def read_checkpoint(path_or_run_dir: str | Path, which: str = "best") -> dict[str, Any]:
    """The raw checkpoint dict (weights_only: a checkpoint cannot run code), its meta in the version-2 layout.

    Raises:
        InputFileError: not found, not loadable, not a tridentnet checkpoint, newer than this tridentnet, or its
            input spec is missing or invalid.
    """
    p = checkpoint_path(path_or_run_dir, which)
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file for the user
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise InputFileError(p, f"not a loadable checkpoint ({type(exc).__name__}: {first})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_NAME:
        raise InputFileError(p, f"not a {FORMAT_NAME} file")
    version = int(payload.get("version", -1))
    if version > FORMAT_VERSION:
        raise InputFileError(p, f"checkpoint version {payload['version']} is newer than this tridentnet")
    meta = dict(payload.get("meta", {}))
    try:
        if version < 2:
            meta = _upgrade_meta_v1(meta, str(p))
        InputSpec.from_dict(meta.get("input_spec", {}), str(p))
    except TridentnetError as exc:
        raise InputFileError(p, str(exc).removeprefix(f"{p}: ")) from None
    payload["meta"] = meta
    payload["path"] = str(p)
    return payload


@dataclass(frozen=True)
class LoadedModel:
    """A checkpoint's model, rebuilt, in eval mode.

    Attributes:
        model: the TridentNet on the requested device.
        model_config: its arguments.
        input_spec: the spec of the data it was trained on (what it must be fed).
        config: the stored run configuration, as nested dicts (``config["data"]["val_split"]``, ...).
        meta: the checkpoint's meta (version-2 layout) plus ``"path"``.
        path: the checkpoint file.
    """

    model: TridentNet
    model_config: ModelConfig
    input_spec: InputSpec
    config: dict[str, Any]
    meta: dict[str, Any]
    path: Path


def load_model_state(model: torch.nn.Module, state: Any, path: str | Path) -> None:
    """Load ``state`` into ``model``; a missing, unexpected or wrongly shaped tensor is one line naming ``path``."""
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


def load_model(
    path_or_run_dir: str | Path, which: str = "best", device: str | torch.device = "cpu", payload: dict | None = None
) -> LoadedModel:
    """Rebuild the model of a checkpoint (or of a run folder: its best.pt, else last.pt), in eval mode.

    Args:
        path_or_run_dir: a ``.pt`` file or a run folder.
        which: "best" or "last" (for a run folder).
        device: where to put the model.
        payload: an already read checkpoint (:func:`read_checkpoint`), to avoid reading it twice.

    Raises:
        InputFileError: the file is not a checkpoint, its stored model arguments are invalid, or the weights do
            not fit them.
    """
    payload = payload if payload is not None else read_checkpoint(path_or_run_dir, which)
    path = payload["path"]
    try:
        model_cfg = from_dict(ModelConfig, payload["config"]["model"])
    except (ConfigError, KeyError, TypeError) as exc:
        raise InputFileError(path, f"stored model config is invalid ({exc})") from None
    model = TridentNet(model_cfg)
    load_model_state(model, payload.get("model_state"), path)
    model.to(device).eval()
    meta = dict(payload["meta"])
    meta["path"] = path
    spec = InputSpec.from_dict(meta["input_spec"], path)
    return LoadedModel(model, model_cfg, spec, dict(payload["config"]), meta, Path(path))


#: InputSpec fields a model depends on, by which plan encoder it uses (None: always).
_SPEC_FIELDS: tuple[tuple[str, str | None], ...] = (
    ("semantic_size_px", None),
    ("semantic_resolution_m_per_px", None),
    ("semantic_ego_pixel_uv", None),
    ("plan_size_px", "raster"),
    ("plan_resolution_m_per_px", "raster"),
    ("plan_ego_pixel_uv", "raster"),
    ("route_points_each", "route_points"),
    ("route_points_spacing_m", "route_points"),
)


def check_compatible(
    meta: dict[str, Any], horizon: int, spacing_m: float, input_spec: InputSpec, where: str = "dataset"
) -> None:
    """Refuse a checkpoint whose horizon, spacing or inputs differ from a dataset's, naming each difference.

    Args:
        meta: the checkpoint's meta (version-2 layout: :func:`read_checkpoint` / :func:`load_model`).
        horizon: H of the dataset.
        spacing_m: S of the dataset, metres.
        input_spec: the dataset's input spec.
        where: how to name the dataset in the message (its path).

    Raises:
        TridentnetError: one line listing every difference.
    """
    trained_spec = InputSpec.from_dict(meta["input_spec"], str(meta.get("path", "checkpoint")))
    dataset = meta.get("dataset", {})
    plan_encoder = meta.get("model_inputs", {}).get("plan_encoder", "raster")
    diffs = []
    for key, value in (("horizon", horizon), ("spacing_m", spacing_m)):
        trained = dataset.get(key)
        if trained is not None and abs(float(trained) - float(value)) > 1e-9:
            diffs.append(f"{key} {trained} (checkpoint) vs {value} ({where})")
    for key, needs in _SPEC_FIELDS:
        if needs is not None and needs != plan_encoder:
            continue
        a, b = getattr(trained_spec, key), getattr(input_spec, key)
        if (abs(a - b) > 1e-9) if isinstance(a, float) else a != b:
            diffs.append(f"{key} {a} (checkpoint) vs {b} ({where})")
    if diffs:
        raise TridentnetError(f"{meta.get('path', 'checkpoint')}: does not match {where}: " + "; ".join(diffs))
