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
    "tridentnet.demo",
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TridentnetError as exc:
        print(f"tridentnet: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tridentnet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
