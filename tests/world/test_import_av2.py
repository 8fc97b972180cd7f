"""AV2 importer on the real sensor-log fixtures in ../shared/data/av2 and on a scenario built from one."""

from __future__ import annotations

import argparse
import json
import shutil
import sys

import numpy as np
import pyarrow as pa
import pyarrow.feather as feather
import pyarrow.parquet as pq
import pytest
from pyproj import Proj

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.scene import classes
from tridentnet.world.format import World
from tridentnet.world.importers.av2 import (
    city_code,
    import_av2,
    mark_patterns,
    yaw_from_quaternion,
)
from tridentnet.world.importers.osm_export import OffsetField
from tridentnet.world.importers.raster import dash_pieces

PIT_LOG = "av2/adcf7d18-0510-35b0-a2fa-b4cea13a6d76"
PIT_LONG_LOG = "av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
PIT_ORIGIN = (40.44177902989321, -80.01294377242584)


def run_cli(argv: list[str]) -> int:
    """``tridentnet.cli.main`` when the ``world`` group is registered; else our ``register_import`` under a
    stand-in ``world`` parser (same error handling as the real CLI)."""
    try:
        import tridentnet.world.cli  # noqa: F401
    except ModuleNotFoundError:
        from tridentnet.world.importers.cli import register_import

        parser = argparse.ArgumentParser(prog="tridentnet")
        world = parser.add_subparsers().add_parser("world")
        register_import(world.add_subparsers())
        args = parser.parse_args(argv)
        try:
            return int(args.func(args) or 0)
        except TridentnetError as exc:
            print(f"tridentnet: error: {exc}", file=sys.stderr)
            return 2
    from tridentnet.cli import main

    return main(argv)


def raw_poses(folder):
    t = feather.read_table(folder / "city_SE3_egovehicle.feather")
    c = {k: np.asarray(t.column(k).to_numpy()) for k in t.column_names}
    return c


def _pit_world(shared_data, tmp_path):
    out = tmp_path / "pit"
    assert run_cli(["world", "import", "av2", str(shared_data(PIT_LOG)), "--out", str(out), "--seed", "3"]) == 0
    return World(out)


@pytest.fixture
def pit(shared_data, tmp_path):
    return _pit_world(shared_data, tmp_path)


def test_sensor_log_world_coverage_and_drive(pit, shared_data):
    smap = pit.semantic_map
    assert smap.resolution_m_per_px == pytest.approx(0.2)
    counts = np.bincount(smap.class_ids.ravel(), minlength=classes.NUM_CLASSES)
    assert counts[classes.ROAD] > 100_000 and counts[classes.LANE_MARKING] > 1000 and counts[classes.CROSSWALK] > 1000
    assert counts[classes.SIDEWALK] == 0 and counts[classes.VEGETATION] == 0
    assert set(pit.manifest.classes_mapped) == {"road", "lane_marking", "crosswalk"}
    (drive,) = pit.drives()
    on_drivable = np.isin(smap.lookup(drive.xy_m), classes.DRIVABLE_CLASSES)
    assert on_drivable.mean() >= 0.95
    np.testing.assert_allclose(np.diff(drive.t_s), 0.1, atol=1e-6)
    raw = raw_poses(shared_data(PIT_LOG))
    raw_len = np.sum(np.hypot(np.diff(raw["tx_m"]), np.diff(raw["ty_m"])))
    length = np.sum(np.hypot(*np.diff(drive.xy_m, axis=0).T))
    assert abs(length - raw_len) < 0.5  # ~40 m (0.03 % UTM scale + resampling)
    assert drive.t_s[-1] == pytest.approx((raw["timestamp_ns"][-1] - raw["timestamp_ns"][0]) * 1e-9, abs=0.1)
    np.testing.assert_allclose(drive.destination_xy_m, drive.xy_m[-1])
    gps_err = np.hypot(*(drive.gps_xy_m - drive.xy_m).T)
    assert 0.2 < gps_err.mean() < 5.0


def test_local_frame_gives_true_latlon_and_yaw(pit, shared_data):
    """First pose → lat/lon against the AV2 recipe computed here independently (UTM zone 17 + city origin)."""
    raw = raw_poses(shared_data(PIT_LOG))
    utm = Proj(proj="utm", zone=17, ellps="WGS84", datum="WGS84", units="m")
    e0, n0 = utm(PIT_ORIGIN[1], PIT_ORIGIN[0])
    lon, lat = utm(raw["tx_m"][0] + e0, raw["ty_m"][0] + n0, inverse=True)
    drive = pit.drives()[0]
    got = pit.projection.to_latlon(drive.xy_m[0])
    np.testing.assert_allclose(got, [lat, lon], atol=2e-7)  # ~2 cm
    # yaw follows the direction of motion wherever the car moves
    d = drive.xy_m[5:] - drive.xy_m[:-5]
    moving = np.hypot(*d.T) > 1.0
    motion_yaw = np.arctan2(d[:, 1], d[:, 0])[moving]
    mid_yaw = drive.yaw_rad[2:-3][moving]
    err = np.angle(np.exp(1j * (motion_yaw - mid_yaw)))
    assert np.max(np.abs(err)) < np.radians(5)


def test_roads_osm_reads_back_through_globalplan(pit):
    gp = pytest.importorskip("tridentnet.globalplan")
    graph = gp.load_road_graph(pit.osm_path, pit.projection)
    stats = graph.stats()
    assert stats["drivable_edges"] > 50 and 1.0 < stats["drivable_km"] < 20.0
    drive = pit.drives()[0]
    route = gp.Router(graph).route(drive.gps_xy_m[0], drive.destination_xy_m, float(drive.gps_yaw_rad[0]))
    length = np.sum(np.hypot(*np.diff(drive.xy_m, axis=0).T))
    assert 0.5 * length < route.length_m < 2.0 * length + 20.0


def test_offset_field_within_real_osm_range():
    field = OffsetField(np.random.default_rng(7))
    g = np.stack(np.meshgrid(np.linspace(-2000, 2000, 81), np.linspace(-2000, 2000, 81)), -1).reshape(-1, 2)
    mag = np.hypot(*field(g).T)
    assert mag.min() >= 0.5 and mag.max() <= 3.0 and mag.std() > 0.05


def test_quaternion_yaw_and_mark_patterns():
    yaw = np.array([0.3, -2.0, 3.0])
    q = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)])
    np.testing.assert_allclose(yaw_from_quaternion(*q), yaw)
    assert mark_patterns("NONE") == [] and mark_patterns("UNKNOWN") == []
    assert mark_patterns("SOLID_WHITE") == [(0.0, None)]
    assert len(mark_patterns("DOUBLE_SOLID_YELLOW")) == 2 and mark_patterns("DASHED_WHITE")[0][1] == (3.0, 9.0)
    pieces = dash_pieces(np.array([[0.0, 0.0], [25.0, 0.0]]), 3.0, 9.0)  # dashes at 0-3, 12-15, 24-25
    np.testing.assert_allclose([p[0, 0] for p in pieces], [0, 12, 24])
    np.testing.assert_allclose([p[-1, 0] for p in pieces], [3, 15, 25])


def _copy_log(shared_data, tmp_path, name=PIT_LOG):
    dst = tmp_path / "log"
    shutil.copytree(shared_data(name), dst)
    for p in dst.rglob("*"):
        p.chmod(0o644 if p.is_file() else 0o755)
    dst.chmod(0o755)
    return dst


def test_pose_jump_splits_with_warning(shared_data, tmp_path, logged_warnings):
    log = _copy_log(shared_data, tmp_path)
    table = feather.read_table(log / "city_SE3_egovehicle.feather")
    cols = {k: np.asarray(table.column(k).to_numpy()) for k in table.column_names}
    t = (cols["timestamp_ns"] - cols["timestamp_ns"][0]) * 1e-9
    cols["tx_m"] = np.where(t > 8.0, cols["tx_m"] + 30.0, cols["tx_m"])
    feather.write_feather(pa.table(cols), log / "city_SE3_egovehicle.feather")
    with logged_warnings(r"t=8\.\d\d s"):
        (res,) = import_av2(log, tmp_path / "w", progress=False)
    drives = World(res.path).drives()
    assert len(drives) == 2
    for d in drives:
        assert np.max(np.hypot(*np.diff(d.xy_m, axis=0).T)) < 2.0


def test_bad_inputs(shared_data, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputFileError, match=r"city_SE3_egovehicle\.feather.*scenario_\*\.parquet"):
        import_av2(tmp_path / "empty", tmp_path / "o", progress=False)
    assert run_cli(["world", "import", "av2", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "not an AV2 folder" in capsys.readouterr().err
    log = _copy_log(shared_data, tmp_path)
    (map_path,) = (log / "map").glob("log_map_archive_*.json")
    m = json.loads(map_path.read_text())
    m["drivable_areas"] = {}
    map_path.write_text(json.dumps(m))
    with pytest.raises(InputFileError, match="no drivable areas"):
        import_av2(log, tmp_path / "o2", progress=False)


def make_scenario(shared_data, root, scenario_id="0a1b2c3d-test", city="pittsburgh"):
    """A motion-forecasting scenario folder (110 steps at 10 Hz, documented columns) from a real sensor log:
    the AV = the log's ego poses; a vehicle following 2 s behind it; a parked vehicle; a pedestrian. The
    ``city`` column holds the full lower-case name, as real forecasting parquets spell it."""
    src = shared_data(PIT_LONG_LOG)
    raw = raw_poses(src)
    t = (raw["timestamp_ns"] - raw["timestamp_ns"][0]) * 1e-9
    steps = np.arange(110)
    ts = steps * 0.1 + 3.0
    x, y = np.interp(ts, t, raw["tx_m"]), np.interp(ts, t, raw["ty_m"])
    yaw = np.interp(ts, t, np.unwrap(yaw_from_quaternion(raw["qw"], raw["qx"], raw["qy"], raw["qz"])))
    tracks = {
        "AV": ("vehicle", x, y, yaw),
        "follower": (
            "vehicle",
            np.interp(ts - 2.0, t, raw["tx_m"]),
            np.interp(ts - 2.0, t, raw["ty_m"]),
            np.interp(ts - 2.0, t, np.unwrap(yaw_from_quaternion(raw["qw"], raw["qx"], raw["qy"], raw["qz"]))),
        ),
        "parked": ("vehicle", x[0] + 5 + 0 * steps, y[0] + 0 * steps, 0 * ts),
        "walker": ("pedestrian", x[0] + 0.1 * steps, y[0] + 3 + 0 * steps, 0 * ts),
    }
    rows: dict[str, list] = {
        k: []
        for k in (
            "observed",
            "track_id",
            "object_type",
            "object_category",
            "timestep",
            "position_x",
            "position_y",
            "heading",
            "velocity_x",
            "velocity_y",
        )
    }
    for tid, (otype, tx, ty, th) in tracks.items():
        vx, vy = np.gradient(tx, 0.1), np.gradient(ty, 0.1)
        for k in steps:
            for col, v in zip(
                rows, (bool(k < 50), tid, otype, 2, int(k), tx[k], ty[k], th[k], vx[k], vy[k]), strict=True
            ):
                rows[col].append(v)
    n = len(rows["timestep"])
    rows.update(
        scenario_id=[scenario_id] * n,
        start_timestamp=[0] * n,
        end_timestamp=[0] * n,
        num_timestamps=[110] * n,
        focal_track_id=["AV"] * n,
        city=[city] * n,
    )
    folder = root / scenario_id
    folder.mkdir(parents=True)
    pq.write_table(pa.table(rows), folder / f"scenario_{scenario_id}.parquet")
    (map_src,) = (src / "map").glob("log_map_archive_*.json")
    shutil.copyfile(map_src, folder / f"log_map_archive_{scenario_id}.json")
    return folder, (x, y)


def test_forecasting_scenario_tracks(shared_data, tmp_path):
    folder, (x, y) = make_scenario(shared_data, tmp_path / "scen")
    (ego,) = import_av2(folder, tmp_path / "ego", progress=False)
    (allw,) = import_av2(tmp_path / "scen", tmp_path / "all", tracks="all", progress=False)
    assert ego.n_drives == 1 and allw.n_drives == 2  # parked car (< 20 m) and pedestrian are not drives
    world = World(allw.path)
    ids = sorted(world.drive_ids())
    assert ids[0].endswith("_AV") and ids[1].endswith("_follower")
    d = world.load_drive(ids[0])
    assert len(d) == 110
    assert abs(np.sum(np.hypot(*np.diff(d.xy_m, axis=0).T)) - np.sum(np.hypot(np.diff(x), np.diff(y)))) < 0.1
    assert np.isin(world.semantic_map.lookup(d.xy_m), classes.DRIVABLE_CLASSES).mean() >= 0.95


def test_forecasting_city_full_names():
    """The six cities as the forecasting parquets' ``city`` column spells them (av2-api scenario data), and the
    sensor logs' codes."""
    names = {"austin": "ATX", "dearborn": "DTW", "miami": "MIA", "palo-alto": "PAO", "pittsburgh": "PIT"}
    names["washington-dc"] = "WDC"
    for name, code in names.items():
        assert city_code(name) == code and city_code(code) == code and city_code(name.upper()) == code
    assert city_code("gotham") is None and city_code("detroit") is None


def test_forecasting_scenario_city_is_located(shared_data, tmp_path, capsys):
    """A scenario whose city column says ``pittsburgh`` lands in Pittsburgh; an unknown city is one line, exit 2."""
    folder, (x, y) = make_scenario(shared_data, tmp_path / "scen")
    (res,) = import_av2(folder, tmp_path / "w", progress=False)
    world = World(res.path)
    utm = Proj(proj="utm", zone=17, ellps="WGS84", datum="WGS84", units="m")
    e0, n0 = utm(PIT_ORIGIN[1], PIT_ORIGIN[0])
    lon, lat = utm(x[0] + e0, y[0] + n0, inverse=True)
    np.testing.assert_allclose(world.projection.to_latlon(world.drives()[0].xy_m[0]), [lat, lon], atol=2e-7)
    bad, _ = make_scenario(shared_data, tmp_path / "bad", city="gotham")
    assert run_cli(["world", "import", "av2", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scenario_0a1b2c3d-test.parquet: unknown AV2 city 'gotham'" in err[0]


def test_folder_of_logs_one_world_per_city_area(shared_data, tmp_path):
    res = import_av2(shared_data("av2"), tmp_path / "all", progress=False)
    assert sorted(r.path.name for r in res) == ["MIA", "PIT-1", "PIT-2"]  # the PIT logs lie ~3.7 km apart
    assert [round(x) for r in sorted(res, key=lambda r: r.path.name) for x in r.drive_lengths_m] == [50, 40, 75]


def test_dataset_spacing_rule_on_av2_world(shared_data, tmp_path):
    build = pytest.importorskip("tridentnet.data.build")
    from tridentnet.data.store import DatasetReader

    (res,) = import_av2(shared_data(PIT_LONG_LOG), tmp_path / "w", progress=False)
    cfg = build.resolve_config("h10s3", None, None)
    build.build_dataset(res.path, tmp_path / "ds", cfg, workers=1, progress=False)
    reader = DatasetReader(tmp_path / "ds")
    n = 0
    for split in ("train", "test"):
        view = reader.split(split)
        if len(view) == 0:
            continue
        wp = view.get(np.arange(len(view)))["waypoints"].astype(np.float64)
        prev = np.concatenate([np.zeros((len(wp), 1, 2)), wp[:, :-1]], axis=1)
        assert np.all(np.hypot(*(wp - prev).transpose(2, 0, 1)) >= 3.0 - 1e-3)
        n += len(view)
    assert n > 0  # a 75 m drive: only its first ~40 m have 30 m of future


def test_cli_agents_option(shared_data, tmp_path):
    """``--agents vehicles`` (the default, as for every recording importer) takes the AV and the moving
    vehicles; ``--agents ego`` the AV only."""
    folder, _ = make_scenario(shared_data, tmp_path / "scen")
    assert run_cli(["world", "import", "av2", str(folder), "--out", str(tmp_path / "v")]) == 0
    assert run_cli(["world", "import", "av2", str(folder), "--out", str(tmp_path / "e"), "--agents", "ego"]) == 0
    assert len(World(tmp_path / "v").drive_ids()) == 2 and len(World(tmp_path / "e").drive_ids()) == 1
