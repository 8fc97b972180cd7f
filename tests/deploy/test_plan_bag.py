"""``tridentnet plan-bag``: a bag recorded from a drive in, the same bag with the plans out, read back
independently (the ``mcap`` + ``mcap-ros2-support`` reader for MCAP) and checked against OnlinePlanner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from tridentnet.cli import main
from tridentnet.data.store import DatasetReader
from tridentnet.deploy import ros_messages as rm
from tridentnet.inference import GnssFix, OnlinePlanner, VehicleObservation
from tridentnet.world.format import World

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("deploy_run")]

T0_NS = 1_700_000_000 * 10**9
N_FRAMES = 15


def _drive(run):
    world = World(run.world)
    drive_id = DatasetReader(run.dataset).manifest["splits"]["test"][0]
    drive = world.load_drive(drive_id)
    goal = world.projection.to_latlon(drive.destination_xy_m)
    return world, drive, (float(goal[0]), float(goal[1]))


def _write_bag(path, storage: str, world, drive) -> list[tuple[int, VehicleObservation]]:
    """/odom (Odometry, frame "map") and /fix (NavSatFix 1 ms earlier) for N_FRAMES frames, plus a /note topic.

    Returns the (log time ns, observation) the planner should see for each pose."""
    ts = get_typestore(Stores.ROS1_NOETIC if storage == "rosbag1" else Stores.ROS2_HUMBLE)
    if storage == "rosbag1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin[storage.upper()])
    ser = ts.serialize_ros1 if storage == "rosbag1" else ts.serialize_cdr
    expected = []
    with writer:
        odom = writer.add_connection("/odom", rm.ODOMETRY, typestore=ts)
        fix = writer.add_connection("/fix", rm.NAV_SAT_FIX, typestore=ts)
        note = writer.add_connection("/note", "std_msgs/msg/String", typestore=ts)
        writer.write(note, T0_NS, ser(ts.types["std_msgs/msg/String"](data="drive start"), "std_msgs/msg/String"))
        for k in range(N_FRAMES):
            t_ns = T0_NS + int(round(drive.t_s[k] * 1e9)) + 10**6
            lat, lon = world.projection.to_latlon(drive.gps_xy_m[k])
            status = rm.build(ts, "sensor_msgs/msg/NavSatStatus", status=0, service=1)
            fix_msg = rm.build(
                ts,
                rm.NAV_SAT_FIX,
                header=rm.header(ts, t_ns - 10**6, "gps"),
                status=status,
                latitude=lat,
                longitude=lon,
            )
            writer.write(fix, t_ns - 10**6, ser(fix_msg, rm.NAV_SAT_FIX))
            x, y = drive.xy_m[k]
            yaw = float(drive.yaw_rad[k])
            point = rm.build(ts, "geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0)
            pose = rm.build(ts, "geometry_msgs/msg/Pose", position=point, orientation=rm.quaternion(ts, yaw))
            pwc = rm.build(ts, "geometry_msgs/msg/PoseWithCovariance", pose=pose)
            odom_msg = rm.build(
                ts, rm.ODOMETRY, header=rm.header(ts, t_ns, "map"), child_frame_id="base_link", pose=pwc
            )
            writer.write(odom, t_ns, ser(odom_msg, rm.ODOMETRY))
            gnss = GnssFix(float(lat), float(lon), float("nan"), (t_ns - 10**6) * 1e-9)
            expected.append((t_ns, VehicleObservation(t_ns * 1e-9, rm.pose_of(odom_msg, rm.ODOMETRY), gnss)))
    return expected


def _direct_steps(run, goal, expected, refine=None):
    planner = OnlinePlanner.from_world(run.run, run.world, device="cpu", backend="onnx", refine=refine)
    planner.set_destination_latlon(*goal)
    return [planner.plan(ob) for _t, ob in expected]


def _cli(run, bag, out, goal, *extra):
    return main(
        ["plan-bag", str(bag), "--run", str(run.run), "--world", str(run.world), "--goal", f"{goal[0]},{goal[1]}"]
        + ["--out", str(out), "--quiet", *extra]
    )


def test_plan_bag_mcap_read_back_with_the_mcap_reader(deploy_run, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    world, drive, goal = _drive(deploy_run)
    bag, out = tmp_path / "drive", tmp_path / "planned"
    expected = _write_bag(bag, "mcap", world, drive)
    assert _cli(deploy_run, bag, out, goal) == 0
    direct = _direct_steps(deploy_run, goal, expected)

    files = sorted(out.glob("*.mcap"))
    assert len(files) == 1 and (out / "metadata.yaml").is_file()
    by_topic: dict[str, list] = {}
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((schema.name, message.log_time, decoded))
    assert {k: len(v) for k, v in by_topic.items()} == {
        "/note": 1,
        "/fix": N_FRAMES,
        "/odom": N_FRAMES,
        "/tridentnet/path": N_FRAMES,
        "/tridentnet/modes": N_FRAMES,
        "/tridentnet/mode_probs": N_FRAMES,
    }
    assert by_topic["/note"][0][2].data == "drive start"
    for k, ((t_ns, _ob), step) in enumerate(zip(expected, direct, strict=True)):
        name, log_ns, path = by_topic["/tridentnet/path"][k]
        assert name == "nav_msgs/msg/Path" and log_ns == t_ns
        assert path.header.frame_id == "map" and path.header.stamp.sec * 10**9 + path.header.stamp.nanosec == t_ns
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
        np.testing.assert_allclose(xy, step.best_xy_local_m, atol=1e-4)
        yaw0 = 2 * math.atan2(path.poses[0].pose.orientation.z, path.poses[0].pose.orientation.w)
        d = xy[1] - xy[0]
        assert abs(math.remainder(yaw0 - math.atan2(d[1], d[0]), 2 * math.pi)) < 1e-6
        _, _, markers = by_topic["/tridentnet/modes"][k]
        assert [m.id for m in markers.markers] == list(range(12))
        probs = np.array([float(m.text.removeprefix("p=")) for m in markers.markers])
        np.testing.assert_allclose(probs, step.result.mode_probs, atol=1e-6)
        for m, mode_xy in zip(markers.markers, step.modes_xy_local_m, strict=True):
            np.testing.assert_allclose([[p.x, p.y] for p in m.points], mode_xy, atol=1e-4)
        _, _, arr = by_topic["/tridentnet/mode_probs"][k]
        np.testing.assert_allclose(np.asarray(arr.data), step.result.mode_probs, atol=1e-7)


@pytest.mark.parametrize(("storage", "refine"), [("sqlite3", False), ("rosbag1", False), ("sqlite3", True)])
def test_plan_bag_sqlite3_and_ros1_keep_their_format(deploy_run, tmp_path, storage, refine):
    from rosbags.highlevel import AnyReader

    from tridentnet.refinement import RefineConfig

    world, drive, goal = _drive(deploy_run)
    suffix = ".bag" if storage == "rosbag1" else ""
    bag, out = tmp_path / f"drive{suffix}", tmp_path / f"planned{suffix}"
    expected = _write_bag(bag, storage, world, drive)
    assert _cli(deploy_run, bag, out, goal, "--backend", "torch", *(["--refine"] if refine else [])) == 0
    if storage == "sqlite3":
        assert len(list(out.glob("*.db3"))) == 1
    else:
        assert out.is_file() and out.read_bytes().startswith(b"#ROSBAG V2.0")
    direct = _direct_steps(deploy_run, goal, expected, RefineConfig() if refine else None)
    if refine:  # the refined plans differ from the model's here, so the bag's paths show the flag took effect
        assert any(step.refined.iterations > 0 for step in direct)
    with AnyReader([out]) as reader:
        conns = [c for c in reader.connections if c.topic == "/tridentnet/path"]
        paths = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=conns)]
    assert len(paths) == N_FRAMES
    for path, step in zip(paths, direct, strict=True):
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
        np.testing.assert_allclose(xy, step.best_xy_local_m, atol=1e-4)  # torch in the bag, onnx direct


def test_plan_bag_refuses_bad_input_in_one_line(deploy_run, tmp_path, capsys):
    world, drive, goal = _drive(deploy_run)
    bag = tmp_path / "drive"
    _write_bag(bag, "mcap", world, drive)
    cases = [
        (("--pose-topic", "/nope"), "pose topic /nope not in the bag"),
        (("--fix-topic", "/odom"), "GNSS topic /odom is nav_msgs/msg/Odometry"),
    ]
    for extra, message in cases:
        assert _cli(deploy_run, bag, tmp_path / "out", goal, *extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and str(bag) in err[0]
        assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.partial-*"))
    assert _cli(deploy_run, bag, bag, goal) == 2  # never overwrites
    assert "already exists" in capsys.readouterr().err
    assert _cli(deploy_run, tmp_path / "missing", tmp_path / "o2", goal) == 2
    assert "not a bag" in capsys.readouterr().err
