"""Session fixture: a tiny trained run on the ``small`` synthetic world (synthesized, built as H10-S3, trained one
short epoch, all through the CLI)."""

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
def tiny_run(tmp_path_factory) -> TinyRun:
    root = tmp_path_factory.mktemp("eval_e2e")
    world, dataset, run = root / "world", root / "h10s3", root / "run"
    synthesize_world(world, preset="small", seed=0)
    assert (
        main(
            [
                "dataset",
                "build",
                "--world",
                str(world),
                "--out",
                str(dataset),
                "--preset",
                "h10s3",
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "train",
                "--data",
                str(dataset),
                "--out",
                str(run),
                "--set",
                "train.epochs=1",
                "--set",
                "train.batch_size=32",
                "--set",
                "data.max_train_samples=128",
                "--set",
                "data.max_val_samples=32",
            ]
        )
        == 0
    )
    return TinyRun(world, dataset, run)
