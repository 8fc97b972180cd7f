"""Session fixture: the ``small`` synthetic world and a tiny trained run on it (``tests/conftest.py``'s chain)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_drive_run(tiny_run):
    """The session's small world (seed 0), its H10-S3 dataset and a one-epoch run: ``.world``, ``.dataset``,
    ``.run``."""
    return tiny_run
