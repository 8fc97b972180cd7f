"""Atomic writes leave the old file intact when writing fails."""

import numpy as np
import pytest

from tridentnet.io import atomic_open, atomic_save_npy, atomic_write_text


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError), atomic_open(target) as fh:
        fh.write(b"half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_npy_round_trip(tmp_path):
    arr = np.arange(12, dtype=np.float32).reshape(3, 4)
    atomic_save_npy(tmp_path / "sub" / "x.npy", arr)
    np.testing.assert_array_equal(np.load(tmp_path / "sub" / "x.npy"), arr)
