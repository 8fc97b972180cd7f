"""Shared fixtures. ``shared_data`` locates ../shared/data: tests that need it skip with a reason when it is
absent, except under CI (CI=true), where its absence is a failure."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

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
