"""``tridentnet world import av2|lanelet2|commonroad|interaction|scenarionet``: registered by
``tridentnet.world.cli`` via :func:`register_import`."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from tridentnet.cli_args import add_quiet, non_negative_float, non_negative_int, positive_float, positive_int
from tridentnet.io import OutputLock


def register_import(world_subparsers: argparse._SubParsersAction) -> None:
    """Add ``import av2|lanelet2|commonroad|interaction|scenarionet`` under the ``world`` command group."""
    p = world_subparsers.add_parser(
        "import", help="import a real map and drives (Argoverse 2, Lanelet2, CommonRoad, INTERACTION, ScenarioNet)"
    )
    sub = p.add_subparsers(dest="import_source", metavar="SOURCE")
    sub.required = True

    a = sub.add_parser(
        "av2",
        help="Argoverse 2 sensor logs or motion-forecasting scenarios",
        description="One world per city (per area of a city when its logs lie far apart): a single "
        "world is written to --out, several to --out/<CITY> (or <CITY>-<k>).",
    )
    a.add_argument(
        "path", type=Path, metavar="PATH", help="a sensor-log folder, a scenario folder, or a folder holding several"
    )
    a.add_argument("--out", required=True, type=Path, metavar="DIR", help="output world folder")
    a.add_argument(
        "--osm", type=Path, default=None, metavar="FILE", help="use this real OSM extract as roads.osm, not the lanes"
    )
    a.add_argument(
        "--agents",
        choices=("vehicles", "ego"),
        default="vehicles",
        help="vehicles: the AV and every moving vehicle/bus track of a scenario; ego: the AV only (default "
        "vehicles; sensor logs hold the AV only)",
    )
    a.add_argument(
        "--tracks",
        choices=("ego", "all"),
        default=None,
        help="older spelling of --agents (all = vehicles); overrides it when given",
    )
    a.add_argument(
        "--min-track-m",
        type=non_negative_float,
        default=20.0,
        help="minimum path length of a non-ego track to become a drive, metres (default 20)",
    )
    a.add_argument("--seed", type=non_negative_int, default=0, help="seed of the GPS noise and OSM offsets (default 0)")
    add_quiet(a)
    a.set_defaults(func=_run_av2)

    ll = sub.add_parser("lanelet2", help="a Lanelet2 HD map (OSM XML); drives generated along lanelet sequences")
    ll.add_argument("file", type=Path, metavar="FILE", help="Lanelet2 .osm file")
    ll.add_argument("--out", required=True, type=Path, metavar="DIR", help="output world folder")
    ll.add_argument("--drives", type=positive_int, default=20, help="number of drives to generate (default 20)")
    ll.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    add_quiet(ll)
    ll.set_defaults(func=_run_lanelet2)

    cr = sub.add_parser(
        "commonroad",
        help="CommonRoad 2020a XML recordings (MONA, SinD, ...): every recorded vehicle a drive",
        description="One world per recording (files <recording>_<first>_T-<last>.xml are its windows, stitched): "
        "a single world is written to --out, several to --out/<recording>.",
    )
    cr.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="CommonRoad .xml files or folders holding them")
    cr.add_argument("--out", required=True, type=Path, metavar="DIR", help="output world folder")
    _recording_options(cr)
    cr.add_argument(
        "--dt",
        type=positive_float,
        default=None,
        help="time step in seconds, overriding the declared one and the one measured from the data",
    )
    cr.add_argument(
        "--lanelet2-map",
        type=Path,
        default=None,
        metavar="MAP.osm",
        help="a Lanelet2 map of the same place to use instead of the scenarios' lanelets (e.g. SinD's own map, "
        "with crosswalks and painted lines)",
    )
    add_quiet(cr)
    cr.set_defaults(func=_run_commonroad)

    ia = sub.add_parser(
        "interaction",
        help="INTERACTION track CSVs with their scene's Lanelet2 map: every recorded vehicle a drive",
        description="One world from the track files of one scene (not georeferenced: the scene's x/y are the "
        "world's local frame).",
    )
    ia.add_argument(
        "tracks", nargs="+", type=Path, metavar="TRACKS.csv", help="vehicle_tracks_*.csv files of the scene"
    )
    ia.add_argument("--map", required=True, type=Path, metavar="MAP.osm", help="the scene's Lanelet2 map (.osm)")
    ia.add_argument("--out", required=True, type=Path, metavar="DIR", help="output world folder")
    _recording_options(ia)
    add_quiet(ia)
    ia.set_defaults(func=_run_interaction)

    sn = sub.add_parser(
        "scenarionet",
        help="ScenarioNet scenario pickles (nuScenes, Waymo, ...), read through a restricted unpickler",
        description="One world per location area: a single world is written to --out, several to "
        "--out/<location>. Pickles are loaded admitting only numpy arrays and builtin containers.",
    )
    sn.add_argument(
        "paths", nargs="+", type=Path, metavar="PATH", help="scenario pickles (sd_*.pkl) or folders holding them"
    )
    sn.add_argument("--out", required=True, type=Path, metavar="DIR", help="output world folder")
    _recording_options(sn)
    add_quiet(sn)
    sn.set_defaults(func=_run_scenarionet)


def _recording_options(p: argparse.ArgumentParser) -> None:
    """Options shared by the recording importers (see importers/recording.py)."""
    p.add_argument(
        "--agents",
        choices=("vehicles", "ego"),
        default="vehicles",
        help="vehicles: every moving car/truck/bus track (and the ego); ego: the recording vehicle only "
        "(default vehicles)",
    )
    p.add_argument(
        "--min-track-m",
        type=non_negative_float,
        default=20.0,
        help="minimum path length of a track to become a drive, metres (default 20)",
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the GPS noise and OSM offsets (default 0)")


def _print_recording_results(results: list, source: str) -> None:
    for r in results:
        print(
            f"{r.path}: {source} world {r.name}, {r.n_drives} drive(s), {r.km:.1f} km, {r.hours:.2f} h; "
            f"classes mapped: {', '.join(r.classes_mapped)}"
        )


log = logging.getLogger(__name__)


def _run_av2(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.av2 import import_av2

    with OutputLock(args.out, "world import av2"):
        results = import_av2(
            args.path,
            args.out,
            osm=args.osm,
            tracks=args.tracks or ("ego" if args.agents == "ego" else "all"),
            seed=args.seed,
            min_track_m=args.min_track_m,
        )
    for r in results:
        lengths = ", ".join(f"{x:.0f}" for x in r.drive_lengths_m)
        print(f"{r.path}: AV2 {r.city} world, {r.n_drives} drive(s), lengths {lengths} m")
    return 0


def _run_commonroad(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.commonroad import import_commonroad

    with OutputLock(args.out, "world import commonroad"):
        results = import_commonroad(
            args.paths,
            args.out,
            agents=args.agents,
            min_track_m=args.min_track_m,
            dt_s=args.dt,
            seed=args.seed,
            lanelet2_map=args.lanelet2_map,
        )
    _print_recording_results(results, "CommonRoad")
    return 0


def _run_interaction(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.interaction import import_interaction

    with OutputLock(args.out, "world import interaction"):
        result = import_interaction(
            args.tracks, args.map, args.out, agents=args.agents, min_track_m=args.min_track_m, seed=args.seed
        )
    _print_recording_results([result], "INTERACTION")
    return 0


def _run_lanelet2(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.lanelet2 import import_lanelet2

    with OutputLock(args.out, "world import lanelet2"):
        path, lengths = import_lanelet2(
            args.file, args.out, n_drives=args.drives, seed=args.seed, progress=not args.quiet
        )
    print(
        f"{path}: Lanelet2 world, {len(lengths)} drive(s), {min(lengths):.0f}-{max(lengths):.0f} m "
        f"(total {sum(lengths) / 1000:.2f} km)"
    )
    return 0


def _run_scenarionet(args: argparse.Namespace) -> int:
    from tridentnet.world.importers.scenarionet import import_scenarionet

    with OutputLock(args.out, "world import scenarionet"):
        results = import_scenarionet(
            args.paths, args.out, agents=args.agents, min_track_m=args.min_track_m, seed=args.seed
        )
    _print_recording_results(results, "ScenarioNet")
    return 0
