"""Session fixture for the deployment tests: a tiny trained run on the ``small`` synthetic world (seed 2: 1,048
H10-S3 samples over 6 drives), made through the CLI, with its ONNX export (the first-use export path)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from tridentnet.cli import main
from tridentnet.world.synth import synthesize_world


@dataclass(frozen=True)
class DeployRun:
    world: Path
    dataset: Path
    run: Path
    onnx: Path


@pytest.fixture(scope="session")
def deploy_run(tmp_path_factory) -> DeployRun:
    from tridentnet.deploy.onnx_export import ensure_export

    root = tmp_path_factory.mktemp("deploy")
    world, dataset, run = root / "world", root / "h10s3", root / "run"
    synthesize_world(world, preset="small", seed=2)
    build = ["dataset", "build", "--world", str(world), "--out", str(dataset), "--preset", "h10s3", "--quiet"]
    assert main([*build, "--workers", "1"]) == 0
    train = ["train", "--data", str(dataset), "--out", str(run), "--set", "train.epochs=1"]
    sizes = ["--set", "train.batch_size=32", "--set", "data.max_train_samples=160", "--set", "data.max_val_samples=32"]
    assert main([*train, *sizes]) == 0
    return DeployRun(world, dataset, run, ensure_export(run))
