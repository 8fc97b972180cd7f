"""kill -9 in the middle of ``tridentnet train`` and ``--resume``: the run ends where an uninterrupted one ends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tridentnet.train.checkpoint import read_checkpoint
from tridentnet.train.config import resolve_config
from tridentnet.train.loop import remove_stray_temp_files, train_run

# batch 4 → 6 optimizer steps per epoch on the 24 training samples, about a second per epoch on 2 cores
SETTINGS = [
    "model.conv_channels=[8,8,8,8]",
    "model.image_feature_dim=32",
    "model.fusion_hidden=32",
    "model.map_code_dim=32",
    "model.decoder_hidden=32",
    "model.num_modes=4",
    "train.batch_size=4",
    "log.progress=false",
    "log.plot=false",
    "log.every_steps=2",
    "loss.kl_anneal_steps=4",
    "train.epochs=4",
]


def _cli(data: Path, out: Path, *extra: str) -> list[str]:
    args = [sys.executable, "-m", "tridentnet", "train", "--data", str(data), "--out", str(out), *extra]
    for s in SETTINGS:
        args += ["--set", s]
    return args


def _scalar_steps(tb_dir: Path, tag: str) -> list[int]:
    """Steps of a scalar as TensorBoard shows it (the accumulator applies the resumed writer's purge)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return [e.step for e in acc.Scalars(tag)]


@pytest.mark.slow
def test_sigkill_mid_epoch_then_resume_equals_uninterrupted(fake_dataset, tmp_path):
    full = train_run(resolve_config(None, SETTINGS), fake_dataset, tmp_path / "full")

    run = tmp_path / "killed"
    last = run / "checkpoints" / "last.pt"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(_cli(fake_dataset, run), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.monotonic() + 60
        while not last.exists():  # end of epoch 1
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "epoch 1 never finished"
            time.sleep(0.02)
        time.sleep(0.3)  # a few steps into epoch 2
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    at_kill = read_checkpoint(last)  # atomic writes: whatever the moment of the kill, last.pt loads
    assert 1 <= at_kill["training"]["epoch"] < 4

    # a kill during a checkpoint write leaves only a temporary file beside last.pt: ignored, then removed
    stray = last.parent / ".last.pt.k1ll3d.tmp"
    stray.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    res = subprocess.run(_cli(fake_dataset, run, "--resume"), capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["epochs"] == 4
    assert not stray.exists()

    a = read_checkpoint(tmp_path / "full" / "checkpoints" / "last.pt")
    b = read_checkpoint(last)
    assert b["training"]["step"] == a["training"]["step"] == 24
    for k, v in a["model_state"].items():
        torch.testing.assert_close(b["model_state"][k], v, rtol=1e-5, atol=1e-6, msg=k)
    history = json.loads((run / "history.json").read_text())
    assert [h["epoch"] for h in history] == [1, 2, 3, 4]  # no epoch twice, none missing
    for key in ("ade_full_m", "fde_m", "min_ade_k_m", "nll", "loss"):
        assert history[-1]["val"][key] == pytest.approx(full["history"][-1]["val"][key], rel=1e-5, abs=1e-6), key
        assert history[-1]["val"][key] == pytest.approx(b["meta"]["val"][key], rel=1e-9)
    assert history[-1]["train"]["loss"] == pytest.approx(full["history"][-1]["train"]["loss"], rel=1e-5)
    # TensorBoard: the killed run's partial epoch is purged, the completed epoch 1 is kept, nothing twice
    assert _scalar_steps(run / "tensorboard", "val/ade_full_m") == [6, 12, 18, 24]
    assert _scalar_steps(run / "tensorboard", "train/loss") == list(range(2, 25, 2))


def test_remove_stray_temp_files_only_touches_run_temporaries(tmp_path):
    ck = tmp_path / "checkpoints"
    ck.mkdir()
    strays = [ck / ".last.pt.abc.tmp", ck / ".best.pt.x1.tmp", tmp_path / ".history.json.q.tmp"]
    keep = [ck / "last.pt", ck / ".other.pt.abc.tmp", tmp_path / "notes.tmp", tmp_path / "history.json"]
    for p in strays + keep:
        p.write_bytes(b"x")
    assert sorted(remove_stray_temp_files(tmp_path)) == sorted(strays)
    assert all(p.exists() for p in keep) and not any(p.exists() for p in strays)
