"""Metrics on closed-form cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from tridentnet.errors import TridentnetError
from tridentnet.evaluation import metrics as mt
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, ROAD, SIDEWALK


def straight_gt(n: int, horizon: int, spacing: float) -> np.ndarray:
    gt = np.zeros((n, horizon, 2))
    gt[..., 0] = spacing * np.arange(1, horizon + 1)
    return gt


@pytest.mark.parametrize(("horizon", "n_half"), [(10, 4), (15, 7), (3, 1), (4, 1), (5, 2)])
def test_half_horizon_convention(horizon, n_half):
    assert mt.half_horizon(horizon) == n_half


@pytest.mark.parametrize(("horizon", "spacing"), [(10, 3.0), (15, 2.0)])
def test_ade_fde_mde_with_growing_lateral_error(horizon, spacing):
    gt = straight_gt(2, horizon, spacing)
    pred = gt.copy()
    err = np.arange(1, horizon + 1, dtype=float)  # error i metres at waypoint i
    pred[0, :, 1] += err
    pred[1, :, 1] -= 2 * err  # twice as wrong, to the other side
    ps = mt.per_sample_displacement_metrics(pred, gt)
    n_half = (horizon - 1) // 2
    np.testing.assert_allclose(ps["ade_full_m"], [(horizon + 1) / 2, horizon + 1])
    np.testing.assert_allclose(ps["ade_half_m"], [(n_half + 1) / 2, n_half + 1])
    np.testing.assert_allclose(ps["fde_m"], [horizon, 2 * horizon])
    np.testing.assert_allclose(ps["mde_m"], [horizon, 2 * horizon])
    agg = mt.aggregate(mt.per_sample_metrics(gt, pred))
    assert agg["ade_full_m"] == pytest.approx(1.5 * (horizon + 1) / 2)
    assert agg["ade_half_m"] == pytest.approx(1.5 * (n_half + 1) / 2)
    assert agg["n_samples"] == 2


def test_ade_half_uses_first_four_of_ten():
    gt = straight_gt(1, 10, 3.0)
    pred = gt.copy()
    pred[0, 4:, 0] += 100.0  # waypoints 5..10 wrong: ADE_HALF must not see them
    pred[0, :4, 0] += 0.5
    ps = mt.per_sample_displacement_metrics(pred, gt)
    assert ps["ade_half_m"][0] == pytest.approx(0.5)
    assert ps["ade_full_m"][0] == pytest.approx((4 * 0.5 + 6 * 100.0) / 10)


def test_mde_is_the_largest_error_not_the_last():
    gt = straight_gt(1, 10, 3.0)
    pred = gt.copy()
    pred[0, 3, 1] = 4.0  # 4 m off at waypoint 4, exact at the end
    ps = mt.per_sample_displacement_metrics(pred, gt)
    assert ps["mde_m"][0] == pytest.approx(4.0)
    assert ps["fde_m"][0] == pytest.approx(0.0)
    assert ps["ade_full_m"][0] == pytest.approx(0.4)


def test_min_over_modes_takes_independent_minima():
    gt = straight_gt(1, 10, 3.0)
    modes = np.repeat(gt[:, None], 3, axis=1)
    modes[0, 0, :, 1] += 1.0  # ADE 1, FDE 1
    modes[0, 1, -1, 1] += 5.0  # ADE 0.5, FDE 5
    modes[0, 2] += 10.0  # far off
    out = mt.per_sample_min_over_modes(modes, gt)
    assert out["min_ade_k_m"][0] == pytest.approx(0.5)
    assert out["min_fde_k_m"][0] == pytest.approx(1.0)


def test_single_gaussian_nll_matches_closed_form_and_scipy():
    cov = np.array([[4.0, 1.0], [1.0, 2.0]])
    r = np.array([1.0, -2.0])
    # closed form: det 7, inverse (1/7)[[2,-1],[-1,4]], r^T Σ^-1 r = 22/7
    expected = math.log(2 * math.pi) + 0.5 * math.log(7.0) + 0.5 * 22.0 / 7.0
    gt = np.zeros((1, 3, 2))
    gt[0, :, 0] = [1.0, 2.0, 3.0]
    modes = (gt - r)[:, None]  # every step's residual is r
    covs = np.broadcast_to(cov, (1, 1, 3, 2, 2))
    nll = mt.per_sample_mixture_nll(modes, covs, np.ones((1, 1)), gt)
    assert nll[0] == pytest.approx(expected, rel=1e-12)
    assert nll[0] == pytest.approx(-multivariate_normal(mean=np.zeros(2), cov=cov).logpdf(r), rel=1e-10)


def test_mixture_nll_weights_components():
    gt = np.zeros((1, 2, 2))
    near = gt.copy()
    far = gt + 3.0
    modes = np.stack([near, far], axis=1)
    covs = np.broadcast_to(np.eye(2), (1, 2, 2, 2, 2))
    p = np.array([[0.25, 0.75]])
    dens_near = 1 / (2 * math.pi)
    dens_far = math.exp(-0.5 * 18.0) / (2 * math.pi)
    expected = -math.log(0.25 * dens_near + 0.75 * dens_far)
    assert mt.per_sample_mixture_nll(modes, covs, p, gt)[0] == pytest.approx(expected, rel=1e-12)
    # a component of weight 0 is ignored
    p0 = np.array([[1.0, 0.0]])
    assert mt.per_sample_mixture_nll(modes, covs, p0, gt)[0] == pytest.approx(-math.log(dens_near))


def test_posterior_mode_probs_bayes_rule():
    gt = straight_gt(1, 4, 3.0)
    modes = np.stack([gt, gt + np.array([0.0, 1.0])], axis=1)
    covs = np.broadcast_to(np.eye(2), (1, 2, 4, 2, 2))
    prior = np.array([[0.2, 0.8]])
    post = mt.posterior_mode_probs(modes, covs, prior, gt)
    # likelihood ratio mode1/mode0 = exp(-0.5 * 1 * 4 steps) = exp(-2)
    w1 = 0.8 * math.exp(-2.0)
    np.testing.assert_allclose(post[0], [0.2 / (0.2 + w1), w1 / (0.2 + w1)], rtol=1e-12)


def test_non_positive_definite_covariance_is_refused():
    gt = np.zeros((1, 3, 2))
    covs = np.broadcast_to(np.array([[1.0, 2.0], [2.0, 1.0]]), (1, 1, 3, 2, 2))
    with pytest.raises(TridentnetError, match="positive definite"):
        mt.per_sample_mixture_nll(gt[:, None], covs, np.ones((1, 1)), gt)


def test_compliance_on_hand_made_crop():
    sem = np.full((1, 400, 400), SIDEWALK, dtype=np.uint8)
    sem[0, :, 190:211] = ROAD  # a road 21 px (4.2 m) wide, ahead and behind the ego
    sem[0, 100, 200] = LANE_MARKING
    # ego (2.0, 1.0) m → u = 200 - 1.0/0.2 = 195, v = 200 - 2.0/0.2 = 190
    sem[0, 190, 180] = CROSSWALK  # ego (2.0, 4.0): u = 180
    pts = np.array(
        [
            [
                [10.0, 0.0],  # road
                [20.0, 0.0],  # lane marking at v = 100
                [2.0, 4.0],  # crosswalk pixel
                [2.0, 4.2],  # sidewalk beside it (u = 179)
                [5.0, 2.0],  # u = 190: road's last column on the left
                [5.0, 2.2],  # u = 189: sidewalk
                [45.0, 0.0],  # v = -25: outside the crop → not compliant
                [5.0, -2.0],  # u = 210: road
            ]
        ]
    )
    assert mt.per_sample_compliance(pts, sem, 0.2)[0] == pytest.approx(5 / 8)
    ok = [mt.per_sample_compliance(pts[:, i : i + 1], sem, 0.2)[0] for i in range(8)]
    assert ok == [1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0]


def test_per_manoeuvre_breakdown_and_empty_classes():
    gt = straight_gt(4, 10, 3.0)
    pred = gt.copy()
    pred[:, :, 1] += np.array([1.0, 2.0, 3.0, 4.0])[:, None]
    ps = mt.per_sample_metrics(gt, pred)
    out = mt.per_manoeuvre(ps, np.array([0, 0, 1, 4]), ("straight", "left", "right", "u_turn", "curve"))
    assert out["straight"]["ade_full_m"] == pytest.approx(1.5)
    assert out["straight"]["n_samples"] == 2
    assert out["left"]["fde_m"] == pytest.approx(3.0)
    assert out["curve"]["mde_m"] == pytest.approx(4.0)
    assert out["u_turn"] == {**{k: None for k in mt.METRIC_KEYS}, "n_samples": 0}
    assert out["straight"]["nll"] is None and out["straight"]["compliance"] is None
    # a deterministic predictor: min over K = 1 equals its own ADE / FDE
    assert out["left"]["min_ade_k_m"] == out["left"]["ade_full_m"]


def test_bad_input_is_one_clear_error():
    gt = straight_gt(2, 10, 3.0)
    with pytest.raises(TridentnetError, match="do not match"):
        mt.per_sample_displacement_metrics(gt[:, :9], gt)
    bad = gt.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(TridentnetError, match="NaN"):
        mt.per_sample_displacement_metrics(bad, gt)
    with pytest.raises(TridentnetError, match="horizon"):
        mt.half_horizon(2)
