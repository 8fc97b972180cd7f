"""Atomic file writes: nothing a user made is half-written or lost when a run is interrupted."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from tridentnet.errors import InputFileError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_open(path: str | Path) -> Iterator[IO[bytes]]:
    """Open a temporary file beside ``path`` for binary writing; on success fsync it and rename it onto
    ``path``; on any error remove it, leaving an existing ``path`` untouched."""
    path = Path(path)
    if path.is_dir():
        raise InputFileError(path, "is a folder; give the name of a file to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the user's usual permissions
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    with atomic_open(path) as fh:
        fh.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` as UTF-8 to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON (keys in insertion order, a final newline) to ``path`` atomically."""
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_save_npy(path: str | Path, array: np.ndarray) -> None:
    """``np.save`` atomically (memory-mappable .npy, deterministic bytes)."""
    with atomic_open(path) as fh:
        np.save(fh, np.ascontiguousarray(array), allow_pickle=False)


def sha256_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes as 64 hex digits, read in 1 MiB chunks (checksums in manifests)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_format_json(path: str | Path, format_name: str, max_version: int, what: str) -> dict[str, Any]:
    """Read a versioned JSON document of tridentnet (a manifest or a sidecar) and check its header.

    Args:
        path: the JSON file.
        format_name: the value its ``"format"`` key must hold, e.g. "tridentnet-world".
        max_version: the newest ``"version"`` this tridentnet reads.
        what: how to name the document in errors, e.g. "world manifest".

    Raises:
        InputFileError: unreadable or invalid JSON, not an object, another format, or a version that is not an
            integer or is newer than ``max_version`` — one line naming the file.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputFileError(p, f"{what} not found") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(p, f"{what} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise InputFileError(p, f"not a tridentnet {what} (a JSON {type(doc).__name__}, not an object)")
    if doc.get("format") != format_name:
        raise InputFileError(p, f"not a tridentnet {what} (format is {doc.get('format')!r}, not {format_name!r})")
    version = doc.get("version", max_version)
    if isinstance(version, bool) or not isinstance(version, int):
        raise InputFileError(p, f'"version" must be an integer, got {version!r}')
    if version > max_version:
        raise InputFileError(p, f"{what} version {version} is newer than this tridentnet (reads up to {max_version})")
    return doc
