"""Multimodality metrics on named closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.errors import TridentnetError
from tridentnet.evaluation.multimodality import multimodality_metrics, per_sample_multimodality, rank_modes

H = 10


def _line(end_y: float) -> np.ndarray:
    """(H, 2) a trajectory 3 m per step forward, drifting linearly to lateral ``end_y`` at the last step."""
    h = np.arange(1, H + 1)
    return np.stack([3.0 * h, end_y * h / H], axis=-1)


def _case() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sample, K = 4: the ground truth goes straight; modes end 0 m (p 0.1), 5 m (p 0.6), 1 m (p 0.28) and
    20 m (p 0.02) to the left."""
    gt = _line(0.0)[None]
    modes = np.stack([_line(0.0), _line(5.0), _line(1.0), _line(20.0)])[None]
    probs = np.array([[0.1, 0.6, 0.28, 0.02]])
    return gt, modes, probs


def test_rank_modes_by_probability_with_stable_ties():
    np.testing.assert_array_equal(rank_modes(np.array([[0.2, 0.5, 0.2, 0.1]])), [[1, 0, 2, 3]])


def test_top_k_errors_closed_form():
    gt, modes, probs = _case()
    m = per_sample_multimodality(gt, modes, probs, ks=(1, 2, 3, 4))
    # k = 1: only the 5 m mode; its lateral error grows linearly: mean over h of 5h/H = 5 (H + 1) / (2H)
    assert m["min_ade_at_1_m"][0] == pytest.approx(5.0 * (H + 1) / (2 * H))
    assert m["min_fde_at_1_m"][0] == pytest.approx(5.0)
    assert m["miss_rate_at_1"][0] == 1.0
    assert m["brier_min_fde_at_1_m"][0] == pytest.approx(5.0 + 0.4**2)
    # k = 2 adds the 1 m mode (p 0.28): FDE 1, not a miss
    assert m["min_fde_at_2_m"][0] == pytest.approx(1.0)
    assert m["miss_rate_at_2"][0] == 0.0
    assert m["brier_min_fde_at_2_m"][0] == pytest.approx(1.0 + 0.72**2)
    # k = 3 adds the exact mode (p 0.1)
    assert m["min_ade_at_3_m"][0] == pytest.approx(0.0)
    assert m["brier_min_fde_at_3_m"][0] == pytest.approx(0.9**2)


def test_diversity_and_distinct_endpoints():
    gt, modes, probs = _case()
    m = per_sample_multimodality(gt, modes, probs, ks=(1,))
    # modes with p >= 0.05: ends at y = 5, 1, 0 (x equal): pairwise 4, 5, 1 -> mean 10/3
    assert m["mode_diversity_m"][0] == pytest.approx(10.0 / 3.0)
    # NMS at 2.5 m by probability: keep 5 (p .6), keep 1 (p .28; 4 m away), drop 0 (1 m from the 1 m mode)
    assert m["distinct_endpoints"][0] == 2.0
    one = per_sample_multimodality(gt, modes, np.array([[0.0, 1.0, 0.0, 0.0]]), ks=(1,))
    assert one["mode_diversity_m"][0] == 0.0 and one["distinct_endpoints"][0] == 1.0


def test_means_over_samples_and_k_beyond_modes_skipped():
    gt, modes, probs = _case()
    gt2, modes2, probs2 = np.concatenate([gt, gt]), np.concatenate([modes, modes]), np.concatenate([probs, probs])
    probs2[1] = [1.0, 0.0, 0.0, 0.0]
    m = multimodality_metrics(gt2, modes2, probs2, ks=(1, 12))
    assert m["miss_rate_at_1"] == pytest.approx(0.5)
    assert "min_ade_at_12_m" not in m


def test_shape_errors_are_one_line():
    gt, modes, probs = _case()
    with pytest.raises(TridentnetError, match="mode_probs must have shape"):
        multimodality_metrics(gt, modes, probs[:, :3])
    with pytest.raises(TridentnetError, match="modes_xy must have shape"):
        multimodality_metrics(gt, modes[:, :, :5], probs)
