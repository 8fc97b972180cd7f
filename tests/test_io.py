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


def test_writing_onto_a_folder_is_a_clear_error(tmp_path):
    from tridentnet.errors import InputFileError

    with pytest.raises(InputFileError, match="is a folder"):
        atomic_write_text(tmp_path, "x")


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "p.txt", "x")
    finally:
        os.umask(mask)
    assert (tmp_path / "p.txt").stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "not valid JSON"),
        ("[1]", "a JSON list, not an object"),
        ('{"format": "other", "version": 1}', "format is 'other'"),
        ('{"format": "tn-x", "version": "one"}', "must be an integer"),
        ('{"format": "tn-x", "version": 3}', "version 3 is newer"),
    ],
)
def test_read_format_json_header_errors(tmp_path, text, message):
    from tridentnet.errors import InputFileError
    from tridentnet.io import read_format_json

    p = tmp_path / "m.json"
    p.write_text(text)
    with pytest.raises(InputFileError, match=message) as info:
        read_format_json(p, "tn-x", 2, "x manifest")
    assert str(info.value).startswith(str(p))
    p.write_text('{"format": "tn-x", "version": 2, "a": 1}')
    assert read_format_json(p, "tn-x", 2, "x manifest")["a"] == 1
