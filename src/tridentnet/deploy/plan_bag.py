"""``tridentnet plan-bag``: replay a recorded drive through the planner and write the bag back with the plans.

Reads a rosbag2 (sqlite3 or MCAP storage) or a ROS 1 bag with ``rosbags`` (pure Python). Every message of the input
is copied unchanged; for each localised pose (``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``, the pose in
the world's local frame) the planner runs once, with the latest ``sensor_msgs/NavSatFix`` for the route, and three
messages are added at the pose's log time, their headers stamped with the pose's header stamp and frame:

    <path topic>    nav_msgs/Path                 the most likely mode, H poses (default /tridentnet/path)
    <modes topic>   visualization_msgs/MarkerArray every mode: LINE_STRIP id k, "p=<probability>" in text
    <probs topic>   std_msgs/Float32MultiArray    the K mode probabilities p(z | m)

The output has the input's format (a ``.bag`` file for ROS 1, a rosbag2 folder with the same storage plugin) and
appears only when complete (it is written beside ``OUT`` and renamed); an existing ``OUT`` is refused.

A live ROS 2 node does the same in two callbacks: the NavSatFix callback stores the latest fix, the odometry
callback calls :meth:`tridentnet.inference.OnlinePlanner.plan` and publishes the three messages (docs/deployment.md).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tridentnet.deploy import ros_messages as rm
from tridentnet.errors import InputFileError, TridentnetError

POSE_TYPES = (rm.ODOMETRY, rm.POSE_STAMPED)


@dataclass(frozen=True)
class BagTopics:
    """Topic names read and written by :func:`plan_bag` (``fix`` None or "": no GNSS, route from the pose)."""

    pose: str = "/odom"
    fix: str | None = "/fix"
    path: str = "/tridentnet/path"
    modes: str = "/tridentnet/modes"
    probs: str = "/tridentnet/mode_probs"


@dataclass
class PlanBagSummary:
    """What :func:`plan_bag` did: messages copied, poses planned, fixes used, replans, mean step time (ms)."""

    out: Path
    storage: str
    n_copied: int = 0
    n_poses: int = 0
    n_fixes: int = 0
    n_routed: int = 0
    n_replans: int = 0
    step_ms: list[float] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "out": str(self.out),
            "storage": self.storage,
            "messages_copied": self.n_copied,
            "poses_planned": self.n_poses,
            "fixes_read": self.n_fixes,
            "steps_with_route": self.n_routed,
            "replans": self.n_replans,
            "step_ms_median": float(np.median(self.step_ms)) if self.step_ms else None,
        }


def bag_storage(path: Path) -> str:
    """ "rosbag1", "sqlite3" or "mcap": the format of a bag (a .bag file or a rosbag2 folder)."""
    import yaml

    if path.is_file() and path.suffix == ".bag":
        return "rosbag1"
    meta = path / "metadata.yaml"
    if not path.is_dir() or not meta.is_file():
        raise InputFileError(path, "not a bag (expected a ROS 1 .bag file or a rosbag2 folder with metadata.yaml)")
    try:
        doc = yaml.safe_load(meta.read_text())
        storage = doc["rosbag2_bagfile_information"]["storage_identifier"]
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise InputFileError(meta, f"not a rosbag2 metadata file ({type(exc).__name__})") from None
    if storage not in ("sqlite3", "mcap"):
        raise InputFileError(meta, f"storage {storage!r} is not supported (sqlite3 or mcap)")
    return storage


def _typestore(storage: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if storage == "rosbag1" else Stores.ROS2_HUMBLE)


class _BagWriter:
    """One writer for either format: copies input connections, adds ours, writes raw or built messages."""

    def __init__(self, path: Path, storage: str, typestore) -> None:
        self.storage, self.typestore = storage, typestore
        if storage == "rosbag1":
            from rosbags.rosbag1 import Writer

            self.writer = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()

    def copy_connection(self, conn):
        msgdef = conn.msgdef.data if conn.msgdef is not None else ""
        if self.storage == "rosbag1":
            kw = {"callerid": conn.ext.callerid, "latching": conn.ext.latching}
            if msgdef and conn.digest:
                return self.writer.add_connection(conn.topic, conn.msgtype, msgdef=msgdef, md5sum=conn.digest, **kw)
            return self.writer.add_connection(conn.topic, conn.msgtype, typestore=self.typestore, **kw)
        kw = {
            "serialization_format": conn.ext.serialization_format,
            "offered_qos_profiles": conn.ext.offered_qos_profiles,
        }
        if msgdef and conn.digest:
            return self.writer.add_connection(conn.topic, conn.msgtype, msgdef=msgdef, rihs01=conn.digest, **kw)
        return self.writer.add_connection(conn.topic, conn.msgtype, typestore=self.typestore, **kw)

    def add(self, topic: str, msgtype: str):
        return self.writer.add_connection(topic, msgtype, typestore=self.typestore)

    def write_raw(self, conn, log_ns: int, data) -> None:
        self.writer.write(conn, log_ns, data)

    def write_msg(self, conn, log_ns: int, msg, msgtype: str) -> None:
        ts = self.typestore
        data = ts.serialize_ros1(msg, msgtype) if self.storage == "rosbag1" else ts.serialize_cdr(msg, msgtype)
        self.writer.write(conn, log_ns, data)

    def close(self) -> None:
        self.writer.close()


def _fix_of(msg, stamp_s: float):
    from tridentnet.inference import GnssFix

    if int(msg.status.status) < 0 or not (np.isfinite(msg.latitude) and np.isfinite(msg.longitude)):
        return None  # STATUS_NO_FIX
    return GnssFix(float(msg.latitude), float(msg.longitude), float("nan"), stamp_s)


def plan_bag(
    in_path: str | Path,
    out_path: str | Path,
    planner,
    goal_latlon: tuple[float, float],
    topics: BagTopics = BagTopics(),
    progress: bool = True,
) -> PlanBagSummary:
    """Plan every localised pose of a bag and write the bag with the plans added (see the module docstring).

    Args:
        in_path: a ROS 1 ``.bag`` file or a rosbag2 folder (sqlite3 or MCAP).
        out_path: the bag to create, of the same format (must not exist).
        planner: a :class:`tridentnet.inference.OnlinePlanner` of the world the poses are localised in.
        goal_latlon: the destination, WGS84 degrees.
        topics: which topics to read and write.
        progress: show a progress bar.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    from tridentnet.inference import VehicleObservation

    src, out = Path(in_path), Path(out_path)
    storage = bag_storage(src)
    if out.exists() or out.is_symlink():
        raise InputFileError(out, "already exists; plan-bag writes a new bag and overwrites nothing")
    if (storage == "rosbag1") != (out.suffix == ".bag"):
        want = "a .bag file name" if storage == "rosbag1" else "a folder name without .bag (a rosbag2 bag)"
        raise InputFileError(out, f"the input is a {storage} bag, so the output must be {want}")
    typestore = _typestore(storage)
    planner.set_destination_latlon(*goal_latlon)
    summary = PlanBagSummary(out, storage)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_root = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    tmp_out = tmp_root / out.name
    try:
        try:
            reader = AnyReader([src], default_typestore=typestore)
            reader.open()
        except (AnyReaderError, FileNotFoundError) as exc:
            raise InputFileError(src, f"cannot read the bag ({exc})") from None
        try:
            by_topic = {c.topic: c for c in reader.connections}
            pose_conn = by_topic.get(topics.pose)
            if pose_conn is None or pose_conn.msgtype not in POSE_TYPES:
                found = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
                what = "not in the bag" if pose_conn is None else f"is {pose_conn.msgtype}"
                raise InputFileError(
                    src, f"pose topic {topics.pose} {what}; need nav_msgs/Odometry or PoseStamped (topics: {found})"
                )
            fix_conn = by_topic.get(topics.fix) if topics.fix else None
            if topics.fix and (fix_conn is None or fix_conn.msgtype != rm.NAV_SAT_FIX):
                what = "not in the bag" if fix_conn is None else f"is {fix_conn.msgtype}, not sensor_msgs/NavSatFix"
                raise InputFileError(src, f"GNSS topic {topics.fix} {what} (give no GNSS topic to route from poses)")
            for ours in (topics.path, topics.modes, topics.probs):
                if ours in by_topic:
                    raise InputFileError(src, f"already holds topic {ours} (choose other output topics)")
            writer = _BagWriter(tmp_out, storage, typestore)
            try:
                copied = {c.id: writer.copy_connection(c) for c in reader.connections}
                path_conn = writer.add(topics.path, rm.PATH)
                modes_conn = writer.add(topics.modes, rm.MARKER_ARRAY)
                probs_conn = writer.add(topics.probs, rm.FLOAT32_MULTI_ARRAY)
                fix = None
                bar = tqdm(total=pose_conn.msgcount, desc="plan-bag", unit="pose", disable=not progress)
                for conn, log_ns, raw in reader.messages():
                    writer.write_raw(copied[conn.id], log_ns, raw)
                    summary.n_copied += 1
                    if fix_conn is not None and conn.id == fix_conn.id:
                        msg = reader.deserialize(raw, conn.msgtype)
                        fix = _fix_of(msg, rm.stamp_s(msg.header)) or fix
                        summary.n_fixes += 1
                    elif conn.id == pose_conn.id:
                        msg = reader.deserialize(raw, conn.msgtype)
                        stamp_ns = rm.stamp_ns_of(msg.header)
                        obs = VehicleObservation(stamp_ns * 1e-9, rm.pose_of(msg, conn.msgtype), fix)
                        step = planner.plan(obs)
                        hdr = rm.header(typestore, stamp_ns, msg.header.frame_id, seq=summary.n_poses)
                        res = step.result
                        writer.write_msg(
                            path_conn, log_ns, rm.path_message(typestore, hdr, step.best_xy_local_m), rm.PATH
                        )
                        markers = rm.mode_markers(
                            typestore, hdr, step.modes_xy_local_m, res.mode_probs, res.best_mode, "tridentnet_modes"
                        )
                        writer.write_msg(modes_conn, log_ns, markers, rm.MARKER_ARRAY)
                        probs = rm.float_array(typestore, res.mode_probs, "mode")
                        writer.write_msg(probs_conn, log_ns, probs, rm.FLOAT32_MULTI_ARRAY)
                        summary.n_poses += 1
                        summary.n_routed += int(step.routed)
                        summary.n_replans += int(step.replanned)
                        summary.step_ms.append(step.stage_ms["total"])
                        bar.update(1)
                bar.close()
            finally:
                writer.close()
        finally:
            reader.close()
        if summary.n_poses == 0:
            raise InputFileError(src, f"pose topic {topics.pose} has no messages")
        os.replace(tmp_out, out)
    except Exception:
        shutil.rmtree(tmp_root, ignore_errors=True)
        raise
    shutil.rmtree(tmp_root, ignore_errors=True)
    return summary


def parse_latlon(text: str, what: str = "goal") -> tuple[float, float]:
    """ "LAT,LON" → (lat, lon) degrees, or a one-line TridentnetError."""
    parts = [p.strip() for p in text.split(",")]
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise TridentnetError(f"{what} '{text}': expected LAT,LON in degrees") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise TridentnetError(f"{what} '{text}': not a valid latitude/longitude")
    return lat, lon
