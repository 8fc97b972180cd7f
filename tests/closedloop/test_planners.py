"""Best-of-modes scoring and the simple planners on closed-form cases (no model needed)."""

from __future__ import annotations

import numpy as np

from tridentnet.closedloop.metrics import DrivableArea
from tridentnet.closedloop.planners import BestOfModesPlanner, ConstantHeadingPlanner
from tridentnet.closedloop.vehicle import VehicleState
from tridentnet.geometry.se2 import Pose2
from tridentnet.scene.classes import ROAD, SIDEWALK
from tridentnet.scene.semantic_map import SemanticMap


def _straight_road() -> DrivableArea:
    """x ∈ [-20, 180) m, road for |y| ≤ 5 m, sidewalk beyond (0.2 m/px)."""
    ys = 40.0 - 0.2 * np.arange(400)
    ids = np.where(np.abs(ys) <= 5.0, ROAD, SIDEWALK).astype(np.uint8)[:, None].repeat(1000, axis=1)
    return DrivableArea.from_semantic_map(SemanticMap.north_up(ids, -20.0, 40.0, 0.2))


def test_best_of_modes_prefers_the_mode_that_stays_on_the_road_and_follows_the_route():
    s = 3.0 * np.arange(1, 11)
    on_road = np.stack([s, np.zeros(10)], -1)
    off_road = np.stack([s, 0.05 * s**2], -1)  # bends left off the 5 m half-width road
    short = np.stack([0.3 * s, np.zeros(10)], -1)  # on the road, but little progress
    modes = np.stack([off_road, short, on_road])
    route_points = np.zeros((50, 6), np.float32)
    route_points[:, 0] = 2.0 * np.arange(-25, 25)
    route_points[:, 2] = 1.0
    planner = BestOfModesPlanner(model_planner=None, drivable=_straight_road())
    scores = planner.score_modes(VehicleState.at(0.0, 0.0, 0.0, 6.0), modes, Pose2(0.0, 0.0, 0.0), route_points)
    assert scores[0] == 0.0  # off the drivable area within the 3 s rollout
    assert scores[2] > scores[1] > 0.0
    assert np.isclose(scores[2], 1.0)  # on the road, best progress, comfortable


def test_constant_heading_points_along_the_yaw():
    plan = ConstantHeadingPlanner(horizon=4, spacing_m=2.5).plan(None, Pose2(1.0, 2.0, np.pi / 2), None, 0.0)
    assert np.allclose(plan.xy_local_m, [[1.0, 4.5], [1.0, 7.0], [1.0, 9.5], [1.0, 12.0]])
