"""``tridentnet train --data A --data B:test``: several datasets train together, merged into RUN/data."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from tridentnet.cli import main as cli_main
from tridentnet.data.store import DatasetReader
from tridentnet.train.checkpoint import read_checkpoint

_spec = importlib.util.spec_from_file_location("train_fakes", Path(__file__).with_name("conftest.py"))
_fakes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_fakes)
write_fake_dataset = _fakes.write_fake_dataset

TINY = [
    "model.conv_channels=[8,8,8,8]",
    "model.image_feature_dim=32",
    "model.fusion_hidden=32",
    "model.map_code_dim=32",
    "model.decoder_hidden=32",
    "model.num_modes=4",
    "train.batch_size=8",
    "log.progress=false",
]


def test_train_on_two_datasets(tmp_path, capsys):
    a = write_fake_dataset(tmp_path / "a", n_drives=3, n_per_drive=12, seed=1)
    b = write_fake_dataset(tmp_path / "b", n_drives=2, n_per_drive=10, seed=2)
    out = tmp_path / "run"
    sets = [x for s in [*TINY, "train.epochs=1", "log.plot=false"] for x in ("--set", s)]
    assert cli_main(["train", "--data", str(a), "--data", f"{b}:test", "--out", str(out), *sets]) == 0
    merged = DatasetReader(out / "data")
    m = merged.manifest
    assert m["n_train"] == 24 and m["n_test"] == 12 + 20  # a keeps its 2 : 1 drives; all of b is test
    assert m["splits"]["train"] == ["a__drive00", "a__drive01"]
    assert m["splits"]["test"] == ["b__drive00", "b__drive01", "a__drive02"]  # sources interleaved by drive rank
    assert [s["assignment"] for s in m["merged_from"]] == ["keep", "test"]
    meta = read_checkpoint(out / "checkpoints" / "last.pt")["meta"]
    assert meta["dataset"]["content_sha256"] == m["content_sha256"]
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["epochs"] == 1
    # resume reuses the merged split written in the run folder
    before = (out / "data" / "manifest.json").read_bytes()
    rc = cli_main(["train", "--data", str(a), "--data", f"{b}:test", "--out", str(out), "--resume", *sets[:-4],
                   "--set", "train.epochs=2", "--set", "log.plot=false"])  # fmt: skip
    assert rc == 0 and (out / "data" / "manifest.json").read_bytes() == before
