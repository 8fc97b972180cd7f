"""The global plan (paper §3.2): OSM → drivable road graph → route → ego-centric global-plan image.

See ``docs/global-plan.md``. The public API::

    graph = load_road_graph("town.osm.pbf")
    router = Router(graph, snap_radius_m=50.0)
    route = router.route(start_xy_m, goal_xy_m, start_yaw_rad)
    renderer = GlobalPlanRenderer(graph, size_px=200, resolution_m_per_px=0.5)  # the model's: InputSpec
    image_rgb = renderer.render(pose, route)
    points = route_points_ego(route, pose, n_each=25, spacing_m=2.0)
"""

from tridentnet.globalplan.osm_reader import CROSSING, DRIVABLE_HIGHWAYS, GIVE_WAY, SIGNAL, STOP
from tridentnet.globalplan.render import BACKGROUND, PALETTE_RGB, ROAD, ROUTE, GlobalPlanRenderer, codes_to_rgb
from tridentnet.globalplan.replan import Replanner
from tridentnet.globalplan.road_graph import RoadGraph, load_road_graph
from tridentnet.globalplan.route_points import ROUTE_POINT_COLUMNS, route_points_ego
from tridentnet.globalplan.routing import Route, Router, Snap, SnapOption

__all__ = [
    "BACKGROUND",
    "CROSSING",
    "DRIVABLE_HIGHWAYS",
    "GIVE_WAY",
    "PALETTE_RGB",
    "ROAD",
    "ROUTE",
    "ROUTE_POINT_COLUMNS",
    "SIGNAL",
    "STOP",
    "GlobalPlanRenderer",
    "Replanner",
    "RoadGraph",
    "Route",
    "Router",
    "Snap",
    "SnapOption",
    "codes_to_rgb",
    "load_road_graph",
    "route_points_ego",
]
