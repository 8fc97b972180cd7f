"""``tridentnet world import av2|lanelet2``: registered by ``tridentnet.world.cli`` via :func:`register_import`."""

from __future__ import annotations

import argparse
import sys
import warnings

from tridentnet.io import OutputLock
from tridentnet.world.cli import non_negative_int


def register_import(world_subparsers: argparse._SubParsersAction) -> None:
    """Add ``import av2`` and ``import lanelet2`` under the ``world`` command group."""
    p = world_subparsers.add_parser("import", help="import a real map and drives (Argoverse 2, Lanelet2) as a world")
    sub = p.add_subparsers(dest="import_source", metavar="SOURCE")
    sub.required = True

    a = sub.add_parser(
        "av2",
        help="Argoverse 2 sensor logs or motion-forecasting scenarios",
        description="One world per city (per area of a city when its logs lie far apart): a single "
        "world is written to --out, several to --out/<CITY> (or <CITY>-<k>).",
    )
    a.add_argument("path", help="a sensor-log folder, a scenario folder, or a folder holding several")
    a.add_argument("--out", required=True, help="output world folder")
    a.add_argument("--osm", default=None, help="use this real OSM extract as roads.osm instead of the lane graph")
    a.add_argument(
        "--tracks",
        choices=("ego", "all"),
        default="ego",
        help="ego: the AV only; all: also every moving vehicle track of a scenario (default ego)",
    )
    a.add_argument(
        "--min-track-m",
        type=float,
        default=20.0,
        help="minimum path length of a non-ego track to become a drive, metres (default 20)",
    )
    a.add_argument("--seed", type=non_negative_int, default=0, help="seed of the GPS noise and OSM offsets (default 0)")
    a.set_defaults(func=_run_av2)

    ll = sub.add_parser("lanelet2", help="a Lanelet2 HD map (OSM XML); drives generated along lanelet sequences")
    ll.add_argument("file", help="Lanelet2 .osm file")
    ll.add_argument("--out", required=True, help="output world folder")
    ll.add_argument("--drives", type=int, default=20, help="number of drives to generate (default 20)")
    ll.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    ll.set_defaults(func=_run_lanelet2)


def _print_warnings(caught: list[warnings.WarningMessage]) -> None:
    for w in caught:
        print(f"tridentnet: warning: {w.message}", file=sys.stderr)


def _run_av2(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.av2 import import_av2

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with OutputLock(args.out, "world import av2"):
                results = import_av2(
                    args.path, args.out, osm=args.osm, tracks=args.tracks, seed=args.seed, min_track_m=args.min_track_m
                )
        finally:
            _print_warnings(caught)
    for r in results:
        lengths = ", ".join(f"{x:.0f}" for x in r.drive_lengths_m)
        print(f"{r.path}: AV2 {r.city} world, {r.n_drives} drive(s), lengths {lengths} m")
    return 0


def _run_lanelet2(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.lanelet2 import import_lanelet2

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with OutputLock(args.out, "world import lanelet2"):
                path, lengths = import_lanelet2(args.file, args.out, n_drives=args.drives, seed=args.seed)
        finally:
            _print_warnings(caught)
    print(
        f"{path}: Lanelet2 world, {len(lengths)} drive(s), {min(lengths):.0f}-{max(lengths):.0f} m "
        f"(total {sum(lengths) / 1000:.2f} km)"
    )
    return 0
