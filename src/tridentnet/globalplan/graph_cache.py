"""A cache of built road graphs, so a planner does not re-parse its OSM file on every start.

A graph is stored as one ``.npz`` (plain arrays, no pickle) named after the SHA-256 of the OSM file's bytes and
the projection it was built in, in ``$TRIDENTNET_CACHE_DIR/road-graphs/`` (default
``$XDG_CACHE_HOME/tridentnet`` or ``~/.cache/tridentnet``). Reading one checks the format version, the file hash
and the projection recorded inside it and the arrays' shapes; a stale or corrupt entry is rebuilt from the OSM
file and rewritten atomically. A cache folder that cannot be written is skipped (the graph is built as usual).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from tridentnet.geometry.projection import LocalProjection
from tridentnet.io import atomic_open

log = logging.getLogger(__name__)

CACHE_VERSION = 1
_ARRAYS = (
    "node_xy_m",
    "osm_node_ids",
    "node_flags",
    "edge_from",
    "edge_to",
    "edge_length_m",
    "edge_twin",
    "edge_way_id",
    "edge_point_offsets",
    "point_xy_m",
    "point_osm_ids",
    "point_flags",
    "point_s_m",
)


def default_cache_dir() -> Path:
    """``$TRIDENTNET_CACHE_DIR``, else ``$XDG_CACHE_HOME/tridentnet``, else ``~/.cache/tridentnet``."""
    env = os.environ.get("TRIDENTNET_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "tridentnet"


def _entry(cache_dir: Path, digest: str, projection: LocalProjection | None) -> tuple[Path, str]:
    tag = "auto" if projection is None else f"{projection.origin_lat_deg!r},{projection.origin_lon_deg!r}"
    name = hashlib.sha256(f"{digest}|{tag}|{CACHE_VERSION}".encode()).hexdigest()[:32]
    return cache_dir / "road-graphs" / f"{name}.npz", tag


def read_cached(
    cache_dir: Path, osm_path: Path, digest: str, projection: LocalProjection | None
) -> dict[str, Any] | None:
    """The cached road graph of ``osm_path`` (with file hash ``digest``) as the keyword arguments of
    :class:`~tridentnet.globalplan.road_graph.RoadGraph`, or None if absent, stale or corrupt."""
    file, tag = _entry(cache_dir, digest, projection)
    if not file.exists():
        return None
    try:
        with np.load(file, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("version") != CACHE_VERSION or meta.get("osm_sha256") != digest or meta.get("tag") != tag:
                raise ValueError("stale entry")
            arrays = {k: z[k] for k in _ARRAYS}
        n, e = len(arrays["node_xy_m"]), len(arrays["edge_from"])
        if (
            arrays["node_xy_m"].shape != (n, 2)
            or any(len(arrays[k]) != e for k in ("edge_to", "edge_length_m", "edge_twin", "edge_way_id"))
            or len(arrays["edge_point_offsets"]) != e + 1
            or int(arrays["edge_point_offsets"][-1]) != len(arrays["point_xy_m"])
        ):
            raise ValueError("inconsistent arrays")
        proj = LocalProjection(float(meta["origin_lat_deg"]), float(meta["origin_lon_deg"]))
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        log.warning("%s: road-graph cache entry for %s is stale or corrupt (%s); rebuilding it", file, osm_path, exc)
        return None
    return {
        "projection": proj,
        "n_ways": int(meta["n_ways"]),
        "skipped_ways": int(meta["skipped_ways"]),
        "source": osm_path,
        **arrays,
    }


def write_cached(cache_dir: Path, graph, digest: str, projection: LocalProjection | None) -> None:
    """Store ``graph`` (built from the file with hash ``digest``); an unwritable cache folder is skipped."""
    file, tag = _entry(cache_dir, digest, projection)
    meta = {
        "version": CACHE_VERSION,
        "osm_sha256": digest,
        "tag": tag,
        "origin_lat_deg": graph.projection.origin_lat_deg,
        "origin_lon_deg": graph.projection.origin_lon_deg,
        "n_ways": int(graph.n_ways),
        "skipped_ways": int(graph.skipped_ways),
    }
    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(file) as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **{k: getattr(graph, k) for k in _ARRAYS})
    except OSError as exc:
        log.warning("%s: cannot write the road-graph cache (%s); continuing without it", file.parent, exc)
