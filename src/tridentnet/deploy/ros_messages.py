"""ROS messages without ROS: build and read the few message types the planner speaks, with ``rosbags`` typestores.

Works for ROS 1 (``Stores.ROS1_NOETIC``, headers with ``seq``) and ROS 2 (``Stores.ROS2_HUMBLE``) alike: a message
is built from the typestore's own field definitions, every field the caller does not give set to its zero value,
so the same code serialises for either wire format.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tridentnet.geometry.se2 import Pose2

PATH = "nav_msgs/msg/Path"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
MARKER = "visualization_msgs/msg/Marker"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
FLOAT32_MULTI_ARRAY = "std_msgs/msg/Float32MultiArray"

_NUMPY_OF_ROS = {
    "bool": np.bool_,
    "int8": np.int8,
    "uint8": np.uint8,
    "byte": np.uint8,
    "char": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _zero(typestore, node: tuple) -> Any:
    """The zero value of one field definition (``(Nodetype, args)`` from ``typestore.fielddefs``)."""
    kind, args = node
    name = getattr(kind, "name", str(kind))
    if name == "BASE":
        typ = args[0]
        return "" if typ == "string" else False if typ == "bool" else 0.0 if typ.startswith("float") else 0
    if name == "NAME":
        return build(typestore, args)
    sub, count = args
    if getattr(sub[0], "name", "") == "BASE" and sub[1][0] in _NUMPY_OF_ROS:
        n = count if name == "ARRAY" else 0
        return np.zeros(n, dtype=_NUMPY_OF_ROS[sub[1][0]])
    return [_zero(typestore, sub) for _ in range(count if name == "ARRAY" else 0)]


def build(typestore, msgtype: str, **fields: Any) -> Any:
    """A message of ``msgtype`` with ``fields`` set and every other field zero (recursively)."""
    _consts, defs = typestore.fielddefs[msgtype]
    values = {}
    for fname, node in defs:
        values[fname] = fields.pop(fname) if fname in fields else _zero(typestore, node)
    if fields:
        raise KeyError(f"{msgtype} has no field(s) {sorted(fields)}")
    return typestore.types[msgtype](**values)


def stamp_s(header) -> float:
    """A header's stamp as seconds."""
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def header(typestore, stamp_ns: int, frame_id: str, seq: int = 0):
    """A std_msgs/Header at ``stamp_ns`` nanoseconds (``seq`` only where the message has one: ROS 1)."""
    time = build(typestore, "builtin_interfaces/msg/Time", sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9))
    names = {f for f, _ in typestore.fielddefs["std_msgs/msg/Header"][1]}
    extra = {"seq": int(seq)} if "seq" in names else {}
    return build(typestore, "std_msgs/msg/Header", stamp=time, frame_id=frame_id, **extra)


def stamp_ns_of(header_msg) -> int:
    """A header's stamp as integer nanoseconds."""
    return int(header_msg.stamp.sec) * 10**9 + int(header_msg.stamp.nanosec)


def yaw_of_quaternion(q) -> float:
    """Yaw (radians, about +z) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion(typestore, yaw_rad: float):
    """A geometry_msgs/Quaternion rotating by ``yaw_rad`` about +z."""
    return build(
        typestore, "geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2)
    )


def pose_of(msg, msgtype: str) -> Pose2:
    """The planar pose of a nav_msgs/Odometry or geometry_msgs/PoseStamped message (its header frame)."""
    pose = msg.pose.pose if msgtype == ODOMETRY else msg.pose
    return Pose2(float(pose.position.x), float(pose.position.y), yaw_of_quaternion(pose.orientation))


def path_message(typestore, hdr, xy_m: np.ndarray):
    """A nav_msgs/Path through ``xy_m`` (N, 2) metres in ``hdr``'s frame; each pose faces the next point."""
    xy = np.asarray(xy_m, dtype=np.float64)
    d = np.diff(xy, axis=0)
    yaws = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
    yaws = np.append(yaws, yaws[-1] if len(yaws) else 0.0)
    poses = []
    for (x, y), yaw in zip(xy, yaws, strict=True):
        position = build(typestore, "geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0)
        pose = build(typestore, "geometry_msgs/msg/Pose", position=position, orientation=quaternion(typestore, yaw))
        poses.append(build(typestore, POSE_STAMPED, header=hdr, pose=pose))
    return build(typestore, PATH, header=hdr, poses=poses)


def mode_markers(typestore, hdr, modes_xy_m: np.ndarray, probs: np.ndarray, best: int, namespace: str):
    """A visualization_msgs/MarkerArray: one LINE_STRIP per mode (id = mode index), its probability in ``text``
    (``"p=<value>"``, 9 decimals) and in the colour's alpha; the most likely mode green, the others orange."""
    consts = dict((n, v) for n, _t, v in typestore.fielddefs[MARKER][0])
    markers = []
    for k, (xy, p) in enumerate(zip(np.asarray(modes_xy_m), np.asarray(probs), strict=True)):
        points = [build(typestore, "geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0) for x, y in xy]
        r, g = (0.0, 1.0) if k == best else (1.0, 0.55)
        color = build(typestore, "std_msgs/msg/ColorRGBA", r=r, g=g, b=0.0, a=float(max(p, 0.05)))
        pose = build(typestore, "geometry_msgs/msg/Pose", orientation=quaternion(typestore, 0.0))
        markers.append(
            build(
                typestore,
                MARKER,
                header=hdr,
                ns=namespace,
                id=k,
                type=consts["LINE_STRIP"],
                action=consts["ADD"],
                pose=pose,
                scale=build(typestore, "geometry_msgs/msg/Vector3", x=0.3, y=0.0, z=0.0),
                color=color,
                points=points,
                text=f"p={float(p):.9f}",
            )
        )
    return build(typestore, MARKER_ARRAY, markers=markers)


def float_array(typestore, values: np.ndarray, label: str):
    """A std_msgs/Float32MultiArray with one dimension named ``label``."""
    dim = build(typestore, "std_msgs/msg/MultiArrayDimension", label=label, size=len(values), stride=len(values))
    layout = build(typestore, "std_msgs/msg/MultiArrayLayout", dim=[dim], data_offset=0)
    return build(typestore, FLOAT32_MULTI_ARRAY, layout=layout, data=np.asarray(values, dtype=np.float32))
