"""``tridentnet train --init-from RUN``: fine-tuning starts from the checkpoint's weights and model arguments."""

from __future__ import annotations

import torch

from tridentnet.cli import main
from tridentnet.io import sha256_file
from tridentnet.model.checkpoint import read_checkpoint


def _weights(path) -> dict[str, torch.Tensor]:
    return read_checkpoint(path)["model_state"]


def test_fine_tuning_starts_from_the_checkpoint(tiny_run, tmp_path, capsys):
    # a learning rate of 1e-12 leaves the weights where they started: the run's weights are the source's
    argv = ["train", "--data", str(tiny_run.dataset), "--quiet", "--set", "train.epochs=1", "--set", "train.lr=1e-12"]
    argv += ["--set", "data.max_train_samples=32", "--set", "data.max_val_samples=16", "--set", "train.weight_decay=0"]
    assert main([*argv, "--out", str(tmp_path / "ft"), "--init-from", str(tiny_run.run)]) == 0
    assert main([*argv, "--out", str(tmp_path / "scratch")]) == 0
    src = _weights(tiny_run.run)
    ft, scratch = _weights(tmp_path / "ft"), _weights(tmp_path / "scratch")
    assert src.keys() == ft.keys()
    for k, v in src.items():
        if v.is_floating_point():
            torch.testing.assert_close(ft[k], v, atol=1e-6, rtol=0)
    assert any(v.is_floating_point() and not torch.allclose(scratch[k], v) for k, v in src.items())
    meta = read_checkpoint(tmp_path / "ft")["meta"]
    source = read_checkpoint(tiny_run.run)["path"]
    assert meta["init_from"] == {"path": source, "sha256": sha256_file(source)}
    capsys.readouterr()


def test_fine_tuning_refuses_a_model_change(tiny_run, tmp_path, capsys):
    argv = ["train", "--data", str(tiny_run.dataset), "--out", str(tmp_path / "ft"), "--init-from", str(tiny_run.run)]
    assert main([*argv, "--quiet", "--set", "model.num_modes=6"]) == 2
    err = capsys.readouterr().err
    assert "cannot fine-tune with model.num_modes changed" in err and "best.pt" in err
    assert not (tmp_path / "ft" / "checkpoints").exists()
