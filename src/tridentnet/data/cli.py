"""``tridentnet dataset build | info | export | import | merge | alternatives``."""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path

from tridentnet.cli_args import add_quiet, non_negative_int, positive_float, positive_int
from tridentnet.errors import TridentnetError


def _add_rule_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", help="h10s3 (10 waypoints 3 m apart) or h15s2 (15 waypoints 2 m apart)")
    p.add_argument("--horizon", type=positive_int, help="H, the number of waypoints (with --spacing)")
    p.add_argument("--spacing", type=positive_float, help="S, metres between waypoints (with --horizon)")


def _config(args: argparse.Namespace, default_preset: str | None = None):
    from tridentnet.data.build import resolve_config

    preset = args.preset
    if preset is None and args.horizon is None and args.spacing is None:
        preset = default_preset
    if preset is not None and (args.horizon is not None or args.spacing is not None):
        raise TridentnetError("give either --preset or --horizon and --spacing, not both")
    if preset is None and (args.horizon is None or args.spacing is None):
        raise TridentnetError("give --preset h10s3|h15s2, or both --horizon H and --spacing S")
    extra = {}
    if getattr(args, "split_seed", None) is not None:
        extra["split_seed"] = args.split_seed
    if getattr(args, "frame_stride", None) is not None:
        extra["frame_stride"] = args.frame_stride
    if getattr(args, "image_codec", None) is not None:
        extra["image_codec"] = args.image_codec
    if getattr(args, "perturb", None) is not None:
        extra["perturb_fraction"] = args.perturb
        extra["perturb_lateral_m"] = args.perturb_lateral_m
        extra["perturb_yaw_rad"] = math.radians(args.perturb_yaw_deg)
    return resolve_config(preset, args.horizon, args.spacing, **extra)


def _cmd_build(args: argparse.Namespace) -> int:
    from tridentnet.data.build import build_dataset

    cfg = _config(args)
    m = build_dataset(args.world, args.out, cfg, workers=args.workers, progress=not args.quiet)
    n_drives = f"{len(m['splits']['train'])} / {len(m['splits']['test'])} drives"
    print(
        f"{args.out}: {m['n_train']} train / {m['n_test']} test samples "
        f"(H={m['horizon']}, S={m['spacing_m']:g} m; {n_drives})"
    )
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from tridentnet.data.store import DatasetReader

    info = DatasetReader(args.dataset).info()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{args.dataset}: H={info['horizon']}, S={info['spacing_m']:g} m")
    print(f"  train: {info['n_train']} samples from {len(info['train_drives'])} drives")
    print(f"  test:  {info['n_test']} samples from {len(info['test_drives'])} drives")
    for split in ("train", "test"):
        counts = ", ".join(f"{k} {v}" for k, v in info["manoeuvres"][split].items())
        print(f"  {split} manoeuvres: {counts}")
    return 0


def _check_format(fmt: str) -> None:
    if fmt != "avl-v1":
        raise TridentnetError(f"unknown dataset format {fmt!r} (supported: avl-v1)")


def _cmd_export(args: argparse.Namespace) -> int:
    from tridentnet.data.avl_v1 import export_avl_v1

    _check_format(args.format)
    out = export_avl_v1(args.dataset, args.out, progress=not args.quiet)
    print(f"{out}: written in the avl-v1 layout")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from tridentnet.data.avl_v1 import import_avl_v1, rule_from_index
    from tridentnet.data.build import resolve_config

    _check_format(args.format)
    recorded = rule_from_index(args.source)
    if recorded is not None and args.preset is None and args.horizon is None and args.spacing is None:
        cfg = resolve_config(None, recorded[0], recorded[1])  # the rule the export was built with
    else:
        cfg = _config(args, default_preset="h10s3")
    m = import_avl_v1(args.source, args.out, cfg, progress=not args.quiet)
    print(f"{args.out}: {m['n_train']} train / {m['n_test']} test samples imported from {args.source}")
    return 0


def _cmd_merge(args: argparse.Namespace) -> int:
    from tridentnet.data.multi import merge_datasets, parse_source

    m = merge_datasets([parse_source(s) for s in args.sources], args.out)
    print(
        f"{args.out}: {m['n_train']} train / {m['n_test']} test samples from {len(m['merged_from'])} datasets "
        f"({len(m['splits']['train'])} / {len(m['splits']['test'])} drives)"
    )
    return 0


def _cmd_alternatives(args: argparse.Namespace) -> int:
    from tridentnet.data.alternatives import (
        ALTERNATIVES_FILE,
        AlternativesConfig,
        alternatives_figure,
        write_alternatives,
    )

    cfg = AlternativesConfig(max_fit_m=args.max_fit_m, max_heading_deg=args.max_heading_deg)
    summaries = write_alternatives(args.data, args.world, cfg, progress=not args.quiet)
    for name, s in summaries.items():
        print(
            f"{name}: {s['n_with_alternatives']} of {s['n_samples']} samples with {s['n_alternatives']} alternative "
            f"futures ({s['n_approaching']} approach a junction; the taken exit's path drawn the same way lies "
            f"{s['taken_fit_median_m']:.2f} m (median) / {s['taken_fit_p90_m']:.2f} m (90th percentile) from the drive)"
        )
    log = logging.getLogger(__name__)
    log.info("wrote %s", Path(args.data) / ALTERNATIVES_FILE)
    if args.png is not None:
        from tridentnet.data.store import DatasetReader
        from tridentnet.viz.figures import write_png

        write_png(args.png, alternatives_figure(DatasetReader(args.data), "train"))
        log.info("wrote figure: %s", args.png)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``dataset build``, ``info``, ``export``, ``merge``, ``alternatives`` and ``import``."""
    p = subparsers.add_parser("dataset", help="build, inspect, export and import training datasets")
    sub = p.add_subparsers(dest="dataset_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    b = sub.add_parser("build", help="build a dataset from a world folder (resumable)")
    b.add_argument(
        "--world",
        required=True,
        type=Path,
        metavar="DIR",
        help="world folder (manifest.json, roads.osm, semantic.png, drives/)",
    )
    b.add_argument("--out", required=True, type=Path, metavar="DIR", help="dataset folder to create or resume")
    _add_rule_options(b)
    b.add_argument("--workers", type=positive_int, default=None, help="worker processes (default: min(2, CPUs))")
    b.add_argument(
        "--split-seed", type=non_negative_int, default=None, help="seed of the train/test drive split, >= 0 (default 0)"
    )
    b.add_argument(
        "--frame-stride",
        type=positive_int,
        default=None,
        metavar="N",
        help="keep every Nth frame of a drive as a sample (default 1: every 10 Hz frame)",
    )
    b.add_argument(
        "--image-codec",
        choices=("raw", "zlib"),
        default=None,
        help="store crops and plans raw (.npy, ~200 KB/sample) or zlib-packed per sample (a few KB; default raw)",
    )
    b.add_argument(
        "--perturb",
        type=float,
        default=None,
        metavar="FRACTION",
        help="recovery samples: render this share of each training drive's samples off the logged path, with "
        "targets that steer back (default 0: none; test drives never)",
    )
    b.add_argument(
        "--perturb-lateral-m", type=positive_float, default=1.0, help="largest sideways shift, metres (default 1.0)"
    )
    b.add_argument(
        "--perturb-yaw-deg", type=float, default=5.7, help="largest heading change, degrees (default 5.7 = 0.1 rad)"
    )
    add_quiet(b)
    b.set_defaults(func=_cmd_build)

    i = sub.add_parser("info", help="summary of a dataset")
    i.add_argument("dataset", type=Path, metavar="DATASET", help="dataset folder")
    i.add_argument("--json", action="store_true", help="print JSON")
    add_quiet(i)
    i.set_defaults(func=_cmd_info)

    e = sub.add_parser("export", help="write a dataset in another layout")
    e.add_argument("dataset", type=Path, metavar="DATASET", help="dataset folder")
    e.add_argument("--format", required=True, help="avl-v1")
    e.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    add_quiet(e)
    e.set_defaults(func=_cmd_export)

    g = sub.add_parser(
        "merge",
        help="one dataset over the shards of several (several worlds train together), split by recording",
        description="SOURCE is a dataset folder, optionally suffixed :train or :test (the whole source goes "
        "into that split) or :keep (default: its own split by drive). Nothing is copied: the merged manifest "
        "lists the sources' shards and records the split.",
    )
    g.add_argument("sources", nargs="+", metavar="SOURCE", help="dataset folder[:train|:test|:keep]")
    g.add_argument("--out", required=True, type=Path, metavar="DIR", help="merged dataset folder to write")
    add_quiet(g)
    g.set_defaults(func=_cmd_merge)

    a = sub.add_parser(
        "alternatives",
        help="the futures into each junction's other legal exits, for training (data.alternatives)",
        description="For every sample approaching a junction, the paths into the legal exits the drive did not "
        "take, drawn from the world's junctions (its true road network for a synthetic world, else its road "
        "graph); written to DATA/alternatives.npz (docs/multimodality.md).",
    )
    a.add_argument("--data", required=True, type=Path, metavar="DIR", help="dataset folder")
    a.add_argument("--world", required=True, type=Path, metavar="DIR", help="the world folder it was built from")
    a.add_argument(
        "--max-fit-m",
        type=positive_float,
        default=1.5,
        help="skip samples whose taken exit, drawn the same way, lies farther from the drive (ADE, default 1.5 m)",
    )
    a.add_argument(
        "--max-heading-deg",
        type=positive_float,
        default=10.0,
        help="only samples heading within this angle of the approach road (not yet turning; default 10)",
    )
    a.add_argument(
        "--png", type=Path, metavar="FILE", help="also draw 8 training samples with their alternatives (a figure)"
    )
    add_quiet(a)
    a.set_defaults(func=_cmd_alternatives)

    m = sub.add_parser(
        "import",
        help="convert a dataset in another layout into tridentnet's",
        description="Without --preset/--horizon/--spacing the rule recorded in the export's "
        "sequences.json is used (h10s3 when it records none).",
    )
    m.add_argument("source", type=Path, metavar="SOURCE", help="folder in the given layout")
    m.add_argument("--format", required=True, help="avl-v1")
    m.add_argument("--out", required=True, type=Path, metavar="DIR", help="dataset folder to write")
    _add_rule_options(m)
    add_quiet(m)
    m.set_defaults(func=_cmd_import)
