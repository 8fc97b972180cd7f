"""The mapping pipeline end to end: one scan of a flat road, exact multi-drive merges, resume, the CLI."""

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.geometry.se2 import Pose2
from tridentnet.scene.classes import CROSSWALK, LANE_MARKING, NUM_CLASSES, ROAD, SIDEWALK, UNKNOWN, VEGETATION
from tridentnet.scene.mapping import SemanticMapper
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.sensors.build import MappingConfig, ScanPipeline, SimScene, build_map, mapper_like
from tridentnet.sensors.lidar import LidarModel
from tridentnet.sensors.segmenter import NoisyOracleSegmenter
from tridentnet.world.format import DriveLog, World, WorldManifest, write_world

RES = 0.2


def _polygon_map(polygon_xy_m: np.ndarray) -> SemanticMap:
    """A 100 × 100 m north-up map around the origin: "other" everywhere but the road polygon."""
    ids = np.zeros((501, 501), np.uint8)
    smap = SemanticMap.north_up(ids, -50.0, 50.0, RES)
    uv = cv2.transform(polygon_xy_m[None].astype(np.float64), smap.pixel_from_local[:2])[0]
    cv2.fillPoly(ids, [np.round(uv * 8).astype(np.int32)], ROAD, cv2.LINE_8, 3)
    return smap


def test_one_scan_of_a_flat_road_matches_the_polygon_within_a_pixel():
    # A 7 m wide road heading 30° north of east; the car on it, 1.75 m right of its centre line.
    yaw = np.deg2rad(30.0)
    u, n = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    poly = np.array([-40 * u - 3.5 * n, 40 * u - 3.5 * n, 40 * u + 3.5 * n, -40 * u + 3.5 * n])
    smap = _polygon_map(poly)
    exact = np.eye(NUM_CLASSES)
    seg = NoisyOracleSegmenter(exact, blur_sigma_px=0.0, error_blob_px=1)
    pipe = ScanPipeline(None, LidarModel(range_noise_m=0.0, dropout=0.0), seg, MappingConfig())
    mapper = mapper_like(smap, exact)
    stats = pipe.simulate_scan(SimScene(smap), mapper, Pose2(*(-1.75 * n), yaw), np.random.default_rng(0))
    assert stats.scans == 1 and stats.labelled_points > 1000
    built = mapper.to_semantic_map().class_ids
    road = smap.class_ids == ROAD
    # Every cell mapped as road is on the polygon or its 1-pixel border; every mapped cell more than a pixel
    # inside the polygon is road, and more than a pixel outside is "other".
    near_road = cv2.dilate(road.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    deep_road = cv2.erode(road.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    observed = mapper.counts.sum(axis=-1) > 0
    assert (built == ROAD).sum() > 150  # a single sweep: arcs of the ground rings in the camera's view
    assert not ((built == ROAD) & ~near_road).any()
    assert (built[observed & deep_road] == ROAD).all()
    assert (built[observed & ~near_road] == UNKNOWN).all()
    assert set(np.unique(built[observed]).tolist()) <= {UNKNOWN, ROAD}


def _tiny_world(root: Path) -> Path:
    """A 120 × 40 m street: road, a dashed centre line, sidewalks, verges, a crosswalk; two drives."""
    w, h = 601, 201
    ids = np.zeros((h, w), np.uint8)
    smap = SemanticMap.north_up(ids, -60.0, 20.0, RES)

    def rows(y0: float, y1: float) -> slice:
        return slice(int(round((20.0 - y1) / RES)), int(round((20.0 - y0) / RES)))

    ids[rows(-12.0, 12.0)] = VEGETATION
    ids[rows(-6.0, 6.0)] = SIDEWALK
    ids[rows(-4.0, 4.0)] = ROAD
    for x in np.arange(-55.0, 55.0, 9.0):  # 3 m dashes every 9 m
        ids[rows(-0.1, 0.1), int(round((x + 60) / RES)) : int(round((x + 63) / RES))] = LANE_MARKING
    ids[rows(-4.0, 4.0), int(round(70 / RES)) : int(round(73 / RES))] = CROSSWALK
    drives = []
    for did, y, yaw in (("east", -1.8, 0.0), ("west", 1.8, np.pi)):
        t = np.arange(0.0, 10.0, 0.1)
        x = -45.0 + 9.0 * t if yaw == 0.0 else 45.0 - 9.0 * t
        xy = np.column_stack([x, np.full_like(x, y)])
        drives.append(
            DriveLog(did, t, xy, np.full_like(t, yaw), np.full_like(t, 9.0), xy, np.full_like(t, yaw), xy[-1])
        )
    manifest = WorldManifest("tiny-street", "user", 32.88, -117.23, world_id="tiny-street-1")
    write_world(root, manifest, smap, drives, osm_xml="<?xml version='1.0'?>\n<osm version='0.6'></osm>\n")
    return root


@pytest.fixture(scope="module")
def tiny_world(tmp_path_factory) -> Path:
    return _tiny_world(tmp_path_factory.mktemp("world") / "street")


def _counts(map_dir: Path, drive: str, like: SemanticMapper) -> np.ndarray:
    like.load_counts(map_dir / "partial" / f"{drive}.npz")
    return like.counts


def test_drives_merge_exactly_and_builds_resume(tiny_world: Path, tmp_path: Path):
    cfg = MappingConfig(scan_stride=3)
    both = build_map(tiny_world, tmp_path / "both", config=cfg, progress=False, workers=1)
    # Two drives mapped at once in forked workers give the same bytes as one after the other.
    forked = build_map(tiny_world, tmp_path / "forked", config=cfg, progress=False, workers=2)
    assert sorted(forked.drives_built) == ["east", "west"] and forked.stats.scans == both.stats.scans
    for name in ("semantic.png", "confidence.png", "partial/east.npz", "partial/west.npz"):
        assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "both" / name).read_bytes()
    east = build_map(tiny_world, tmp_path / "east", ["east"], config=cfg, progress=False)
    west = build_map(tiny_world, tmp_path / "west", ["west"], config=cfg, progress=False)
    assert both.stats.scans == east.stats.scans + west.stats.scans > 0
    np.testing.assert_array_equal(both.mapper.counts, east.mapper.counts + west.mapper.counts)
    # Partial maps made in separate runs, merged in the other order, give the same bytes as one run.
    (tmp_path / "rev" / "partial").mkdir(parents=True)
    for d in ("east", "west"):
        for ext in ("npz", "json"):
            shutil.copy(tmp_path / d / "partial" / f"{d}.{ext}", tmp_path / "rev" / "partial")
    rev = build_map(tiny_world, tmp_path / "rev", ["west", "east"], config=cfg, progress=False)
    assert sorted(rev.drives_resumed) == ["east", "west"] and rev.drives_built == []
    for name in ("semantic.png", "confidence.png"):
        assert (tmp_path / "rev" / name).read_bytes() == (tmp_path / "both" / name).read_bytes()
    # Other settings do not reuse a partial map.
    other = build_map(tiny_world, tmp_path / "both", ["east"], config=MappingConfig(scan_stride=6), progress=False)
    assert other.drives_built == ["east"] and other.drives_resumed == []


def test_cli_map_build_writes_a_world_format_map(tiny_world: Path, tmp_path: Path, capsys):
    out = tmp_path / "map"
    assert main(["map", "build", "--world", str(tiny_world), "--out", str(out), "--stride", "2"]) == 0
    assert "2 drives mapped" in capsys.readouterr().out
    built = SemanticMap.load(out / "semantic.png")
    truth = World(tiny_world).semantic_map
    np.testing.assert_array_equal(built.pixel_from_local, truth.pixel_from_local)
    assert built.world_id == "tiny-street-1"
    conf = cv2.imread(str(out / "confidence.png"), cv2.IMREAD_UNCHANGED)
    assert conf.shape == built.shape_hw and conf.dtype == np.uint8
    seen = conf > 0
    assert seen.mean() > 0.2  # the street within the camera's view
    assert (built.class_ids[~seen] == UNKNOWN).all()
    agree = (built.class_ids == truth.class_ids)[seen & (truth.class_ids != UNKNOWN)].mean()
    assert agree > 0.85
    road = (truth.class_ids == ROAD) & seen
    assert (built.class_ids[road] == ROAD).mean() > 0.9
    # Bad input: one line, exit code 2.
    assert main(["map", "build", "--world", str(tiny_world), "--out", str(out), "--drives", "north"]) == 2
    assert "no drive 'north'" in capsys.readouterr().err
    bad = tmp_path / "rig.yaml"
    bad.write_text("format: tridentnet-rig\ncamera: {}\nlidar: {}\n")
    assert main(["map", "build", "--world", str(tiny_world), "--out", str(out), "--rig", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"tridentnet: error: {bad}: camera.width_px: missing"
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "manifest.json").write_text('{"format": "tridentnet-dataset"}')
    assert main(["map", "build", "--world", str(tiny_world), "--out", str(tmp_path / "ds")]) == 2
    assert "refusing to write over it" in capsys.readouterr().err


def test_world_synth_with_sensor_map(tmp_path: Path, monkeypatch):
    import tridentnet.sensors.build as build
    from tridentnet.world.synth import synthesize_world

    full = build.keyframes
    monkeypatch.setattr(build, "keyframes", lambda d, m, s=1: full(d, m, s)[:15])  # a short stretch of each drive
    root = synthesize_world(tmp_path / "w", "small", seed=0, map_source="sensors", progress=False)
    world = World(root)
    assert world.manifest.extra["map_source"] == "sensors"
    assert world.manifest.world_id.endswith("-sensors") and world.semantic_map.world_id == world.manifest.world_id
    ids = world.semantic_map.class_ids
    assert 0.001 < (ids != UNKNOWN).mean() < 0.2  # mapped only around the drives' first metres
    drive = world.load_drive(world.drive_ids()[0])
    assert world.semantic_map.lookup(
        drive.xy_m[5] + 8.0 * np.array([np.cos(drive.yaw_rad[5]), np.sin(drive.yaw_rad[5])])
    ) in (ROAD, LANE_MARKING, CROSSWALK)


def test_ground_plane_fit_ignores_obstacles():
    from tridentnet.sensors.build import fit_ground_plane

    rng = np.random.default_rng(0)
    xy = rng.uniform(-20, 20, (3000, 2))
    z = 0.02 * xy[:, 0] - 0.01 * xy[:, 1] - 1.9 + rng.normal(0, 0.02, 3000)  # a gently sloped road, LiDAR frame
    cars = np.column_stack([rng.uniform(-20, 20, (800, 2)), rng.uniform(-1.5, 0.0, 800)])
    a, b, c, d = fit_ground_plane(np.vstack([np.column_stack([xy, z]), cars]), rng)
    np.testing.assert_allclose([-a / c, -b / c, -d / c], [0.02, -0.01, -1.9], atol=0.01)
