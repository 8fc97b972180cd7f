"""SE(2): compose/inverse round trips against the matrices, closed-form transforms, heading ↔ yaw."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.geometry.se2 import (
    Pose2,
    apply_transform,
    heading_deg_from_yaw,
    pixel_from_ego_matrix,
    wrap_angle,
    yaw_from_heading_deg,
)

POSES = [Pose2(0.0, 0.0, 0.0), Pose2(1.0, 2.0, math.pi / 2), Pose2(-35.5, 12.25, -2.9), Pose2(1e3, -4e2, 3.1)]


def _close(a: Pose2, b: Pose2, atol: float = 1e-9) -> None:
    assert a.x == pytest.approx(b.x, abs=atol) and a.y == pytest.approx(b.y, abs=atol)
    assert abs(wrap_angle(a.yaw - b.yaw)) < atol


@pytest.mark.parametrize("p", POSES)
def test_inverse_round_trips(p):
    _close(p.compose(p.inverse()), Pose2(0.0, 0.0, 0.0))
    _close(p.inverse().compose(p), Pose2(0.0, 0.0, 0.0))
    _close(p.inverse().inverse(), p)
    np.testing.assert_allclose(p.inverse_matrix(), np.linalg.inv(p.matrix()), atol=1e-9)
    np.testing.assert_allclose(p.inverse().matrix(), p.inverse_matrix(), atol=1e-9)


@pytest.mark.parametrize(("a", "b"), [(POSES[1], POSES[2]), (POSES[2], POSES[3]), (POSES[3], POSES[1])])
def test_compose_is_the_matrix_product(a, b):
    np.testing.assert_allclose(a.compose(b).matrix(), a.matrix() @ b.matrix(), atol=1e-9)
    pts = np.array([[0.0, 0.0], [1.0, -2.0], [30.0, 4.0]])
    np.testing.assert_allclose(a.compose(b).to_parent(pts), a.to_parent(b.to_parent(pts)), atol=1e-9)


def test_closed_form_points():
    p = Pose2(1.0, 2.0, math.pi / 2)  # local_from_ego: ego faces north at (1, 2)
    np.testing.assert_allclose(p.to_parent([[1.0, 0.0], [0.0, 1.0]]), [[1.0, 3.0], [0.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(p.to_body([[1.0, 3.0]]), [[1.0, 0.0]], atol=1e-12)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-100, 100, size=(50, 2))
    for q in POSES:
        np.testing.assert_allclose(q.to_body(q.to_parent(pts)), pts, atol=1e-9)


def test_pixel_from_ego_is_heading_up():
    m = pixel_from_ego_matrix(0.2, (200, 200))
    # 1 m forward → 5 px up; 1 m left → 5 px left
    np.testing.assert_allclose(
        apply_transform(m, [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), [[200, 195], [195, 200], [200, 200]]
    )
    with pytest.raises(ValueError, match="3x3"):
        apply_transform(np.eye(2), [[0.0, 0.0]])
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        apply_transform(np.eye(3), [[0.0, 0.0, 0.0]])


@pytest.mark.parametrize(
    ("heading_deg", "yaw_rad"),
    [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2), (270.0, -math.pi), (45.0, math.pi / 4)],
)
def test_heading_and_yaw(heading_deg, yaw_rad):
    assert yaw_from_heading_deg(heading_deg) == pytest.approx(yaw_rad, abs=1e-12)
    assert heading_deg_from_yaw(yaw_rad) == pytest.approx(heading_deg, abs=1e-9)


def test_heading_yaw_round_trip_and_wrap():
    headings = np.linspace(0.0, 359.9, 3600)
    back = np.array([heading_deg_from_yaw(yaw_from_heading_deg(h)) for h in headings])
    np.testing.assert_allclose(back, headings, atol=1e-9)
    assert -math.pi <= yaw_from_heading_deg(-720.0 + 1e-3) < math.pi
    np.testing.assert_allclose(wrap_angle(np.array([3 * math.pi, -3 * math.pi, 0.5])), [-math.pi, -math.pi, 0.5])
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
