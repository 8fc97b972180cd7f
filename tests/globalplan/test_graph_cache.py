"""The road-graph cache: a cached graph equals a fresh build, is read without parsing, and a changed OSM file or
a stale, corrupt or unwritable cache is detected and rebuilt."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest

from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan import graph_cache, load_road_graph, road_graph
from tridentnet.globalplan.sample import TINY_TOWN_ORIGIN_LATLON, tiny_town_osm_path


def _equal(a, b) -> None:
    for k in graph_cache._ARRAYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.projection == b.projection
    assert (a.n_ways, a.skipped_ways) == (b.n_ways, b.skipped_ways)


@pytest.fixture
def osm(tmp_path):
    p = tmp_path / "town.osm"
    shutil.copy(tiny_town_osm_path(), p)
    return p


def _no_parsing(monkeypatch) -> None:
    def refuse(path):
        raise AssertionError(f"{path} was parsed although a valid cache entry exists")

    monkeypatch.setattr(road_graph, "read_drivable_ways", refuse)


@pytest.mark.parametrize("projection", [None, LocalProjection(*TINY_TOWN_ORIGIN_LATLON)])
def test_cached_graph_equals_fresh_build_and_is_read_without_parsing(osm, tmp_path, monkeypatch, projection):
    cache = tmp_path / "cache"
    fresh = load_road_graph(osm, projection, cache=False)
    first = load_road_graph(osm, projection, cache=cache)
    assert len(list((cache / "road-graphs").glob("*.npz"))) == 1
    _no_parsing(monkeypatch)
    second = load_road_graph(osm, projection, cache=cache)
    _equal(fresh, first)
    _equal(fresh, second)


def test_changed_osm_file_is_rebuilt(osm, tmp_path):
    cache = tmp_path / "cache"
    before = load_road_graph(osm, cache=cache)
    text = osm.read_text()
    osm.write_text(text.replace('oneway="yes"', 'oneway="no"', 1) if 'oneway="yes"' in text else text + "\n")
    after = load_road_graph(osm, cache=cache)
    _equal(after, load_road_graph(osm, cache=False))
    assert len(list((cache / "road-graphs").glob("*.npz"))) == 2  # one entry per file content
    assert before.n_nodes == after.n_nodes


@pytest.mark.parametrize("damage", ["truncate", "garbage", "stale_version"])
def test_corrupt_or_stale_entry_is_rebuilt(osm, tmp_path, caplog, damage, monkeypatch):
    cache = tmp_path / "cache"
    load_road_graph(osm, cache=cache)
    (entry,) = (cache / "road-graphs").glob("*.npz")
    if damage == "truncate":
        entry.write_bytes(entry.read_bytes()[:300])
    elif damage == "garbage":
        entry.write_bytes(b"\x00not a zip" * 50)
    else:
        monkeypatch.setattr(graph_cache, "CACHE_VERSION", graph_cache.CACHE_VERSION + 1)
        monkeypatch.setattr(graph_cache, "_entry", lambda *a: (entry, "auto"))
    with caplog.at_level(logging.WARNING):
        rebuilt = load_road_graph(osm, cache=cache)
    assert "stale or corrupt" in caplog.text
    _equal(rebuilt, load_road_graph(osm, cache=False))
    _no_parsing(monkeypatch)
    _equal(rebuilt, load_road_graph(osm, cache=cache))  # rewritten: now read without parsing


def test_unwritable_cache_folder_is_skipped(osm, tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with caplog.at_level(logging.WARNING):
        g = load_road_graph(osm, cache=blocker)
    _equal(g, load_road_graph(osm, cache=False))
    assert "cannot write the road-graph cache" in caplog.text
