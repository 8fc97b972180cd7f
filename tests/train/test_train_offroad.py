"""Training with the off-road term and manoeuvre-balanced sampling: the term is computed and logged."""

from __future__ import annotations

import json

from tests.train.test_train_run import tiny_cfg

from tridentnet.train.loop import train_run


def test_training_logs_the_offroad_term(fake_dataset, tmp_path):
    cfg = tiny_cfg("train.epochs=1", "loss.offroad_weight=5", "data.manoeuvre_balance=0.5")
    train_run(cfg, fake_dataset, tmp_path / "run")
    epoch = json.loads((tmp_path / "run" / "history.json").read_text())[0]
    for split in ("train", "val"):
        assert 0.0 <= epoch[split]["offroad"] < 20.0  # metres: finite, inside the 80 m crop
    # the untrained model's plans leave the fake dataset's narrow drawn roads: the term sees them
    assert epoch["train"]["offroad"] > 0.05
