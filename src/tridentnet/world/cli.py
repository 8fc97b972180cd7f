"""``tridentnet world``: make worlds (``world synth``) and import real ones (``world import``, registered by
:func:`tridentnet.world.importers.cli.register_import`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tridentnet.cli_args import add_quiet, lat_lon, non_negative_int
from tridentnet.errors import TridentnetError
from tridentnet.world.importers import cli as importers_cli


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``world synth`` and ``world import av2|lanelet2``."""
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
        help="small (~500 m square, seconds; for tests), campus (~2 km square, ≥ 9,000 H10-S3 samples) or fork "
        "(two junctions where 80 drives split 50/50 and 70/30; docs/multimodality.md)",
    )
    s.add_argument("--seed", type=non_negative_int, default=0, metavar="N", help="random seed (default 0)")
    s.add_argument(
        "--origin",
        type=lat_lon,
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
    add_quiet(s)
    s.set_defaults(func=_synth)
    importers_cli.register_import(sub)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _synth(args: argparse.Namespace) -> int:
    from tridentnet.io import OutputLock
    from tridentnet.world.synth import DEFAULT_ORIGIN_LATLON, get_preset, synthesize_world

    get_preset(args.preset)  # unknown preset: one line, exit 2, before any work
    origin = DEFAULT_ORIGIN_LATLON if args.origin is None else args.origin
    if args.out.exists() and not args.out.is_dir():
        raise TridentnetError(f"{args.out}: exists and is not a folder")
    with OutputLock(args.out, "world synth"):
        root = synthesize_world(
            args.out, args.preset, args.seed, origin, map_source=args.map_source, progress=False if args.quiet else None
        )
    manifest = json.loads((root / "manifest.json").read_text())
    st = manifest["extra"]["stats"]
    print(
        f"{root}: synthetic world, {st['roads']} roads ({st['road_km']} km), {st['drives']} drives, "
        f"{st['frames']} frames ({st['usable_frames_30m']} moving with 30 m ahead)"
    )
    return 0
