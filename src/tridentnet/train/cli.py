"""``tridentnet train --data DIR --out RUN [--config FILE.yaml] [--set key=value ...] [--resume]``."""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
from pathlib import Path

from tridentnet.cli_args import add_quiet

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train --data DIR --out RUN``."""
    p = subparsers.add_parser(
        "train",
        help="train TridentNet on a dataset (also under torchrun --nproc_per_node=N)",
        description="Train the TridentNet CVAE. The run folder gets config.yaml, checkpoints/{last,best}.pt, "
        "history.json, loss_curves.png and tensorboard/. Under torchrun the same command trains "
        "with DistributedDataParallel.",
    )
    p.add_argument(
        "--data",
        required=True,
        action="append",
        metavar="DIR[:train|:test]",
        help="dataset folder (tridentnet dataset build); repeat to train on several worlds together: they are "
        "merged into RUN/data (tridentnet dataset merge; :train/:test put a whole dataset in one split)",
    )
    p.add_argument(
        "--out", required=True, type=Path, metavar="RUN", help="run folder to create (or to continue with --resume)"
    )
    p.add_argument(
        "--config",
        default=None,
        help="YAML config file or preset name (default, quick, reference, modes, closedloop); default: built-in "
        "defaults",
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
    p.add_argument(
        "--init-from",
        type=Path,
        default=None,
        metavar="RUN|CKPT",
        help="fine-tune: start from this run's best checkpoint (or this checkpoint file): its weights and model "
        "arguments, a fresh optimizer and schedule from the config",
    )
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``tridentnet train``: the JSON summary of the run on stdout (rank 0 only under torchrun)."""
    from tridentnet.io import OutputLock
    from tridentnet.train.config import resolve_config
    from tridentnet.train.loop import train_run

    if args.resume and args.config:
        log.warning("--config is ignored with --resume (the run continues with its stored config.yaml, plus any --set)")
    cfg = resolve_config(args.config, tuple(args.overrides))
    # One writer per run folder; under torchrun rank 0 holds the lock for all ranks.
    lock = OutputLock(args.out, "train") if int(os.environ.get("RANK", "0")) == 0 else contextlib.nullcontext()
    with lock:
        data = args.data[0]
        if len(args.data) > 1 or ":" in data and not os.path.isdir(data):
            from tridentnet.data.multi import merge_datasets, parse_source

            data = str(Path(args.out) / "data")  # the merged split lives in the run folder
            if not (args.resume and (Path(data) / "manifest.json").is_file()):
                merge_datasets([parse_source(s) for s in args.data], data)
        summary = train_run(
            cfg, data, args.out, resume=args.resume, overrides=tuple(args.overrides), init_from=args.init_from
        )
    if summary.get("val") and int(os.environ.get("RANK", "0")) == 0:  # under torchrun, rank 0 speaks
        brief = {
            k: round(summary["val"][k], 4) for k in ("ade_full_m", "fde_m", "min_ade_k_m", "nll") if k in summary["val"]
        }
        print(
            json.dumps(
                {
                    "run": summary["run"],
                    "epochs": summary["epochs_done"],
                    "val": brief,
                    "best_ade_full_m": round(summary["best_ade_full_m"], 4),
                }
            ),
            file=sys.stdout,
        )
    return 0
