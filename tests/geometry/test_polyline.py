"""Arc length along polylines: closed-form paths."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.geometry.polyline import arc_length_m, polyline_length_m


def test_right_triangle_legs():
    np.testing.assert_array_equal(arc_length_m([[0.0, 0.0], [3.0, 0.0], [3.0, 4.0], [0.0, 0.0]]), [0, 3, 7, 12])


def test_circle_converges_to_its_circumference():
    theta = np.linspace(0.0, 2 * np.pi, 20_001)
    xy = 10.0 * np.stack([np.cos(theta), np.sin(theta)], -1)
    assert polyline_length_m(xy) == pytest.approx(20 * np.pi, rel=1e-7)
    s = arc_length_m(xy)
    assert s.shape == (20_001,) and s.dtype == np.float64 and np.all(np.diff(s) > 0)


def test_degenerate_polylines():
    assert arc_length_m(np.zeros((0, 2))).shape == (0,)
    np.testing.assert_array_equal(arc_length_m([[5.0, 5.0]]), [0.0])
    np.testing.assert_array_equal(arc_length_m([[1.0, 1.0], [1.0, 1.0], [2.0, 1.0]]), [0.0, 0.0, 1.0])
    assert polyline_length_m(np.zeros((0, 2))) == 0.0 and polyline_length_m([[1.0, 2.0]]) == 0.0
