"""Plan refinement on the drivable area: closed-form cases on a drawn straight road."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tridentnet.closedloop.planners import RefinedPlanner
from tridentnet.closedloop.vehicle import PACIFICA
from tridentnet.geometry.se2 import Pose2
from tridentnet.input_spec import InputSpec
from tridentnet.refinement import RefineConfig, refine_plan_on_drivable
from tridentnet.scene.classes import ROAD, SIDEWALK

SPEC = InputSpec()  # 400 px at 0.2 m/px, the ego on pixel (200, 200)
HALF_ROAD_M = 3.5


def road_crop(half_width_m: float = HALF_ROAD_M) -> np.ndarray:
    """(400, 400): road for |y| ≤ half_width_m straight along ego x, sidewalk beyond."""
    y_of_col = (200 - np.arange(400)) * 0.2
    ids = np.full((400, 400), SIDEWALK, np.uint8)
    ids[:, np.abs(y_of_col) <= half_width_m] = ROAD
    return ids


def plan(lateral_m_per_waypoint: float, horizon: int = 10) -> np.ndarray:
    """(H, 2): waypoints every 3 m ahead drifting sideways by ``lateral_m_per_waypoint`` each (ego metres)."""
    t = np.arange(1, horizon + 1)
    return np.stack([3.0 * t, lateral_m_per_waypoint * t], axis=-1)


def corner_y_m(xy: np.ndarray) -> np.ndarray:
    """(H, 4) lateral positions of the footprint corners, the heading along each chord (as the refinement's)."""
    prev = np.vstack([np.zeros((1, 2)), xy[:-1]])
    fwd = (xy - prev) / np.linalg.norm(xy - prev, axis=1, keepdims=True)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=1)
    f, r, w = PACIFICA.front_length_m, PACIFICA.rear_length_m, 0.5 * PACIFICA.width_m
    return np.stack([(xy + a * fwd + b * left)[:, 1] for a, b in [(f, w), (f, -w), (-r, -w), (-r, w)]], axis=1)


def test_a_plan_clear_of_the_edge_is_returned_unchanged():
    xy = plan(0.0)
    out = refine_plan_on_drivable(xy, road_crop(), SPEC)
    assert out.iterations == 0
    assert np.array_equal(out.xy_ego_m, xy) and not out.offsets_m.any()
    assert out.worst_corner_before_m == pytest.approx(1.15 - HALF_ROAD_M, abs=0.25)  # 2.35 m inside the edge


def test_a_plan_drifting_over_the_kerb_is_moved_back_inside_by_the_margin():
    xy = plan(-0.3)  # the last waypoint 3 m right: its right corners 0.65 m past the 3.5 m edge
    assert corner_y_m(xy).min() < -HALF_ROAD_M - 0.5
    cfg = RefineConfig()
    out = refine_plan_on_drivable(xy, road_crop(), SPEC, cfg)
    assert out.iterations > 0 and out.worst_corner_before_m > 0.5
    # every corner within the margin of the edge, up to the field's half block and the regularisers' pull
    assert out.worst_corner_after_m <= -cfg.margin_m + 0.15
    assert corner_y_m(out.xy_ego_m).min() >= -HALF_ROAD_M + cfg.margin_m - 0.25
    assert np.all(out.offsets_m >= -0.01)  # moved left, back onto the road (the smoothing rings by millimetres)
    # sideways only: each waypoint moved along its own normal, so the distances along x stay where they were
    assert np.allclose(out.xy_ego_m[:, 0], xy[:, 0] + out.offsets_m * 0.3 / np.hypot(3.0, 0.3))
    # the near waypoints, clear of the edge, move little: the plan leaves the vehicle smoothly
    assert abs(out.offsets_m[0]) < 0.2 < out.offsets_m[-1]


def test_offsets_are_capped():
    xy = plan(-1.0)  # 10 m off at the end: more than the cap can mend
    out = refine_plan_on_drivable(xy, road_crop(), SPEC, RefineConfig(max_offset_m=1.0))
    assert np.abs(out.offsets_m).max() <= 1.0 + 1e-12
    assert out.worst_corner_after_m > 0.0  # reported as still off


def test_bad_plans_and_crops_are_named():
    with pytest.raises(ValueError, match=r"\(H, 2\)"):
        refine_plan_on_drivable(np.zeros((10, 3)), road_crop(), SPEC)
    with pytest.raises(ValueError, match="finite"):
        refine_plan_on_drivable(np.full((10, 2), np.nan), road_crop(), SPEC)
    with pytest.raises(ValueError, match="input spec"):
        refine_plan_on_drivable(plan(0.0), np.zeros((200, 200), np.uint8), SPEC)


def test_the_refined_planner_executes_the_refined_z_star_in_the_local_frame():
    xy = plan(-0.3)
    frame = SimpleNamespace(result=SimpleNamespace(best_xy_m=xy), inputs=SimpleNamespace(semantic=road_crop()))
    pose = Pose2(10.0, -5.0, 0.5 * np.pi)
    modes = pose.to_parent(np.stack([xy, plan(0.1)]))

    class Model:
        online = SimpleNamespace(spec=SPEC)
        last_frame = frame

        def plan(self, *args):
            return SimpleNamespace(modes_xy_local_m=modes, mode_probs=np.array([0.7, 0.3]), mode=0)

    planner = RefinedPlanner(Model())
    out = planner.plan(None, pose, pose, 0.0)
    expected = refine_plan_on_drivable(xy, road_crop(), SPEC).xy_ego_m
    assert np.allclose(out.xy_local_m, pose.to_parent(expected))
    assert not np.allclose(out.xy_local_m, pose.to_parent(xy))
    assert out.modes_xy_local_m is modes and out.mode == 0
    assert planner.last_refined.iterations > 0
