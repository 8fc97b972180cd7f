"""The ``tridentnet`` command line. Thin: each part of the system registers its own subcommands.

Every subcommand module exposes ``register(subparsers)``, which adds its parsers and sets
``func=callable(args) -> int`` on them. A :class:`~tridentnet.errors.TridentnetError` becomes one line on
stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from tridentnet import __version__
from tridentnet.errors import TridentnetError

#: Modules that register subcommands, in the order they appear in ``--help``. A module that cannot be
#: imported (e.g. a part not yet installed) is skipped only if it is missing; real import errors surface.
COMMAND_MODULES: tuple[str, ...] = (
    "tridentnet.globalplan.cli",
    "tridentnet.world.cli",
    "tridentnet.data.cli",
    "tridentnet.train.cli",
    "tridentnet.evaluation.cli",
    "tridentnet.viz.cli",
    "tridentnet.sensors.cli",
    "tridentnet.closedloop.cli",
    "tridentnet.deploy.cli",
    "tridentnet.demo",
    "tridentnet.benchmark_real",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tridentnet",
        description="Map-free trajectory generation: OSM global plans, semantic local scenes, TridentNet CVAE.",
    )
    parser.add_argument("--version", action="version", version=f"tridentnet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


#: Options whose value is a comma-separated list of numbers that may start with a minus sign (southern or western
#: coordinates, e.g. ``--start -33.86,151.2``); argparse would take such a value for an option.
COORDINATE_OPTIONS = ("--start", "--goal", "--origin")


def _join_negative_coordinates(argv: Sequence[str]) -> list[str]:
    """``["--start", "-33.8,151.2"]`` → ``["--start=-33.8,151.2"]`` so argparse reads it as the option's value."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in COORDINATE_OPTIONS and nxt is not None and nxt.startswith("-") and _is_number_list(nxt):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _is_number_list(text: str) -> bool:
    try:
        [float(v) for v in text.split(",")]
    except ValueError:
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_coordinates(sys.argv[1:] if argv is None else list(argv)))
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TridentnetError as exc:
        print(f"tridentnet: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. an output path that is a folder, a full disk, no permission
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"tridentnet: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tridentnet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
