"""DAC is judged on a synthetic world's true geometry, not on its map's deliberate mapping noise."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from tridentnet.closedloop import metrics as cm
from tridentnet.closedloop.harness import SimConfig, episode_from_drive, run_episode, trim_log_to_map
from tridentnet.closedloop.planners import ExpertPlanner
from tridentnet.closedloop.vehicle import footprint_corners_local_m
from tridentnet.geometry.se2 import apply_transform
from tridentnet.world.format import World
from tridentnet.world.synth import synthesize_world


@pytest.fixture(scope="module")
def small_world(tmp_path_factory):
    return synthesize_world(tmp_path_factory.mktemp("dac") / "small", preset="small", seed=0, progress=False)


def test_noise_blobs_on_the_road_are_violations_on_the_map_but_not_on_the_true_geometry(small_world):
    world = World(small_world)
    truth, source = cm.DrivableArea.from_world(world)
    assert source.startswith("true geometry of the synthetic world (preset small, seed 0")
    noisy = cm.DrivableArea.from_semantic_map(world.semantic_map)
    assert truth.mask.shape == noisy.mask.shape
    # Points well inside the true road (≥ 1.5 m from its edge) that the noisy map puts ≥ 0.6 m from any drivable
    # pixel: a blob of sidewalk / vegetation / unknown painted on the road.
    res = truth.resolution_m_per_px
    inside = cv2.distanceTransform(truth.mask.view(np.uint8), cv2.DIST_L2, 5) * res >= 1.5
    off_map = cv2.distanceTransform((~noisy.mask).view(np.uint8), cv2.DIST_L2, 5) * res >= 0.6
    v, u = np.nonzero(inside & off_map)
    assert len(u) > 0, "the small world's map has no blob on the road"
    pts = apply_transform(np.linalg.inv(truth.pixel_from_local), np.stack([u, v], -1).astype(np.float64))
    assert cm.corners_off_drivable(pts, noisy).all()
    assert not cm.corners_off_drivable(pts, truth).any()


def test_the_logged_drives_comply_more_often_on_the_true_geometry(small_world):
    world = World(small_world)
    truth, _ = cm.DrivableArea.from_world(world)
    noisy = cm.DrivableArea.from_semantic_map(world.semantic_map)
    share = {}
    for name, area in (("truth", truth), ("map", noisy)):
        off = []
        for d in world.drive_ids():
            log = world.load_drive(d)
            c = footprint_corners_local_m(np.asarray(log.xy_m), np.asarray(log.yaw_rad))
            off.append(cm.corners_off_drivable(c, area).any(-1).mean())
        share[name] = float(np.mean(off))
    assert share["truth"] < share["map"]
    assert share["truth"] == 0.0  # the expert's footprint never leaves its own roads


def _drives_off_truth(world_dir) -> dict[str, int]:
    world = World(world_dir)
    truth, _ = cm.DrivableArea.from_world(world)
    out = {}
    for d in world.drive_ids():
        log = world.load_drive(d)
        c = footprint_corners_local_m(np.asarray(log.xy_m), np.asarray(log.yaw_rad))
        out[d] = int(cm.corners_off_drivable(c, truth).any(-1).sum())
    return out


def test_every_campus_drive_keeps_its_footprint_on_the_true_roads(tmp_path):
    """The expert of the demo's world (campus, seed 0) is DAC-compliant in every drive, left turns included:
    before the fix, four of its 18 drives swept the far kerb with the outside front corner on a left turn."""
    world_dir = synthesize_world(tmp_path / "campus", preset="campus", seed=0, progress=False)
    off = _drives_off_truth(world_dir)
    assert len(off) >= 15
    assert {d: n for d, n in off.items() if n} == {}
    # Replayed through the tracker (a few cm off the log), drive_003's U-turn loop clipped the corner where the
    # turning bulb meets its road until the raster paved that corner's chamfer.
    world = World(world_dir)
    truth, _ = cm.DrivableArea.from_world(world)
    log, _, _ = trim_log_to_map(world.load_drive("drive_003"), truth)
    res = run_episode(episode_from_drive(log, 0, None), ExpertPlanner(10, 3.0), SimConfig())
    assert res.end_reason == "reached"
    assert not cm.corners_off_drivable(footprint_corners_local_m(res.xy_m, res.yaw_rad), truth).any()


def test_a_world_whose_generator_version_differs_falls_back_to_its_semantic_map(small_world, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(small_world, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["extra"]["generator_version"] = 0
    (copy / "manifest.json").write_text(json.dumps(manifest))
    area, source = cm.DrivableArea.from_world(World(copy))
    assert source == "the world's semantic map"
    assert np.array_equal(area.mask, cm.DrivableArea.from_semantic_map(World(copy).semantic_map).mask)
