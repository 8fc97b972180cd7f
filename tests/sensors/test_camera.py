"""Pinhole projection round trips and the rendered class image against closed-form ground distances."""

import numpy as np
import pytest

from tridentnet.geometry.se2 import Pose2
from tridentnet.geometry.se3 import SE3
from tridentnet.scene.classes import ROAD, SIDEWALK, UNKNOWN, VEGETATION
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.calibration import PinholeIntrinsics, camera_pose_from_rpy
from tridentnet.sensors.camera import PinholeCamera
from tridentnet.sensors.objects import Boxes


@pytest.mark.parametrize("distortion", [(0.0, 0.0, 0.0), (-0.24, -0.21, 0.33)])
def test_projection_round_trip(distortion):
    cam = PinholeCamera(PinholeIntrinsics(320, 240, 200.0, 210.0, 161.0, 118.5, distortion))
    rng = np.random.default_rng(0)
    uv = np.column_stack([rng.uniform(10, 310, 50), rng.uniform(10, 230, 50)])
    depth = rng.uniform(1.0, 40.0, 50)
    pts = cam.back_project(uv, depth)
    np.testing.assert_allclose(pts[:, 2], depth)
    back, ok = cam.project(pts)
    assert ok.all()
    np.testing.assert_allclose(back, uv, atol=1e-3 if any(distortion) else 1e-9)
    _, ok = cam.project(np.array([[0.0, 0.0, -5.0], [100.0, 0.0, 1.0]]))  # behind, far outside
    assert not ok.any()


def test_ideal_pinhole_projects_by_the_formula():
    cam = PinholeCamera(PinholeIntrinsics(640, 480, 500.0, 500.0, 319.5, 239.5))
    uv, ok = cam.project(np.array([[1.0, -0.5, 10.0]]))
    np.testing.assert_allclose(uv, [[319.5 + 50.0, 239.5 - 25.0]])
    assert ok.all()


def test_rendered_ground_boundary_lies_on_the_closed_form_row():
    # Ground north of y = 10 m is sidewalk, south of it road; the camera at (0, 0, 1.5) looks north, level.
    res = 0.05
    ids = np.full((1200, 400), ROAD, np.uint8)
    smap = SemanticMap.north_up(ids, -10.0, 50.0, res)
    ids[: int(round((50.0 - 10.0) / res)), :] = SIDEWALK  # rows above y = 10 m
    k = PinholeIntrinsics(200, 400, 300.0, 300.0, 99.5, 199.5)
    cam = PinholeCamera(k)
    world_from_vehicle = SE3.from_pose2(Pose2(0.0, 0.0, np.pi / 2))
    world_from_cam = world_from_vehicle.compose(camera_pose_from_rpy([0, 0, 0], [0.0, 0.0, 1.5]))
    img = cam.render_classes(world_from_cam, smap, max_distance_m=45.0)
    col = img[:, 100]
    # A level camera sees the ground at distance d on row v = cy + f h / d.
    v_edge = 199.5 + 300.0 * 1.5 / 10.0
    assert (col[int(np.ceil(v_edge)) + 1 :] == ROAD).all()
    v_far = 199.5 + 300.0 * 1.5 / 45.0  # rows above see ground beyond max_distance_m
    assert (col[int(np.ceil(v_far)) : int(np.floor(v_edge))] == SIDEWALK).all()
    assert (col[: int(np.floor(v_far))] == UNKNOWN).all()  # above the horizon or too far: "other"
    # A 3 m tall box 5 m ahead fills the centre columns from the ground up.
    boxes = Boxes([[0.0, 6.0]], [[2.0, 2.0, 3.0]], [0.0], [VEGETATION])
    img = cam.render_classes(world_from_cam, smap, boxes, max_distance_m=45.0)
    v_top, v_bottom = 199.5 - 300.0 * 1.5 / 5.0, 199.5 + 300.0 * 1.5 / 5.0
    assert (img[int(v_top) + 2 : int(v_bottom) - 1, 100] == VEGETATION).all()
    assert img[int(v_bottom) + 3, 100] == ROAD and img[int(v_top) - 3, 100] == UNKNOWN
