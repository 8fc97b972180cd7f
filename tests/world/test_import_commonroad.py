"""CommonRoad importer: small scenarios written here (closed-form checks) and the real MONA / SinD windows."""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pytest
from pyproj import Transformer

from tridentnet.errors import InputFileError, TridentnetError
from tridentnet.scene import classes
from tridentnet.world.format import World
from tridentnet.world.importers.commonroad import import_commonroad, measured_dt_s, read_window

LANE_W = 3.5
CAR_L = 4.5
MONA_TMERC = (
    "+proj=tmerc +lat_0=48.17722803371593 +lon_0=11.59292664305758 +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m "
    "+geoidgrids=egm96_15.gtx +vunits=m +no_defs"
)


def run_cli(argv: list[str]) -> int:
    try:
        from tridentnet.cli import main
    except ModuleNotFoundError:  # pragma: no cover - the package CLI is always there in this repository
        from tridentnet.world.importers.cli import register_import

        parser = argparse.ArgumentParser(prog="tridentnet")
        register_import(parser.add_subparsers().add_parser("world").add_subparsers())
        args = parser.parse_args(argv)
        try:
            return int(args.func(args) or 0)
        except TridentnetError as exc:
            print(f"tridentnet: error: {exc}", file=sys.stderr)
            return 2
    return main(argv)


def _pts(xy) -> str:
    return "".join(f"<point><x>{x:.4f}</x><y>{y:.4f}</y></point>" for x, y in xy)


def _lanelet(lid, y0, x0, x1, left_mark="dashed", right_mark="solid", succ=(), adj_left=None, ltype="urban"):
    xs = np.linspace(x0, x1, 5)
    left = np.column_stack([xs, np.full(5, y0 + LANE_W)])
    right = np.column_stack([xs, np.full(5, y0)])
    out = f"<lanelet id='{lid}'><leftBound>{_pts(left)}"
    out += f"<lineMarking>{left_mark}</lineMarking>" if left_mark else ""
    out += f"</leftBound><rightBound>{_pts(right)}"
    out += f"<lineMarking>{right_mark}</lineMarking>" if right_mark else ""
    out += "</rightBound>" + "".join(f"<successor ref='{s}'/>" for s in succ)
    if adj_left is not None:
        out += f"<adjacentLeft ref='{adj_left}' drivingDir='same'/>"
    return out + f"<laneletType>{ltype}</laneletType></lanelet>"


def _obstacle(oid, otype, steps, xy, yaw, speed, length=CAR_L, width=1.8):
    def state(tag, k):
        return (
            f"<{tag}><time><exact>{int(steps[k])}</exact></time><position><point><x>{float(xy[k][0])!r}</x>"
            f"<y>{float(xy[k][1])!r}</y></point></position><orientation><exact>{float(yaw[k])!r}</exact>"
            f"</orientation><velocity><exact>{float(speed[k])!r}"
            f"</exact></velocity>"
            + ("<acceleration><exact>0.0</exact></acceleration>" if tag != "state" else "")
            + f"</{tag}>"
        )

    traj = "".join(state("state", k) for k in range(1, len(steps)))
    return (
        f"<dynamicObstacle id='{oid}'><type>{otype}</type><shape><rectangle><length>{length}</length>"
        f"<width>{width}</width></rectangle></shape>{state('initialState', 0)}<trajectory>{traj}</trajectory>"
        "</dynamicObstacle>"
    )


def write_scenario(path, dt_declared=0.2, geo=None, lanelets=None, obstacles=()):
    """A CommonRoad 2020a file: by default two 60 m lanelets in a row (1 → 2) along +x, a same-direction lane 3
    to the left of 1, and a crosswalk lanelet across lane 2."""
    if lanelets is None:
        lanelets = [
            _lanelet(1, 0.0, 0.0, 60.0, succ=[2], adj_left=3),
            _lanelet(2, 0.0, 60.0, 120.0),
            _lanelet(3, LANE_W, 0.0, 60.0, left_mark="solid", right_mark="dashed"),
        ]
        cw_left = np.array([[92.0, -1.0], [92.0, 2 * LANE_W + 1]])
        cw_right = np.array([[88.0, -1.0], [88.0, 2 * LANE_W + 1]])
        lanelets.append(
            f"<lanelet id='9'><leftBound>{_pts(cw_left)}</leftBound><rightBound>{_pts(cw_right)}</rightBound>"
            "<laneletType>crosswalk</laneletType></lanelet>"
        )
    loc = "<location><geoNameId>-999</geoNameId><gpsLatitude>0</gpsLatitude><gpsLongitude>0</gpsLongitude>"
    if geo:
        loc += f"<geoTransformation><geoReference>{geo}</geoReference></geoTransformation>"
    loc += "</location>"
    path.write_text(
        "<?xml version='1.0' encoding='UTF-8'?>\n"
        f"<commonRoad timeStepSize='{dt_declared}' commonRoadVersion='2020a' author='test' affiliation='test' "
        f"source='test' benchmarkID='{path.stem}' date='2026-01-01'>{loc}<scenarioTags/>"
        + "".join(lanelets)
        + "".join(obstacles)
        + "</commonRoad>\n"
    )
    return path


def car_windows(folder, dt_data=0.2, dt_declared=0.2, geo=None, n=80, split=40, v=8.0):
    """Two windows REC_1_T-39 / REC_40_T-79 of one recording: a car at ``v`` m/s along lane 1's centre (x from
    5 m) whose track is cut at the border, a parked car, a pedestrian."""
    folder.mkdir(parents=True, exist_ok=True)
    steps = np.arange(n)
    x = 5.0 + v * dt_data * steps
    y = np.full(n, LANE_W / 2)
    files = []
    for first, sl in ((1, slice(0, split)), (split, slice(split, n))):
        s = steps[sl] - (0 if first == 1 else first)
        k = len(s)
        obs = [
            _obstacle(10000, "car", s, np.column_stack([x[sl], y[sl]]), np.zeros(k), np.full(k, v)),
            _obstacle(10001, "car", s, np.tile([[30.0, 5.2]], (k, 1)), np.zeros(k), np.zeros(k)),
            _obstacle(
                10002, "pedestrian", s, np.column_stack([90.0 + 0 * s, 0.1 * steps[sl]]), np.full(k, 1.57), np.ones(k)
            ),
        ]
        last = steps[sl][-1]
        files.append(write_scenario(folder / f"REC_{first}_T-{last}.xml", dt_declared, geo, obstacles=obs))
    return files, np.column_stack([x, y])


def test_windows_stitched_rear_axle_classes_and_raster(tmp_path):
    _, xy = car_windows(tmp_path / "cr")
    (res,) = import_commonroad([tmp_path / "cr"], tmp_path / "w", progress=False)
    world = World(res.path)
    m = world.manifest
    assert m.classes_mapped == ["road", "lane_marking", "crosswalk"]  # no sidewalk or vegetation layer
    assert m.extra["frame"] == "local" and (m.origin_lat_deg, m.origin_lon_deg) == (0.0, 0.0)
    assert m.extra["tracks_skipped"] == {"parked": 1, "type pedestrian": 1} and m.extra["stitched_joins"] == 3
    (drive,) = world.drives()  # one car, continuous across the window border
    assert drive.t_s[-1] == pytest.approx(79 * 0.2)
    np.testing.assert_allclose(np.diff(drive.t_s), 0.1, atol=1e-9)
    # box centre moved 0.3 x 4.5 m back along the heading (+x) to the rear axle
    np.testing.assert_allclose(drive.xy_m[0], xy[0] - [0.3 * CAR_L, 0.0], atol=1e-6)
    np.testing.assert_allclose(drive.xy_m[-1], xy[-1] - [0.3 * CAR_L, 0.0], atol=1e-6)
    np.testing.assert_allclose(drive.speed_mps[1:-1], 8.0, atol=1e-6)
    np.testing.assert_allclose(drive.destination_xy_m, drive.xy_m[-1])
    assert 0.2 < np.hypot(*(drive.gps_xy_m - drive.xy_m).T).mean() < 5.0
    smap = world.semantic_map
    look = smap.lookup
    assert look(np.array([[30.0, 1.75]]))[0] == classes.ROAD
    assert look(np.array([[90.0, 1.75]]))[0] == classes.CROSSWALK
    assert look(np.array([[30.0, 0.0]]))[0] == classes.LANE_MARKING  # solid right bound of lane 1
    assert look(np.array([[30.0, -3.0]]))[0] == classes.UNKNOWN
    xs = np.arange(0.5, 60.0, 0.5)
    rows = [look(np.column_stack([xs, np.full(len(xs), LANE_W + dy)])) == classes.LANE_MARKING for dy in (-0.1, 0, 0.1)]
    dashes = np.any(rows, axis=0)  # a 1-px line: whichever pixel row holds y = 3.5 m
    assert 0.25 < dashes.mean() < 0.45  # dashed between lanes 1 and 3: 3 m of paint per 9 m
    gp = pytest.importorskip("tridentnet.globalplan")
    graph = gp.load_road_graph(world.osm_path, world.projection)
    route = gp.Router(graph).route(drive.gps_xy_m[0], drive.destination_xy_m, float(drive.gps_yaw_rad[0]))
    assert 0.7 * 126.4 < route.length_m < 1.5 * 126.4 + 20


def test_declared_time_step_checked_against_the_data(tmp_path, logged_warnings):
    car_windows(tmp_path / "cr", dt_data=0.2, dt_declared=0.1)
    with logged_warnings(r"REC_1_T-39\.xml: declares timeStepSize 0\.1 s but .* fit 0\.2 s"):
        (res,) = import_commonroad([tmp_path / "cr"], tmp_path / "w", progress=False)
    (drive,) = World(res.path).drives()
    assert drive.t_s[-1] == pytest.approx(79 * 0.2) and World(res.path).manifest.extra["dt_from"] == "measured"
    np.testing.assert_allclose(drive.speed_mps[1:-1], 8.0, atol=1e-6)  # the stored velocity
    with logged_warnings(none=True):
        (res,) = import_commonroad([tmp_path / "cr"], tmp_path / "w2", dt_s=0.1, progress=False)
    assert World(res.path).drives()[0].t_s[-1] == pytest.approx(79 * 0.1)
    assert measured_dt_s(0.1, 5.02) == 0.5 and measured_dt_s(0.1, 1.0) == 0.1 and measured_dt_s(0.2, 2.5) == 0.5


def test_georeference_gives_true_latlon(tmp_path):
    _, xy = car_windows(tmp_path / "cr", geo=MONA_TMERC)
    (res,) = import_commonroad([tmp_path / "cr"], tmp_path / "w", progress=False)
    world = World(res.path)
    assert world.manifest.extra["frame"] == "georeferenced"
    drive = world.drives()[0]
    tm = Transformer.from_crs(
        "+proj=tmerc +lat_0=48.17722803371593 +lon_0=11.59292664305758 +k=1 +datum=WGS84 +units=m",
        "EPSG:4326",
        always_xy=True,
    )
    lon, lat = tm.transform(xy[0, 0] - 0.3 * CAR_L, xy[0, 1])
    np.testing.assert_allclose(world.projection.to_latlon(drive.xy_m[0]), [lat, lon], atol=2e-7)  # ~2 cm


def test_bad_inputs_one_line_exit_2(tmp_path, capsys):
    files, _ = car_windows(tmp_path / "ok")
    cases = {}
    cases["no lanelets"] = write_scenario(tmp_path / "nolanes.xml", lanelets=[], obstacles=[])
    s = np.arange(20)
    walker = _obstacle(100, "pedestrian", s, np.column_stack([s * 1.0, 0 * s + 1]), 0 * s + 0.0, 0 * s + 1.0)
    cases["no moving vehicle"] = write_scenario(tmp_path / "novehicles.xml", obstacles=[walker])
    xy = np.column_stack([5.0 + 2 * s, 0 * s + 1.75])
    xy_nan = xy.copy()
    xy_nan[5, 0] = np.nan
    car_nan = _obstacle(100, "car", s, xy_nan, 0 * s + 0.0, 0 * s + 10.0)
    cases["NaN"] = write_scenario(tmp_path / "nan.xml", obstacles=[car_nan])
    s_dup = s.copy()
    s_dup[7] = s_dup[6]
    car_dup = _obstacle(100, "car", s_dup, xy, 0 * s + 0.0, 0 * s + 10.0)
    cases["time does not increase"] = write_scenario(tmp_path / "dup.xml", obstacles=[car_dup])
    (tmp_path / "broken.xml").write_text("<commonRoad><lanelet id='1'>")
    cases["not a readable CommonRoad"] = tmp_path / "broken.xml"
    for problem, path in cases.items():
        rc = run_cli(["world", "import", "commonroad", str(path), "--out", str(tmp_path / "o" / path.stem)])
        err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]  # (progress bars aside)
        assert rc == 2 and len(err) == 1, (problem, err)
        assert err[0].startswith(f"tridentnet: error: {path}: ") and problem in err[0], err[0]
        assert not (tmp_path / "o" / path.stem / "manifest.json").exists()
    with pytest.raises(InputFileError, match="no ego track"):
        import_commonroad([files[0]], tmp_path / "ego", agents="ego", progress=False)
    with pytest.raises(InputFileError, match="not found"):
        import_commonroad([tmp_path / "missing.xml"], tmp_path / "m", progress=False)


def test_real_sind_windows_time_step_and_stitching(shared_data, tmp_path, logged_warnings):
    """Three consecutive SinD windows: the declared 0.1 s is refused for the measured 0.5 s; tracks run on."""
    folder = shared_data("commonroad/SinD")
    files = [folder / f"CHN_SIND-7281_{w}.cr.xml" for w in ("1_T-75", "75_T-150", "150_T-225")]
    with logged_warnings(r"CHN_SIND-7281_1_T-75\.cr\.xml: declares timeStepSize 0\.1 s .* fit 0\.5 s"):
        (res,) = import_commonroad(files, tmp_path / "w", progress=False)
    world = World(res.path)
    extra = world.manifest.extra
    assert extra["dt_s"] == 0.5 and 4.8 < extra["dt_speed_ratio"] < 5.2 and extra["stitched_joins"] > 10
    assert world.manifest.classes_mapped == ["road", "lane_marking"] and extra["frame"] == "local"
    drives = world.drives()
    assert len(drives) >= 10 and max(d.t_s[-1] for d in drives) > 37.5  # longer than one 75-step window
    on = np.concatenate([np.isin(world.semantic_map.lookup(d.xy_m), classes.DRIVABLE_CLASSES) for d in drives])
    assert on.mean() > 0.97
    assert max(float(d.speed_mps.max()) for d in drives) < 25.0  # urban speeds once the step is right


def test_real_mona_windows_georeferenced(shared_data, tmp_path):
    folder = shared_data("commonroad/MONA-West")
    files = [folder / f"C-DEU_MONAWest-2_{w}.xml" for w in ("1_T-79", "80_T-159")]
    assert run_cli(["world", "import", "commonroad", *map(str, files), "--out", str(tmp_path / "w")]) == 0
    world = World(tmp_path / "w")
    assert world.manifest.classes_mapped == ["road"]  # MONA maps no markings, crosswalks, sidewalks, vegetation
    assert world.manifest.extra["dt_from"] == "declared" and world.manifest.extra["dt_s"] == 0.2
    drives = world.drives()
    assert len(drives) > 20 and world.manifest.extra["stitched_joins"] >= 10
    first = read_window(files[0])  # a vehicle cut at the 16 s border runs on as one drive
    steps = first.obstacles["10053"][1]
    (d,) = [d for d in drives if d.drive_id == "C-DEU_MONAWest-2_10053"]
    assert d.t_s[-1] > (steps[-1] - steps[0]) * 0.2 + 1.0
    ll = np.concatenate([world.projection.to_latlon(d.xy_m) for d in drives])
    assert np.all((ll > [48.170, 11.585]) & (ll < [48.180, 11.600]))  # MONA: 48.1736-48.1772 N, 11.589-11.597 E
    on = np.concatenate([np.isin(world.semantic_map.lookup(d.xy_m), classes.DRIVABLE_CLASSES) for d in drives])
    assert on.mean() > 0.97


def test_real_sind_with_its_lanelet2_map(shared_data, tmp_path, logged_warnings):
    """SinD's own Lanelet2 map (local x/y stored as lat/lon, UTM around (0, 0)) replaces the scenario's lanelets:
    crosswalks and painted lines come with it, in the same frame as the tracks."""
    folder = shared_data("commonroad/SinD")
    files = [folder / "CHN_SIND-7281_1_T-75.cr.xml"]
    with logged_warnings():
        (res,) = import_commonroad(
            files, tmp_path / "w", lanelet2_map=folder / "sind_tianjin_lanelet2.osm", progress=False
        )
    world = World(res.path)
    assert world.manifest.classes_mapped == ["road", "lane_marking", "crosswalk"]
    counts = np.bincount(world.semantic_map.class_ids.ravel(), minlength=classes.NUM_CLASSES)
    assert counts[classes.CROSSWALK] > 5000  # four 6 m x 26 m crosswalks at 0.2 m/px
    on = np.concatenate([np.isin(world.semantic_map.lookup(d.xy_m), classes.DRIVABLE_CLASSES) for d in world.drives()])
    assert on.mean() > 0.97
