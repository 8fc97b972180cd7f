"""Fixtures of the global-plan tests: the tiny hand-made town in its own metric frame."""

from __future__ import annotations

import pytest

from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan import Router, load_road_graph
from tridentnet.globalplan.sample import TINY_TOWN_ORIGIN_LATLON, tiny_town_osm_path


@pytest.fixture(scope="session")
def town_graph():
    """The tiny town with its local frame at the file's design origin, so coordinates are the designed metres."""
    return load_road_graph(tiny_town_osm_path(), LocalProjection(*TINY_TOWN_ORIGIN_LATLON))


@pytest.fixture(scope="session")
def town_router(town_graph):
    return Router(town_graph)
