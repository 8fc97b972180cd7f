"""One process or many: the same training command, with ``torchrun`` detected from its environment variables.

Under ``torchrun --nproc_per_node=N`` (RANK, WORLD_SIZE, LOCAL_RANK set) the process group is initialised
(NCCL on CUDA, gloo on the CPU), each rank takes one GPU (``cuda:LOCAL_RANK``), metrics are summed across
ranks and only rank 0 writes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from tridentnet.device import pick_device


@dataclass(frozen=True)
class DistContext:
    """Where this process stands: its rank among ``world_size`` processes and its device."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def init_distributed(device_name: str = "auto") -> DistContext:
    """Initialise the process group when launched by torchrun; a single-process context otherwise."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(device_name, local_rank)
    if world_size > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return DistContext(rank, world_size, local_rank, device)


def all_reduce_sum(values: dict[str, float], ctx: DistContext) -> dict[str, float]:
    """Sum each scalar across ranks (identity in one process). A key missing on some rank (e.g. a rank that saw no
    validation batch) counts as 0 there: the key sets are merged first, so every rank reduces the same vector."""
    if not ctx.distributed:
        return dict(values)
    key_sets: list[list[str] | None] = [None] * ctx.world_size
    dist.all_gather_object(key_sets, sorted(values))
    keys = sorted({k for ks in key_sets for k in (ks or [])})
    t = torch.tensor(
        [float(values.get(k, 0.0)) for k in keys],
        dtype=torch.float64,
        device=ctx.device if ctx.device.type == "cuda" else "cpu",
    )
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return {k: float(v) for k, v in zip(keys, t.tolist(), strict=True)}


def barrier(ctx: DistContext) -> None:
    if ctx.distributed:
        dist.barrier()


def shutdown(ctx: DistContext) -> None:
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()
