"""The training loader applies the route conditions of ``data.route_*``; validation sees the samples as built."""

from __future__ import annotations

from tridentnet.data.store import DatasetReader
from tridentnet.train.config import DataConfig
from tridentnet.train.torch_data import train_val_datasets


def test_training_dataset_applies_route_dropout(fake_dataset):
    reader = DatasetReader(fake_dataset)
    train, val = train_val_datasets(reader, DataConfig(route_dropout_p=1.0), seed=0)
    b = train[list(range(8))]
    assert not (b["plan"] == 2).any() and (b["route_points"] == 0).all()
    v = val[list(range(4))]
    assert (v["plan"] == 2).any()  # validation as built
    plain, _ = train_val_datasets(reader, DataConfig(), seed=0)
    assert plain.conditions is None and (plain[list(range(8))]["plan"] == 2).any()
