"""Drives between random destinations on the true road network, in the right-hand lane.

A drive starts at rest somewhere on a road, follows the shortest route (by centre-line length, on the directed
graph of roads; U-turns only at dead ends) to a destination on another road, and stops there. Its path is the
right-hand lane's centre line, joined through junctions by tangent arcs and made curvature-limited by
:func:`tridentnet.world.dynamics.smooth_path`; the speed profile (slowing for turns, halting at stop signs and
at some red lights) is :func:`tridentnet.world.dynamics.drive_along_path`.

Destinations are drawn so that left turns, right turns and straight passages through intersections come in
balanced proportions: each new drive is the best of a few random candidates for the running balance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from tridentnet.geometry.polyline import arc_length_m
from tridentnet.geometry.se2 import wrap_angle
from tridentnet.world.dynamics import drive_along_path, gps_noise, smooth_path
from tridentnet.world.format import DriveLog
from tridentnet.world.synth.presets import SynthPreset
from tridentnet.world.synth.road_network import DirectedEdge, RoadNetwork

MANOEUVRES = ("left", "right", "straight", "u_turn")
STRAIGHT_MAX_RAD = np.deg2rad(35.0)
#: how far before a ring node the approach lane ends, and how far along the ring the ring lane starts (m).
RING_APPROACH_TRIM_M = 6.0
RING_ARC_TRIM_M = 8.0
#: U-turn loop: radius (m) and where the lane ends before the dead end (m).
UTURN_POLYGON_RADIUS_M = 8.0
UTURN_CENTRE_BACK_M = 2.0
UTURN_LEAD_M = 14.0
#: paved radius of a dead end's turning bulb, around :func:`uturn_centre`.
BULB_RADIUS_M = 11.5
JOIN_RADIUS_M = 9.0
#: a left turn's arc: it ends in the far lane, where the outside front corner sweeps
#: √((R + w/2)² + front²) − R beyond the rear axle's path (1.93 m at 9 m, 1.80 m at 12 m for nuPlan's vehicle):
#: at 12 m it keeps within a 3 m lane's kerb plus DAC's 0.3 m.
LEFT_TURN_RADIUS_M = 12.0
JOIN_LEAD_M = 6.0
#: the lead at a tangent crossing: room for the whole JOIN_RADIUS_M arc of a sharp left turn, whose crossing lies
#: across the junction (the arc is cut back R tan(θ/2) along each line; the lane keeps its line up to there).
JOIN_LEAD_CROSSING_M = 25.0
FUTURE_NEEDED_M = 30.0
#: random candidate routes drawn for each drive; the one that best balances left / right / straight is kept.
N_CANDIDATES = 24


@dataclass
class PlannedDrive:
    """A route and its path, before dynamics."""

    edges: list[int]  # directed edge ids
    start_s_m: float  # arc length on the first edge's lane
    goal_s_m: float  # arc length on the last edge's lane
    path_xy_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (M, 2) dense smooth path
    stops_s_m: list[float] = field(default_factory=list)
    manoeuvres: list[str] = field(default_factory=list)  # one per junction passage
    seed: int = 0  # seed of this drive's dynamics and GPS noise
    log: DriveLog | None = None


class DrivePlanner:
    """Routes and lane-level paths on a :class:`RoadNetwork`."""

    def __init__(self, net: RoadNetwork) -> None:
        self.net = net
        self.edges: list[DirectedEdge] = net.directed_edges()
        self.lanes = [net.edge_lane(e) for e in self.edges]
        self.lane_s = [arc_length_m(p) for p in self.lanes]
        self.kind = {j.id: j.kind for j in net.junctions}
        by_road: dict[tuple[int, int], int] = {(e.road, e.sign): e.id for e in self.edges}
        #: directed edge id -> the same road driven the other way (two-way roads only)
        self.reverse = {e.id: by_road[(e.road, -e.sign)] for e in self.edges if (e.road, -e.sign) in by_road}
        pairs = list(zip(self.lanes, self.lane_s, strict=True))
        self.h_start = np.array([_heading_between(p, s, 0.0, 6.0) for p, s in pairs])  # (n_edges,) rad
        self.h_end = np.array([_heading_between(p, s, s[-1] - 6.0, s[-1]) for p, s in pairs])
        n = len(self.edges)
        rows, cols, w = [], [], []
        for e in self.edges:
            for f in self.edges:
                if f.tail != e.head:
                    continue
                if f.road == e.road and f.sign != e.sign and self.kind[e.head] != "dead_end":
                    continue  # no U-turns except at dead ends
                rows.append(e.id)
                cols.append(f.id)
                w.append(max(float(self.lane_s[f.id][-1]), 1e-3))
        self.graph = csr_matrix((w, (rows, cols)), shape=(n, n))
        self.dist, self.pred = dijkstra(self.graph, directed=True, return_predecessors=True)

    # ---- routing -------------------------------------------------------------------------------------------
    def route(self, e_start: int, e_goal: int) -> list[int] | None:
        if e_start == e_goal:
            return [e_start]
        if not np.isfinite(self.dist[e_start, e_goal]):
            return None
        out = [e_goal]
        while out[-1] != e_start:
            out.append(int(self.pred[e_start, out[-1]]))
        return out[::-1]

    def usable_range(self, e: int) -> tuple[float, float]:
        """Arc lengths on edge e's lane where a drive may start or end (clear of junction areas)."""
        ed = self.edges[e]
        lo = self._trim(ed.tail) + 5.0
        hi = self.lane_s[e][-1] - self._trim(ed.head) - 5.0
        return lo, hi

    def _trim(self, j: int) -> float:
        k = self.kind[j]
        if k == "intersection":
            return self.net.trim_m[j]
        if k == "ring":
            return RING_ARC_TRIM_M + 2.0
        return UTURN_LEAD_M

    # ---- lane-level path -----------------------------------------------------------------------------------
    def build_path(self, drive: PlannedDrive, rng: np.random.Generator) -> PlannedDrive:
        """Fill ``path_xy_m``, ``stops_s_m`` and ``manoeuvres`` of a routed drive."""
        pieces: list[np.ndarray] = []
        joins: list[np.ndarray] = []  # corner points between pieces k and k+1 (possibly none)
        stop_points: list[np.ndarray] = []
        n = len(drive.edges)
        for k, eid in enumerate(drive.edges):
            lane, s = self.lanes[eid], self.lane_s[eid]
            s0 = drive.start_s_m if k == 0 else self._trim_after(drive.edges[k - 1], eid)
            s1 = drive.goal_s_m if k == n - 1 else s[-1] - self._trim_before(eid, drive.edges[k + 1])
            piece = _cut(lane, s, s0, max(s1, s0 + 0.5))
            if pieces:
                prev = pieces[-1]
                pe = self.edges[drive.edges[k - 1]]
                node = pe.head
                kind = self.kind[node]
                if kind == "dead_end":
                    joins.append(_uturn_polygon(prev, self.net.junctions[node].xy_m))
                else:
                    x = _tangent_crossing(prev, piece)
                    joins.append(np.zeros((0, 2)) if x is None else x[None, :])
                    if kind == "intersection":
                        ctrl = self.net.junctions[node].control
                        if ctrl == "stop" or (ctrl == "signals" and rng.random() < 0.4):
                            stop_points.append(prev[-1])
            pieces.append(piece)
        pieces = _join_pieces(pieces, joins)
        path = smooth_path(np.concatenate(pieces), 0.2, JOIN_RADIUS_M)
        s_path = arc_length_m(path)
        stops = []
        for p in stop_points:
            i = int(np.argmin(np.hypot(*(path - p).T)))
            stops.append(float(s_path[i]))
        drive.path_xy_m = path
        drive.stops_s_m = sorted(stops)
        drive.manoeuvres = self.manoeuvres(drive.edges)
        return drive

    def manoeuvres(self, route: list[int]) -> list[str]:
        """One label per junction passage of a route: left / right / straight (by the heading change between
        the lanes' ends, ±35° straight; a roundabout passage counts once, approach to exit), u_turn at dead ends."""
        out: list[str] = []
        h_in_ring: float | None = None
        for a, b in zip(route[:-1], route[1:], strict=True):
            node = self.edges[a].head
            kind = self.kind[node]
            if kind == "dead_end":
                out.append("u_turn")
            elif kind == "intersection":
                out.append(_classify(self.h_end[a], self.h_start[b]))
            else:
                ring_a = self.net.roads[self.edges[a].road].kind == "ring"
                ring_b = self.net.roads[self.edges[b].road].kind == "ring"
                if ring_b and not ring_a:
                    h_in_ring = self.h_end[a]
                elif ring_a and not ring_b:
                    out.append(_classify(h_in_ring, self.h_start[b]))
        return out

    def _trim_after(self, prev: int, cur: int) -> float:
        """Arc length where edge ``cur``'s lane piece starts after coming from ``prev``."""
        node = self.edges[cur].tail
        kind = self.kind[node]
        if kind == "intersection":
            return self.net.trim_m[node]
        if kind == "dead_end":
            return UTURN_LEAD_M
        return self._ring_trim(prev, cur, entering=False)

    def _trim_before(self, cur: int, nxt: int) -> float:
        node = self.edges[cur].head
        kind = self.kind[node]
        if kind == "intersection":
            return self.net.trim_m[node]
        if kind == "dead_end":
            return UTURN_LEAD_M
        return self._ring_trim(cur, nxt, entering=True)

    def _ring_trim(self, a: int, b: int, entering: bool) -> float:
        """Trim at a ring node between edges a → b, on a's end (entering=True) or b's start."""
        ring_a = self.net.roads[self.edges[a].road].kind == "ring"
        ring_b = self.net.roads[self.edges[b].road].kind == "ring"
        if ring_a and ring_b:
            return 0.0
        mine_is_ring = ring_a if entering else ring_b
        return RING_ARC_TRIM_M if mine_is_ring else RING_APPROACH_TRIM_M


def plan_drives(
    net: RoadNetwork, preset: SynthPreset, rng: np.random.Generator, progress=None
) -> tuple[DrivePlanner, list[PlannedDrive]]:
    """Draw drives until ``preset.target_usable_frames`` (estimated from path lengths) and ``min_drives``."""
    planner = DrivePlanner(net)
    starts = [e.id for e in planner.edges if net.roads[e.road].kind != "ring"]
    starts = [e for e in starts if planner.usable_range(e)[1] > planner.usable_range(e)[0]]
    into_dead_end = [e for e in starts if planner.kind[planner.edges[e].head] == "dead_end"]
    counts = dict.fromkeys(MANOEUVRES, 0)
    drives: list[PlannedDrive] = []
    usable_est = 0.0
    while len(drives) < preset.max_drives and (
        len(drives) < preset.min_drives or usable_est < preset.target_usable_frames
    ):
        force_uturn = bool(into_dead_end) and len(drives) % preset.uturn_every == preset.uturn_every - 1
        best, best_score = None, np.inf
        for attempt in range(400):
            if best is not None and attempt >= N_CANDIDATES:
                break
            pool = into_dead_end if force_uturn else starts
            e0 = int(pool[int(rng.integers(len(pool)))])
            e1 = int(starts[int(rng.integers(len(starts)))])
            if planner.edges[e1].road == planner.edges[e0].road:
                continue
            lo0, hi0 = planner.usable_range(e0)
            lo1, hi1 = planner.usable_range(e1)
            s0 = float(rng.uniform(lo0, hi0))
            s1 = float(rng.uniform(lo1, hi1))
            # The goal is a place on a road: arrive in whichever direction is shorter (as a router would).
            options = [(e1, s1)]
            rev = planner.reverse.get(e1)
            if rev is not None:
                options.append((rev, float(np.clip(planner.lane_s[rev][-1] - s1, *planner.usable_range(rev)))))
            length, e1, s1 = min(
                ((planner.lane_s[e0][-1] - s0) + float(planner.dist[e0, g]) - (planner.lane_s[g][-1] - sg), g, sg)
                for g, sg in options
            )
            route = planner.route(e0, e1) if np.isfinite(length) else None
            if route is None:
                continue
            if not (preset.route_length_m[0] <= length <= preset.route_length_m[1]):
                continue
            c = dict(counts)
            for m in planner.manoeuvres(route):
                c[m] += 1
            trio = np.array([c["left"], c["right"], c["straight"]], dtype=np.float64)
            score = float(trio.max() - trio.min()) / max(trio.sum(), 1.0)
            if score < best_score - 1e-12:
                best, best_score = PlannedDrive(route, s0, s1), score
        if best is None:
            break
        planner.build_path(best, np.random.default_rng(rng.integers(2**32)))
        for m in best.manoeuvres:
            counts[m] += 1
        best.seed = int(rng.integers(2**32))
        best.log = drive_log(best, f"drive_{len(drives):03d}")
        drives.append(best)
        usable_est += usable_frames(best.log)
        if progress is not None:
            progress.update(1)
    return planner, drives


def drive_log(d: PlannedDrive, drive_id: str, hz: float = 10.0) -> DriveLog:
    """Dynamics and GPS noise of a planned drive (deterministic in ``d.seed``); yaw wrapped to [-π, π)."""
    r = np.random.default_rng(d.seed)
    t, xy, yaw, v = drive_along_path(
        d.path_xy_m, r, hz=hz, stops=d.stops_s_m, stop_duration_s=float(r.uniform(2.0, 5.0))
    )
    gxy, gyaw = gps_noise(xy, yaw, r, hz=hz)
    return DriveLog(drive_id, t, xy, wrap_angle(yaw), v, gxy, wrap_angle(gyaw), d.path_xy_m[-1].copy())


def usable_frames(log: DriveLog, future_m: float = FUTURE_NEEDED_M, min_speed_mps: float = 0.2) -> int:
    """Frames with speed > ``min_speed_mps`` and at least ``future_m`` of path still ahead."""
    s = arc_length_m(log.xy_m)
    return int(np.sum((log.speed_mps > min_speed_mps) & (s[-1] - s >= future_m)))


# ---- geometry helpers ----------------------------------------------------------------------------------------
def _cut(p: np.ndarray, s: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The part of polyline p (arc lengths s) between arc lengths s0 < s1, endpoints interpolated."""
    s0, s1 = max(s0, 0.0), min(s1, s[-1])
    inner = (s > s0) & (s < s1)
    a = np.array([np.interp(s0, s, p[:, 0]), np.interp(s0, s, p[:, 1])])
    b = np.array([np.interp(s1, s, p[:, 0]), np.interp(s1, s, p[:, 1])])
    return np.vstack([a, p[inner], b])


def _heading_between(p: np.ndarray, s: np.ndarray, s0: float, s1: float) -> float:
    a = np.array([np.interp(s0, s, p[:, 0]), np.interp(s0, s, p[:, 1])])
    b = np.array([np.interp(s1, s, p[:, 0]), np.interp(s1, s, p[:, 1])])
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def _end_heading(p: np.ndarray) -> float:
    d = p[-1] - p[max(len(p) - 4, 0)]
    return float(np.arctan2(d[1], d[0]))


def _start_heading(p: np.ndarray) -> float:
    d = p[min(3, len(p) - 1)] - p[0]
    return float(np.arctan2(d[1], d[0]))


def _classify(h_in: float | None, h_out: float) -> str:
    if h_in is None:
        return "straight"
    dh = float(wrap_angle(h_out - h_in))
    if abs(dh) < STRAIGHT_MAX_RAD:
        return "straight"
    return "left" if dh > 0 else "right"


def _tangent_crossing(prev: np.ndarray, nxt: np.ndarray) -> np.ndarray | None:
    """Where the tangent at prev's end meets the tangent at nxt's start (ahead of both), or None."""
    a, b = prev[-1], nxt[0]
    ha, hb = _end_heading(prev), _start_heading(nxt)
    if abs(float(wrap_angle(hb - ha))) < np.deg2rad(8.0):
        return None
    ua = np.array([np.cos(ha), np.sin(ha)])
    ub = np.array([np.cos(hb), np.sin(hb)])
    m = np.column_stack([ua, ub])  # a + t ua = b - r ub
    try:
        t, r = np.linalg.solve(m, b - a)
    except np.linalg.LinAlgError:
        return None
    gap = float(np.hypot(*(b - a)))
    if t <= 0 or r <= 0 or t > 2 * gap + 5 or r > 2 * gap + 5:
        return None
    return a + t * ua


def uturn_centre(end_xy_m: np.ndarray, heading_in_rad: float) -> np.ndarray:
    """Centre (2,) of the U-turn loop (and of the paved turning bulb) at a dead end reached with this heading."""
    return end_xy_m - UTURN_CENTRE_BACK_M * np.array([np.cos(heading_in_rad), np.sin(heading_in_rad)])


def _uturn_polygon(prev: np.ndarray, end_xy_m: np.ndarray) -> np.ndarray:
    """Corner points of a counter-clockwise loop around the turning bulb (filleted later to ~7 m radius)."""
    h = _end_heading(prev)
    q = uturn_centre(end_xy_m, h)
    a0 = h - np.pi / 2  # the direction to the right of travel
    ang = a0 + np.deg2rad(np.array([-30.0, 30.0, 90.0, 150.0, 210.0]))
    return q + UTURN_POLYGON_RADIUS_M * np.column_stack([np.cos(ang), np.sin(ang)])


def _straight_lead_m(p: np.ndarray, max_m: float, tol_m: float = 0.05) -> float:
    """How far (m, ≤ ``max_m``) a polyline (M, 2) stays within ``tol_m`` of the line along its first heading."""
    h = _start_heading(p)
    u = np.array([np.cos(h), np.sin(h)])
    rel = p - p[0]
    s = arc_length_m(p)
    off = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    bad = np.nonzero((off > tol_m) | (s > max_m))[0]
    return float(s[bad[0] - 1]) if len(bad) and bad[0] > 0 else float(min(s[-1], max_m))


def _turn_left_rad(prev: np.ndarray, nxt: np.ndarray) -> float:
    """Signed heading change (rad, positive = left) from the end of ``prev`` to the start of ``nxt``."""
    return float(wrap_angle(_start_heading(nxt) - _end_heading(prev)))


def _join_pieces(pieces: list[np.ndarray], joins: list[np.ndarray]) -> list[np.ndarray]:
    """Pieces joined through their corner points by tangent arcs (JOIN_RADIUS_M), as dense polylines.

    Each join is smoothed on its own: the last JOIN_LEAD_M of the piece before, the corner points and the first
    JOIN_LEAD_M of the piece after, so that the corners at the pieces' ends get room for their arcs. A join through
    one tangent crossing leads in and out along the lanes' straight ends (up to JOIN_LEAD_CROSSING_M) and gets a
    single arc, LEFT_TURN_RADIUS_M for a left turn of more than 60°.
    """
    out: list[np.ndarray] = []
    cur = pieces[0]
    for nxt, mids in zip(pieces[1:], joins, strict=True):
        s_cur, s_nxt = arc_length_m(cur), arc_length_m(nxt)
        lead_a = min(JOIN_LEAD_M, 0.45 * s_cur[-1])
        lead_b = min(JOIN_LEAD_M, 0.45 * s_nxt[-1])
        if len(mids) == 1:  # as far back (ahead) as the lane stays on the line through the crossing
            lead_a = max(lead_a, _straight_lead_m(cur[::-1], min(JOIN_LEAD_CROSSING_M, 0.45 * s_cur[-1])))
            lead_b = max(lead_b, _straight_lead_m(nxt, min(JOIN_LEAD_CROSSING_M, 0.45 * s_nxt[-1])))
        keep = _cut(cur, s_cur, 0.0, s_cur[-1] - lead_a)
        tail = _cut(nxt, s_nxt, lead_b, s_nxt[-1])
        if len(mids) == 1:
            # A tangent crossing: the lanes' ends lie on the lines through it, so leaving them out gives the arc
            # the whole lead on both sides. With them in, a left turn (whose crossing lies across the junction)
            # got an arc of about half the radius, and the vehicle's outside front corner swept over the far kerb.
            coarse = np.vstack([keep[-1], mids[0], tail[0]])
        elif len(mids):
            coarse = np.vstack([keep[-1], cur[-1], *mids, nxt[0], tail[0]])
        else:
            coarse = np.vstack([keep[-1], cur[-1], nxt[0], tail[0]])
        radius = JOIN_RADIUS_M
        if len(mids) == 1 and _turn_left_rad(cur, nxt) > np.deg2rad(60.0):
            radius = LEFT_TURN_RADIUS_M
        # A single corner may use (nearly) the whole lead on each side for its arc.
        join = smooth_path(coarse, 0.2, radius, max_cutback_share=0.95 if len(coarse) == 3 else 0.5)
        out += [keep[:-1], join[:-1]]
        cur = tail
    out.append(cur)
    return out
