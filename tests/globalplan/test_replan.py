"""Replanning: cheap progress along the route, a new route after leaving it."""

from __future__ import annotations

import math

import pytest

from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan import Replanner

EAST, NORTH = 0.0, math.pi / 2


def test_advance_without_replanning(town_router):
    rp = Replanner(town_router, goal_xy_m=(100.0, 150.0), max_deviation_m=10.0)
    rp.update(Pose2(20.0, 0.0, EAST))
    assert rp.n_replans == 1 and rp.replanned
    first = rp.route
    for x in range(25, 100, 5):
        route = rp.update(Pose2(float(x), 1.5, EAST))  # drifting 1.5 m off the centre line
        assert route is first and not rp.replanned
        assert rp.progress_m == pytest.approx(x - 20.0, abs=0.05)
        assert rp.deviation_m == pytest.approx(1.5, abs=0.05)
    rp.update(Pose2(101.0, 40.0, NORTH))
    assert rp.progress_m == pytest.approx(80.0 + 40.0, abs=0.05) and rp.n_replans == 1
    assert rp.remaining_m == pytest.approx(110.0, abs=0.05)


def test_leaving_the_route_replans(town_router):
    rp = Replanner(town_router, goal_xy_m=(100.0, 150.0), max_deviation_m=10.0)
    rp.update(Pose2(20.0, 0.0, EAST))
    # the vehicle went straight on past the left turn: 30 m east of the corner, off the route
    route = rp.update(Pose2(130.0, 0.0, EAST))
    assert rp.replanned and rp.n_replans == 2
    # from (130, 0) heading east: on to (200, 0), north to (200, 100), west to (100, 100), north 50 m
    assert route.length_m == pytest.approx(70.0 + 100.0 + 100.0 + 50.0, abs=0.05)
    assert rp.progress_m == pytest.approx(0.0, abs=1e-6)


def test_bad_parameters(town_router):
    with pytest.raises(TridentnetError, match="must be positive"):
        Replanner(town_router, (0.0, 0.0), max_deviation_m=0.0)
