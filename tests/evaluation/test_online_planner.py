"""The deployable online planner reproduces the dataset's inputs and the model's predictions frame by frame."""

from __future__ import annotations

import numpy as np
import pytest

from tridentnet.data.store import DatasetReader
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.inference import OnlinePlanner
from tridentnet.world.format import World

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("evaluation_tiny_run")]


def test_online_planner_matches_the_dataset_and_the_model(tiny_run):
    reader = DatasetReader(tiny_run.dataset)
    shard = sorted((tiny_run.dataset / "shards").iterdir())[0]
    drive_id = shard.name
    frames = np.load(shard / "frames.npz")
    drive = World(tiny_run.world).load_drive(drive_id)
    planner = OnlinePlanner.from_world(tiny_run.run, tiny_run.world, device="cpu")
    with pytest.raises(TridentnetError, match="set_destination"):
        planner.step(Pose2(0.0, 0.0, 0.0))
    planner.set_destination(drive.destination_xy_m)

    semantic = np.load(shard / "semantic.npy", mmap_mode="r")
    plan = np.load(shard / "plan.npy", mmap_mode="r")
    for k in range(min(5, len(frames["frame"]))):
        pose = Pose2(*frames["pose_xy_m"][k], float(frames["pose_yaw_rad"][k]))
        gps = Pose2(*frames["gps_xy_m"][k], float(frames["gps_yaw_rad"][k]))
        out = planner.step(pose, gps_pose=gps)
        np.testing.assert_array_equal(out.inputs.semantic, semantic[k])
        np.testing.assert_array_equal(out.inputs.plan, plan[k])
        # the waypoints in the local frame are the ego-frame ones moved by the precise pose
        np.testing.assert_allclose(pose.to_body(out.best_xy_local_m), out.result.best_xy_m, atol=1e-4)
        assert out.result.best_xy_m.shape == (reader.horizon, 2)
        assert abs(out.result.mode_probs.sum() - 1.0) < 1e-5
