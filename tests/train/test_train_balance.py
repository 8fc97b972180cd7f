"""Manoeuvre-balanced sampling: shares in closed form, reproducible per (seed, epoch), sharded across ranks."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.config import ConfigError
from tridentnet.train.config import DataConfig
from tridentnet.train.torch_data import BalancedSampler

LABELS = np.array([0] * 900 + [3] * 100)  # 90 % straight, 10 % U-turns


@pytest.mark.parametrize(("alpha", "u_turn_share"), [(0.0, 0.1), (0.5, 0.25), (1.0, 0.5)])
def test_shares_follow_the_counts_power(alpha, u_turn_share):
    # share of manoeuvre m ∝ n(m)^(1 − α): 100^(1−α) / (900^(1−α) + 100^(1−α)); α = 0.5 → 10 / (30 + 10)
    sampler = BalancedSampler(LABELS, alpha, seed=0)
    draws = np.concatenate([list(iter(sampler)) for sampler.epoch in range(20)])
    assert len(sampler) == len(LABELS)
    assert (LABELS[draws] == 3).mean() == pytest.approx(u_turn_share, abs=0.01)


def test_reproducible_per_epoch_and_sharded():
    a, b = BalancedSampler(LABELS, 0.5, seed=7), BalancedSampler(LABELS, 0.5, seed=7)
    a.set_epoch(3)
    b.set_epoch(3)
    assert list(a) == list(b)
    b.set_epoch(4)
    assert list(a) != list(b)
    ranks = [BalancedSampler(LABELS, 0.5, seed=7, rank=r, world_size=2) for r in range(2)]
    for r in ranks:
        r.set_epoch(3)
    merged = np.empty(len(LABELS), dtype=np.int64)
    merged[0::2], merged[1::2] = list(ranks[0]), list(ranks[1])
    assert merged.tolist() == list(a)  # the ranks split one draw between them


def test_balance_out_of_range_is_refused():
    with pytest.raises(ConfigError, match="manoeuvre_balance"):
        DataConfig(manoeuvre_balance=1.5)
