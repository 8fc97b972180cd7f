"""ScenarioNet importer: the restricted unpickler, a scenario built by the test, and the real nuScenes pickles."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from tridentnet.cli import main
from tridentnet.errors import InputFileError
from tridentnet.scene import classes
from tridentnet.world.format import World
from tridentnet.world.importers.recording import REAR_AXLE_BEHIND_CENTRE
from tridentnet.world.importers.scenarionet import agent_type, load_pickle, read_scenario, scenario_tracks


def _error_lines(stderr: str) -> list[str]:
    """The ``tridentnet: error:`` lines of stderr (progress bars write their own \\r-separated lines)."""
    parts = [q for line in stderr.splitlines() for q in line.split("\r")]
    return [q for q in parts if q.startswith("tridentnet: error: ")]


class _WritesAFile:
    """Unpickling this with a plain ``pickle.load`` would create ``self.path`` (``open(path, "w")``)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_restricted_unpickler_refuses_code_and_writes_nothing(tmp_path, capsys):
    target = tmp_path / "pwned.txt"
    bad = tmp_path / "sd_bad.pkl"
    bad.write_bytes(pickle.dumps({"tracks": {}, "payload": _WritesAFile(str(target))}))
    with pytest.raises(InputFileError) as err:
        load_pickle(bad)
    assert not target.exists()
    assert str(bad) in str(err.value) and "open" in str(err.value) and "refusing to unpickle" in str(err.value)
    rc = main(["world", "import", "scenarionet", str(bad), "--out", str(tmp_path / "w")])
    lines = _error_lines(capsys.readouterr().err)
    assert rc == 2 and len(lines) == 1 and str(bad) in lines[0]
    assert not target.exists() and not (tmp_path / "w").exists()


def test_restricted_unpickler_reads_arrays_and_containers(tmp_path):
    obj = {"a": np.arange(6, dtype=np.float64).reshape(2, 3), "b": [1, (2.5, "x")], "c": {3, 4}, "d": np.float32(2)}
    for proto in (2, 4, 5):
        p = tmp_path / f"ok{proto}.pkl"
        p.write_bytes(pickle.dumps(obj, protocol=proto))
        got = load_pickle(p)
        np.testing.assert_array_equal(got["a"], obj["a"])
        assert got["b"] == [1, (2.5, "x")] and got["c"] == {3, 4} and got["d"] == np.float32(2)


def test_tracks_split_at_invalid_steps_and_typed(tmp_path):
    raw = _scenario()
    valid = np.ones(120)
    valid[50:55] = 0
    raw["tracks"]["car1"]["state"]["valid"] = valid
    raw["tracks"]["car1"]["metadata"]["type"] = "vehicle.bus.rigid"
    p = tmp_path / "sd_gap.pkl"
    p.write_bytes(pickle.dumps(raw))
    sc = read_scenario(p)
    tracks = {t.track_id: t for t in scenario_tracks(sc)}
    assert sorted(tracks) == ["scene-test_car1_r0", "scene-test_car1_r1", "scene-test_ped", "scene-test_sdc"]
    assert len(tracks["scene-test_car1_r0"].t_s) == 50 and tracks["scene-test_car1_r1"].t_s[0] == pytest.approx(5.5)
    assert tracks["scene-test_car1_r0"].agent_type == "bus" and tracks["scene-test_ped"].agent_type == "pedestrian"
    assert tracks["scene-test_sdc"].is_ego and tracks["scene-test_sdc"].rear_axle
    assert agent_type(sc.tracks["ego"]) == "car"


def _scenario(n: int = 120, nan_track: bool = False) -> dict:
    """A straight eastbound 200 m lane at y = 0 (polygon ±1.75 m), a broken line at y = 1.75, an SDC at 8 m/s
    and another vehicle (box centres, 4.5 m long) at 6 m/s; a pedestrian that must not become a drive."""
    t = np.arange(n) * 0.1
    lane_x = np.linspace(-100.0, 100.0, 201)

    def track(kind, x0, v, length, valid=None):
        pos = np.column_stack([x0 + v * t, np.zeros(n), np.zeros(n)])
        return {
            "type": kind,
            "state": {
                "position": pos,
                "heading": np.zeros(n),
                "velocity": np.column_stack([np.full(n, v), np.zeros(n)]),
                "valid": np.ones(n) if valid is None else valid,
                "length": np.full((n, 1), length),
                "width": np.full((n, 1), 1.8),
            },
            "metadata": {"type": kind.lower()},
        }

    other = track("VEHICLE", -60.0, 6.0, 4.5)
    if nan_track:
        other["state"]["position"][5, 0] = np.nan
    return {
        "id": "scene-test",
        "length": n,
        "metadata": {"map": "testtown", "dataset": "unit", "sdc_id": "ego", "ts": t, "sample_rate": 0.1},
        "tracks": {
            "ego": track("VEHICLE", -90.0, 8.0, 4.0),
            "car1": other,
            "ped": track("PEDESTRIAN", -50.0, 1.2, 0.5),
        },
        "map_features": {
            "lane1": {
                "type": "LANE_SURFACE_STREET",
                "polyline": np.column_stack([lane_x, np.zeros_like(lane_x), np.zeros_like(lane_x)]),
                "polygon": np.array([[-100.0, -1.75], [100.0, -1.75], [100.0, 1.75], [-100.0, 1.75]]),
            },
            "line1": {"type": "ROAD_LINE_SOLID_SINGLE_WHITE", "polyline": [[-100.0, -1.9], [100.0, -1.9]]},
        },
        "dynamic_map_states": {},
    }


def test_import_built_scenario(tmp_path):
    src = tmp_path / "sd_unit_scene-test.pkl"
    src.write_bytes(pickle.dumps(_scenario()))
    out = tmp_path / "w"
    assert main(["world", "import", "scenarionet", str(src), "--out", str(out), "--seed", "1"]) == 0
    world = World(out)
    m = world.manifest
    assert m.source == "scenarionet" and m.classes_mapped == ["road", "lane_marking"]
    assert m.extra["frame"] == "local"  # "testtown" is no nuScenes location: the source frame is the local frame
    drives = {d.drive_id: d for d in world.drives()}
    assert sorted(drives) == ["testtown_scene-test_car1", "testtown_scene-test_sdc"]  # the pedestrian is no drive
    sdc, car = drives["testtown_scene-test_sdc"], drives["testtown_scene-test_car1"]
    t = np.arange(120) * 0.1
    np.testing.assert_allclose(sdc.xy_m[:, 0], -90.0 + 8.0 * t, atol=1e-5)  # the SDC is its rear axle
    back = REAR_AXLE_BEHIND_CENTRE["car"] * 4.5
    np.testing.assert_allclose(car.xy_m[:, 0], -60.0 + 6.0 * t - back, atol=1e-5)
    np.testing.assert_allclose(car.speed_mps[1:-1], 6.0, atol=1e-4)
    np.testing.assert_allclose(sdc.destination_xy_m, sdc.xy_m[-1])
    smap = world.semantic_map
    ids = smap.lookup(np.array([[0.0, 0.5], [0.0, 5.0], [0.0, -1.9]]))
    assert ids[0] == classes.ROAD and ids[1] == classes.UNKNOWN and ids[2] == classes.LANE_MARKING


def test_import_refuses_nan_and_non_scenarios(tmp_path, capsys):
    bad = tmp_path / "sd_nan.pkl"
    bad.write_bytes(pickle.dumps(_scenario(nan_track=True)))
    assert main(["world", "import", "scenarionet", str(bad), "--out", str(tmp_path / "w")]) == 2
    lines = _error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and str(bad) in lines[0] and "car1" in lines[0] and "NaN" in lines[0]
    other = tmp_path / "sd_list.pkl"
    other.write_bytes(pickle.dumps([1, 2, 3]))
    assert main(["world", "import", "scenarionet", str(other), "--out", str(tmp_path / "w")]) == 2
    assert "not a ScenarioNet scenario" in capsys.readouterr().err


@pytest.mark.shared
def test_real_nuscenes_scenario(shared_data):
    path = shared_data("scenarionet/nuscenes_0/sd_nuscenes_v1.0-mini_scene-0061.pkl")
    sc = read_scenario(path)
    assert sc.id == "scene-0061" and sc.location == "singapore-onenorth" and sc.sdc_id == "ego"
    assert len(sc.t_s) == 191 and np.allclose(np.diff(sc.t_s), 0.1, atol=1e-3)
    assert len(sc.map.lanes) == 460 and len(sc.map.lane_polygons) == 213
    assert sum(t.type == "VEHICLE" for t in sc.tracks.values()) == 24
    assert len(sc.map.road_lines) == 72 + 29 + 25


@pytest.mark.shared
def test_real_nuscenes_world(shared_data, tmp_path):
    src = shared_data("scenarionet/nuscenes_1")
    out = tmp_path / "sn1"
    assert main(["world", "import", "scenarionet", str(src), "--out", str(out)]) == 0
    world = World(out)
    assert world.manifest.extra["location"] == "boston-seaport"
    assert [s["id"] for s in world.manifest.extra["scenarios"]] == ["scene-0553", "scene-0655"]
    assert world.manifest.extra["frame"] == "georeferenced"
    ids = world.drive_ids()
    assert "boston-seaport_scene-0655_sdc" in ids and len(ids) >= 10
    sc = read_scenario(src / "sd_nuscenes_v1.0-mini_scene-0655.pkl")
    sdc = world.load_drive("boston-seaport_scene-0655_sdc")
    raw = sc.tracks["ego"].xy_m[: len(sdc)]  # 10 Hz already: the drive is the raw SDC path, moved rigidly
    np.testing.assert_allclose(np.hypot(*np.diff(sdc.xy_m, axis=0).T), np.hypot(*np.diff(raw, axis=0).T), atol=2e-3)
    assert len(sdc) == len(sc.t_s)
    on_road = world.semantic_map.lookup(sdc.xy_m)
    assert np.mean(np.isin(on_road, [classes.ROAD, classes.LANE_MARKING, classes.CROSSWALK])) > 0.95
