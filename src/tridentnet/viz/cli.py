"""``tridentnet visualize``: the paper's Figure 6 with all modes and the plan, grids per manoeuvre, the loss curves
and the error against waypoint index."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from tridentnet.cli_args import add_quiet, positive_int

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``visualize --run RUN --data DIR --out DIR``."""
    p = subparsers.add_parser(
        "visualize",
        help="draw Figure 6 panels, per-manoeuvre grids, loss curves and error by waypoint",
        description="Semantic crop with ground truth (blue), the most likely mode (green) and all modes (yellow, "
        "opacity by probability), the rear axle as a red box, and the global plan beside it.",
    )
    p.add_argument("--run", required=True, type=Path, help="training run folder (or checkpoint file)")
    p.add_argument("--data", required=True, type=Path, help="dataset folder")
    p.add_argument("--out", required=True, type=Path, help="folder for the figures")
    p.add_argument("--n", type=positive_int, default=8, help="samples per manoeuvre grid and single panels (default 8)")
    p.add_argument("--split", default="test")
    p.add_argument("--error-samples", type=positive_int, default=500, help="samples for the error-by-waypoint plot")
    p.add_argument("--device", default="auto")
    add_quiet(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tridentnet.viz.visualize import visualize_run

    written = visualize_run(
        args.run, args.data, args.out, n=args.n, split=args.split, device=args.device, error_samples=args.error_samples
    )
    for kind, path in written.items():
        if isinstance(path, list):
            log.info("wrote %d %s under %s", len(path), kind, args.out)
        else:
            log.info("wrote %s: %s", kind, path)
    return 0
