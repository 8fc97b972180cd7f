"""The small OSM file that ships with the package (a hand-made town: grid, one-way street, roundabout)."""

from __future__ import annotations

from pathlib import Path

#: lat/lon of the town's local (0, 0) metres (its south-west grid node); see the file's header comment.
TINY_TOWN_ORIGIN_LATLON = (32.8801, -117.2340)


def tiny_town_osm_path() -> Path:
    """Path of ``tridentnet/assets/tiny_town.osm``."""
    return Path(__file__).resolve().parents[1] / "assets" / "tiny_town.osm"
