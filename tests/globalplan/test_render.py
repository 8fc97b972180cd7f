"""Global-plan images, pixel by pixel where closed form allows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tridentnet.errors import TridentnetError
from tridentnet.geometry.se2 import Pose2
from tridentnet.globalplan import BACKGROUND, ROAD, ROUTE, GlobalPlanRenderer, load_road_graph

EAST, NORTH, WEST = 0.0, math.pi / 2, math.pi


@pytest.fixture(scope="module")
def renderer(town_graph):
    return GlobalPlanRenderer(town_graph, 200, 0.5)


def test_roads_only_closed_form(renderer):
    # ego on South Street at (50, 0) heading east: the road runs straight up the image through the centre;
    # Centre Avenue (x = 100) and West Avenue (x = 0) run to the left along the top and bottom edges
    codes = renderer.render_codes(Pose2(50.0, 0.0, EAST))
    assert codes.shape == (200, 200) and codes.dtype == np.uint8
    assert set(np.unique(codes)) <= {BACKGROUND, ROAD}
    assert np.all(codes[:, 100] == ROAD)  # the whole column through the ego
    assert np.all(codes[:, 97:104] == ROAD)  # 8 px thick around column 100
    assert np.all(codes[8:192, :90] == BACKGROUND) and np.all(codes[:, 110:] == BACKGROUND)
    assert np.all(codes[:4, :100] == ROAD) and np.all(codes[197:, :100] == ROAD)  # x = 100 ahead, x = 0 behind
    # heading north from (100, 50) on Centre Avenue: Middle Street y = 100 crosses 50 m ahead = row 0
    codes = renderer.render_codes(Pose2(100.0, 50.0, NORTH))
    assert codes[100, 100] == ROAD and np.all(codes[:, 100] == ROAD)
    assert codes[2, 20] == ROAD and codes[2, 180] == ROAD  # Middle Street (y = 100) along the top edge
    assert np.all(codes[196:, 100] == ROAD) and codes[196, 20] == ROAD  # South Street y = 0 at the bottom edge
    assert codes[50, 20] == BACKGROUND


@pytest.mark.parametrize("yaw", [0.0, 0.7, math.pi / 2, 2.5, math.pi, -math.pi / 2, -2.0])
def test_ego_pixel_on_road_at_any_heading(renderer, yaw):
    for xy in [(37.0, 0.0), (0.0, 163.0), (100.0, 120.0), (300.0, 150.0)]:
        assert renderer.render_codes(Pose2(*xy, yaw))[100, 100] == ROAD


def test_rotation_moves_a_known_road_pixel(renderer):
    # ego at (0, 150) on West Avenue; North Street (y = 200) lies 50 m north, reaching east from x = 0.
    # Facing north: the point (20, 200) is 50 m ahead and 20 m right → pixel (u, v) = (100 + 40, 100 - 100).
    m_north = renderer.render_codes(Pose2(0.0, 150.0, NORTH))
    assert m_north[1, 140] == ROAD and m_north[1, 60] == BACKGROUND
    # Facing east: (20, 200) is 20 m ahead and 50 m left → (100 - 100, 100 - 40) = (0, 60)
    m_east = renderer.render_codes(Pose2(0.0, 150.0, EAST))
    assert m_east[60, 1] == ROAD and m_east[60, 150] == BACKGROUND


def test_route_ahead_green_nothing_behind(renderer, town_router):
    route = town_router.route((20.0, 0.0), (100.0, 150.0), EAST)  # east on South Street, left up Centre Avenue
    pose = Pose2(60.0, 0.0, EAST)  # 40 m along the route
    codes = renderer.render_codes(pose, route)
    assert np.all(codes[24:100, 100] == ROUTE)  # ahead: 40 m of South Street = 80 px up the image (row 20)
    assert np.all(codes[:12, 100] == ROAD)  # South Street goes on east past the left turn: road, not route
    assert np.all(codes[101:, 100] == ROAD)  # behind the ego: road, never route
    assert not np.any(codes[101:, :] == ROUTE)
    assert codes[99, 100] == ROUTE
    assert codes[20, 60] == ROUTE  # up Centre Avenue: (100, 20) is 40 m ahead, 20 m left → (u, v) = (60, 20)
    rgb = renderer.render(pose, route)
    assert rgb.shape == (200, 200, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[50, 100]) == (0, 255, 0) and tuple(rgb[150, 100]) == (255, 255, 255)
    assert tuple(rgb[150, 10]) == (0, 0, 0)
    colours = {tuple(c) for c in rgb.reshape(-1, 3)}
    assert colours <= {(0, 0, 0), (255, 255, 255), (0, 255, 0)}  # no anti-aliasing


def test_progress_overrides_nearest_projection(renderer, town_router):
    route = town_router.route((20.0, 0.0), (80.0, 0.0), EAST)
    codes = renderer.render_codes(Pose2(20.0, 0.0, EAST), route, progress_m=30.0)  # route drawn from x = 50
    assert codes[80, 100] == ROAD and codes[45, 100] == ROAD and codes[35, 100] == ROUTE


def test_size_resolution_and_ego_pixel(town_graph, town_router):
    r = GlobalPlanRenderer(
        town_graph,
        size_px=64,
        resolution_m_per_px=1.0,
        road_thickness_px=3,
        route_thickness_px=1,
        ego_pixel_uv=(32, 60),
    )
    route = town_router.route((20.0, 0.0), (80.0, 0.0), EAST)
    codes = r.render_codes(Pose2(20.0, 0.0, EAST), route)
    assert codes.shape == (64, 64)
    assert codes[60, 32] == ROUTE and codes[0, 32] == ROUTE  # ahead reaches the top (60 m of route)
    assert codes[60, 30] == ROAD and codes[60, 28] == BACKGROUND  # 3 px road, 1 px route
    assert codes[62, 32] == ROAD and codes[62, 31] == ROAD  # behind
    # the ego pixel moved: a pose 10 m west of the road's end... the road column is at u = 32 everywhere
    assert np.all(codes[:, 32] != BACKGROUND)


def test_no_roads_in_window_is_black(renderer):
    assert not renderer.render_codes(Pose2(1000.0, 1000.0, 0.3)).any()


def test_bad_parameters(town_graph):
    with pytest.raises(TridentnetError, match="must be positive"):
        GlobalPlanRenderer(town_graph, size_px=0, resolution_m_per_px=0.5)


@pytest.mark.shared
def test_monaco_ego_on_road(shared_data):
    g = load_road_graph(shared_data("osm/monaco.osm.pbf"))
    r = GlobalPlanRenderer(g, 200, 0.5)
    rng = np.random.default_rng(3)
    for e in rng.integers(0, g.n_edges, size=30):
        p = g.edge_points_xy_m(int(e))
        xy = (p[0] + p[1]) / 2
        assert r.render_codes(Pose2(float(xy[0]), float(xy[1]), float(rng.uniform(-3, 3))))[100, 100] == ROAD
