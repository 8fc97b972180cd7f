"""``tridentnet export onnx`` and ``tridentnet plan-bag`` (docs/deployment.md)."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from tridentnet.cli_args import add_quiet, lat_lon, positive_int

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export onnx`` and ``plan-bag``."""
    e = subparsers.add_parser("export", help="export a trained model for deployment (onnx)")
    esub = e.add_subparsers(dest="export_format", metavar="FORMAT", required=True)
    o = esub.add_parser(
        "onnx",
        help="the map encoders, prior and all-modes decoder as one ONNX graph",
        description="Export a run's checkpoint to ONNX (opset 20, dynamic batch axis): uint8 class ids and plan "
        "codes in, every mode's waypoints, covariances and probabilities out. The export is checked against "
        "PyTorch in onnxruntime before it is written.",
    )
    o.add_argument("--run", required=True, type=Path, metavar="RUN", help="run folder (its best.pt) or a .pt file")
    o.add_argument("--out", required=True, type=Path, metavar="OUT", help="the .onnx file to write (atomically)")
    o.add_argument(
        "--exporter",
        choices=("torchscript", "dynamo"),
        default="torchscript",
        help="torch.onnx exporter: torchscript (default, fast) or dynamo (torch.export based, slower)",
    )
    add_quiet(o)
    o.set_defaults(func=_export_onnx)

    b = subparsers.add_parser(
        "plan-bag",
        help="plan every pose of a ROS bag and write the bag with the plans added",
        description="Read a rosbag2 (sqlite3 or MCAP) or ROS 1 bag: localised poses (nav_msgs/Odometry or "
        "geometry_msgs/PoseStamped, in the world's local frame) and GNSS fixes (sensor_msgs/NavSatFix). Write the "
        "same bag format with, per pose, the most likely trajectory (nav_msgs/Path), every mode with its "
        "probability (visualization_msgs/MarkerArray) and the probabilities (std_msgs/Float32MultiArray).",
    )
    b.add_argument("bag", type=Path, metavar="IN", help="a ROS 1 .bag file or a rosbag2 folder")
    b.add_argument("--run", required=True, type=Path, metavar="RUN", help="run folder or .pt checkpoint")
    b.add_argument("--world", required=True, type=Path, metavar="DIR", help="the world the poses are localised in")
    b.add_argument("--goal", required=True, type=lat_lon, metavar="LAT,LON", help="destination, degrees")
    b.add_argument("--out", required=True, type=Path, metavar="OUT", help="bag to create (same format as IN)")
    b.add_argument("--pose-topic", default="/odom", help="Odometry or PoseStamped topic (default /odom)")
    b.add_argument("--fix-topic", default="/fix", help="NavSatFix topic (default /fix; 'none': route from poses)")
    b.add_argument("--path-topic", default="/tridentnet/path", help="output Path topic (default /tridentnet/path)")
    b.add_argument("--modes-topic", default="/tridentnet/modes", help="output MarkerArray topic")
    b.add_argument("--probs-topic", default="/tridentnet/mode_probs", help="output Float32MultiArray topic")
    b.add_argument("--backend", choices=("torch", "onnx"), default="onnx", help="inference backend (default onnx)")
    b.add_argument("--threads", type=positive_int, default=2, help="inference threads (default 2)")
    b.add_argument(
        "--refine",
        action="store_true",
        help="publish the most likely mode refined on the crop's drivable area (docs/closed-loop.md)",
    )
    b.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_quiet(b)
    b.set_defaults(func=_plan_bag)


def _export_onnx(args: argparse.Namespace) -> int:
    from tridentnet.deploy.onnx_export import export_checkpoint

    out = export_checkpoint(args.run, args.out, exporter=args.exporter)
    log.info("wrote %s (%.1f MB)", out, out.stat().st_size / 1e6)
    return 0


def _plan_bag(args: argparse.Namespace) -> int:
    from tridentnet.deploy.plan_bag import BagTopics, plan_bag
    from tridentnet.inference import OnlinePlanner

    goal = args.goal
    fix = None if args.fix_topic.lower() in ("", "none") else args.fix_topic
    topics = BagTopics(args.pose_topic, fix, args.path_topic, args.modes_topic, args.probs_topic)
    from tridentnet.refinement import RefineConfig

    refine = RefineConfig() if args.refine else None
    planner = OnlinePlanner.from_world(
        args.run, args.world, device="cpu", backend=args.backend, threads=args.threads, refine=refine
    )
    summary = plan_bag(args.bag, args.out, planner, goal, topics, progress=not args.quiet)
    doc = summary.as_dict()
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(
            f"wrote {doc['out']} ({doc['storage']}): {doc['poses_planned']} plans from {doc['poses_planned']} poses, "
            f"{doc['fixes_read']} fixes, {doc['replans']} routes computed, median step {doc['step_ms_median']:.1f} ms"
        )
    return 0
