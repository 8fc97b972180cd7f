"""Snapping and shortest routes on a :class:`~tridentnet.globalplan.road_graph.RoadGraph`.

A query point is snapped to the nearest drivable road segment by perpendicular projection (a KD-tree over
≤ 10 m pieces of every segment finds the candidates). The route runs from the start projection to the goal
projection: the partial edge after the start, whole edges found by networkit's compiled bidirectional Dijkstra
(which stops where its forward and backward frontiers meet, instead of settling every node nearer than the goal)
from a virtual source joined to the start edges' head nodes to a virtual target joined from the goal edges' tail
nodes, and the partial edge before the goal. A projection within :data:`NODE_SNAP_M` of a graph node may also
leave (start) or be reached (goal) through that node's other edges, at the cost of the distance to the node.

No U-turn right after the start: from a start on edge u→v the route may not turn straight back along the twin
v→u of that road piece at v (and, symmetrically, may not reach a goal on u'→v' by arriving at u' through the
twin v'→u'), unless that node is a dead end, or the goal cannot be reached otherwise. Each query blocks those
one or two entries by overriding their cost in the search graph (restored afterwards); the graph is never
rebuilt. If the goal is unreachable under these rules the search is repeated without them, so a reachable goal is
always routed.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import networkit as nk
import numpy as np
import numpy.typing as npt
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from tridentnet.errors import TridentnetError
from tridentnet.geometry.projection import LocalProjection
from tridentnet.globalplan.road_graph import RoadGraph

FloatArray = npt.NDArray[np.float64]

#: Index pieces are at most this long (metres): a candidate segment lies within the query radius + half of it.
_INDEX_PIECE_M = 10.0
#: With a heading, a road whose allowed direction agrees with it is preferred over a nearer one that does
#: not, if it is at most this much farther (metres) and inside the snap radius (e.g. dual carriageways).
_HEADING_PREFERENCE_M = 20.0
#: A snap first looks for segments within this many metres, then wider only where a segment outside could still
#: win (see :meth:`Router.snap`). The snap is the same whatever this is; it sets only the work.
_SNAP_FIRST_RADIUS_M = 10.0
#: A start or goal projected within this distance (metres) of a graph node is also connected to that node's other
#: edges (a point at a junction may leave or be reached by any of its ways), at the cost of the distance to it.
NODE_SNAP_M = 1.0
#: Graphs with at least this many nodes are searched by A* with landmark (ALT) bounds instead of the
#: bidirectional Dijkstra: on a city-scale graph the bounds steer the search straight to the goal, while on a town
#: the per-query bound vector costs more than it saves.
ALT_MIN_NODES = 20_000
#: Number of ALT landmarks, and how many of them (those that bound the start's distance best) a query uses.
ALT_LANDMARKS, ALT_ACTIVE = 8, 3
#: Stored for a landmark distance that does not exist (unreachable): far beyond any road distance, but finite.
_FAR_M = 1e9
#: networkit reports an unreachable target at the largest double; any distance beyond this is "unreachable".
_UNREACHABLE_M = 1e300


@dataclass(frozen=True)
class SnapOption:
    """A place on a directed edge: ``edge`` index and arc length ``s_m`` from the edge's start (metres)."""

    edge: int
    s_m: float


@dataclass(frozen=True)
class Snap:
    """A query point projected onto the road graph.

    Attributes:
        query_xy_m: (2,) the query point, local metres.
        xy_m: (2,) its perpendicular projection onto the nearest drivable segment, local metres.
        distance_m: distance between the two, metres.
        options: the directed edges (and arc positions) on which the projection may be driven from / to.
        yaw_rad: the heading the snap was made with (radians, CCW from east), or None.
    """

    query_xy_m: FloatArray
    xy_m: FloatArray
    distance_m: float
    options: tuple[SnapOption, ...]
    yaw_rad: float | None = None


@dataclass
class Route:
    """A drivable route from a start projection to a goal projection.

    Attributes:
        length_m: length along the route, metres.
        osm_node_ids: OSM ids of every OSM node the route passes, in order.
        polyline_local_m: (M, 2) route polyline, local metres (starts at the start projection, ends at the goal
            projection).
        polyline_latlon: (M, 2) the same in (lat, lon) degrees (a property: converted through ``projection`` on
            first access, then cached).
        polyline_flags: (M,) uint8 node flags (CROSSING, SIGNAL, STOP, GIVE_WAY) of each polyline point; 0 for
            the two projections.
        start_snap_m: distance from the start query point to the road, metres.
        goal_snap_m: distance from the goal query point to the road, metres.
        cumulative_m: (M,) arc length of each polyline point from the start, metres.
        edges: directed edge indices traversed (partial first and last included).
        projection: the local frame of ``polyline_local_m`` (the graph's).
    """

    length_m: float
    osm_node_ids: list[int]
    polyline_local_m: FloatArray
    polyline_flags: npt.NDArray[np.uint8]
    start_snap_m: float
    goal_snap_m: float
    cumulative_m: FloatArray = field(repr=False)
    edges: list[int] = field(default_factory=list, repr=False)
    projection: LocalProjection | None = field(default=None, repr=False)
    _latlon: FloatArray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def polyline_latlon(self) -> FloatArray:
        """(M, 2) the polyline in (lat, lon) degrees, converted once on first access."""
        if self._latlon is None:
            if self.projection is None:
                raise TridentnetError("route: no projection to convert the polyline to lat/lon")
            self._latlon = self.projection.to_latlon(self.polyline_local_m)
        return self._latlon

    def project(
        self, xy_m: npt.ArrayLike, near_s_m: float | None = None, window_m: float | None = None
    ) -> tuple[float, float]:
        """Perpendicular projection of a point onto the route polyline.

        Args:
            xy_m: (2,) point, local metres.
            near_s_m: if given with ``window_m``, only the part of the route within ``window_m`` of this arc
                length is searched (cheap tracking of a moving vehicle; resolves self-approaching routes).
            window_m: half-width of that search window along the route, metres.

        Returns:
            (s_m, distance_m): arc length of the projection from the route start, and the distance to it.
        """
        p = np.asarray(xy_m, dtype=np.float64)
        pts, cum = self.polyline_local_m, self.cumulative_m
        if len(pts) == 1:
            return 0.0, float(np.hypot(*(p - pts[0])))
        lo, hi = 0, len(pts) - 1
        if near_s_m is not None and window_m is not None:
            lo = max(0, int(np.searchsorted(cum, near_s_m - window_m, side="right")) - 1)
            hi = min(len(pts) - 1, int(np.searchsorted(cum, near_s_m + window_m, side="left")) + 1)
            hi = max(hi, lo + 1)
        a, b = pts[lo:hi], pts[lo + 1 : hi + 1]
        ab = b - a
        seg_len2 = np.einsum("ij,ij->i", ab, ab)
        t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(seg_len2, 1e-18), 0.0, 1.0)
        foot = a + t[:, None] * ab
        d = np.hypot(foot[:, 0] - p[0], foot[:, 1] - p[1])
        k = int(np.argmin(d))
        s = cum[lo + k] + t[k] * math.sqrt(seg_len2[k])
        return float(s), float(d[k])

    def points_at(self, s_m: npt.ArrayLike) -> FloatArray:
        """Points (..., 2) at arc lengths ``s_m`` (...,) along the route (clamped to its ends), local metres."""
        s = np.clip(np.asarray(s_m, dtype=np.float64), 0.0, self.cumulative_m[-1])
        x = np.interp(s, self.cumulative_m, self.polyline_local_m[:, 0])
        y = np.interp(s, self.cumulative_m, self.polyline_local_m[:, 1])
        return np.stack([x, y], axis=-1)

    def to_json_dict(self) -> dict:
        """The ``route --json`` document."""
        return {
            "length_m": float(self.length_m),
            "osm_node_ids": [int(i) for i in self.osm_node_ids],
            "polyline_latlon": self.polyline_latlon.tolist(),
            "polyline_local_m": self.polyline_local_m.tolist(),
            "start_snap_m": float(self.start_snap_m),
            "goal_snap_m": float(self.goal_snap_m),
        }


class Router:
    """Snaps points to the drivable graph and finds shortest routes between them.

    Args:
        graph: the road graph (its search graph and a KD-tree over its segments are built once, here).
        snap_radius_m: a start or goal farther than this from every drivable road is refused.
        no_uturn_at_ends: block the U-turn right after the start and right before the goal (see the module
            docstring); False gives the plain shortest route between the snapped points.
        search: "bidirectional" (networkit's bidirectional Dijkstra), "alt" (A* with landmark bounds, built here)
            or "auto": "alt" on graphs of at least :data:`ALT_MIN_NODES` nodes. Both give the same routes.
    """

    def __init__(
        self, graph: RoadGraph, snap_radius_m: float = 50.0, no_uturn_at_ends: bool = True, search: str = "auto"
    ) -> None:
        if snap_radius_m <= 0:
            raise TridentnetError(f"snap radius must be positive, got {snap_radius_m}")
        if search not in ("auto", "bidirectional", "alt"):
            raise TridentnetError(f"route search must be auto, bidirectional or alt, got {search!r}")
        self.graph = graph
        self.snap_radius_m = float(snap_radius_m)
        self.no_uturn_at_ends = bool(no_uturn_at_ends)
        csr, self._csr_edge = graph.csr()
        n = graph.n_nodes
        self._n = n
        indptr = csr.indptr.astype(np.int64)
        indices = csr.indices.astype(np.int64)
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        keys = rows * n + indices  # CSR entries are sorted by (row, column): keys are sorted
        self._csr_key_sorted, self._csr_edge_sorted = keys, self._csr_edge
        self._out_degree = np.diff(indptr)
        # every directed edge (parallel ones and self-loops included) by tail and by head node
        self._out_edges = np.argsort(graph.edge_from, kind="stable")
        self._out_ptr = np.searchsorted(graph.edge_from[self._out_edges], np.arange(n + 1))
        self._in_edges = np.argsort(graph.edge_to, kind="stable")
        self._in_ptr = np.searchsorted(graph.edge_to[self._in_edges], np.arange(n + 1))
        self._in_degree = np.bincount(indices, minlength=n)
        # the search graph: the CSR entries, plus a virtual source (n) and target (n + 1) for the queries
        self._nk = nk.Graph(n + 2, weighted=True, directed=True)
        if len(indices):
            self._nk.addEdges((csr.data.astype(np.float64), (rows.astype(np.uint64), indices.astype(np.uint64))))
        self._build_uturn_tables(keys)
        self._build_segment_index()
        self._build_scalar_views()
        self._landmark_from_m: FloatArray | None = None
        self._landmark_to_m: FloatArray | None = None
        #: the search in use: "alt" or "bidirectional"
        self.search = "alt" if search == "alt" or (search == "auto" and n >= ALT_MIN_NODES) else "bidirectional"
        if self.search == "alt":
            self._build_landmarks(csr)

    def _build_landmarks(self, csr) -> None:
        """Distances from and to :data:`ALT_LANDMARKS` landmarks, spread over the largest strongly connected
        component by farthest-point selection in the plane (two compiled Dijkstras per landmark, forward on the
        graph and backward on its transpose); unreachable is stored as :data:`_FAR_M`."""
        xy = self.graph.node_xy_m
        _, labels = connected_components(csr, directed=True, connection="strong")
        pool = np.flatnonzero(labels == np.argmax(np.bincount(labels)))
        gap_m = np.hypot(*(xy[pool] - xy[pool].mean(axis=0)).T)
        chosen: list[int] = []
        for _ in range(min(ALT_LANDMARKS, len(pool))):
            k = int(np.argmax(gap_m))
            chosen.append(int(pool[k]))
            gap_m = np.minimum(gap_m, np.hypot(*(xy[pool] - xy[pool[k]]).T))
        frm = dijkstra(csr, directed=True, indices=chosen)
        to = dijkstra(csr.T.tocsr(), directed=True, indices=chosen)
        self._landmark_from_m = np.where(np.isfinite(frm), frm, _FAR_M)
        self._landmark_to_m = np.where(np.isfinite(to), to, _FAR_M)

    def _landmark_bound_m(self, heads: list[int], tails: list[int]) -> list[float]:
        """(n + 2,) lower bounds (metres) of every search node's distance to the nearest of ``tails`` (ALT:
        by the triangle inequality through each landmark ℓ, d(x, t) ≥ d(x, ℓ) − d(t, ℓ) and ≥ d(ℓ, t) − d(ℓ, x));
        consistent, so A* settles each node once. Only the :data:`ALT_ACTIVE` landmarks that bound the distance
        from ``heads`` best are used (the bound is valid with any subset). 0 for the virtual nodes."""
        assert self._landmark_from_m is not None and self._landmark_to_m is not None
        frm, to = self._landmark_from_m, self._landmark_to_m
        to_tail = to[:, tails].max(axis=1)
        from_tail = frm[:, tails].min(axis=1)
        at_heads = np.maximum(to[:, heads] - to_tail[:, None], from_tail[:, None] - frm[:, heads]).max(axis=1)
        bound = np.zeros(self._n)
        for k in np.argsort(-at_heads)[:ALT_ACTIVE].tolist():
            np.maximum(bound, to[k] - to_tail[k], out=bound)
            np.maximum(bound, from_tail[k] - frm[k], out=bound)
        out = bound.tolist()
        out += [0.0, 0.0]
        return out

    def _build_uturn_tables(self, keys: npt.NDArray[np.int64]) -> None:
        """Per edge, the CSR entry it stands for (-1: a shorter parallel edge does); per CSR entry, the next
        shortest parallel edge (cost and id; inf / -1 when none), used when the entry's own edge is blocked."""
        g, n = self.graph, self._n
        self._csr_pos_of_edge = np.full(g.n_edges, -1, dtype=np.int64)
        self._csr_pos_of_edge[self._csr_edge] = np.arange(len(self._csr_edge))
        self._alt_cost_m = np.full(len(keys), np.inf)
        self._alt_edge = np.full(len(keys), -1, dtype=np.int64)
        loop_free = np.flatnonzero(g.edge_from != g.edge_to)
        order = loop_free[np.lexsort((g.edge_length_m[loop_free], g.edge_to[loop_free], g.edge_from[loop_free]))]
        k = g.edge_from[order] * n + g.edge_to[order]
        second = np.flatnonzero((k[1:] == k[:-1]) & np.concatenate([[True], k[1:-1] != k[:-2]])) + 1
        pos = np.searchsorted(keys, k[second])
        self._alt_cost_m[pos] = g.edge_length_m[order[second]]
        self._alt_edge[pos] = order[second]

    def _build_scalar_views(self) -> None:
        """Read-only memoryviews of the arrays a query reads one element at a time (an element of a memoryview is
        a plain Python int or float in ~40 ns, where indexing a numpy array costs ~100 ns and gives a numpy
        scalar that is slow in arithmetic), and the arrays the polyline assembly gathers from."""
        g = self.graph

        def view(a: npt.NDArray) -> memoryview:
            return np.ascontiguousarray(a).data.toreadonly()

        self._v_edge_from, self._v_edge_to = view(g.edge_from), view(g.edge_to)
        self._v_edge_len, self._v_edge_twin = view(g.edge_length_m), view(g.edge_twin)
        self._v_offsets, self._v_point_s = view(g.edge_point_offsets), view(g.point_s_m)
        self._v_out_degree, self._v_in_degree = view(self._out_degree), view(self._in_degree)
        self._v_csr_pos, self._v_alt_cost = view(self._csr_pos_of_edge), view(self._alt_cost_m)
        self._v_alt_edge = view(self._alt_edge)
        self._v_piece_seg, self._v_seg_edge = view(self._piece_seg), view(self._seg_edge)
        self._v_seg_twin, self._v_seg_s0, self._v_seg_len = (
            view(self._seg_twin),
            view(self._seg_s0),
            view(self._seg_len),
        )
        self._v_seg_ax, self._v_seg_ay = view(self._seg_a[:, 0]), view(self._seg_a[:, 1])
        self._v_seg_abx, self._v_seg_aby = view(self._seg_ab[:, 0]), view(self._seg_ab[:, 1])
        self._v_seg_inv_len2 = view(self._seg_inv_len2)
        self._point_xy_c = np.ascontiguousarray(g.point_xy_m, dtype=np.float64).view(np.complex128).reshape(-1)
        self._point_flags = np.ascontiguousarray(g.point_flags, dtype=np.uint8)
        self._point_osm_ids = np.ascontiguousarray(g.point_osm_ids)
        # per edge: the first geometry point after its tail, and how many points follow the tail
        self._edge_after_tail = g.edge_point_offsets[:-1] + 1
        self._edge_n_after_tail = np.diff(g.edge_point_offsets) - 1

    def _build_segment_index(self) -> None:
        g = self.graph
        phys = g.physical_edges()
        starts, stops = g.edge_point_offsets[phys], g.edge_point_offsets[phys + 1]
        nseg = stops - starts - 1
        seg_edge = np.repeat(phys, nseg)
        # index of segment start point in point arrays
        first = np.repeat(starts - np.concatenate([[0], np.cumsum(nseg)[:-1]]), nseg) + np.arange(nseg.sum())
        a, b = g.point_xy_m[first], g.point_xy_m[first + 1]
        s0 = g.point_s_m[first]
        length = np.hypot(*(b - a).T)
        npieces = np.maximum(1, np.ceil(length / _INDEX_PIECE_M).astype(np.int64))
        seg_of_piece = np.repeat(np.arange(len(a)), npieces)
        k = np.arange(npieces.sum()) - np.repeat(np.cumsum(npieces) - npieces, npieces)
        t_mid = (k + 0.5) / npieces[seg_of_piece]
        mids = a[seg_of_piece] + t_mid[:, None] * (b - a)[seg_of_piece]
        self._seg_a, self._seg_ab, self._seg_edge, self._seg_s0 = a, b - a, seg_edge, s0
        self._seg_inv_len2 = 1.0 / np.maximum(np.einsum("ij,ij->i", b - a, b - a), 1e-18)
        self._seg_len = np.hypot(*(b - a).T)
        self._seg_twin = g.edge_twin[seg_edge]
        self._piece_seg = seg_of_piece
        self._piece_half_m = float((length / npieces).max() / 2.0) if len(length) else 0.0
        self._tree = cKDTree(mids)

    # ----------------------------------------------------------------------------------------------- snapping
    def _point_name(self, what: str, xy_m: FloatArray) -> str:
        lat, lon = self.graph.projection.to_latlon(xy_m)
        return f"{what} ({lat:.6f}, {lon:.6f})"

    def _candidates(
        self, x: float, y: float, radius_m: float, pieces: list[int] | None = None
    ) -> tuple[list[int], list[float], list[float]]:
        """Segments that may lie within ``radius_m`` of (x, y) (all that do, and perhaps a few more), in increasing
        id order: (segment ids, distances, t along segment). ``pieces``: the index pieces within ``radius_m`` +
        :attr:`_piece_half_m` + 1e-6 of (x, y), if already queried.

        A ball query's few dozen candidates are cheaper in plain Python floats than in numpy calls (~1 µs each);
        the distances alone go through one ``np.hypot`` so that they are the same floats as numpy gives.
        """
        if pieces is None:
            pieces = self._tree.query_ball_point((x, y), radius_m + self._piece_half_m + 1e-6)
        piece_seg = self._v_piece_seg
        segs = sorted({piece_seg[i] for i in pieces})
        seg_ax, seg_ay, seg_abx, seg_aby = self._v_seg_ax, self._v_seg_ay, self._v_seg_abx, self._v_seg_aby
        inv_len2 = self._v_seg_inv_len2
        ts, ex, ey = [], [], []
        for sg in segs:
            ax, ay, abx, aby = x - seg_ax[sg], y - seg_ay[sg], seg_abx[sg], seg_aby[sg]
            t = (ax * abx + ay * aby) * inv_len2[sg]
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            ts.append(t)
            ex.append(ax - t * abx)
            ey.append(ay - t * aby)
        return segs, np.hypot(ex, ey).tolist(), ts

    def _heading_choice(
        self, segs: list[int], d: list[float], d_min: float, cos_yaw: float, sin_yaw: float
    ) -> tuple[int, float]:
        """The candidate a snap with a heading takes: (index into ``segs``, its score; -1, inf when none lies within
        the snap radius). A segment whose direction agrees with the heading (or a two-way one) up to
        :data:`_HEADING_PREFERENCE_M` farther than the nearest (``d_min``) scores its distance, any other its
        distance + 10⁶; among equally near segments (e.g. at a node) the one best aligned with the heading wins
        (−10⁻⁶ × |cos| of the angle between them), then the lowest segment id."""
        seg_abx, seg_aby, seg_twin, seg_len = self._v_seg_abx, self._v_seg_aby, self._v_seg_twin, self._v_seg_len
        snap_radius_m, d_near = self.snap_radius_m, d_min + _HEADING_PREFERENCE_M
        k, best = -1, math.inf
        for i, sg in enumerate(segs):
            di = d[i]
            if di > snap_radius_m:
                continue
            agree = seg_abx[sg] * cos_yaw + seg_aby[sg] * sin_yaw
            penalty = 0.0 if (agree >= 0.0 or seg_twin[sg] >= 0) and di <= d_near else 1e6
            score = di + penalty - 1e-6 * (abs(agree) / max(seg_len[sg], 1e-12))
            if score < best:
                k, best = i, score
        return k, best

    def snap(self, xy_m: npt.ArrayLike, yaw_rad: float | None = None, what: str = "point") -> Snap:
        """Project a point onto the nearest drivable segment within the snap radius.

        Args:
            xy_m: (2,) point, local metres.
            yaw_rad: optional heading (radians, CCW from east). On a two-way road only the direction within 90°
                of it is kept; without it both directions are options. One-way roads only in their direction.
            what: name used in error messages ("start", "goal").

        Raises:
            TridentnetError: no drivable road within the snap radius (the message gives the nearest distance).
        """
        return self._snap(self._query_point(xy_m, what), yaw_rad, what)

    @staticmethod
    def _query_point(xy_m: npt.ArrayLike, what: str) -> FloatArray:
        """(2,) float64 copy of a query point; refused when not finite."""
        p = np.asarray(xy_m, dtype=np.float64).reshape(2)
        x, y = p.tolist()
        if not (math.isfinite(x) and math.isfinite(y)):
            raise TridentnetError(f"{what}: coordinates are not finite ({x}, {y})")
        return p

    def _snap(self, p: FloatArray, yaw_rad: float | None, what: str, first_pieces: list[int] | None = None) -> Snap:
        """:meth:`snap` of a checked point; ``first_pieces``: the index pieces of the first ball, if queried."""
        x, y = p.tolist()
        # The snap must see every segment that could win: search a small ball first and widen it only when a
        # segment outside it still could (see the loop), so the snap does not depend on the first radius.
        snap_radius_m = self.snap_radius_m
        cos_yaw = sin_yaw = 0.0
        if yaw_rad is not None:
            cos_yaw, sin_yaw = math.cos(yaw_rad), math.sin(yaw_rad)
        radius_m = min(snap_radius_m, _SNAP_FIRST_RADIUS_M)
        while True:
            segs, d, t = self._candidates(x, y, radius_m, first_pieces)
            first_pieces = None
            d_min = min(d) if d else math.inf
            if yaw_rad is None:
                # the nearest segment wins (the lowest id among equally near ones): settled once it lies inside
                if d_min <= radius_m or radius_m >= snap_radius_m:
                    break
                reach = min(snap_radius_m, d_min)
            else:
                k, best = self._heading_choice(segs, d, d_min, cos_yaw, sin_yaw)
                # A segment outside the ball is farther than radius_m, so it scores above radius_m − 1e-6 (its
                # distance less at most 1e-6 of alignment): a candidate scoring below that is the winner. Else
                # every segment within the heading preference of the nearest one must be a candidate.
                reach = min(snap_radius_m, d_min + _HEADING_PREFERENCE_M)
                if (d_min <= radius_m and best < radius_m - 1e-5) or reach <= radius_m or radius_m >= snap_radius_m:
                    break
            radius_m = min(snap_radius_m, max(reach, 4.0 * radius_m))
        if d_min > snap_radius_m:
            _, d_all, _ = self._candidates(x, y, float(self._tree.query(p)[0]))
            raise TridentnetError(
                f"{self._point_name(what, p)}: no drivable road within {snap_radius_m:g} m (nearest {min(d_all):.1f} m)"
            )
        if yaw_rad is None:
            k = d.index(d_min)
        seg_abx, seg_aby, seg_twin = self._v_seg_abx, self._v_seg_aby, self._v_seg_twin
        seg, t_k = segs[k], t[k]
        e, twin = self._v_seg_edge[seg], seg_twin[seg]
        dx, dy = seg_abx[seg], seg_aby[seg]
        s_fwd = self._v_seg_s0[seg] + t_k * self._v_seg_len[seg]
        foot = np.array([self._v_seg_ax[seg] + t_k * dx, self._v_seg_ay[seg] + t_k * dy])
        options: list[SnapOption] = []
        fwd_ok = yaw_rad is None or dx * cos_yaw + dy * sin_yaw >= 0.0 or twin < 0
        if fwd_ok:
            options.append(SnapOption(e, s_fwd))
        if twin >= 0 and (yaw_rad is None or not fwd_ok):
            options.append(SnapOption(twin, self._v_edge_len[twin] - s_fwd))
        return Snap(p, foot, d[k], tuple(options), yaw_rad)

    # ------------------------------------------------------------------------------------------------ routing
    def route(self, start_xy_m: npt.ArrayLike, goal_xy_m: npt.ArrayLike, start_yaw_rad: float | None = None) -> Route:
        """Shortest drivable route from the start projection to the goal projection.

        Args:
            start_xy_m: (2,) start, local metres.
            goal_xy_m: (2,) goal, local metres.
            start_yaw_rad: optional start heading (radians, CCW from east), see :meth:`snap`.

        Raises:
            TridentnetError: start or goal too far from any drivable road, or the goal unreachable from the start.
        """
        p_start = self._query_point(start_xy_m, "start")
        try:
            p_goal = self._query_point(goal_xy_m, "goal")
        except TridentnetError:  # a start error, if any, is reported first
            self._snap(p_start, start_yaw_rad, "start")
            raise
        # one ball query for the first radius of both snaps
        first = self._tree.query_ball_point(
            np.concatenate((p_start, p_goal)).reshape(2, 2),
            min(self.snap_radius_m, _SNAP_FIRST_RADIUS_M) + self._piece_half_m + 1e-6,
        )
        start = self._snap(p_start, start_yaw_rad, "start", first[0])
        goal = self._snap(p_goal, None, "goal", first[1])
        return self.route_between(start, goal)

    def route_latlon(
        self,
        start_latlon: tuple[float, float],
        goal_latlon: tuple[float, float],
        start_heading_deg: float | None = None,
    ) -> Route:
        """:meth:`route` with (lat, lon) degrees and a compass heading (degrees clockwise from north)."""
        proj = self.graph.projection
        yaw = None if start_heading_deg is None else math.pi / 2.0 - math.radians(start_heading_deg)
        return self.route(proj.to_local(*start_latlon), proj.to_local(*goal_latlon), yaw)

    def _with_node_options(self, snap: Snap, role: str, respect_heading: bool = True) -> Snap:
        """``snap`` with the edges of any graph node within :data:`NODE_SNAP_M` of its projection added as options.

        A start option on edge e at arc position s (possibly < 0: that far before e's tail) costs
        ``length(e) − s`` to leave e's head; a goal option costs ``s`` (possibly > length(e)) from e's tail. So a
        start 0.4 m before node v may leave by any way out of v at 0.4 m more, and a goal 0.4 m after node u' may
        be reached through any way into u' at 0.4 m more. With a start heading (and ``respect_heading``), ways out
        of the node behind the start must agree with it (within 90°); the start edge's own twin is never added.
        """
        edge_len, edge_to, edge_from, edge_twin = (
            self._v_edge_len,
            self._v_edge_to,
            self._v_edge_from,
            self._v_edge_twin,
        )
        near = []  # (option, node, distance to it along the edge, node is behind the start)
        for o in snap.options:
            length = edge_len[o.edge]
            if length - o.s_m <= NODE_SNAP_M:
                near.append((o, edge_to[o.edge], length - o.s_m, False))
            if o.s_m <= NODE_SNAP_M:
                near.append((o, edge_from[o.edge], o.s_m, True))
        if not near:
            return snap
        g = self.graph
        opts = list(snap.options)
        have = {o.edge for o in opts}
        heading = None if snap.yaw_rad is None else np.array([math.cos(snap.yaw_rad), math.sin(snap.yaw_rad)])
        for o, node, gap_m, behind in near:
            if role == "start":
                for e in self._out_edges[self._out_ptr[node] : self._out_ptr[node + 1]].tolist():
                    if e in have or e == edge_twin[o.edge]:
                        continue
                    if behind and heading is not None and respect_heading:
                        a, b = g.point_xy_m[g.edge_point_offsets[e] : g.edge_point_offsets[e] + 2]
                        if float((b - a) @ heading) < 0.0:
                            continue
                    opts.append(SnapOption(e, -gap_m))
                    have.add(e)
            else:
                for e in self._in_edges[self._in_ptr[node] : self._in_ptr[node + 1]].tolist():
                    if e in have:
                        continue
                    opts.append(SnapOption(e, edge_len[e] + gap_m))
                    have.add(e)
        if len(opts) == len(snap.options):
            return snap
        return Snap(snap.query_xy_m, snap.xy_m, snap.distance_m, tuple(opts), snap.yaw_rad)

    def route_between(self, start: Snap, goal: Snap) -> Route:
        """Shortest route between two snapped points (see :meth:`snap`), without a U-turn right after the start.

        One bidirectional Dijkstra (see :meth:`_search`) from the head node v of every start option u→v (one, or
        two on a two-way road without a heading, more at a junction: see :meth:`_with_node_options`) to the tail
        node of every goal option. For the search the twin v→u of each start edge is blocked (unless v has no
        other way out), and so is the twin v'→u' of each goal edge u'→v' (unless u' has no other way in). If the
        goal is then unreachable, the search is repeated with U-turns allowed and every way out of a node near the
        start, so a goal reachable in the graph is never reported unreachable.
        """
        goal = self._with_node_options(goal, "goal")
        ruled = self._with_node_options(start, "start")
        blocked_start, blocked_goal = self._uturn_blocks(ruled, goal) if self.no_uturn_at_ends else ([], [])
        found = self._search(ruled, goal, blocked_start, blocked_goal)
        if found is None:
            start = self._with_node_options(start, "start", respect_heading=False)
            if blocked_start or blocked_goal or len(start.options) > len(ruled.options):
                found = self._search(start, goal, [], [])
        if found is None:
            raise TridentnetError(
                f"{self._point_name('goal', goal.query_xy_m)} unreachable from "
                f"{self._point_name('start', start.query_xy_m)}"
            )
        edges, s_first, s_last, best_cost = found
        return self._assemble(edges, s_first, s_last, start, goal, best_cost)

    def _uturn_blocks(self, start: Snap, goal: Snap) -> tuple[list[int], list[int]]:
        """Edges to block: twins of the start edges (at a head with another way out) and of the goal edges (at
        a tail with another way in)."""
        edge_twin, out_degree, in_degree = self._v_edge_twin, self._v_out_degree, self._v_in_degree
        edge_from, edge_to = self._v_edge_from, self._v_edge_to
        blocked_start, blocked_goal = [], []
        for o in start.options:
            tw = edge_twin[o.edge]
            if tw >= 0 and out_degree[edge_to[o.edge]] > 1:
                blocked_start.append(tw)
        for o in goal.options:
            tw = edge_twin[o.edge]
            if tw >= 0 and in_degree[edge_from[o.edge]] > 1:
                blocked_goal.append(tw)
        return blocked_start, blocked_goal

    def _search(
        self, start: Snap, goal: Snap, blocked_start: list[int], blocked_goal: list[int]
    ) -> tuple[list[int], float, float, float] | None:
        """The best (edges, s_first_m, s_last_m, length_m) with ``blocked_*`` edges unusable; None: unreachable.

        The search is networkit's compiled bidirectional Dijkstra, which stops where its two frontiers meet, from
        a virtual source node (joined to the head of each start option by an edge of the rest of that option's
        edge) to a virtual target node (joined from the tail of each goal option by an edge of the goal's arc
        position on it); those few edges are added for the query and removed afterwards.
        """
        # The start twin can be only a path's first hop (it leaves a source) and the goal twin only its last (it
        # enters a goal tail), so blocking their entries for the whole search blocks exactly those U-turns. A
        # parallel edge of another way between the same nodes stays usable (its cost replaces the entry's).
        nkg = self._nk
        edge_from, edge_to, edge_twin = self._v_edge_from, self._v_edge_to, self._v_edge_twin
        saved: list[tuple[int, int, float]] = []
        blocked_pos: set[int] = set()
        replaced: dict[int, int] = {}  # CSR entry → the parallel edge whose cost it now carries
        for e in (*blocked_start, *blocked_goal):
            pos = self._v_csr_pos[e]
            if pos >= 0 and pos not in blocked_pos:
                blocked_pos.add(pos)
                u, v = edge_from[e], edge_to[e]
                saved.append((u, v, nkg.weight(u, v)))
                alt_cost = self._v_alt_cost[pos]
                if math.isfinite(alt_cost):
                    nkg.setWeight(u, v, alt_cost)
                    replaced[pos] = self._v_alt_edge[pos]
                else:
                    nkg.removeEdge(u, v)
        try:
            best_cost, best = math.inf, None
            for i, sopt in enumerate(start.options):
                for j, gopt in enumerate(goal.options):
                    if sopt.edge == gopt.edge and gopt.s_m >= sopt.s_m - 1e-9 and gopt.s_m - sopt.s_m < best_cost:
                        best_cost, best = max(0.0, gopt.s_m - sopt.s_m), ([gopt.edge], i, j)
            # a start option whose head is the tail of the goal on its own twin may not turn there (the U-turn
            # itself, without a graph hop): such an option is searched on its own, without that goal entry
            uturn_at_head = [
                bool(blocked_start)
                and any(gopt.edge in blocked_start and edge_twin[sopt.edge] == gopt.edge for gopt in goal.options)
                for sopt in start.options
            ]
            groups = [[i] for i, bad in enumerate(uturn_at_head) if bad]
            groups.append([i for i, bad in enumerate(uturn_at_head) if not bad])
            for group in groups:
                alone = len(group) == 1 and uturn_at_head[group[0]]
                found = self._shortest(start, goal, group, alone, replaced)
                if found is not None and found[0] < best_cost:
                    best_cost, best = found
        finally:
            for u, v, w in saved:
                if nkg.hasEdge(u, v):
                    nkg.setWeight(u, v, w)
                else:
                    nkg.addEdge(u, v, w)
        if best is None:
            return None
        edges, i, j = best
        return edges, start.options[i].s_m, goal.options[j].s_m, best_cost

    def _shortest(
        self, start: Snap, goal: Snap, group: list[int], no_uturn_goal: bool, replaced: dict[int, int]
    ) -> tuple[float, tuple[list[int], int, int]] | None:
        """The shortest (length_m, (edges, i, j)) from the start options ``group`` to any goal option (with
        ``no_uturn_goal``, not to the goal option on the twin of the group's one start edge)."""
        if not group:
            return None
        nkg, n = self._nk, self._n
        edge_from, edge_to, edge_len, edge_twin = (
            self._v_edge_from,
            self._v_edge_to,
            self._v_edge_len,
            self._v_edge_twin,
        )
        src, dst = n, n + 1
        sources: dict[int, tuple[float, int]] = {}
        for i in group:
            o = start.options[i]
            node, cost = edge_to[o.edge], edge_len[o.edge] - o.s_m
            if node not in sources or cost < sources[node][0]:
                sources[node] = (cost, i)
        targets: dict[int, tuple[float, int]] = {}
        no_goal_edge = edge_twin[start.options[group[0]].edge] if no_uturn_goal else -2
        for j, o in enumerate(goal.options):
            if o.edge == no_goal_edge:
                continue
            node = edge_from[o.edge]
            if node not in targets or o.s_m < targets[node][0]:
                targets[node] = (o.s_m, j)
        for node, (cost, _) in sources.items():
            nkg.addEdge(src, node, cost)
        for node, (cost, _) in targets.items():
            nkg.addEdge(node, dst, cost)
        try:
            if self._landmark_from_m is None:
                # a new object per query: networkit 11.2's BidirectionalDijkstra, rerun on a graph whose edges
                # changed, returned wrong routes (85 of 6,000 Monaco queries differed)
                search = nk.distance.BidirectionalDijkstra(nkg, src, dst, True)
            else:
                search = nk.distance.AStar(nkg, self._landmark_bound_m(list(sources), list(targets)), src, dst, True)
            search.run()
            dist = search.getDistance()
            path = search.getPath() if dist < _UNREACHABLE_M else []
        finally:
            for node in sources:
                nkg.removeEdge(src, node)
            for node in targets:
                nkg.removeEdge(node, dst)
        if not path:
            return None
        i, j = sources[path[0]][1], targets[path[-1]][1]
        if len(path) > 1:
            hops = np.asarray(path, dtype=np.int64)
            pos = self._csr_key_sorted.searchsorted(hops[:-1] * n + hops[1:])
            middle = self._csr_edge_sorted[pos].tolist()
            if replaced:  # a blocked entry that was used stood for its parallel edge
                for k, p in enumerate(pos.tolist()):
                    if p in replaced:
                        middle[k] = replaced[p]
        else:
            middle = []
        return dist, ([start.options[i].edge, *middle, goal.options[j].edge], i, j)

    def _assemble(
        self, edges: list[int], s_first: float, s_last: float, start: Snap, goal: Snap, length_m: float
    ) -> Route:
        """The :class:`Route` along ``edges`` from arc position ``s_first`` on the first edge to ``s_last`` on the
        last: start projection, the first edge's points after ``s_first``, every later edge's points after its
        tail (the previous edge's head), the last edge's points before ``s_last``, goal projection; zero-length
        steps (a projection on a point) are dropped, keeping that point's OSM id and flags."""
        g, offsets, point_s = self.graph, self._v_offsets, self._v_point_s
        # the points kept on the first and the last edge are a suffix and a prefix (arc lengths increase)
        e0 = edges[0]
        first_lo = bisect.bisect_right(point_s, s_first + 1e-9, offsets[e0], offsets[e0 + 1])
        if len(edges) == 1:
            idx = np.arange(
                first_lo, max(first_lo, bisect.bisect_left(point_s, s_last - 1e-9, first_lo, offsets[e0 + 1]))
            )
        else:
            e_last = edges[-1]
            last_hi = bisect.bisect_left(point_s, s_last - 1e-9, offsets[e_last] + 1, offsets[e_last + 1])
            # per edge, the first point index and the count taken (every point after the tail but on the ends)
            e = np.asarray(edges, dtype=np.int64)
            lo, counts = self._edge_after_tail[e], self._edge_n_after_tail[e]
            lo[0], counts[0] = first_lo, offsets[e0 + 1] - first_lo
            counts[-1] = last_hi - offsets[e_last] - 1
            ends = np.add.accumulate(counts)
            idx = (lo - ends + counts).repeat(counts) + np.arange(ends[-1])
        m = len(idx)
        # the points as complex x + iy: one 1-D gather instead of numpy's slower 2-D fancy indexing
        xy_c = np.empty(m + 2, dtype=np.complex128)
        (x0, y0), (xg, yg) = start.xy_m.tolist(), goal.xy_m.tolist()
        xy_c[0], xy_c[-1] = complex(x0, y0), complex(xg, yg)
        xy_c[1:-1] = self._point_xy_c[idx]
        flags = np.zeros(m + 2, dtype=np.uint8)
        flags[1:-1] = self._point_flags[idx]
        d_xy = xy_c[1:] - xy_c[:-1]
        step = np.hypot(d_xy.real, d_xy.imag)
        xy = xy_c.view(np.float64).reshape(m + 2, 2)
        # drop zero-length steps (a projection that falls on a node), keeping the node's id and flags
        cum = np.zeros(m + 2)
        if step.min() >= 1e-9:
            np.add.accumulate(step, out=cum[1:])
        else:
            keep = np.ones(m + 2, dtype=bool)
            keep[1:] = step >= 1e-9
            xy, flags = xy[keep], np.bitwise_or.reduceat(flags, np.flatnonzero(keep))  # keep[0] is always True
            cum = np.zeros(len(xy))
            np.add.accumulate(step[keep[1:]], out=cum[1:])
        return Route(
            length_m=float(length_m),
            osm_node_ids=self._point_osm_ids[idx].tolist(),
            polyline_local_m=xy,
            polyline_flags=flags,
            start_snap_m=start.distance_m,
            goal_snap_m=goal.distance_m,
            cumulative_m=cum,
            edges=list(edges),
            projection=g.projection,
        )
