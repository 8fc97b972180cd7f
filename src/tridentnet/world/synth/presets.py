"""Presets of the synthetic world: sizes, densities and drive budgets."""

from __future__ import annotations

from dataclasses import dataclass

from tridentnet.errors import TridentnetError


@dataclass(frozen=True)
class SynthPreset:
    """Parameters of one synthetic world (lengths in metres)."""

    name: str
    size_m: float  # side of the square area holding the street grid
    spacing_m: tuple[float, float]  # range of the distance between neighbouring parallel streets
    remove_edge_fraction: float  # share of grid edges removed (T-junctions, bends)
    bend_radius_m: tuple[float, float]  # curves where a street bends at a former crossing
    bump_fraction: float  # share of straight block edges given an S-shaped bump
    bump_radius_m: tuple[float, float]
    ring_radius_m: tuple[float, float]  # roundabout centre-line radius
    n_dead_ends: int
    spur_length_m: tuple[float, float]
    oneway_fraction: float
    min_oneways: int
    unmarked_fraction: float  # share of streets without painted lines
    control_probs: tuple[float, float, float]  # none, stop, signals at intersections
    min_drives: int
    max_drives: int
    target_usable_frames: int  # frames with speed > 0.2 m/s and ≥ 30 m of future path
    route_length_m: tuple[float, float]
    uturn_every: int  # every k-th drive starts heading into a dead end (so it U-turns)
    map_margin_m: float = 40.0


PRESETS: dict[str, SynthPreset] = {
    "small": SynthPreset(
        name="small",
        size_m=600.0,
        spacing_m=(92.0, 110.0),
        remove_edge_fraction=0.08,
        bend_radius_m=(15.0, 45.0),
        bump_fraction=0.3,
        bump_radius_m=(50.0, 150.0),
        ring_radius_m=(16.0, 20.0),
        n_dead_ends=2,
        spur_length_m=(44.0, 50.0),
        oneway_fraction=0.15,
        min_oneways=2,
        unmarked_fraction=0.15,
        control_probs=(0.4, 0.35, 0.25),
        min_drives=6,
        max_drives=12,
        target_usable_frames=500,
        route_length_m=(60.0, 120.0),
        uturn_every=3,
    ),
    "campus": SynthPreset(
        name="campus",
        size_m=2000.0,
        spacing_m=(150.0, 200.0),
        remove_edge_fraction=0.15,
        bend_radius_m=(15.0, 60.0),
        bump_fraction=0.25,
        bump_radius_m=(50.0, 150.0),
        ring_radius_m=(16.0, 22.0),
        n_dead_ends=12,
        spur_length_m=(45.0, 60.0),
        oneway_fraction=0.15,
        min_oneways=4,
        unmarked_fraction=0.15,
        control_probs=(0.4, 0.35, 0.25),
        min_drives=16,
        max_drives=200,
        target_usable_frames=12000,
        route_length_m=(200.0, 600.0),
        uturn_every=4,
    ),
    # The fork world (tridentnet.world.synth.fork): a fixed layout; only map_margin_m and min_drives are read.
    "fork": SynthPreset(
        name="fork",
        size_m=400.0,
        spacing_m=(130.0, 130.0),
        remove_edge_fraction=0.0,
        bend_radius_m=(15.0, 15.0),
        bump_fraction=0.0,
        bump_radius_m=(50.0, 50.0),
        ring_radius_m=(16.0, 16.0),
        n_dead_ends=4,
        spur_length_m=(130.0, 130.0),
        oneway_fraction=0.0,
        min_oneways=0,
        unmarked_fraction=0.0,
        control_probs=(1.0, 0.0, 0.0),
        min_drives=80,
        max_drives=80,
        target_usable_frames=0,
        route_length_m=(100.0, 400.0),
        uturn_every=1000,
    ),
}


def get_preset(name: str) -> SynthPreset:
    """The preset called ``name``; an unknown name is a :class:`TridentnetError` listing the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise TridentnetError(f"unknown world preset {name!r} (known: {', '.join(sorted(PRESETS))})") from None
