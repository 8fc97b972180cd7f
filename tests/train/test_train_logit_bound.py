"""An annealed logit bound: each training step uses ``LossConfig.logit_bound_at(step)``; the checkpoint the final."""

from __future__ import annotations

import json

import pytest
import torch
from tests.train.test_train_run import tiny_cfg

from tridentnet.data.store import DatasetReader
from tridentnet.model.cvae import bounded_logits
from tridentnet.train.checkpoint import load_checkpoint
from tridentnet.train.loop import train_run


def test_annealed_logit_bound_per_step_and_final_at_inference(fake_dataset, tmp_path):
    extra = [
        "train.epochs=2",
        "model.logit_bound=4",
        "loss.logit_bound_start=0.5",
        "loss.logit_bound_crossover_steps=3",
    ]
    cfg = tiny_cfg("log.tensorboard=false", "log.plot=false", *extra, "loss.logit_bound_divisor=2")
    train_run(cfg, fake_dataset, tmp_path / "run")
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    # the fixture's one training drive (the other is held out) gives 24 samples: 3 full batches per epoch
    assert [h["step"] for h in history] == [3, 6]
    for h, steps in zip(history, (range(0, 3), range(3, 6)), strict=True):
        expected = sum(cfg.loss.logit_bound_at(s, 4.0) for s in steps) / 3
        assert h["train"]["logit_bound"] == pytest.approx(expected, rel=1e-6)
    assert 0.5 < history[0]["train"]["logit_bound"] < 2.25 < history[1]["train"]["logit_bound"] < 4.0
    # the checkpoint's model bounds its logits with the final bound, whatever the schedule ended at
    model, stored, _ = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert stored.model.logit_bound == 4.0 and stored.loss.logit_bound_start == 0.5
    batch = {k: torch.from_numpy(v) for k, v in DatasetReader(fake_dataset).split("test").get([0, 1]).items()}
    with torch.no_grad():
        raw = model.prior(model.encode_map(batch))
    expected_p = torch.softmax(bounded_logits(raw, 4.0), -1)
    assert torch.allclose(model.predict(batch)["mode_probs"], expected_p, atol=1e-6)
