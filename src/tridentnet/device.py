"""Choosing the torch device: one rule for training, evaluation and inference."""

from __future__ import annotations

import torch

from tridentnet.errors import TridentnetError


def pick_device(name: str, local_rank: int = 0) -> torch.device:
    """``"auto"`` → ``cuda:LOCAL_RANK`` when CUDA is available, else the CPU; otherwise the named device.

    Args:
        name: "auto", "cpu", "cuda", "cuda:N", "mps", ...
        local_rank: the GPU index "auto" and "cuda" take (a torchrun process's LOCAL_RANK).

    Raises:
        TridentnetError: CUDA was asked for but is not available, or the name is not a device.
    """
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise TridentnetError(f"device {name!r} requested but CUDA is not available")
    if name == "cuda":
        return torch.device(f"cuda:{local_rank}")
    try:
        return torch.device(name)
    except RuntimeError:
        raise TridentnetError(f"unknown device {name!r} (use auto, cpu, cuda, cuda:N, ...)") from None
