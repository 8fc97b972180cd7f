"""The simulated LiDAR against closed-form ray casts."""

import numpy as np
import pytest

from tridentnet.geometry.se3 import SE3
from tridentnet.scene.classes import UNKNOWN
from tridentnet.sensors.lidar import HIT_BOX, HIT_GROUND, LidarModel, SpinningLidar
from tridentnet.sensors.objects import Boxes


def test_a_beam_hits_the_ground_at_its_closed_form_range():
    h = 1.9
    lidar = SpinningLidar(LidarModel(range_noise_m=0.0, dropout=0.0))
    t, hit, _ = lidar.ranges(SE3.from_euler_deg(0.0, 0.0, 30.0, [5.0, -2.0, h]))
    n_beams = len(lidar.model.beam_elevations_deg)
    for b, e in enumerate(lidar.model.beam_elevations_deg):
        beam = t.reshape(-1, n_beams)[:, b]
        if e < 0 and h / np.sin(np.deg2rad(-e)) <= lidar.model.max_range_m:
            np.testing.assert_allclose(beam, h / np.sin(np.deg2rad(-e)), rtol=1e-12)
            assert (hit.reshape(-1, n_beams)[:, b] == HIT_GROUND).all()
        else:
            assert np.isinf(beam).all()  # upward, level and too-shallow beams see nothing
    scan = lidar.scan(SE3.from_euler_deg(0.0, 0.0, 30.0, [5.0, -2.0, h]))
    np.testing.assert_allclose(scan.points_xyz_m[:, 2], -h, atol=1e-9)  # every return lies on the ground
    # The −15° ring lands at h / tan 15° from the sensor.
    ring = scan.points_xyz_m[scan.beam == 0]
    np.testing.assert_allclose(np.hypot(ring[:, 0], ring[:, 1]), h / np.tan(np.deg2rad(15.0)), rtol=1e-12)


def test_a_box_in_front_stops_the_level_beams():
    model = LidarModel(beam_elevations_deg=(-1.0, 1.0), azimuth_step_deg=1.0, range_noise_m=0.0, dropout=0.0)
    lidar = SpinningLidar(model)
    # A 2 m tall box whose near face is 10 m ahead of a sensor 1 m up, facing +x (azimuth 0).
    boxes = Boxes([[11.0, 0.0]], [[2.0, 4.0, 2.0]], [0.0], [UNKNOWN])
    t, hit, idx = lidar.ranges(SE3.from_euler_deg(0.0, 0.0, 0.0, [0.0, 0.0, 1.0]), boxes)
    t = t.reshape(-1, 2)
    az0 = t[0]  # azimuth 0, both beams
    np.testing.assert_allclose(az0, 10.0 / np.cos(np.deg2rad(1.0)), rtol=1e-12)
    assert (hit.reshape(-1, 2)[0] == HIT_BOX).all() and (idx.reshape(-1, 2)[0] == 0).all()
    # Azimuth 11°: tan 11° · 10 m = 1.94 m < 2 m half-width: still the box; 12°: the box's side is missed.
    np.testing.assert_allclose(t[11], 10.0 / np.cos(np.deg2rad(11.0)) / np.cos(np.deg2rad(1.0)), rtol=1e-9)
    # Behind the sensor the downward beam meets the ground at 1 / sin 1°.
    np.testing.assert_allclose(t[180, 0], 1.0 / np.sin(np.deg2rad(1.0)), rtol=1e-9)
    assert np.isinf(t[180, 1])


def test_dropout_and_range_noise_follow_the_model():
    model = LidarModel(range_noise_m=0.05, dropout=0.2)
    lidar = SpinningLidar(model)
    pose = SE3.from_euler_deg(0.0, 0.0, 0.0, [0.0, 0.0, 1.9])
    clean, _, _ = lidar.ranges(pose)
    scan = lidar.scan(pose, rng=np.random.default_rng(1))
    assert len(scan.points_xyz_m) / np.isfinite(clean).sum() == pytest.approx(0.8, abs=0.01)
    # Range error of each ground return along its ray: the −15° ring's true range is 1.9 / sin 15°.
    ring = scan.points_xyz_m[scan.beam == 0]
    err = np.linalg.norm(ring, axis=1) - 1.9 / np.sin(np.deg2rad(15.0))
    assert np.std(err) == pytest.approx(0.05, rel=0.1)
    assert abs(np.mean(err)) < 0.005
