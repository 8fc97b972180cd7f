"""The directed drivable road graph of an OSM file, in the local metric frame.

Graph nodes are the OSM nodes where the graph can branch: the ends of drivable ways and the nodes shared by two
or more drivable ways (or visited twice by one). Each directed edge keeps the full node geometry of the way
between its two graph nodes, its length in metres along that geometry, and the OSM ids of every point on it.
A two-way road piece becomes two edges (``edge_twin`` links them); a one-way piece one edge.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from tridentnet.errors import InputFileError
from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan.osm_reader import CROSSING, GIVE_WAY, SIGNAL, STOP, read_drivable_ways
from tridentnet.io import sha256_file

__all__ = ["CROSSING", "GIVE_WAY", "SIGNAL", "STOP", "RoadGraph", "load_road_graph"]


@dataclass(eq=False)
class RoadGraph:
    """Directed drivable graph in the local frame of ``projection`` (x east, y north, metres).

    Attributes:
        projection: the lat/lon ↔ local-metres projection every coordinate here is in.
        node_xy_m: (n, 2) float64 graph node positions, local metres.
        osm_node_ids: (n,) int64 OSM id of each graph node.
        node_flags: (n,) uint8 bit flags CROSSING=1, SIGNAL=2, STOP=4, GIVE_WAY=8 (from OSM node tags).
        edge_from: (E,) int64 tail node index of each directed edge.
        edge_to: (E,) int64 head node index.
        edge_length_m: (E,) float64 length along the full geometry, metres.
        edge_twin: (E,) int64 index of the opposite edge of a two-way piece, -1 for one-way.
        edge_way_id: (E,) int64 OSM way id.
        edge_point_offsets: (E + 1,) int64; the points of edge e are ``point_*[offsets[e]:offsets[e + 1]]``,
            in travel order, from node ``edge_from[e]`` to node ``edge_to[e]``.
        point_xy_m: (P, 2) float64 edge geometry points, local metres.
        point_osm_ids: (P,) int64 OSM node id of each geometry point.
        point_flags: (P,) uint8 node flags of each geometry point.
        point_s_m: (P,) float64 arc length of each point from the start of its edge, metres.
        n_ways: number of drivable ways used.
        skipped_ways: drivable ways skipped because they reference nodes missing from the file (or keep fewer
            than two distinct nodes, as ways cut by an extract do).
        source: the file the graph was read from (or None).
    """

    projection: LocalProjection
    node_xy_m: npt.NDArray[np.float64]
    osm_node_ids: npt.NDArray[np.int64]
    node_flags: npt.NDArray[np.uint8]
    edge_from: npt.NDArray[np.int64]
    edge_to: npt.NDArray[np.int64]
    edge_length_m: npt.NDArray[np.float64]
    edge_twin: npt.NDArray[np.int64]
    edge_way_id: npt.NDArray[np.int64]
    edge_point_offsets: npt.NDArray[np.int64]
    point_xy_m: npt.NDArray[np.float64]
    point_osm_ids: npt.NDArray[np.int64]
    point_flags: npt.NDArray[np.uint8]
    point_s_m: npt.NDArray[np.float64]
    n_ways: int = 0
    skipped_ways: int = 0
    source: Path | None = None
    _csr: sp.csr_matrix | None = field(default=None, repr=False)
    _csr_edge: npt.NDArray[np.int64] | None = field(default=None, repr=False)

    @property
    def n_nodes(self) -> int:
        return int(self.node_xy_m.shape[0])

    @property
    def n_edges(self) -> int:
        return int(self.edge_from.shape[0])

    def edge_points_xy_m(self, edge: int) -> npt.NDArray[np.float64]:
        """(k, 2) geometry of directed edge ``edge`` in travel order, local metres."""
        return self.point_xy_m[self.edge_point_offsets[edge] : self.edge_point_offsets[edge + 1]]

    def physical_edges(self) -> npt.NDArray[np.int64]:
        """Indices of one directed edge per road piece (two-way pieces once), shape (E_phys,)."""
        e = np.arange(self.n_edges)
        return e[(self.edge_twin < 0) | (e < self.edge_twin)]

    def csr(self) -> tuple[sp.csr_matrix, npt.NDArray[np.int64]]:
        """The (n, n) CSR adjacency (weights = metres, the shortest of parallel edges) and, for each stored
        entry, the directed edge it stands for; built once and cached."""
        if self._csr is None:
            order = np.lexsort((self.edge_length_m, self.edge_to, self.edge_from))
            u, v = self.edge_from[order], self.edge_to[order]
            first = np.ones(len(order), dtype=bool)
            first[1:] = (u[1:] != u[:-1]) | (v[1:] != v[:-1])
            keep = order[first]
            keep = keep[self.edge_from[keep] != self.edge_to[keep]]  # self-loops never shorten a path
            mat = sp.csr_matrix(
                (self.edge_length_m[keep], (self.edge_from[keep], self.edge_to[keep])),
                shape=(self.n_nodes, self.n_nodes),
            )
            mat.sort_indices()
            # Map each CSR entry back to its edge (rows and columns are unique after the dedupe above).
            rows = np.repeat(np.arange(self.n_nodes), np.diff(mat.indptr))
            key_csr = rows * self.n_nodes + mat.indices
            key_keep = self.edge_from[keep] * self.n_nodes + self.edge_to[keep]
            idx = np.argsort(key_keep)
            self._csr_edge = keep[idx][np.searchsorted(key_keep[idx], key_csr)]
            self._csr = mat
        assert self._csr_edge is not None
        return self._csr, self._csr_edge

    def stats(self) -> dict[str, float | int]:
        """dict(nodes, ways, drivable_edges, drivable_km, scc, skipped_ways, largest_scc_nodes).

        ``drivable_km`` counts each road piece once (a two-way road is not counted twice); ``scc`` is the number
        of strongly connected components of the directed graph.
        """
        mat, _ = self.csr()
        n_scc, labels = connected_components(mat, directed=True, connection="strong")
        largest = int(np.bincount(labels).max()) if self.n_nodes else 0
        return {
            "nodes": self.n_nodes,
            "ways": int(self.n_ways),
            "drivable_edges": self.n_edges,
            "drivable_km": float(self.edge_length_m[self.physical_edges()].sum() / 1000.0),
            "scc": int(n_scc),
            "largest_scc_nodes": largest,
            "skipped_ways": int(self.skipped_ways),
        }


def _split_points(all_ids: npt.NDArray[np.int64], way_ids_list: list[npt.NDArray[np.int64]]) -> set[int]:
    """OSM ids of graph nodes: way ends and nodes referenced ≥ 2 times over all drivable ways."""
    uniq, counts = np.unique(all_ids, return_counts=True)
    split = set(uniq[counts >= 2].tolist())
    for ids in way_ids_list:
        split.add(int(ids[0]))
        split.add(int(ids[-1]))
    return split


def load_road_graph(
    path: str | Path, projection: LocalProjection | None = None, cache: bool | str | Path = True
) -> RoadGraph:
    """Read an OSM file (``.osm``, ``.osm.bz2``, ``.osm.gz``, ``.osm.pbf``) into a :class:`RoadGraph`.

    Args:
        path: the OSM file.
        projection: local frame to use; None puts the origin at the centre of the bounding box of the file's
            drivable nodes.
        cache: True: read and write the graph cache in the default folder
            (:func:`tridentnet.globalplan.graph_cache.default_cache_dir`), keyed by the file's SHA-256 and the
            projection; a folder: use that one; False: always parse the file.

    Raises:
        InputFileError: missing/unreadable file, not OSM, or no drivable roads in it.
    """
    from tridentnet.globalplan import graph_cache

    path = Path(path)
    if cache is False:
        return _build_road_graph(path, projection)
    cache_dir = graph_cache.default_cache_dir() if cache is True else Path(cache)
    try:
        digest = sha256_file(path)
    except OSError:
        return _build_road_graph(path, projection)  # the reader gives the one-line error
    fields = graph_cache.read_cached(cache_dir, path, digest, projection)
    graph = RoadGraph(**fields) if fields is not None else None
    if graph is None:
        graph = _build_road_graph(path, projection)
        graph_cache.write_cached(cache_dir, graph, digest, projection)
    return graph


def _build_road_graph(path: Path, projection: LocalProjection | None) -> RoadGraph:
    """Parse ``path`` and build its graph (see :func:`load_road_graph`)."""
    data = read_drivable_ways(path)
    ways = data.ways
    if not ways:
        raise InputFileError(path, "no drivable roads (no way with a drivable highway tag and all its nodes)")
    lat = np.concatenate([w.lat_deg for w in ways])
    lon = np.concatenate([w.lon_deg for w in ways])
    ids = np.concatenate([w.node_ids for w in ways])
    if projection is None:
        projection = LocalProjection(float((lat.min() + lat.max()) / 2.0), float((lon.min() + lon.max()) / 2.0))
    xy = projection.to_local(lat, lon)
    split = _split_points(ids, [w.node_ids for w in ways])
    is_split = np.fromiter((int(i) in split for i in ids.tolist()), dtype=bool, count=len(ids))

    node_index: dict[int, int] = {}
    node_xy: list[npt.NDArray[np.float64]] = []
    e_from: list[int] = []
    e_to: list[int] = []
    e_twin: list[int] = []
    e_way: list[int] = []
    pieces: list[tuple[int, int]] = []  # (start, stop) into the concatenated per-way point arrays, travel order
    reverse: list[bool] = []

    def node_of(k: int) -> int:
        osm_id = int(ids[k])
        idx = node_index.get(osm_id)
        if idx is None:
            idx = node_index[osm_id] = len(node_xy)
            node_xy.append(xy[k])
        return idx

    start = 0
    for w in ways:
        n = len(w.node_ids)
        cuts = np.flatnonzero(is_split[start : start + n]) + start
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            u, v = node_of(int(a)), node_of(int(b))
            e = len(e_from)
            e_from.append(u)
            e_to.append(v)
            e_way.append(w.way_id)
            pieces.append((int(a), int(b) + 1))
            reverse.append(False)
            if w.oneway:
                e_twin.append(-1)
            else:
                e_twin.append(e + 1)
                e_from.append(v)
                e_to.append(u)
                e_way.append(w.way_id)
                e_twin.append(e)
                pieces.append((int(a), int(b) + 1))
                reverse.append(True)
        start += n

    osm_ids_of_node = np.fromiter(node_index.keys(), dtype=np.int64, count=len(node_index))
    flags_of = data.node_flags
    point_idx = np.concatenate(
        [np.arange(a, b)[::-1] if r else np.arange(a, b) for (a, b), r in zip(pieces, reverse, strict=True)]
    )
    lengths_pts = np.array([b - a for a, b in pieces], dtype=np.int64)
    offsets = np.zeros(len(pieces) + 1, dtype=np.int64)
    np.cumsum(lengths_pts, out=offsets[1:])
    point_xy = xy[point_idx]
    step = np.zeros(len(point_idx))
    step[1:] = np.hypot(*(point_xy[1:] - point_xy[:-1]).T)
    step[offsets[:-1]] = 0.0  # first point of each edge
    cum = np.cumsum(step)
    point_s = cum - np.repeat(cum[offsets[:-1]], lengths_pts)
    edge_len = point_s[offsets[1:] - 1]
    point_osm = ids[point_idx]
    if flags_of:
        flag_lookup = np.vectorize(lambda i: flags_of.get(int(i), 0), otypes=[np.uint8])
        point_flags = flag_lookup(point_osm)
        node_flags = flag_lookup(osm_ids_of_node) if len(osm_ids_of_node) else np.zeros(0, np.uint8)
    else:
        point_flags = np.zeros(len(point_osm), dtype=np.uint8)
        node_flags = np.zeros(len(osm_ids_of_node), dtype=np.uint8)

    return RoadGraph(
        projection=projection,
        node_xy_m=np.asarray(node_xy, dtype=np.float64).reshape(-1, 2),
        osm_node_ids=osm_ids_of_node,
        node_flags=node_flags.astype(np.uint8),
        edge_from=np.asarray(e_from, dtype=np.int64),
        edge_to=np.asarray(e_to, dtype=np.int64),
        edge_length_m=edge_len.astype(np.float64),
        edge_twin=np.asarray(e_twin, dtype=np.int64),
        edge_way_id=np.asarray(e_way, dtype=np.int64),
        edge_point_offsets=offsets,
        point_xy_m=point_xy,
        point_osm_ids=point_osm,
        point_flags=point_flags.astype(np.uint8),
        point_s_m=point_s,
        n_ways=len(ways),
        skipped_ways=data.skipped_ways,
        source=Path(path),
    )
