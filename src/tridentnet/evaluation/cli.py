"""``tridentnet evaluate``: the paper's Table 1 metrics, the baselines and robustness on a dataset split.

Settings are an :class:`~tridentnet.evaluation.config.EvalConfig`: defaults ← ``--config FILE.yaml`` ← ``--set
key=value`` ← the shortcut flags below (each one a ``--set`` of the same key).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from tridentnet.cli_args import add_quiet
from tridentnet.evaluation.baselines import DEFAULT_LANE_OFFSET_M

log = logging.getLogger(__name__)

#: shortcut flag (argparse dest) → EvalConfig key. EvalConfig checks the values (the same message as for --set).
_SHORTCUTS: tuple[tuple[str, str], ...] = (
    ("split", "split"),
    ("batch_size", "batch_size"),
    ("device", "device"),
    ("lane_offset_m", "lane_offset_m"),
    ("max_samples", "max_samples"),
    ("robustness_samples", "robustness_samples"),
    ("timing_frames", "timing_frames"),
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``evaluate --run RUN --data DIR``."""
    p = subparsers.add_parser(
        "evaluate",
        help="score a trained run and the baselines on a dataset split",
        description="Most likely mode: ADE_FULL, ADE_HALF, FDE, MDE; over all modes: minADE_K, minFDE_K, NLL; road "
        "compliance; per manoeuvre; baselines (route following, constant heading, posterior best mode); robustness "
        "to a calibration error and a moved ego reference; inference time per frame.",
    )
    p.add_argument("--run", required=True, type=Path, help="training run folder (or checkpoint file)")
    p.add_argument("--data", required=True, type=Path, help="dataset folder")
    p.add_argument("--out", type=Path, default=Path("metrics.json"), help="metrics.json to write (a .md beside it)")
    p.add_argument("--predictions", type=Path, default=None, help="also write predictions.npz here")
    p.add_argument(
        "--world",
        type=Path,
        default=None,
        metavar="DIR",
        help="the dataset's world: adds junction-exit metrics with the route shown and hidden (exit coverage, "
        "routed exit rate, calibration against recorded split rates) and their figures (docs/multimodality.md)",
    )
    p.add_argument("--config", type=Path, default=None, help="evaluation settings (YAML, keys of EvalConfig)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting, e.g. --set batch_size=64 --set robustness_samples=0 (repeatable)",
    )
    p.add_argument("--split", default=None, help="split to evaluate (default: test)")
    p.add_argument("--batch-size", type=int, default=None, help="samples per model call (default 32)")
    p.add_argument("--device", default=None, help="auto (CUDA when present), cpu, cuda, ...")
    p.add_argument(
        "--lane-offset-m",
        type=float,
        default=None,
        help=f"route following: metres right of the OSM line (default {DEFAULT_LANE_OFFSET_M})",
    )
    p.add_argument("--max-samples", type=int, default=None, help="evaluate at most N samples, evenly spaced")
    p.add_argument(
        "--robustness-samples",
        type=int,
        default=None,
        help="samples for each robustness perturbation (0: skip robustness; default 1000)",
    )
    p.add_argument("--timing-frames", type=int, default=None, help="frames timed at batch 1 (0: skip; default 20)")
    add_quiet(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from tridentnet.evaluation.config import resolve_eval_config
    from tridentnet.evaluation.runner import evaluate_run

    shortcuts = [f"{key}={getattr(args, dest)}" for dest, key in _SHORTCUTS if getattr(args, dest) is not None]
    cfg = resolve_eval_config(args.config, (*args.overrides, *shortcuts))
    result = evaluate_run(
        args.run, args.data, cfg, out_path=args.out, predictions_path=args.predictions, world_dir=args.world
    )
    print(result.markdown)
    summary = {k: result.metrics[k] for k in ("ade_full_m", "ade_half_m", "fde_m", "mde_m", "n_samples")}
    log.info("%s", json.dumps(summary))
    for kind, path in result.paths.items():
        log.info("wrote %s: %s", kind, path)
    return 0
