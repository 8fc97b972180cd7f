"""The real AV2 sweeps through the pipeline: poses, ground surface, seven ring cameras."""

import numpy as np
import pytest

from tridentnet.scene.classes import ROAD
from tridentnet.sensors.av2_lidar import CityPoses, GroundHeight, map_av2_log, read_sweep
from tridentnet.sensors.build import MappingConfig

LOG = "av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
pytestmark = pytest.mark.shared


def test_sweep_pose_and_ground_surface_agree(shared_data):
    log = shared_data(LOG)
    sweep = read_sweep(sorted((log / "sensors" / "lidar").glob("*.feather"))[0])
    assert len(sweep.points_ego_m) > 90_000
    pose = CityPoses(log / "city_SE3_egovehicle.feather").at(sweep.timestamp_ns)
    ground = GroundHeight(next((log / "map").glob("*.npy")), next((log / "map").glob("*___img_Sim2_city.json")))
    # AV2's ego origin is the rear axle's centre, about 0.33 m above the road.
    assert pose.translation_m[2] - ground.at(pose.translation_m[None, :2])[0] == pytest.approx(0.33, abs=0.1)
    assert np.isnan(ground.at(np.array([[-1e6, 0.0]])))[0]


def test_real_sweeps_map_onto_the_vector_map(shared_data):
    cfg = MappingConfig()
    r = map_av2_log(shared_data(LOG), cfg)
    assert r.stats.scans == 2 and r.stats.labelled_points > 10_000
    assert np.all(np.hypot(*(r.labelled_xy_city_m - r.ego_xy_city_m[0]).T) <= cfg.max_range_m + 0.5)
    built = r.mapper.to_semantic_map().class_ids
    seen = r.mapper.counts.sum(axis=-1) > 0
    truth = r.truth.class_ids
    road = (built == ROAD) & seen, (truth == ROAD) & seen
    assert (road[0] & road[1]).sum() / (road[0] | road[1]).sum() > 0.9
