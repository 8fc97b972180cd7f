"""Route hidden / shifted inputs: closed-form pixel moves, the draws' rates and determinism, the config
checks (the training loader: tests/train/test_train_route_conditions.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.config import ConfigError
from tridentnet.evaluation.route_conditions import ROUTE_HIDDEN, RouteConditions, hide_route, shift_route
from tridentnet.train.config import DataConfig


def _plan_and_points(b: int = 2) -> tuple[np.ndarray, np.ndarray]:
    plan = np.zeros((b, 200, 200), np.uint8)
    plan[:, 60:140, 95:106] = 1  # a road up the middle
    plan[:, 60:101, 99:102] = 2  # the route on it, from 20 m ahead to the ego pixel
    rp = np.zeros((b, 50, 6), np.float32)
    rp[:, 25:, 0] = np.arange(25) * 2.0
    rp[:, 25:, 2] = 1.0
    return plan, rp


def test_hide_route_leaves_roads_only_and_no_valid_points():
    plan, rp = _plan_and_points()
    p, r = hide_route(plan, rp)
    assert not (p == 2).any()
    assert (p == 1).sum() == (plan > 0).sum()  # the route pixels became road, nothing else changed
    assert (r == 0).all() and r.shape == rp.shape
    assert (plan == 2).any() and rp[:, 25:, 2].all()  # inputs untouched


def test_shift_route_moves_route_pixels_and_points_by_the_rounded_offset():
    plan, rp = _plan_and_points()
    off = np.array([[2.0, 0.0], [0.0, 1.2]])  # 2 m forward (4 px up); 1.2 m left → 2 px (rounded 2.4) left
    p, r = shift_route(plan, rp, off, 0.5)
    rows, cols = np.nonzero(p[0] == 2)
    assert rows.min() == 56 and rows.max() == 96 and set(cols) == {99, 100, 101}
    assert (p[0, 97:101, 99:102] == 1).all()  # the pixels it left are road again
    rows, cols = np.nonzero(p[1] == 2)
    assert set(cols) == {97, 98, 99} and rows.min() == 60
    np.testing.assert_allclose(r[0, 25:, 0], rp[0, 25:, 0] + 2.0)
    np.testing.assert_allclose(r[1, 25:, 1], 1.0)  # 2 px · 0.5 m
    np.testing.assert_array_equal(r[:, :25], rp[:, :25])  # invalid rows untouched


def test_conditions_draw_at_their_rates_and_repeat_for_the_same_batch():
    c = RouteConditions(dropout_p=0.3, shift_p=0.5, shift_m=4.0, seed=7)
    ids = np.arange(4000)
    hidden, shifted, off = c.draw(ids)
    assert abs(hidden.mean() - 0.3) < 0.03
    assert not (hidden & shifted).any() and abs(shifted.sum() / (~hidden).sum() - 0.5) < 0.04
    assert np.hypot(*off.T).max() <= 4.0 and np.hypot(*off.T).mean() == pytest.approx(8 / 3, abs=0.1)
    again = c.draw(ids)
    np.testing.assert_array_equal(again[0], hidden)
    plan, rp = _plan_and_points(64)
    out = RouteConditions(dropout_p=1.0).apply({"plan": plan, "route_points": rp, "x": 1}, np.arange(64))
    assert not (out["plan"] == 2).any() and (out["route_points"] == 0).all() and out["x"] == 1
    assert out[ROUTE_HIDDEN].dtype == np.bool_ and out[ROUTE_HIDDEN].all()
    half = c.apply({"plan": plan, "route_points": rp}, np.arange(64))
    hidden_rows = ~(half["plan"] == 2).any(axis=(1, 2))  # every test plan has route pixels: hidden ⇔ none left
    np.testing.assert_array_equal(half[ROUTE_HIDDEN], hidden_rows)
    assert not RouteConditions().active


@pytest.mark.parametrize(
    "kwargs, name",
    [({"route_dropout_p": 1.5}, "route_dropout_p"), ({"route_shift_p": -0.1}, "route_shift_p"),
     ({"route_shift_m": -1.0}, "route_shift_m")],
)  # fmt: skip
def test_data_config_refuses_bad_route_settings(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        DataConfig(**kwargs)
