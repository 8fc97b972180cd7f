"""The fork world (``world synth --preset fork``): two junctions where drives split between exits at known rates.

Layout (local metres, x east / y north)::

                                 north (dead end, 0,+L)
                                   |
    west (dead end) ---- J1 ------ J2 ---- east (dead end)
                          |
                        entry (dead end, south)

Every drive starts at rest on the entry road heading north, 35–115 m before J1. At J1 (a T junction) it turns
left onto ``west`` or right onto ``east_link`` at :data:`FORK_SPLITS` ``J1`` (50/50); after a right turn, at J2
it goes straight onto ``east`` or turns left onto ``north`` (70/30). It stops 45–75 m into its exit road. Each
choice is an independent draw of the seeded generator, so the counts per exit are binomial around the rates.

The true rates, the junctions and the exit roads' centre lines (true geometry) are recorded in the world
manifest under ``extra["junction_splits"]``, and each drive's exits under ``extra["drive_exits"]``, so that
evaluation can compare predicted exit probabilities with them (``docs/multimodality.md``). Junctions are
uncontrolled and have no crosswalks: the road graph's nodes are exactly the junctions and the dead ends.
"""

from __future__ import annotations

import numpy as np

from tridentnet.world.dynamics import resample_polyline
from tridentnet.world.synth.drives import DrivePlanner, PlannedDrive, drive_log
from tridentnet.world.synth.presets import SynthPreset
from tridentnet.world.synth.road_network import GEOMETRY_SPACING_M, Junction, Road, RoadNetwork

#: junction → (approach road, {exit road: probability}); J2 is reached only from ``east_link``.
FORK_SPLITS: dict[str, tuple[str, dict[str, float]]] = {
    "J1": ("entry", {"west": 0.5, "east_link": 0.5}),
    "J2": ("east_link", {"east": 0.7, "north": 0.3}),
}
#: junction and dead-end positions (local metres).
_NODES: dict[str, tuple[float, float]] = {
    "J1": (0.0, 0.0),
    "J2": (130.0, 0.0),
    "S": (0.0, -150.0),
    "W": (-130.0, 0.0),
    "E": (260.0, 0.0),
    "N": (130.0, 130.0),
}
#: road name → (start node, end node, OSM name).
_ROADS: dict[str, tuple[str, str, str]] = {
    "entry": ("S", "J1", "Fork Entry Road"),
    "west": ("J1", "W", "West Branch"),
    "east_link": ("J1", "J2", "East Link"),
    "east": ("J2", "E", "East Branch"),
    "north": ("J2", "N", "North Branch"),
}
#: where a drive starts: metres before J1's stop line; where it stops: metres into the exit road's usable lane.
START_BEFORE_J1_M = (35.0, 115.0)
GOAL_INTO_EXIT_M = (45.0, 75.0)


def build_fork_network(rng: np.random.Generator) -> RoadNetwork:
    """The fork world's true road network (lane widths drawn from ``rng``; the layout is fixed)."""
    names = list(_NODES)
    junctions = []
    for i, n in enumerate(names):
        kind = "intersection" if n.startswith("J") else "dead_end"
        junctions.append(Junction(i, np.array(_NODES[n], dtype=np.float64), kind, "none", False))
    roads = []
    for i, (a, b, osm_name) in enumerate(_ROADS.values()):
        pa, pb = np.array(_NODES[a]), np.array(_NODES[b])
        centre = resample_polyline(np.vstack([pa, pb]), GEOMETRY_SPACING_M)
        lane_w = float(np.round(rng.uniform(3.2, 3.6), 2))
        roads.append(
            Road(i, names.index(a), names.index(b), centre, 2, lane_w, False, osm_name, "residential", "street")
        )
    allxy = np.concatenate([r.centre_xy_m for r in roads])
    bounds = (float(allxy[:, 0].min()), float(allxy[:, 1].min()), float(allxy[:, 0].max()), float(allxy[:, 1].max()))
    net = RoadNetwork(roads, junctions, None, bounds, [])
    for j in junctions:
        widths = [roads[r].width_m for r in net.incident_roads(j.id)]
        net.trim_m[j.id] = 6.0 + max(widths) if j.kind == "intersection" else 0.0
    return net


#: the layout's road names by road index.
ROAD_KEYS: tuple[str, ...] = tuple(_ROADS)


def road_index(net: RoadNetwork, key: str) -> int:
    """Index in ``net.roads`` of the road called ``key`` in :data:`FORK_SPLITS` / the layout."""
    return ROAD_KEYS.index(key)


def _edge(planner: DrivePlanner, net: RoadNetwork, key: str) -> int:
    """The directed edge driving road ``key`` away from the entry (start node → end node)."""
    r = road_index(net, key)
    return next(e.id for e in planner.edges if e.road == r and e.sign == 1)


def plan_fork_drives(
    net: RoadNetwork, preset: SynthPreset, rng: np.random.Generator
) -> tuple[DrivePlanner, list[PlannedDrive], list[list[str]]]:
    """``preset.min_drives`` drives through the fork with exits drawn at :data:`FORK_SPLITS`.

    Returns:
        (the planner, the drives, each drive's exit roads in order, e.g. ``["east_link", "north"]``).
    """
    planner = DrivePlanner(net)
    e_entry = _edge(planner, net, "entry")
    lo, hi = planner.usable_range(e_entry)
    drives: list[PlannedDrive] = []
    exits: list[list[str]] = []
    for i in range(preset.min_drives):
        chosen: list[str] = []
        at = "J1"
        while at in FORK_SPLITS:
            _, rates = FORK_SPLITS[at]
            names = list(rates)
            pick = names[int(rng.choice(len(names), p=[rates[n] for n in names]))]
            chosen.append(pick)
            at = _ROADS[pick][1]
        s0 = float(np.clip(hi - rng.uniform(*START_BEFORE_J1_M), lo, hi))
        e_goal = _edge(planner, net, chosen[-1])
        glo, ghi = planner.usable_range(e_goal)
        s1 = float(np.clip(glo + rng.uniform(*GOAL_INTO_EXIT_M), glo, ghi))
        route = planner.route(e_entry, e_goal)
        if route is None or [ROAD_KEYS[planner.edges[e].road] for e in route[1:]] != chosen:
            raise RuntimeError(f"fork world: no route through {chosen}")  # the fixed layout always has one
        d = PlannedDrive(route, s0, s1)
        planner.build_path(d, np.random.default_rng(rng.integers(2**32)))
        d.seed = int(rng.integers(2**32))
        d.log = drive_log(d, f"drive_{i:03d}")
        drives.append(d)
        exits.append(chosen)
    return planner, drives, exits


def split_record(net: RoadNetwork, drive_exits: list[list[str]]) -> list[dict]:
    """The manifest's ``junction_splits``: per junction its position, approach, and per exit the true rate, the
    number of drives that took it and the exit road's centre line leaving the junction (local metres)."""
    out = []
    for name, (approach, rates) in FORK_SPLITS.items():
        j = next(k for k, n in enumerate(_NODES) if n == name)
        entry = []
        for ex, rate in rates.items():
            road = net.roads[road_index(net, ex)]
            entry.append(
                {
                    "road": ex,
                    "osm_name": road.name,
                    "rate": rate,
                    "n_drives": sum(ex in d for d in drive_exits),
                    "centre_xy_m": [[round(float(v), 3) for v in p] for p in road.centre_xy_m[::20]],
                }
            )
        out.append(
            {
                "junction": name,
                "xy_m": [float(v) for v in net.junctions[j].xy_m],
                "approach_road": approach,
                "n_drives": sum(approach in d or (approach == "entry") for d in drive_exits),
                "exits": entry,
            }
        )
    return out
