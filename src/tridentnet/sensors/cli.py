"""``tridentnet map build``: a world's semantic map rebuilt from simulated camera + LiDAR along its drives."""

from __future__ import annotations

import argparse
from pathlib import Path

from tridentnet.cli_args import add_quiet, non_negative_int, positive_float, positive_int
from tridentnet.errors import TridentnetError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``map``."""
    m = subparsers.add_parser(
        "map",
        help="build semantic maps from sensors (camera + LiDAR)",
        description="Semantic mapping from a simulated camera and LiDAR (docs/mapping.md).",
    )
    m.set_defaults(func=lambda args: _help(m))
    sub = m.add_subparsers(dest="map_command", metavar="SUBCOMMAND")
    b = sub.add_parser(
        "build",
        help="map a world's drives with a simulated camera, LiDAR and noisy segmenter",
        description="Drive the world's drives with a VLP-16-like LiDAR and a forward camera (or the rig of "
        "--rig), label the LiDAR's ground points with a noisy segmentation of the camera image, and fuse them into "
        "MAP/semantic.png (+ .json, confidence.png) on the world's map grid. Resumes from MAP/partial/.",
    )
    b.add_argument("--world", required=True, type=Path, metavar="DIR", help="world folder (its map is the truth)")
    b.add_argument("--out", required=True, type=Path, metavar="MAP", help="map folder to write")
    b.add_argument("--drives", default=None, metavar="ID,ID", help="drives to map (default: all)")
    b.add_argument("--rig", type=Path, default=None, metavar="YAML", help="rig calibration (default: built-in)")
    b.add_argument(
        "--max-range", type=positive_float, default=None, metavar="M", help="mapping range, metres (default 15)"
    )
    b.add_argument(
        "--stride", type=positive_int, default=1, metavar="N", help="scan at most every N-th frame (default 1)"
    )
    b.add_argument(
        "--min-support",
        type=non_negative_int,
        default=None,
        metavar="N",
        help="observations of a class within the 1 m square around a cell it needs to take that class "
        "(default 8; 0: off)",
    )
    b.add_argument("--seed", type=non_negative_int, default=0, metavar="N", help="random seed (default 0)")
    add_quiet(b)
    b.set_defaults(func=_build)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _build(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tridentnet.sensors.build import MappingConfig, build_map
    from tridentnet.sensors.calibration import load_rig

    if args.stride < 1 or args.seed < 0 or (args.max_range is not None and not args.max_range > 0):
        raise TridentnetError("--stride must be >= 1, --seed >= 0 and --max-range > 0")
    rig = load_rig(args.rig) if args.rig is not None else None
    config = MappingConfig(scan_stride=args.stride, seed=args.seed)
    if args.max_range is not None:
        config = replace(config, max_range_m=args.max_range)
    if args.min_support is not None:
        config = replace(config, min_support=args.min_support)
    drives = [d for d in args.drives.split(",") if d] if args.drives else None
    r = build_map(args.world, args.out, drives, rig=rig, config=config)
    observed = int((r.confidence > 0).sum())
    print(
        f"wrote {r.out_dir}: {r.stats.scans} scans ({len(r.drives_built)} drives mapped, "
        f"{len(r.drives_resumed)} resumed), {observed} cells observed "
        f"({observed * r.semantic_map.resolution_m_per_px**2 / 1e4:.2f} ha)"
    )
    return 0
