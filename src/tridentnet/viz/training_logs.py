"""Reading a training run's curves: ``RUN/history.json`` (per epoch) and ``RUN/tensorboard/`` (per step).

``history.json`` (written by ``tridentnet.train.loop``) is a list of ``{"epoch", "step", "train": {term: value},
"val": {metric: value}}``. TensorBoard event files under the run hold the same train terms per optimiser step
(tags ``train/<term>``). Curves are keyed by tag (``train/loss``, ``val/ade``, ...) and indexed by step.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tridentnet.errors import InputFileError

Curves = dict[str, tuple[np.ndarray, np.ndarray]]


def curves_from_history(path: str | Path) -> Curves:
    """Tag → (steps, values) from a history.json; InputFileError if it is not one."""
    p = Path(path)
    try:
        history = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(p, f"unreadable training history ({exc})") from exc
    return curves_from_records(history, p)


def curves_from_records(history: object, path: str | Path = "history.json") -> Curves:
    """Tag → (steps, values) from the epoch records of a run (the list ``history.json`` holds).

    Args:
        history: a list of ``{"epoch", "step", "train": {term: value}, "val": {metric: value}}``.
        path: the file they came from, for error messages.

    Raises:
        InputFileError: ``history`` is not a list of objects.
    """
    p = Path(path)
    if not isinstance(history, list):
        raise InputFileError(p, "training history is not a list of epochs")
    acc: dict[str, tuple[list, list]] = {}
    for i, h in enumerate(history):
        if not isinstance(h, dict):
            raise InputFileError(p, f"epoch entry {i} is not an object")
        x: Any = h.get("step", h.get("epoch", i + 1))
        for part in ("train", "val"):
            for k, v in (h.get(part) or {}).items():
                if isinstance(v, (int, float)) and np.isfinite(v):
                    steps, values = acc.setdefault(f"{part}/{k}", ([], []))
                    steps.append(float(x))
                    values.append(float(v))
    return {tag: (np.asarray(s), np.asarray(v)) for tag, (s, v) in acc.items()}


def write_loss_curves(history: list[dict], path: str | Path) -> Path:
    """The run's ``loss_curves.png`` from its epoch records (the training loop calls this after every epoch).

    Args:
        history: the run's epoch records (see :func:`curves_from_records`).
        path: PNG to write (atomically).

    Returns:
        ``path``.
    """
    from tridentnet.viz.figures import plot_loss_curves

    return plot_loss_curves(curves_from_records(history, Path(path).with_name("history.json")), path)


def curves_from_tensorboard(run_dir: str | Path, prefix: str = "train/") -> Curves:
    """Tag → (steps, values) of the scalars under ``run_dir`` (recursively) whose tag starts with ``prefix``."""
    files = sorted(Path(run_dir).rglob("events.out.tfevents.*"))
    if not files:
        return {}
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc: dict[str, dict[float, float]] = {}
    for f in files:
        ea = EventAccumulator(str(f), size_guidance={"scalars": 0})
        ea.Reload()
        for tag in ea.Tags().get("scalars", []):
            if tag.startswith(prefix):
                for ev in ea.Scalars(tag):
                    acc.setdefault(tag, {})[float(ev.step)] = float(ev.value)
    out = {}
    for tag, d in acc.items():
        steps = np.array(sorted(d))
        out[tag] = (steps, np.array([d[s] for s in steps]))
    return out


def read_training_curves(run_dir: str | Path) -> Curves:
    """The run's curves: per epoch from history.json, each tag replaced by TensorBoard's per-step values where
    those are denser; {} when the run holds neither."""
    run = Path(run_dir)
    if run.is_file():
        run = run.parent.parent if run.parent.name == "checkpoints" else run.parent
    curves: Curves = {}
    hist = run / "history.json"
    if hist.is_file():
        curves.update(curves_from_history(hist))
    for tag, (steps, values) in curves_from_tensorboard(run).items():
        if tag not in curves or len(steps) > len(curves[tag][0]):
            curves[tag] = (steps, values)  # per-step logs replace per-epoch means where they are denser
    return curves
