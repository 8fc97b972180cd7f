"""The vehicle-facing planner step: GNSS fixes and a lat/lon destination in, several vehicles per model call."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2, heading_deg_from_yaw
from tridentnet.inference import GnssFix, OnlinePlanner, VehicleObservation
from tridentnet.world.format import World

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("deploy_run")]


def _drive_inputs(run, drive_id: str, n: int):
    """The first ``n`` dataset frames of a drive: (observations, dataset arrays, goal lat/lon)."""
    world = World(run.world)
    shard = run.dataset / "shards" / drive_id
    frames = np.load(shard / "frames.npz")
    proj = world.projection
    goal = proj.to_latlon(world.load_drive(drive_id).destination_xy_m)
    obs = []
    for k in range(n):
        pose = Pose2(*frames["pose_xy_m"][k], float(frames["pose_yaw_rad"][k]))
        lat, lon = proj.to_latlon(frames["gps_xy_m"][k])
        heading = heading_deg_from_yaw(float(frames["gps_yaw_rad"][k]))
        t = float(frames["t_s"][k])
        obs.append(VehicleObservation(t, pose, GnssFix(float(lat), float(lon), heading, t), vehicle_id=drive_id))
    arrays = {name: np.load(shard / f"{name}.npy", mmap_mode="r")[:n] for name in ("semantic", "plan")}
    return obs, arrays, (float(goal[0]), float(goal[1]))


def test_gnss_fixes_and_a_latlon_goal_reproduce_the_dataset_inputs(deploy_run):
    drive_id = DatasetReader(deploy_run.dataset).manifest["splits"]["test"][0]
    obs, arrays, goal = _drive_inputs(deploy_run, drive_id, 6)
    planner = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu")
    with pytest.raises(TridentnetError, match="no destination"):
        planner.plan(obs[0])
    planner.set_destination_latlon(*goal, vehicle_id=drive_id)
    for k, ob in enumerate(obs):
        step = planner.plan(ob)
        # the crop is taken at the localised pose, the plan from the fix (lat/lon → local → the dataset's GPS pose)
        np.testing.assert_array_equal(step.inputs.semantic, arrays["semantic"][k])
        assert np.mean(step.inputs.plan != arrays["plan"][k]) < 1e-3  # at most a few rounding pixels
        assert step.routed and step.stamp_s == ob.stamp_s and step.vehicle_id == drive_id
        np.testing.assert_allclose(ob.pose_local.to_body(step.best_xy_local_m), step.result.best_xy_m, atol=1e-4)
        np.testing.assert_allclose(step.modes_xy_local_m[step.result.best_mode], step.best_xy_local_m, atol=1e-9)
        assert set(step.stage_ms) == {"crop", "route_and_plan", "model", "result", "total"}
    assert planner.plan(obs[-1]).n_replans == 1  # one route for the whole stretch: no needless replanning


def test_a_batch_of_vehicles_equals_each_vehicle_alone(deploy_run):
    test_ids = DatasetReader(deploy_run.dataset).manifest["splits"]["test"]
    fleet = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu", backend="onnx")
    drives = [_drive_inputs(deploy_run, d, 4) for d in test_ids[:2]]
    singles = []
    for d, (obs, _arrays, goal) in zip(test_ids[:2], drives, strict=True):
        fleet.set_destination_latlon(*goal, vehicle_id=d)
        alone = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu", backend="onnx")
        alone.set_destination_latlon(*goal, vehicle_id=d)
        singles.append([alone.plan(ob) for ob in obs])
    for k in range(4):
        steps = fleet.plan_batch([drives[0][0][k], drives[1][0][k]])
        assert [s.vehicle_id for s in steps] == test_ids[:2]
        for s, single in zip(steps, (singles[0][k], singles[1][k]), strict=True):
            np.testing.assert_array_equal(s.inputs.plan, single.inputs.plan)
            np.testing.assert_allclose(s.best_xy_local_m, single.best_xy_local_m, atol=1e-4)
            np.testing.assert_allclose(s.result.mode_probs, single.result.mode_probs, atol=1e-5)


def test_replans_when_the_fix_leaves_the_route_and_refuses_bad_steps(deploy_run):
    drive_id = DatasetReader(deploy_run.dataset).manifest["splits"]["test"][0]
    obs, _arrays, goal = _drive_inputs(deploy_run, drive_id, 3)
    planner = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu")
    planner.set_destination_latlon(*goal)  # the "ego" vehicle
    ego = [VehicleObservation(o.stamp_s, o.pose_local, o.fix) for o in obs]
    first = planner.plan(ego[0])
    assert first.replanned and first.n_replans == 1
    assert not planner.plan(ego[1]).replanned
    # a fix 40 m to the side of the route (beyond the 15 m reroute distance) computes a new route from it
    proj = World(deploy_run.world).projection
    side = ego[2].pose_local.to_parent(np.array([0.0, 40.0]))
    lat, lon = proj.to_latlon(side)
    fix = GnssFix(float(lat), float(lon), ego[2].fix.heading_deg, ego[2].stamp_s)
    moved = VehicleObservation(ego[2].stamp_s, ego[2].pose_local, fix)
    step = planner.plan(moved)
    assert step.replanned and step.n_replans == 2
    np.testing.assert_allclose(step.gps_pose_local.xy, side, atol=1e-6)
    # a fix older than max_fix_age_s is not used: the route follows the localised pose
    stale = VehicleObservation(ego[2].stamp_s + 5.0, ego[2].pose_local, ego[2].fix)
    assert planner.plan(stale).gps_pose_local == ego[2].pose_local
    with pytest.raises(TridentnetError, match="earlier than the last"):
        planner.plan(ego[0])
    with pytest.raises(TridentnetError, match="not a valid latitude"):
        planner.set_destination_latlon(123.0, 0.0)
    with pytest.raises(TridentnetError, match="not finite"):
        planner.plan(VehicleObservation(100.0, Pose2(float("nan"), 0.0, 0.0)))


def test_a_refining_planner_drives_the_refined_mode_and_keeps_the_models_output(deploy_run):
    from tridentnet.refinement import RefineConfig, refine_plan_on_drivable

    drive_id = DatasetReader(deploy_run.dataset).manifest["splits"]["test"][0]
    obs, _arrays, goal = _drive_inputs(deploy_run, drive_id, 4)
    plain = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu")
    refining = OnlinePlanner.from_world(deploy_run.run, deploy_run.world, device="cpu", refine=RefineConfig())
    for p in (plain, refining):
        p.set_destination_latlon(*goal, vehicle_id=drive_id)
    moved = 0
    for ob in obs:
        a, b = plain.plan(ob), refining.plan(ob)
        assert a.refined is None and b.refined is not None
        np.testing.assert_allclose(b.result.best_xy_m, a.result.best_xy_m, atol=1e-5)  # the model's own output
        expected = refine_plan_on_drivable(b.result.best_xy_m, b.inputs.semantic, refining.spec).xy_ego_m
        np.testing.assert_allclose(b.best_xy_local_m, ob.pose_local.to_parent(expected), atol=1e-9)
        moved += b.refined.iterations > 0
    # the single-vehicle step refines the same way
    refining.set_destination(np.asarray(obs[0].pose_local.xy) + 100.0)
    frame = refining.step(obs[0].pose_local)
    expected = refine_plan_on_drivable(frame.result.best_xy_m, frame.inputs.semantic, refining.spec).xy_ego_m
    np.testing.assert_allclose(frame.best_xy_local_m, obs[0].pose_local.to_parent(expected), atol=1e-9)
    assert frame.refined is not None
    assert moved > 0  # some plan was moved (the tiny run grazes the kerb): the comparison checks the refinement
