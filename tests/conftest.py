"""Shared fixtures.

``shared_data`` locates ../shared/data: tests that need it skip with a reason when it is absent, except under CI
(CI=true), where its absence is a failure.

One session chain builds the small world the end-to-end suites share, each step through the code a user runs:
``small_world`` (the ``small`` synthetic world, seed 0) → ``built_dataset`` (its H10-S3 dataset, ``tridentnet
dataset build``) → ``tiny_run`` (one short training epoch on it, ``tridentnet train``). Session fixtures live once
per pytest-xdist worker; suites that use ``tiny_run`` mark themselves ``xdist_group("evaluation_tiny_run")`` so it
is trained once.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

from tridentnet.cli import main
from tridentnet.world.synth import synthesize_world

REPO_ROOT = Path(__file__).resolve().parents[1]
# Road graphs built by the tests are cached in a folder of the test session, never in the user's cache.
os.environ.setdefault("TRIDENTNET_CACHE_DIR", tempfile.mkdtemp(prefix="tridentnet-test-cache-"))
SHARED_DATA = Path(os.environ.get("TRIDENTNET_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


def _shared_path(rel: str) -> Path:
    p = SHARED_DATA / rel
    if not p.exists():
        msg = f"{p} is absent (real third-party data lives in ../shared/data beside the checkout)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true but {msg}")
        pytest.skip(msg)
    return p


@pytest.fixture
def shared_data():
    """Callable ``shared_data("osm/monaco.osm.pbf") -> Path``, skipping (or failing under CI) when absent."""
    return _shared_path


@dataclass(frozen=True)
class TinyRun:
    """The folders of the session chain: world → dataset → run."""

    world: Path
    dataset: Path
    run: Path


@pytest.fixture(scope="session")
def small_world(tmp_path_factory) -> Path:
    """Path of the ``small`` synthetic world, seed 0 (synthesized once per worker)."""
    out = tmp_path_factory.mktemp("world") / "small"
    synthesize_world(out, preset="small", seed=0)
    return out


@pytest.fixture(scope="session")
def built_dataset(small_world, tmp_path_factory) -> Path:
    """Path of the H10-S3 dataset of ``small_world``, built in-process through the CLI with one worker."""
    out = tmp_path_factory.mktemp("dataset") / "h10s3"
    argv = ["dataset", "build", "--world", str(small_world), "--out", str(out), "--preset", "h10s3"]
    assert main([*argv, "--workers", "1", "--quiet"]) == 0
    return out


@pytest.fixture(scope="session")
def tiny_run(small_world, built_dataset, tmp_path_factory) -> TinyRun:
    """A run trained one short epoch on ``built_dataset`` through ``tridentnet train`` (128 train samples)."""
    run = tmp_path_factory.mktemp("tiny_run") / "run"
    settings = ("train.epochs=1", "train.batch_size=32", "data.max_train_samples=128", "data.max_val_samples=32")
    argv = ["train", "--data", str(built_dataset), "--out", str(run), "--quiet"]
    for s in settings:
        argv += ["--set", s]
    assert main(argv) == 0
    return TinyRun(small_world, built_dataset, run)


@pytest.fixture
def logged_warnings(caplog):
    """``with logged_warnings(r"pattern"):`` asserts that the block logs a warning (library code warns through the
    ``tridentnet`` logger) matching ``pattern`` (any warning when None); ``logged_warnings(none=True)`` asserts
    that it logs none."""
    import contextlib
    import logging
    import re

    @contextlib.contextmanager
    def expect(pattern: str | None = None, none: bool = False):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="tridentnet"):
            yield
        messages = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
        if none:
            assert messages == [], messages
        elif pattern is None:
            assert messages, "no warning was logged"
        else:
            assert any(re.search(pattern, m) for m in messages), messages

    return expect
