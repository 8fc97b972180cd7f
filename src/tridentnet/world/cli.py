"""``tridentnet world``: make worlds (``world synth``) and, where installed, import real ones (``world import``).

Other world sources plug in through ``tridentnet.world.importers.cli.register_import(world_subparsers)``, which
is called when that module exists.
"""

from __future__ import annotations

import argparse
import importlib
import json
from pathlib import Path

from tridentnet.errors import TridentnetError


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0 (seeds); anything else is a usage error (exit 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    world = subparsers.add_parser(
        "world",
        help="make or import a world (roads, semantic map, drives)",
        description="Worlds are folders of an OSM file, a global semantic map and drive logs (docs/world-format.md).",
    )
    world.set_defaults(func=lambda args: _help(world))
    sub = world.add_subparsers(dest="world_command", metavar="SUBCOMMAND")
    s = sub.add_parser(
        "synth",
        help="generate the built-in synthetic campus world",
        description="Generate a procedural campus: a street grid with curves, T- and 4-way junctions, a "
        "roundabout, dead ends and one-ways, written as OSM, a semantic map and routed 10 Hz drives. "
        "Deterministic: the same preset and seed give identical bytes.",
    )
    s.add_argument("--out", required=True, type=Path, metavar="DIR", help="world folder to write")
    s.add_argument(
        "--preset",
        default="small",
        metavar="NAME",
        help="small (~500 m square, seconds; for tests) or campus (~2 km square, ≥ 9,000 H10-S3 samples)",
    )
    s.add_argument("--seed", type=non_negative_int, default=0, metavar="N", help="random seed (default 0)")
    s.add_argument(
        "--origin",
        default=None,
        metavar="LAT,LON",
        help="lat/lon of the local frame's origin (default near UC San Diego, 32.8801,-117.2340)",
    )
    s.add_argument(
        "--map-source",
        choices=("drawn", "sensors"),
        default="drawn",
        help="drawn: the semantic map drawn from the true geometry (default); sensors: built by a simulated "
        "camera + LiDAR along the drives (docs/mapping.md)",
    )
    s.set_defaults(func=_synth)
    try:
        importers = importlib.import_module("tridentnet.world.importers.cli")
    except ModuleNotFoundError as exc:
        if exc.name not in ("tridentnet.world.importers.cli", "tridentnet.world.importers"):
            raise
    else:
        importers.register_import(sub)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _parse_origin(text: str | None) -> tuple[float, float]:
    from tridentnet.world.synth import DEFAULT_ORIGIN_LATLON

    if text is None:
        return DEFAULT_ORIGIN_LATLON
    parts = text.split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise TridentnetError(f"--origin '{text}': expected LAT,LON in degrees") from None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise TridentnetError(f"--origin '{text}': not a valid latitude, longitude")
    return lat, lon


def _synth(args: argparse.Namespace) -> int:
    from tridentnet.world.synth import get_preset, synthesize_world

    get_preset(args.preset)  # unknown preset: one line, exit 2, before any work
    origin = _parse_origin(args.origin)
    if args.out.exists() and not args.out.is_dir():
        raise TridentnetError(f"{args.out}: exists and is not a folder")
    root = synthesize_world(args.out, args.preset, args.seed, origin, map_source=args.map_source)
    manifest = json.loads((root / "manifest.json").read_text())
    st = manifest["extra"]["stats"]
    print(
        f"wrote {root}: {st['roads']} roads ({st['road_km']} km), {st['drives']} drives, {st['frames']} frames "
        f"({st['usable_frames_30m']} moving with 30 m ahead)"
    )
    return 0
