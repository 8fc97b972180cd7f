"""The same training command under torchrun with 2 CPU processes (gloo): one run folder, rank 0 writes."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import pytest
import torch

from tridentnet.data.store import DatasetReader
from tridentnet.train.checkpoint import load_checkpoint, read_checkpoint
from tridentnet.train.distributed import DistContext
from tridentnet.train.loop import evaluate
from tridentnet.train.torch_data import eval_loader, train_val_datasets

TINY = [
    "model.conv_channels=[8,8,8,8]",
    "model.image_feature_dim=32",
    "model.fusion_hidden=32",
    "model.map_code_dim=32",
    "model.decoder_hidden=32",
    "model.num_modes=4",
    "train.batch_size=4",
    "log.progress=false",
    "train.threads=1",
    "train.device=cpu",
    "train.epochs=2",
]


#: What a rank prints when it aborts in gloo's teardown at process exit, after its work is done.
TEARDOWN_ABORT = "terminate called without an active exception"


def _torchrun_train(data, out, sets: list[str]) -> subprocess.CompletedProcess:
    """``tridentnet train`` under ``torchrun --nproc_per_node=2`` on the CPU (gloo), one thread per process."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "tridentnet", "train", "--data", str(data), "--out", str(out),
           *[a for s in sets for a in ("--set", s)]]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    if proc.returncode != 0 and TEARDOWN_ABORT in proc.stderr and re.search(r"epoch (\d+)/\1:", proc.stderr):
        # The run finished (its last epoch's line is out) and a rank then aborted in gloo's teardown at exit; about
        # one two-process run in twenty does on this 2-core machine. Run it once more, from scratch.
        shutil.rmtree(out, ignore_errors=True)
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_two_process_gloo_run(fake_dataset, tmp_path):
    out = tmp_path / "ddp"
    _torchrun_train(fake_dataset, out, TINY)
    history = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    ckpt = read_checkpoint(out / "checkpoints" / "last.pt")
    # 24 training samples split over 2 ranks of batch 4 → 3 steps per epoch per rank
    assert ckpt["training"]["step"] == 6
    # validation covered each held-out sample once across the ranks (sums reduced, no padding): the figures
    # equal a single-process evaluation of the final weights on the same samples
    model, cfg, _ = load_checkpoint(out / "checkpoints" / "last.pt")
    _, val_ds = train_val_datasets(DatasetReader(fake_dataset), cfg.data)
    single = evaluate(
        model,
        eval_loader(val_ds, cfg.train.batch_size),
        cfg.loss,
        DistContext(0, 1, 0, torch.device("cpu")),
        amp=cfg.train.amp,  # the run validated with its own precision
    )
    assert history[-1]["val"]["ade_full_m"] == pytest.approx(single["ade_full_m"], rel=1e-5)
    assert history[-1]["val"]["fde_m"] == pytest.approx(single["fde_m"], rel=1e-5)


@pytest.mark.slow
def test_two_process_run_with_fewer_validation_batches_than_ranks(fake_dataset, tmp_path):
    # one validation sample: rank 1 sees no validation batch and must still join the reduction
    out = tmp_path / "ddp1"
    proc = _torchrun_train(fake_dataset, out, [*TINY[:-1], "train.epochs=1", "data.max_val_samples=1"])
    assert proc.stdout.count('"run"') == 1  # only rank 0 prints the summary
    history = json.loads((out / "history.json").read_text())
    assert history[-1]["val"]["ade_full_m"] > 0
