"""``tridentnet osm-info`` and ``tridentnet route``."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import cv2

from tridentnet.cli_args import add_quiet, lat_lon, lat_lon_heading, positive_float
from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2, yaw_from_heading_deg
from tridentnet.io import atomic_write_bytes, atomic_write_json

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``osm-info FILE`` and ``route --osm FILE --start ... --goal ...``."""
    p = subparsers.add_parser(
        "osm-info",
        help="counts of an OSM file's drivable road graph",
        description="Summarise an OSM file's "
        "drivable road graph: nodes, ways, drivable edges, drivable km, strongly connected components.",
    )
    p.add_argument("file", metavar="FILE", type=Path, help=".osm, .osm.bz2, .osm.gz or .osm.pbf")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    add_quiet(p)
    p.set_defaults(func=_osm_info)

    r = subparsers.add_parser(
        "route",
        help="route between two GPS points on an OSM file",
        description="Route from a GPS pose to a destination on an OSM file; print the length in metres.",
    )
    r.add_argument("--osm", required=True, type=Path, metavar="FILE", help=".osm, .osm.bz2, .osm.gz or .osm.pbf")
    r.add_argument(
        "--start",
        required=True,
        type=lat_lon_heading,
        metavar="LAT,LON[,HEADING_DEG]",
        help="start; optional compass heading in degrees, clockwise from north",
    )
    r.add_argument("--goal", required=True, type=lat_lon, metavar="LAT,LON")
    r.add_argument("--json", metavar="OUT", type=Path, help="write the route as JSON")
    r.add_argument("--png", metavar="OUT", type=Path, help="write the global-plan image at the start pose")
    r.add_argument(
        "--snap-radius",
        type=positive_float,
        default=50.0,
        metavar="M",
        help="farthest a point may be from a drivable road, metres (default 50)",
    )
    add_quiet(r)
    r.set_defaults(func=_route)


def _osm_info(args: argparse.Namespace) -> int:
    from tridentnet.globalplan.road_graph import load_road_graph

    stats = load_road_graph(args.file).stats()
    if args.json:
        print(json.dumps(stats, indent=2))
    else:
        print(f"{args.file}")
        print(f"  nodes           {stats['nodes']}")
        print(f"  ways            {stats['ways']}  (skipped, missing nodes: {stats['skipped_ways']})")
        print(f"  drivable edges  {stats['drivable_edges']}")
        print(f"  drivable km     {stats['drivable_km']:.3f}")
        print(f"  scc             {stats['scc']}  (largest: {stats['largest_scc_nodes']} nodes)")
    return 0


def _route(args: argparse.Namespace) -> int:
    from tridentnet.globalplan.render import GlobalPlanRenderer
    from tridentnet.globalplan.road_graph import load_road_graph
    from tridentnet.globalplan.routing import Router
    from tridentnet.input_spec import InputSpec

    s_lat, s_lon, heading = args.start
    g_lat, g_lon = args.goal
    graph = load_road_graph(args.osm)
    router = Router(graph, snap_radius_m=args.snap_radius)
    start_xy = graph.projection.to_local(s_lat, s_lon)
    goal_xy = graph.projection.to_local(g_lat, g_lon)
    yaw = None if heading is None else yaw_from_heading_deg(heading)
    route = router.route(start_xy, goal_xy, yaw)
    print(f"{route.length_m:.1f} m")
    if args.json:
        atomic_write_json(args.json, route.to_json_dict())
        log.info("wrote route: %s", args.json)
    if args.png:
        if yaw is None:  # heading of the route's first metres
            ahead = route.points_at(min(5.0, route.cumulative_m[-1]))
            d = ahead - route.polyline_local_m[0]
            yaw = math.atan2(d[1], d[0]) if float(d @ d) > 0 else 0.0
        pose = Pose2(float(start_xy[0]), float(start_xy[1]), float(yaw))
        spec = InputSpec()  # the dataset builder's plan: size, resolution and ego pixel
        renderer = GlobalPlanRenderer(
            graph, spec.plan_size_px, spec.plan_resolution_m_per_px, ego_pixel_uv=spec.plan_ego_pixel_uv
        )
        rgb = renderer.render(pose, route, progress_m=0.0)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        if not ok:
            raise TridentnetError(f"{args.png}: could not encode the PNG")
        atomic_write_bytes(args.png, buf.tobytes())
        log.info("wrote global plan: %s", args.png)
    sys.stdout.flush()
    return 0
