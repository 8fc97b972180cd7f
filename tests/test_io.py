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


def test_safe_name_refuses_names_that_are_paths(tmp_path):
    from tridentnet.errors import InputFileError
    from tridentnet.io import safe_name, safe_relative_path

    src = tmp_path / "manifest.json"
    assert safe_name("drive_000", src) == "drive_000"
    for bad in ("", "..", ".", "../x", "a/b", "a\\b", ".hidden", "x\0y", "a\nb", "x" * 256, 7, None):
        with pytest.raises(InputFileError) as exc:
            safe_name(bad, src, "drive id")
        assert exc.value.path == src
    assert safe_relative_path("drives/a.csv", src) == "drives/a.csv"
    for bad in ("/etc/passwd", "../x.csv", "drives/../../x", "drives//a.csv", "./a", "a\\b"):
        with pytest.raises(InputFileError, match="drive file|must"):
            safe_relative_path(bad, src, "drive file")


def test_output_lock_refuses_a_live_owner_takes_over_a_dead_one_and_nests(tmp_path):
    import json
    import os
    import socket
    import subprocess
    import sys

    from tridentnet.errors import InputFileError
    from tridentnet.io import LOCK_NAME, OutputLock

    out = tmp_path / "new" / "out"
    with OutputLock(out, "one"):
        owner = json.loads((out / LOCK_NAME).read_text())
        assert owner == {"pid": os.getpid(), "host": socket.gethostname(), "command": "one"}
        with OutputLock(out, "nested"):  # the same process: nests
            pass
        assert (out / LOCK_NAME).exists()
    assert not out.exists()  # created by the lock and left empty: removed again
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out.mkdir(parents=True)
        (out / LOCK_NAME).write_text(json.dumps({"pid": live.pid, "host": socket.gethostname(), "command": "train"}))
        with pytest.raises(InputFileError, match=f"in use by train \\(pid {live.pid}"):
            OutputLock(out, "two").acquire()
    finally:
        live.kill()
        live.wait()
    with OutputLock(out, "three"):  # the owner is dead now: stale, taken over
        assert json.loads((out / LOCK_NAME).read_text())["command"] == "three"
    assert not (out / LOCK_NAME).exists() and out.is_dir()  # a folder we did not create stays


def test_atomic_write_names_the_users_file(tmp_path):
    from tridentnet.errors import InputFileError

    (tmp_path / "f").write_text("x")
    with pytest.raises(InputFileError, match="is a file, not a folder") as exc:
        atomic_write_text(tmp_path / "f" / "sub" / "r.json", "{}")
    assert exc.value.path == tmp_path / "f" / "sub" / "r.json"
