"""Training with the off-road term: the loop builds each batch's field from its own crops and logs the term."""

from __future__ import annotations

import json

from tests.train.test_train_run import tiny_cfg

from tridentnet.train.loop import train_run


def test_training_logs_the_offroad_term(fake_dataset, tmp_path):
    train_run(tiny_cfg("train.epochs=1", "loss.offroad_weight=5"), fake_dataset, tmp_path / "run")
    epoch = json.loads((tmp_path / "run" / "history.json").read_text())[0]
    for split in ("train", "val"):
        assert 0.0 <= epoch[split]["offroad"] < 20.0  # metres: finite, inside the 80 m crop
