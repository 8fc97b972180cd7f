"""The ``tridentnet`` command line. Thin: each part of the system registers its own subcommands.

Every subcommand module exposes ``register(subparsers)``, which adds its parsers and sets
``func=callable(args) -> int`` on them. A :class:`~tridentnet.errors.TridentnetError` and a usage error each
become one line on stderr and exit code 2.

Output: results on stdout; progress, "wrote ..." lines and warnings on stderr, all through the ``tridentnet``
logger, configured here once per invocation (``--quiet`` keeps only warnings and errors). Library code logs and
never prints to stderr. Argument types shared by the commands live in :mod:`tridentnet.cli_args`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from typing import NoReturn

from tridentnet import __version__, benchmark_real, demo, progress
from tridentnet.cli_args import join_negative_coordinates
from tridentnet.closedloop import cli as closedloop_cli
from tridentnet.data import cli as data_cli
from tridentnet.deploy import cli as deploy_cli
from tridentnet.errors import TridentnetError
from tridentnet.evaluation import cli as evaluation_cli
from tridentnet.globalplan import cli as globalplan_cli
from tridentnet.sensors import cli as sensors_cli
from tridentnet.train import cli as train_cli
from tridentnet.viz import cli as viz_cli
from tridentnet.world import cli as world_cli

#: Modules that register subcommands, in the order they appear in ``--help``.
COMMAND_MODULES = (
    globalplan_cli,
    world_cli,
    data_cli,
    train_cli,
    evaluation_cli,
    viz_cli,
    sensors_cli,
    closedloop_cli,
    deploy_cli,
    demo,
    benchmark_real,
)


class UsageError(Exception):
    """A command line argparse rejects (unknown option, missing or malformed value)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (``tridentnet: error: argument --seed: ...``), exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see: {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    """The ``tridentnet`` parser with every command module's subcommands."""
    parser = _Parser(
        prog="tridentnet",
        description="Map-free trajectory generation: OSM global plans, semantic local scenes, TridentNet CVAE.",
    )
    parser.add_argument("--version", action="version", version=f"tridentnet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


class _StderrFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"tridentnet: {record.levelname.lower()}: {text}"
        return text


def configure_logging(quiet: bool = False) -> logging.Handler:
    """Send the ``tridentnet`` logger to the current stderr: INFO and up, or WARNING and up (and no progress bars)
    when ``quiet``.

    Replaces the handler an earlier call installed. Returns the handler (``main`` removes it when done).
    """
    logger = logging.getLogger("tridentnet")
    for h in list(logger.handlers):
        if getattr(h, "_tridentnet_cli", False):
            logger.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_StderrFormatter())
    handler._tridentnet_cli = True  # type: ignore[attr-defined]
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logger.propagate = False
    progress.silence(quiet)
    return handler


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tridentnet ARGS``; returns the exit code (0 ok, 2 bad input, 130 interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(join_negative_coordinates(sys.argv[1:] if argv is None else list(argv)))
    except UsageError as exc:
        print(f"tridentnet: error: {exc}", file=sys.stderr)
        return 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    logger = logging.getLogger("tridentnet")
    # a nested call (benchmark real runs other commands in-process) restores its caller's logging when done
    before = (list(logger.handlers), logger.level, logger.propagate, progress.is_silenced())
    handler = configure_logging(quiet=bool(getattr(args, "quiet", False)))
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
    finally:  # leave the process as it was (main is also called in-process, by tests and scripts)
        logger.removeHandler(handler)
        for h in before[0]:
            if h not in logger.handlers:
                logger.addHandler(h)
        logger.setLevel(before[1])
        logger.propagate = before[2]
        progress.silence(before[3])


if __name__ == "__main__":
    raise SystemExit(main())
