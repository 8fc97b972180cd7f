"""Session fixtures: the ``small`` synthetic world (synthesized once) and an H10-S3 dataset built from it."""

from __future__ import annotations

import pytest

from tridentnet.cli import main
from tridentnet.world.synth import synthesize_world


@pytest.fixture(scope="session")
def small_world(tmp_path_factory):
    """Path of the ``small`` synthetic world, seed 0."""
    out = tmp_path_factory.mktemp("world") / "small"
    synthesize_world(out, preset="small", seed=0)
    return out


@pytest.fixture(scope="session")
def built_dataset(small_world, tmp_path_factory):
    """Path of the H10-S3 dataset of ``small_world``, built in-process through the CLI with one worker."""
    out = tmp_path_factory.mktemp("dataset") / "h10s3"
    rc = main(
        [
            "dataset",
            "build",
            "--world",
            str(small_world),
            "--out",
            str(out),
            "--preset",
            "h10s3",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    assert rc == 0
    return out
