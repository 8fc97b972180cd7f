"""The same training command under torchrun with 2 CPU processes (gloo): one run folder, rank 0 writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tridentnet.train.checkpoint import read_checkpoint

TINY = ["model.conv_channels=[8,8,8,8]", "model.image_feature_dim=32", "model.fusion_hidden=32",
        "model.map_code_dim=32", "model.decoder_hidden=32", "model.num_modes=4", "train.batch_size=4",
        "log.progress=false", "train.threads=1", "train.device=cpu", "train.epochs=2"]


@pytest.mark.slow
def test_two_process_gloo_run(fake_dataset, tmp_path):
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", "-m", "tridentnet",
           "train", "--data", str(fake_dataset), "--out", str(out), *[a for s in TINY for a in ("--set", s)]]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    history = json.loads((out / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2]
    ckpt = read_checkpoint(out / "checkpoints" / "last.pt")
    # 24 training samples split over 2 ranks of batch 4 → 3 steps per epoch per rank
    assert ckpt["training"]["step"] == 6
    # validation covered each of the 24 held-out samples once across the ranks (sums reduced, no padding)
    assert history[-1]["val"]["ade"] > 0
