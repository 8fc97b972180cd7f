"""Running a model over dataset samples: numpy ↔ torch adapters, batch iteration and latency timing.

The model is anything with ``predict(batch: ModelBatch) -> Prediction`` (``TridentNet.predict``; the keys, shapes,
frames and units are in :mod:`tridentnet.batch`). Images travel as uint8 class ids.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import torch

from tridentnet.batch import MODEL_INPUT_KEYS, ModelBatch, SampleBatch
from tridentnet.device import pick_device

if TYPE_CHECKING:
    from tridentnet.data.store import SplitView


def resolve_device(device: str = "auto") -> torch.device:
    """ "auto" → CUDA when present, else the CPU; otherwise the named device (an unknown or unavailable one is a
    TridentnetError, one line)."""
    return pick_device(device)


def model_device(model: object) -> torch.device:
    """The device of the model's first parameter (the CPU for a model without parameters)."""
    try:
        return next(model.parameters()).device
    except (AttributeError, StopIteration):
        return torch.device("cpu")


def batch_to_torch(batch: SampleBatch | Mapping[str, np.ndarray], device: torch.device) -> ModelBatch:
    """The model's inputs of a numpy batch as tensors on ``device`` (dtypes kept: uint8 images, float32)."""
    return {k: torch.from_numpy(np.ascontiguousarray(batch[k])).to(device) for k in MODEL_INPUT_KEYS if k in batch}


def outputs_to_numpy(outputs: Mapping[str, object]) -> dict[str, np.ndarray]:
    """Model outputs as float64 numpy arrays (tensors detached and moved to the CPU)."""
    out = {}
    for k, v in outputs.items():
        if isinstance(v, torch.Tensor):
            out[k] = v.detach().float().cpu().numpy().astype(np.float64)
        elif isinstance(v, np.ndarray):
            out[k] = v.astype(np.float64)
    return out


def supports_posterior(model: object) -> bool:
    """True if ``model.predict`` takes ``with_posterior`` (q(z|m, y) from the batch's waypoints, same pass)."""
    try:
        return "with_posterior" in inspect.signature(model.predict).parameters
    except (TypeError, ValueError):
        return False


def recognition_probs_numpy(model: object, batch: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """q(z | m, y) of the model's recognition network, (B, K), from ``model(batch)["posterior_logits"]``
    (the training forward, given the batch's "waypoints"); None if the model's forward offers no such output."""
    if not isinstance(model, torch.nn.Module) or "waypoints" not in batch:
        return None
    tb = batch_to_torch(batch, model_device(model))
    with torch.inference_mode():
        out = model(tb)
    logits = out.get("posterior_logits") if isinstance(out, Mapping) else None
    if logits is None:
        return None
    return torch.softmax(logits.float(), dim=-1).cpu().numpy().astype(np.float64)


def predict_numpy(
    model: object, batch: Mapping[str, np.ndarray], with_posterior: bool = False
) -> dict[str, np.ndarray]:
    """``model.predict`` on a numpy batch, under ``torch.inference_mode``, outputs back as float64 numpy.

    Args:
        model: has ``predict`` (TridentNet's contract).
        batch: a sample batch (numpy).
        with_posterior: also return "posterior_probs" (the model must take ``with_posterior``).
    """
    tb = batch_to_torch(batch, model_device(model))
    with torch.inference_mode():
        out = model.predict(tb, with_posterior=True) if with_posterior else model.predict(tb)
    return outputs_to_numpy(out)


def batch_indices(n: int, batch_size: int) -> list[np.ndarray]:
    """Consecutive index chunks (each (≤ batch_size,) int64) covering ``range(n)``."""
    return [np.arange(i, min(i + batch_size, n)) for i in range(0, n, batch_size)]


def time_inference_ms(model: object, split: SplitView, n_frames: int = 20, warmup: int = 3) -> dict[str, float]:
    """Latency of ``model.predict`` at batch 1 (all K modes), over ``n_frames`` frames spread over the split.

    Returns:
        {"median_ms", "p90_ms", "mean_ms", "n_frames"}; data loading and the host copy are excluded, the
        transfer to the model's device and a CUDA synchronise are included.
    """
    n = len(split)
    if n == 0:
        return {"median_ms": float("nan"), "p90_ms": float("nan"), "mean_ms": float("nan"), "n_frames": 0}
    idx = np.unique(np.linspace(0, n - 1, num=min(n, n_frames + warmup)).astype(np.int64))
    device = model_device(model)
    samples = [split.get([int(i)]) for i in idx]
    times = []
    with torch.inference_mode():
        for j, s in enumerate(samples):
            t0 = time.perf_counter()
            tb = batch_to_torch(s, device)
            model.predict(tb)
            if device.type == "cuda":
                torch.cuda.synchronize(device)
            if j >= min(warmup, len(samples) - 1):
                times.append((time.perf_counter() - t0) * 1e3)
    t = np.asarray(times)
    return {
        "median_ms": float(np.median(t)),
        "p90_ms": float(np.percentile(t, 90)),
        "mean_ms": float(t.mean()),
        "n_frames": len(t),
    }
