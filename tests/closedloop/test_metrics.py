"""Every closed-loop metric on named closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.closedloop import metrics as cm
from tridentnet.scene.classes import ROAD, SIDEWALK, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap


@pytest.fixture
def road_map() -> SemanticMap:
    """A 0.2 m/px north-up map, x ∈ [0, 100) m: road for |y| ≤ 5 m, sidewalk beyond; a 1 m unknown hole."""
    res = 0.2
    ys = 20.0 - res * np.arange(200)  # row centres from y = 20 down
    ids = np.where(np.abs(ys) <= 5.0, ROAD, SIDEWALK).astype(np.uint8)[:, None].repeat(500, axis=1)
    xs = res * np.arange(500)
    hole = (np.abs(ys[:, None]) <= 0.5) & (np.abs(xs[None, :] - 50.0) <= 0.5)
    ids[hole] = UNKNOWN
    return SemanticMap.north_up(ids, 0.0, 20.0, res)


def test_route_completion():
    assert cm.route_completion(40.0, 100.0, reached=False) == 0.4
    assert cm.route_completion(96.0, 100.0, reached=True) == 1.0
    assert cm.route_completion(140.0, 100.0, reached=False) == 1.0


def test_dac_tolerance_is_0p3_m_past_the_road_edge(road_map):
    da = cm.DrivableArea.from_semantic_map(road_map)
    # road edge at y = 5 m (+ half a pixel): corners 0.2 m past it comply, 0.5 m past do not
    assert not cm.corners_off_drivable(np.array([20.0, 5.1 + 0.2]), da)
    assert cm.corners_off_drivable(np.array([20.0, 5.1 + 0.5]), da)
    assert cm.corners_off_drivable(np.array([200.0, 0.0]), da)  # outside the map
    corners = np.array([[[20.0, 1.0], [20.0, -1.0]], [[30.0, 6.0], [30.0, 1.0]]])
    dac, off = cm.drivable_area_compliance(corners, da)
    assert dac == 0.0 and off.tolist() == [False, True]
    assert cm.drivable_area_compliance(corners[:1], da)[0] == 1.0


def test_unknown_holes_inside_the_road_are_drivable_but_not_without_filling(road_map):
    assert not cm.corners_off_drivable(np.array([50.0, 0.0]), cm.DrivableArea.from_semantic_map(road_map))
    assert cm.corners_off_drivable(np.array([50.0, 0.0]), cm.DrivableArea.from_semantic_map(road_map, 0.0))


def test_ddc_thresholds_on_backward_progress():
    dt = 0.1
    forward = np.arange(50) * 0.5
    assert cm.driving_direction_compliance(forward, dt) == (1.0, 0.0)
    back3 = np.concatenate([np.zeros(10), -0.3 * np.arange(1, 11), np.full(10, -3.0)])  # 3 m back in 1 s
    assert cm.driving_direction_compliance(back3, dt) == (0.5, pytest.approx(3.0))
    back7 = np.concatenate([np.zeros(10), -0.7 * np.arange(1, 11)])
    assert cm.driving_direction_compliance(back7, dt)[0] == 0.0


def test_ego_progress_and_making_progress():
    assert cm.ego_progress(50.0, 100.0) == 0.5
    assert cm.ego_progress(120.0, 100.0) == 1.0
    assert cm.ego_progress(0.0, 1.0) == 1.0  # both under the 2 m floor
    assert cm.making_progress(0.2) == 1.0 and cm.making_progress(0.19) == 0.0


def test_comfort_of_a_constant_turn_and_of_hard_braking():
    dt, n = 0.1, 100
    t = dt * np.arange(n)
    v = np.full(n, 5.0)
    yaw = 0.5 * t  # 0.5 rad/s: lateral 2.5 m/s²
    sig = cm.comfort_signals(v, yaw, dt, np.zeros(n))
    assert np.allclose(sig["yaw_rate"], 0.5) and np.allclose(sig["lat_accel"], 2.5) and np.allclose(sig["yaw_accel"], 0)
    assert cm.comfort(sig) == (1.0, 1.0)
    sig_fast = cm.comfort_signals(v, 1.2 * t, dt, np.zeros(n))  # 1.2 rad/s > 0.95
    assert cm.comfort(sig_fast) == (0.0, 0.0)
    assert cm.comfort_violation_shares(sig) == {}
    # 1.2 rad/s at 5 m/s is also 6 m/s² sideways (> 4.89)
    assert cm.comfort_violation_shares(sig_fast) == {"yaw_rate": 1.0, "lat_accel": 1.0}
    a = np.where(t < 5.0, 0.0, -5.0)  # braking harder than -4.05 half the time
    braking = cm.comfort_signals(np.maximum(10 - 5 * np.maximum(t - 5, 0), 0), np.zeros(n), dt, a)
    c, share = cm.comfort(braking)
    assert c == 0.0 and 0.4 < share < 0.5
    shares = cm.comfort_violation_shares(braking)
    assert shares["lon_accel"] == 0.5 and set(shares) <= {"lon_accel", "lon_jerk", "jerk"}


def test_composite_agent_free():
    assert cm.composite_agent_free(1, 1, 1, 1, 1) == 1.0
    assert cm.composite_agent_free(1, 0.5, 1, 0.6, 0.0) == pytest.approx(0.5 * 3.0 / 7.0)
    assert cm.composite_agent_free(0, 1, 1, 1, 1) == 0.0


def test_track_along_path_follows_an_out_and_back_path():
    path = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 4.0], [0.0, 4.0]])  # out along y=0, back along y=4
    back_x = np.arange(49.0, 0.0, -1.0)
    xy = np.stack(
        [np.concatenate([np.arange(0, 45, 1.0), back_x]), np.concatenate([np.full(45, 0.5), np.full(49, 3.5)])], -1
    )
    s, d = cm.track_along_path(xy, path, window_m=10.0)
    assert np.allclose(s[:45], np.arange(45)) and np.allclose(d, 0.5)
    assert np.allclose(s[45:], 54.0 + (50.0 - back_x))  # the return leg, not the outbound one 3 m away


def test_outside_lanes_lateral_and_routed_exit():
    lat = np.array([0.1, 0.5, 2.0, 3.0])
    assert cm.outside_route_lanes_share(lat) == 0.5
    s = np.arange(0.0, 100.0, 1.0)
    on = np.zeros(100)
    assert cm.routed_exit_rate([30.0, 60.0], s, on) == (1.0, 2)
    off_after_60 = np.where(s > 62.0, 10.0, 0.0)  # left the route at the second junction
    assert cm.routed_exit_rate([30.0, 60.0], s, off_after_60) == (0.5, 2)
    assert cm.routed_exit_rate([150.0], s, on) == (None, 0)


def test_plan_consistency_and_mode_switches():
    p0 = np.stack([np.arange(0.0, 31.0, 3.0), np.zeros(11)], -1)
    p1 = p0 + [1.0, 0.5]  # shifted: overlapping points are 0.5 m off the old plan
    assert cm.plan_consistency_m([p0, p1]) == pytest.approx(0.5)
    assert cm.plan_consistency_m([p0, p0]) == 0.0
    assert cm.plan_consistency_m([p0]) is None
    assert cm.mode_switches_per_min(np.array([0, 0, 3, 3, 1, 1]), 30.0) == 4.0


def test_lane_progress_falls_when_driving_against_the_path_and_ignores_leg_jumps():
    path = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 4.0], [0.0, 4.0]])
    fwd = np.stack([np.arange(0.0, 20.0, 1.0), np.zeros(20)], -1)
    s, _ = cm.track_along_path(fwd, path)
    assert np.allclose(cm.lane_progress_m(fwd, s, path), np.arange(20.0))
    # Driving west on the outbound leg (against it): progress falls by 1 m a step.
    back = fwd[::-1]
    s_back, _ = cm.track_along_path(back, path)
    assert np.allclose(cm.lane_progress_m(back, s_back, path), -np.arange(20.0))
    # Projections that jump to the other leg (arc length +60 m) while driving east along y = 4 count as backward
    # motion along that leg, not as a 60 m jump.
    s_jump = np.where(np.arange(20) < 10, fwd[:, 0], 104.0 - fwd[:, 0])
    lp = cm.lane_progress_m(fwd + [0.0, 2.0], s_jump, path)
    assert np.allclose(np.diff(lp)[:9], 1.0) and np.allclose(np.diff(lp)[10:], -1.0)
