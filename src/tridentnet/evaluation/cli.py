"""``tridentnet evaluate``: the paper's Table 1 metrics, the baselines and robustness on a dataset split."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tridentnet.evaluation.baselines import DEFAULT_LANE_OFFSET_M


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="score a trained run and the baselines on a dataset split",
        description="Most likely mode: ADE_FULL, ADE_HALF, FDE, MDE; over all modes: minADE_K, minFDE_K, NLL; road "
        "compliance; per manoeuvre; baselines (route following, constant heading, posterior best mode); robustness "
        "to a calibration error and a moved ego reference; inference time per frame.",
    )
    p.add_argument("--run", required=True, type=Path, help="training run folder (or checkpoint file)")
    p.add_argument("--data", required=True, type=Path, help="dataset folder")
    p.add_argument("--split", default="test", help="split to evaluate (default: test)")
    p.add_argument("--out", type=Path, default=Path("metrics.json"), help="metrics.json to write (a .md beside it)")
    p.add_argument("--predictions", type=Path, default=None, help="also write predictions.npz here")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda, ...")
    p.add_argument(
        "--lane-offset-m",
        type=_lane_offset_m,
        default=DEFAULT_LANE_OFFSET_M,
        help=f"route following: metres right of the OSM line (default {DEFAULT_LANE_OFFSET_M})",
    )
    p.add_argument("--max-samples", type=int, default=None, help="evaluate at most N samples, evenly spaced")
    p.add_argument(
        "--robustness-samples",
        type=int,
        default=1000,
        help="samples for each robustness perturbation (0: skip robustness)",
    )
    p.add_argument("--timing-frames", type=int, default=20, help="frames timed at batch 1 (0: skip)")
    p.set_defaults(func=_run)


#: the largest --batch-size accepted: a batch of 400 × 400 crops this large is already about 1 GB.
MAX_BATCH_SIZE = 4096
#: the largest |lane offset| accepted, metres: a lane is a few metres wide; beyond this the baseline is not one.
MAX_LANE_OFFSET_M = 10.0


def _lane_offset_m(text: str) -> float:
    """argparse type of ``--lane-offset-m``: a finite number of metres in [-10, 10] (sizes derive from it)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of metres, got {text!r}") from None
    if not abs(value) <= MAX_LANE_OFFSET_M:
        limit = f"{MAX_LANE_OFFSET_M:g}"
        raise argparse.ArgumentTypeError(f"must be a finite number in [-{limit}, {limit}] m")
    return value


def _run(args: argparse.Namespace) -> int:
    from tridentnet.errors import TridentnetError
    from tridentnet.evaluation.robustness import DEFAULT_PERTURBATIONS
    from tridentnet.evaluation.runner import evaluate_run

    if not 1 <= args.batch_size <= MAX_BATCH_SIZE:  # bounded before anything is allocated from it
        raise TridentnetError(f"--batch-size must be in 1..{MAX_BATCH_SIZE}, got {args.batch_size}")
    if args.max_samples is not None and args.max_samples < 1:
        raise TridentnetError(f"--max-samples must be at least 1, got {args.max_samples}")
    result = evaluate_run(
        args.run,
        args.data,
        split=args.split,
        out_path=args.out,
        predictions_path=args.predictions,
        device=args.device,
        batch_size=args.batch_size,
        lane_offset_m=args.lane_offset_m,
        max_samples=args.max_samples,
        perturbations=DEFAULT_PERTURBATIONS if args.robustness_samples > 0 else (),
        robustness_max_samples=max(args.robustness_samples, 1),
        timing_frames=args.timing_frames,
    )
    print(result.markdown)
    summary = {k: result.metrics[k] for k in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "n_samples")}
    print(json.dumps(summary), file=sys.stderr)
    for kind, path in result.paths.items():
        print(f"wrote {kind}: {path}", file=sys.stderr)
    return 0
