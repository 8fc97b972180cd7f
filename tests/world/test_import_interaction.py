"""INTERACTION importer: a scene written here (closed-form checks), bad input, and the real DR_USA_Intersection_EP0."""

from __future__ import annotations

import numpy as np
import pytest
from pyproj import Proj

from tridentnet.cli import main
from tridentnet.errors import TridentnetError
from tridentnet.scene import classes
from tridentnet.world.format import World
from tridentnet.world.importers.interaction import import_interaction, xy_from_latlon
from tridentnet.world.importers.lanelet2 import pair_pedestrian_markings

HEADER = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,psi_rad,length,width"
X0, Y0 = 900.0, 1000.0  # the scene's x/y are around 1 km, as in the real files


def latlon_from_xy(xy):
    utm = Proj(proj="utm", zone=31, ellps="WGS84")
    e0, n0 = utm(0.0, 0.0)
    lon, lat = utm(np.asarray(xy)[:, 0] + e0, np.asarray(xy)[:, 1] + n0, inverse=True)
    return np.column_stack([lat, lon])


def write_scene_map(path, with_lanelets=True):
    """Lanelets 100 → 101 along +x (4 m wide, 60 m each, from (X0, Y0)), bounds line_thin solid; two
    pedestrian_marking lines 4 m apart across lanelet 101 (a crosswalk between x = X0 + 80 and X0 + 84)."""
    nodes = {1: (0, 4), 2: (60, 4), 3: (120, 4), 11: (0, 0), 12: (60, 0), 13: (120, 0)}
    nodes.update({21: (80, -1), 22: (80, 5), 23: (84, -1), 24: (84, 5)})
    ways = {
        1001: ([1, 2], "line_thin", "solid"),
        1002: ([2, 3], "line_thin", "solid"),
        1011: ([11, 12], "line_thin", "solid"),
        1012: ([12, 13], "line_thin", "solid"),
        1021: ([21, 22], "pedestrian_marking", ""),
        1022: ([23, 24], "pedestrian_marking", ""),
    }
    ids = list(nodes)
    ll = latlon_from_xy(np.array([nodes[i] for i in ids], dtype=float) + [X0, Y0])
    out = ["<?xml version='1.0'?>", "<osm version='0.6' generator='lanelet2'>"]
    out += [f"<node id='{i}' lat='{a:.11f}' lon='{b:.11f}'/>" for i, (a, b) in zip(ids, ll, strict=True)]
    for wid, (refs, t, sub) in ways.items():
        tags = f"<tag k='type' v='{t}'/>" + (f"<tag k='subtype' v='{sub}'/>" if sub else "")
        out.append(f"<way id='{wid}'>" + "".join(f"<nd ref='{r}'/>" for r in refs) + tags + "</way>")
    if with_lanelets:
        for rid, (left, right) in {100: (1001, 1011), 101: (1002, 1012)}.items():
            out.append(
                f"<relation id='{rid}'><member type='way' ref='{left}' role='left'/><member type='way' ref='{right}' "
                "role='right'/><tag k='type' v='lanelet'/><tag k='subtype' v='road'/><tag k='one_way' v='yes'/>"
                "</relation>"
            )
    out.append("</osm>")
    path.write_text("\n".join(out))
    return path


def write_tracks(path, rows_override=None):
    """Track 1: a car (4 m) at 10 m/s along the lanelets' centre for 6 s; 2: a parked car; 3: a pedestrian."""
    rows = []
    for k in range(60):
        t = (k + 1) * 100
        rows.append(f"1,{k + 1},{t},car,{X0 + 5 + k:.3f},{Y0 + 2:.3f},10.0,0.0,0.0,4.0,1.8")
        rows.append(f"2,{k + 1},{t},car,{X0 + 30:.3f},{Y0 + 2:.3f},0.0,0.0,0.0,4.5,1.8")
        rows.append(f"3,{k + 1},{t},pedestrian/bicycle,{X0 + 82:.3f},{Y0 + k * 0.1:.3f},0.0,1.0,1.57,,")
    if rows_override:
        rows = rows_override(rows)
    path.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    return path


def test_scene_world_frame_rear_axle_crosswalk(tmp_path):
    osm = write_scene_map(tmp_path / "scene.osm")
    csv = write_tracks(tmp_path / "vehicle_tracks_000.csv")
    res = import_interaction([csv], osm, tmp_path / "w", progress=False)
    world = World(res.path)
    m = world.manifest
    assert m.source == "interaction" and m.extra["frame"] == "local"
    assert m.classes_mapped == ["road", "lane_marking", "crosswalk"]  # no walkway or vegetation in this map
    assert m.extra["tracks_skipped"] == {"parked": 1, "type pedestrian_bicycle": 1}
    (drive,) = world.drives()
    assert drive.drive_id == "scene_vehicle_tracks_000-1"
    assert m.extra["drive_start_s"] == {drive.drive_id: 0.1}
    # the scene's x/y are the local frame; the box centre moves 0.3 x 4 m back to the rear axle
    np.testing.assert_allclose(drive.xy_m[0], [X0 + 5 - 1.2, Y0 + 2], atol=1e-6)
    assert drive.t_s[-1] == pytest.approx(5.9) and np.allclose(drive.speed_mps[1:-1], 10.0)
    look = world.semantic_map.lookup
    assert look(np.array([[X0 + 30, Y0 + 2]]))[0] == classes.ROAD
    assert look(np.array([[X0 + 82, Y0 + 2]]))[0] == classes.CROSSWALK  # between the pedestrian markings
    assert look(np.array([[X0 + 60, Y0 - 5]]))[0] == classes.UNKNOWN
    line = look(np.column_stack([np.full(3, X0 + 40), Y0 + np.array([-0.1, 0.0, 0.1])]))
    assert classes.LANE_MARKING in line  # the solid right bound
    # the map's lat/lon come back to the scene's x/y through the dataset's projection
    ll = latlon_from_xy(np.array([[X0 + 12.5, Y0 + 3.25]]))
    np.testing.assert_allclose(xy_from_latlon(ll[:, 0], ll[:, 1]), [[X0 + 12.5, Y0 + 3.25]], atol=1e-6)


def test_pair_pedestrian_markings():
    a = np.array([[0.0, 0.0], [0.0, 6.0]])
    b = np.array([[4.0, 6.0], [4.0, 0.0]])  # the other edge, drawn the other way
    far = np.array([[30.0, 0.0], [30.0, 6.0]])
    polys, single = pair_pedestrian_markings([a, b, far])
    assert len(polys) == 1 and len(single) == 1 and np.array_equal(single[0], far)
    np.testing.assert_allclose(polys[0], [[0, 0], [0, 6], [4, 6], [4, 0]])


@pytest.mark.parametrize(
    ("problem", "edit"),
    [
        ("missing columns psi_rad", lambda text: text.replace(",psi_rad", ",heading")),
        ("NaN", lambda text: text.replace(f"{X0 + 15:.3f}", "nan")),
        ("time does not increase", lambda text: text.replace("1,11,1100,", "1,11,900,")),
        ("no moving vehicle", lambda text: "\n".join(ln for ln in text.splitlines() if not ln.startswith("1,")) + "\n"),
    ],
)
def test_bad_tracks_one_line_exit_2(tmp_path, capsys, problem, edit):
    osm = write_scene_map(tmp_path / "scene.osm")
    csv = write_tracks(tmp_path / "tracks.csv")
    csv.write_text(edit(csv.read_text()))
    rc = main(["world", "import", "interaction", str(csv), "--map", str(osm), "--out", str(tmp_path / "w")])
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert rc == 2 and len(err) == 1 and err[0].startswith(f"tridentnet: error: {csv}: ") and problem in err[0], err
    assert not (tmp_path / "w" / "manifest.json").exists()


def test_map_without_lanelets(tmp_path, capsys):
    osm = write_scene_map(tmp_path / "scene.osm", with_lanelets=False)
    csv = write_tracks(tmp_path / "tracks.csv")
    assert main(["world", "import", "interaction", str(csv), "--map", str(osm), "--out", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err
    assert f"{osm}: no lanelets" in err


def test_real_ep0(shared_data, tmp_path):
    folder = shared_data("interaction/DR_USA_Intersection_EP0")
    res = import_interaction(
        [folder / "vehicle_tracks_000.csv"], folder / "DR_USA_Intersection_EP0.osm", tmp_path / "w", progress=False
    )
    world = World(res.path)
    assert world.manifest.classes_mapped == ["road", "lane_marking", "crosswalk"]
    drives = world.drives()
    assert 60 <= len(drives) <= 74 and 4.0 < res.km < 8.0  # 74 vehicle tracks, ~300 s
    on = np.concatenate([np.isin(world.semantic_map.lookup(d.xy_m), classes.DRIVABLE_CLASSES) for d in drives])
    assert on.mean() > 0.98
    starts = world.manifest.extra["drive_start_s"]
    assert set(starts) == set(world.drive_ids()) and 250 < max(starts.values()) < 320
    gp = pytest.importorskip("tridentnet.globalplan")
    router = gp.Router(gp.load_road_graph(world.osm_path, world.projection))
    ratios = []
    for d in drives:  # the lane-level roads.osm routes most drives from their first GPS pose to their end
        try:
            route = router.route(d.gps_xy_m[0], d.destination_xy_m, float(d.gps_yaw_rad[0]))
        except TridentnetError:
            continue
        ratios.append(route.length_m / max(float(np.sum(np.hypot(*np.diff(d.xy_m, axis=0).T))), 1.0))
    assert len(ratios) >= 0.7 * len(drives)  # 57 of 71 measured
    assert 0.7 < float(np.median(ratios)) < 1.3
