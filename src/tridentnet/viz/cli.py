"""``tridentnet visualize``: the paper's Figure 6 with all modes and the plan, grids per manoeuvre, the loss curves
and the error against waypoint index."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "visualize",
        help="draw Figure 6 panels, per-manoeuvre grids, loss curves and error by waypoint",
        description="Semantic crop with ground truth (blue), the most likely mode (green) and all modes (yellow, "
        "opacity by probability), the rear axle as a red box, and the global plan beside it.",
    )
    p.add_argument("--run", required=True, type=Path, help="training run folder (or checkpoint file)")
    p.add_argument("--data", required=True, type=Path, help="dataset folder")
    p.add_argument("--out", required=True, type=Path, help="folder for the figures")
    p.add_argument("--n", type=int, default=8, help="samples per manoeuvre grid and single panels (default 8)")
    p.add_argument("--split", default="test")
    p.add_argument("--error-samples", type=int, default=500, help="samples for the error-by-waypoint plot")
    p.add_argument("--device", default="auto")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tridentnet.errors import TridentnetError
    from tridentnet.viz.visualize import visualize_run

    if args.n < 1:
        raise TridentnetError(f"--n must be at least 1, got {args.n}")
    if args.error_samples < 1:
        raise TridentnetError(f"--error-samples must be at least 1, got {args.error_samples}")
    written = visualize_run(
        args.run, args.data, args.out, n=args.n, split=args.split, device=args.device, error_samples=args.error_samples
    )
    for kind, path in written.items():
        if isinstance(path, list):
            print(f"wrote {len(path)} {kind} under {args.out}", file=sys.stderr)
        else:
            print(f"wrote {kind}: {path}", file=sys.stderr)
    return 0
