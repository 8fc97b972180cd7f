"""Session fixture: the ``small`` synthetic world and a tiny trained run on it (through the CLI)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from tridentnet.cli import main
from tridentnet.world.synth import synthesize_world


@dataclass(frozen=True)
class TinyRun:
    world: Path
    dataset: Path
    run: Path


@pytest.fixture(scope="session")
def tiny_drive_run(tmp_path_factory) -> TinyRun:
    root = tmp_path_factory.mktemp("closedloop")
    world, dataset, run = root / "world", root / "h10s3", root / "run"
    synthesize_world(world, preset="small", seed=0)
    build = ["dataset", "build", "--world", str(world), "--out", str(dataset), "--preset", "h10s3", "--workers", "1"]
    assert main([*build, "--quiet"]) == 0
    train = ["train", "--data", str(dataset), "--out", str(run), "--set", "train.epochs=1"]
    sets = ["train.batch_size=32", "data.max_train_samples=64", "data.max_val_samples=32"]
    assert main([*train, *(a for s in sets for a in ("--set", s))]) == 0
    return TinyRun(world, dataset, run)
