"""SE(3) transforms against closed-form rotations and the SE(2) poses they extend."""

import numpy as np
import pytest

from tridentnet.geometry.se2 import Pose2
from tridentnet.geometry.se3 import SE3


def test_quaternion_of_a_quarter_turn_about_z():
    # q = (cos 45°, 0, 0, sin 45°): x → y, y → −x.
    t = SE3.from_quaternion(np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(t.transform_points([[1.0, 0.0, 0.0]]), [[1.0, 3.0, 3.0]], atol=1e-12)
    np.testing.assert_allclose(t.quaternion_wxyz(), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    assert t.yaw_rad() == pytest.approx(np.pi / 2)


def test_compose_and_inverse_round_trip():
    rng = np.random.default_rng(0)
    a = SE3.from_euler_deg(10.0, -20.0, 130.0, [1.0, -2.0, 0.5])
    b = SE3.from_euler_deg(-5.0, 3.0, -40.0, [0.2, 0.3, 1.9])
    p = rng.normal(size=(7, 3))
    np.testing.assert_allclose(a.compose(b).transform_points(p), a.transform_points(b.transform_points(p)))
    np.testing.assert_allclose(a.inverse().transform_points(a.transform_points(p)), p, atol=1e-12)
    np.testing.assert_allclose(a.compose(a.inverse()).matrix(), np.eye(4), atol=1e-12)


def test_from_pose2_matches_the_planar_pose():
    pose = Pose2(3.0, -1.0, 0.7)
    t = SE3.from_pose2(pose, z_m=0.4)
    xy = np.array([[2.0, 1.0], [-1.0, 0.5]])
    out = t.transform_points(np.column_stack([xy, np.zeros(2)]))
    np.testing.assert_allclose(out[:, :2], pose.to_parent(xy))
    np.testing.assert_allclose(out[:, 2], 0.4)
    assert t.to_pose2().yaw == pytest.approx(0.7)


def test_bad_rotations_are_refused():
    with pytest.raises(ValueError, match="orthonormal"):
        SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="non-zero"):
        SE3.from_quaternion(0.0, 0.0, 0.0, 0.0, np.zeros(3))
