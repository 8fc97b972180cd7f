"""The built-in synthetic world: a procedural campus in the real formats (``tridentnet world synth``).

``synthesize_world(out_dir, preset, seed)`` writes a world folder (format v1, ``docs/world-format.md``):
``roads.osm`` (imperfect OSM of the roads), ``semantic.png`` (+ sidecar, preview; true geometry + mapping
noise), ``drives/*.csv`` (routed drives with GPS noise) and ``manifest.json``. The same preset and seed give
identical bytes. :func:`generate_world` returns the same content in memory, with the true road network.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from tridentnet.geometry.projection import LocalProjection
from tridentnet.progress import progress as progress_bar
from tridentnet.scene.classes import CLASS_NAMES, UNKNOWN
from tridentnet.scene.semantic_map import SemanticMap
from tridentnet.world.format import DriveLog, WorldManifest, write_world
from tridentnet.world.synth.drives import DrivePlanner, PlannedDrive, plan_drives, usable_frames
from tridentnet.world.synth.fork import build_fork_network, plan_fork_drives, split_record
from tridentnet.world.synth.osm_writer import OFFSET_RANGE_M, osm_xml
from tridentnet.world.synth.presets import PRESETS, SynthPreset, get_preset
from tridentnet.world.synth.road_network import RoadNetwork, build_road_network
from tridentnet.world.synth.semantic_raster import rasterize

#: Near the UC San Diego campus (Gilman Drive), lat, lon in degrees.
DEFAULT_ORIGIN_LATLON = (32.8801, -117.2340)
GENERATOR_VERSION = 2

__all__ = ["DEFAULT_ORIGIN_LATLON", "PRESETS", "SynthWorld", "generate_world", "get_preset", "synthesize_world"]


@dataclass
class SynthWorld:
    """A synthetic world in memory."""

    preset: SynthPreset
    seed: int
    network: RoadNetwork
    planner: DrivePlanner
    planned: list[PlannedDrive]
    drives: list[DriveLog]
    semantic_map: SemanticMap
    osm_xml: str
    manifest: WorldManifest


def _rng(seed: int, component: int) -> np.random.Generator:
    """One independent stream per component (network, drives, raster, OSM), so that each is stable alone."""
    return np.random.default_rng([int(seed), component])


def true_road_network(world) -> tuple[RoadNetwork, SynthPreset, int] | None:
    """The true road network of a synthetic world, generated again from its manifest's preset and seed.

    Args:
        world: a :class:`tridentnet.world.format.World`.

    Returns:
        ``(network, preset, seed)``; None when the world is not this generator's, or was made by another
        generator version (its network would differ).
    """
    extra = world.manifest.extra or {}
    if world.manifest.source != "synthetic" or extra.get("generator") != "tridentnet.world.synth":
        return None
    preset, seed = extra.get("preset"), extra.get("seed")
    if extra.get("generator_version") != GENERATOR_VERSION or preset not in PRESETS or not isinstance(seed, int):
        return None
    p = PRESETS[preset]
    net = build_fork_network(_rng(seed, 0)) if p.name == "fork" else build_road_network(p, _rng(seed, 0))
    return net, p, seed


def generate_world(
    preset: str | SynthPreset = "small",
    seed: int = 0,
    origin_latlon: tuple[float, float] = DEFAULT_ORIGIN_LATLON,
    progress: bool | None = None,
) -> SynthWorld:
    """Build a synthetic world in memory; ``progress`` None shows a bar for the campus preset only."""
    p = get_preset(preset) if isinstance(preset, str) else preset
    show = (p.name == "campus") if progress is None else progress
    with progress_bar(total=3, desc=f"world synth {p.name}", unit="step", disable=not show) as bar:
        return _generate(p, seed, origin_latlon, bar)


def _generate(p: SynthPreset, seed: int, origin_latlon: tuple[float, float], bar) -> SynthWorld:
    projection = LocalProjection(float(origin_latlon[0]), float(origin_latlon[1]))
    bar.set_postfix_str("roads")
    fork = p.name == "fork"
    net = build_fork_network(_rng(seed, 0)) if fork else build_road_network(p, _rng(seed, 0))
    bar.set_postfix_str("drives")
    drive_exits: list[list[str]] = []
    if fork:
        planner, planned, drive_exits = plan_fork_drives(net, p, _rng(seed, 1))
    else:
        planner, planned = plan_drives(net, p, _rng(seed, 1))
    drives = [d.log for d in planned]
    bar.update(1)
    bar.set_postfix_str("OSM")
    # The fork world's OSM keeps the true node positions (simplified only): its exits are scored within 2 m.
    xml = osm_xml(net, projection, _rng(seed, 3), offset_range_m=(0.0, 0.0) if fork else OFFSET_RANGE_M)
    config = repr(sorted(asdict(p).items())) + repr((int(seed), tuple(origin_latlon), GENERATOR_VERSION))
    world_id = f"synth-{p.name}-{seed}-{hashlib.sha256(config.encode()).hexdigest()[:12]}"
    bar.update(1)
    bar.set_postfix_str("semantic map")
    smap = rasterize(net, p, _rng(seed, 2), world_id)
    bar.update(1)
    stats = {
        "roads": len(net.roads),
        "road_km": round(sum(r.length_m for r in net.roads) / 1000.0, 3),
        "intersections_3way": sum(1 for j in net.junctions if j.kind == "intersection" and net.degree(j.id) == 3),
        "intersections_4way": sum(1 for j in net.junctions if j.kind == "intersection" and net.degree(j.id) == 4),
        "dead_ends": sum(1 for j in net.junctions if j.kind == "dead_end"),
        "oneway_roads": sum(1 for r in net.roads if r.oneway and r.kind != "ring"),
        "roundabout_radius_m": round(net.roundabout.radius_m, 2) if net.roundabout else None,
        "drives": len(drives),
        "frames": int(sum(len(d) for d in drives)),
        "moving_frames": int(sum(int(np.sum(d.speed_mps > 0.2)) for d in drives)),
        "usable_frames_30m": int(sum(usable_frames(d) for d in drives)),
        "manoeuvres": {
            m: int(sum(d.manoeuvres.count(m) for d in planned)) for m in ("left", "right", "straight", "u_turn")
        },
    }
    extra: dict = {
        "generator": "tridentnet.world.synth",
        "generator_version": GENERATOR_VERSION,
        "preset": p.name,
        "seed": int(seed),
        "stats": stats,
    }
    notes = (
        "Procedural campus of tridentnet world synth: true geometry in the semantic map (plus mapping noise), "
        "offset and simplified geometry in the OSM file."
    )
    if fork:
        extra["junction_splits"] = split_record(net, drive_exits)
        extra["drive_exits"] = {d.drive_id: ex for d, ex in zip(drives, drive_exits, strict=True)}
        notes = (
            "Fork world of tridentnet world synth: drives split between the exits of two junctions at the known "
            "rates of extra.junction_splits (tridentnet.world.synth.fork); OSM geometry simplified, not offset."
        )
    manifest = WorldManifest(
        name=f"synth-{p.name}-seed{seed}",
        source="synthetic",
        origin_lat_deg=float(origin_latlon[0]),
        origin_lon_deg=float(origin_latlon[1]),
        classes_mapped=[v for k, v in sorted(CLASS_NAMES.items()) if k != UNKNOWN],
        world_id=world_id,
        notes=notes,
        extra=extra,
    )
    return SynthWorld(p, int(seed), net, planner, planned, drives, smap, xml, manifest)


MAP_SOURCES = ("drawn", "sensors")


def synthesize_world(
    out_dir: str | Path,
    preset: str = "small",
    seed: int = 0,
    origin_latlon: tuple[float, float] = DEFAULT_ORIGIN_LATLON,
    progress: bool | None = None,
    map_source: str = "drawn",
) -> Path:
    """Generate a synthetic world and write it to ``out_dir`` (world format v1). Returns the folder.

    ``map_source`` "sensors" replaces the drawn semantic map by the one a simulated camera + LiDAR build along
    the world's drives (``tridentnet.sensors``), from the true geometry drawn without map noise: holes where no
    beam landed, labels bleeding across borders.
    """
    if map_source not in MAP_SOURCES:
        raise ValueError(f"map_source must be one of {MAP_SOURCES}, got {map_source!r}")
    p = get_preset(preset)
    show = (p.name == "campus") if progress is None else progress
    with progress_bar(total=4, desc=f"world synth {p.name}", unit="step", disable=not show) as bar:
        world = _generate(p, seed, origin_latlon, bar)
        if map_source == "sensors":
            bar.set_postfix_str("sensor map")
            _use_sensor_map(world, show)
        bar.set_postfix_str("writing")
        root = write_world(out_dir, world.manifest, world.semantic_map, world.drives, osm_xml=world.osm_xml)
        bar.update(1)
    return root


def _use_sensor_map(world: SynthWorld, progress: bool) -> None:
    """Replace ``world``'s drawn map by the sensor-built one (a separate world id: datasets keep them apart)."""
    from tridentnet.sensors.build import MappingConfig, sensor_map

    truth = rasterize(world.network, world.preset, _rng(world.seed, 2), world.manifest.world_id, noise=False)
    smap, _, stats = sensor_map(truth, world.drives, MappingConfig(seed=world.seed), progress=progress)
    world.manifest.world_id += "-sensors"
    smap.world_id = world.manifest.world_id
    world.semantic_map = smap
    world.manifest.notes += " Semantic map built by the simulated camera + LiDAR pipeline (tridentnet.sensors)."
    world.manifest.extra["map_source"] = "sensors"
    world.manifest.extra["sensor_scans"] = stats.scans
