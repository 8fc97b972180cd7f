"""Torch datasets over :class:`tridentnet.data.store.DatasetReader` splits (the only torch ↔ data bridge).

Batches are read whole (one memory-mapped fancy index per shard), so the DataLoader runs with
``batch_size=None`` over a sampler that yields index lists. Shuffling uses
:class:`~torch.utils.data.DistributedSampler` (also with one process): its order depends only on
(seed, epoch), which makes ``--resume`` and DDP reproducible.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset, DistributedSampler, Sampler

from tridentnet.batch import MODEL_INPUT_KEYS, SAMPLE_ID
from tridentnet.data.alternatives import ALT_VALID, ALT_XY_M, load_alternatives
from tridentnet.data.store import SAMPLE_ID_STRIDE, DatasetReader, SplitView
from tridentnet.errors import TridentnetError
from tridentnet.evaluation.route_conditions import ROUTE_HIDDEN, RouteConditions
from tridentnet.model.offroad import OFFROAD_FIELD, offroad_distance_field
from tridentnet.train.config import DataConfig


def dataset_record(reader: DatasetReader) -> dict[str, object]:
    """What a checkpoint records of its dataset besides the input spec: horizon, spacing and content hash."""
    return {
        "horizon": reader.horizon,
        "spacing_m": reader.spacing_m,
        "content_sha256": str(reader.manifest.get("content_sha256", "")),
    }


class BatchDataset(Dataset):
    """Item ``i`` of this dataset is a *batch*: ``ds[[3, 7, 1]]`` → dict of tensors for those samples.

    Args:
        view: a split of the dataset.
        indices: (N,) the split's sample indices this dataset covers.
        conditions: route dropout / shift applied to each batch (None: the samples as built).
        offroad_field_resolution_m_per_px: when set (the crops' resolution), each batch also holds
            :data:`OFFROAD_FIELD` (B, 1, F, F) float32, the distance (m) off the drivable area of each sample's crop
            (:func:`tridentnet.model.offroad.offroad_distance_field`), for the off-road loss term.
        alternatives: (xy (N_split, A, H, 2) float32, valid (N_split, A) bool) over the whole split, indexed like
            ``view``: each batch also holds :data:`ALT_XY_M` and :data:`ALT_VALID` of its samples.
    """

    def __init__(
        self,
        view: SplitView,
        indices: np.ndarray,
        conditions: RouteConditions | None = None,
        offroad_field_resolution_m_per_px: float | None = None,
        alternatives: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.view = view
        self.indices = np.asarray(indices, dtype=np.int64)
        self.conditions = conditions
        self.offroad_field_resolution_m_per_px = offroad_field_resolution_m_per_px
        self.alternatives = alternatives

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, positions: Sequence[int]) -> dict[str, torch.Tensor]:
        split_idx = self.indices[np.asarray(positions, dtype=np.int64)]
        arrays = self.view.get(split_idx)
        if self.conditions is not None:
            arrays = self.conditions.apply(arrays, arrays[SAMPLE_ID])
        out = {k: torch.from_numpy(arrays[k]) for k in MODEL_INPUT_KEYS}
        out[SAMPLE_ID] = torch.from_numpy(arrays[SAMPLE_ID])
        if ROUTE_HIDDEN in arrays:  # route dropout: the loss may leave these samples' MSE out
            out[ROUTE_HIDDEN] = torch.from_numpy(np.asarray(arrays[ROUTE_HIDDEN], dtype=np.bool_))
        if self.offroad_field_resolution_m_per_px is not None:
            out[OFFROAD_FIELD] = offroad_distance_field(arrays["semantic"], self.offroad_field_resolution_m_per_px)
        if self.alternatives is not None:
            out[ALT_XY_M] = torch.from_numpy(np.ascontiguousarray(self.alternatives[0][split_idx]))
            out[ALT_VALID] = torch.from_numpy(np.ascontiguousarray(self.alternatives[1][split_idx]))
        return out


class BalancedSampler(Sampler[int]):
    """Manoeuvre-balanced positions for one rank: each epoch ``len(labels)`` draws with replacement, position i
    with probability ∝ n(labels[i])^−α, split across ranks like :class:`DistributedSampler` (rank r takes draws
    r, r + world, …). The draws depend only on (seed, epoch): reproducible, and resumable.

    Args:
        labels: (N,) int manoeuvre label of each position.
        alpha: the balance exponent α in [0, 1] (``DataConfig.manoeuvre_balance``).
    """

    def __init__(self, labels: np.ndarray, alpha: float, seed: int, rank: int = 0, world_size: int = 1) -> None:
        labels = np.asarray(labels, dtype=np.int64)
        counts = np.bincount(labels)
        weights = counts[labels].astype(np.float64) ** -alpha
        self.probs = weights / weights.sum()
        self.seed, self.rank, self.world_size, self.epoch = seed, rank, world_size, 0
        self.num_samples = math.ceil(len(labels) / world_size)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng([self.seed, self.epoch])
        draws = rng.choice(len(self.probs), size=self.num_samples * self.world_size, p=self.probs)
        return iter(draws[self.rank :: self.world_size].tolist())

    def __len__(self) -> int:
        return self.num_samples


class ShardedBatches(Sampler[list[int]]):
    """In-order batches of the positions ``rank, rank + world, …`` (evaluation: no padding, no duplicates)."""

    def __init__(self, n: int, batch_size: int, rank: int = 0, world_size: int = 1) -> None:
        self.positions = np.arange(rank, n, world_size)
        self.batch_size = batch_size

    def __iter__(self) -> Iterator[list[int]]:
        for s in range(0, len(self.positions), self.batch_size):
            yield self.positions[s : s + self.batch_size].tolist()

    def __len__(self) -> int:
        return math.ceil(len(self.positions) / self.batch_size)


def train_val_datasets(
    reader: DatasetReader, cfg: DataConfig, seed: int = 0, offroad_field: bool = False
) -> tuple[BatchDataset, BatchDataset]:
    """The training and validation datasets of a run (held-out drives or the test split, see DataConfig); the
    training one applies the route conditions of ``cfg`` (drawn with ``seed``), validation sees the samples as
    built. With ``offroad_field`` both batch the crops' off-road distance fields too (:class:`BatchDataset`); with
    ``cfg.alternatives`` the training batches carry the alternative futures (read from the dataset's
    ``alternatives.npz``)."""
    train = reader.split("train")
    all_idx = np.arange(len(train), dtype=np.int64)
    if cfg.val_split == "test":
        val_view, val_idx, train_idx = reader.split("test"), np.arange(len(reader.split("test"))), all_idx
    else:
        drives = train.sample_ids // SAMPLE_ID_STRIDE
        unique = np.unique(drives)
        if len(unique) < 2:
            raise TridentnetError(
                f"{reader.root}: the train split has {len(unique)} drive(s), too few to hold one out for validation "
                "(rebuild the dataset from more drives; data.val_split=test would select the model on the test split)"
            )
        n_val = min(len(unique) - 1, max(1, round(cfg.val_fraction * len(unique))))
        val_drives = unique[-n_val:]
        is_val = np.isin(drives, val_drives)
        val_view, val_idx, train_idx = train, all_idx[is_val], all_idx[~is_val]
    if cfg.max_train_samples is not None:
        train_idx = train_idx[: cfg.max_train_samples]
    if cfg.max_val_samples is not None and len(val_idx) > cfg.max_val_samples:
        val_idx = val_idx[np.linspace(0, len(val_idx) - 1, cfg.max_val_samples).round().astype(np.int64)]
    if len(train_idx) == 0 or len(val_idx) == 0:
        raise TridentnetError(f"{reader.root}: no samples to train on or to validate with")
    conditions = RouteConditions(
        cfg.route_dropout_p,
        cfg.route_shift_p,
        cfg.route_shift_m,
        reader.input_spec.plan_resolution_m_per_px,
        seed,
    )
    res = reader.input_spec.semantic_resolution_m_per_px if offroad_field else None
    alternatives = load_alternatives(reader, "train") if cfg.alternatives else None
    return (
        BatchDataset(train, train_idx, conditions if conditions.active else None, res, alternatives),
        BatchDataset(val_view, val_idx, None, res),
    )


def train_loader(
    ds: BatchDataset,
    batch_size: int,
    seed: int,
    rank: int = 0,
    world_size: int = 1,
    num_workers: int = 0,
    manoeuvre_balance: float = 0.0,
) -> tuple[DataLoader, DistributedSampler | BalancedSampler]:
    """Shuffled batches (the last incomplete one dropped); call ``sampler.set_epoch(e)`` before each epoch.

    With ``manoeuvre_balance`` > 0 the epoch's samples are drawn by :class:`BalancedSampler`.
    """
    sampler: DistributedSampler | BalancedSampler
    if manoeuvre_balance > 0:
        labels = np.asarray(ds.view.manoeuvre)[ds.indices]
        sampler = BalancedSampler(labels, manoeuvre_balance, seed, rank, world_size)
    else:
        sampler = DistributedSampler(ds, num_replicas=world_size, rank=rank, shuffle=True, seed=seed)
    drop_last = len(ds) // world_size >= batch_size
    batches = BatchSampler(sampler, batch_size, drop_last=drop_last)
    loader = DataLoader(
        ds, sampler=batches, batch_size=None, num_workers=num_workers, persistent_workers=num_workers > 0
    )
    return loader, sampler


def eval_loader(
    ds: BatchDataset, batch_size: int, rank: int = 0, world_size: int = 1, num_workers: int = 0
) -> DataLoader:
    """Every sample once across ranks, in order."""
    return DataLoader(
        ds, sampler=ShardedBatches(len(ds), batch_size, rank, world_size), batch_size=None, num_workers=num_workers
    )
