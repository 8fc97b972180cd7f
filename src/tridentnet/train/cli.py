"""``tridentnet train --data DIR --out RUN [--config FILE.yaml] [--set key=value ...] [--resume]``."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train TridentNet on a dataset (also under torchrun --nproc_per_node=N)",
        description="Train the TridentNet CVAE. The run folder gets config.yaml, checkpoints/{last,best}.pt, "
        "history.json, loss_curves.png and tensorboard/. Under torchrun the same command trains "
        "with DistributedDataParallel.",
    )
    p.add_argument("--data", required=True, help="dataset folder (tridentnet dataset build)")
    p.add_argument("--out", required=True, help="run folder to create (or to continue with --resume)")
    p.add_argument(
        "--config",
        default=None,
        help="YAML config file or preset name (default, quick, reference); default: built-in defaults",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set train.epochs=3 --set model.num_modes=6 (repeatable)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue RUN from checkpoints/last.pt with its stored config (plus --set overrides)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tridentnet.io import OutputLock
    from tridentnet.train.config import resolve_config
    from tridentnet.train.loop import main

    if args.resume and args.config:
        print(
            "tridentnet train: --config is ignored with --resume (the run continues with its stored config.yaml, "
            "plus any --set)",
            file=sys.stderr,
        )
    cfg = resolve_config(args.config, tuple(args.overrides))
    # One writer per run folder; under torchrun rank 0 holds the lock for all ranks.
    lock = OutputLock(args.out, "train") if int(os.environ.get("RANK", "0")) == 0 else contextlib.nullcontext()
    with lock:
        summary = main(cfg, args.data, args.out, resume=args.resume, overrides=tuple(args.overrides))
    if summary.get("val") and int(os.environ.get("RANK", "0")) == 0:  # under torchrun, rank 0 speaks
        brief = {k: round(summary["val"][k], 4) for k in ("ade", "fde", "min_ade", "nll") if k in summary["val"]}
        print(
            json.dumps(
                {
                    "run": summary["run"],
                    "epochs": summary["epochs_done"],
                    "val": brief,
                    "best_ade": round(summary["best_ade"], 4),
                }
            ),
            file=sys.stdout,
        )
    return 0
