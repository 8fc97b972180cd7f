"""The training loader applies the route conditions of ``data.route_*``; validation sees the samples as built."""

from __future__ import annotations

import torch

from tridentnet.data.store import DatasetReader
from tridentnet.evaluation.route_conditions import ROUTE_HIDDEN
from tridentnet.train.config import DataConfig
from tridentnet.train.torch_data import train_val_datasets


def test_training_dataset_applies_route_dropout(fake_dataset):
    reader = DatasetReader(fake_dataset)
    train, val = train_val_datasets(reader, DataConfig(route_dropout_p=1.0), seed=0)
    b = train[list(range(8))]
    assert not (b["plan"] == 2).any() and (b["route_points"] == 0).all()
    assert b[ROUTE_HIDDEN].dtype == torch.bool and b[ROUTE_HIDDEN].all()  # for loss.mse_route_hidden
    v = val[list(range(4))]
    assert (v["plan"] == 2).any() and ROUTE_HIDDEN not in v  # validation as built
    plain, _ = train_val_datasets(reader, DataConfig(), seed=0)
    assert plain.conditions is None and (plain[list(range(8))]["plan"] == 2).any()
