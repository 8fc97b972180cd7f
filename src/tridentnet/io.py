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
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputFileError(path, f"cannot be written: {parent} is a file, not a folder")
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # name the user's file, not our hidden temporary one
        raise InputFileError(path, f"cannot be written ({exc.strerror or exc})") from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600 files; give the user's usual permissions
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        if exc.filename in (tmp, str(path)) or exc.filename is None:
            raise InputFileError(path, f"cannot be written ({exc.strerror or exc})") from None
        raise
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


# ------------------------------------------------------------------------------------------ names from files
#: The longest name we accept for one path component read from a file (most file systems allow 255 bytes).
MAX_NAME_BYTES = 255


def safe_name(name: object, source: str | Path, what: str = "name") -> str:
    """Check that ``name``, read from the file ``source``, can be used as ONE path component.

    A name from inside a file (a drive id, a sequence name) becomes a folder or a file name under an output folder;
    ``../victim`` or ``/etc`` would escape it. Accepted: a non-empty string without ``/``, ``\\`` or NUL, not
    ``.`` or ``..``, not starting with ``.`` (our temporary and hidden files), at most 255 bytes.

    Args:
        name: the value read.
        source: the file it was read from (named in the error).
        what: how to name the value in the error, e.g. ``"drive id"``.

    Returns:
        ``name``, unchanged.

    Raises:
        InputFileError: one line naming ``source``, the value and why it is refused.
    """
    if not isinstance(name, str) or not name:
        raise InputFileError(source, f"{what} must be a non-empty string, got {name!r}")
    problem = None
    if any(c in name for c in "/\\\0"):
        problem = "holds a path separator"
    elif name in (".", "..") or name.startswith("."):
        problem = "starts with '.'"
    elif len(name.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES:
        problem = f"is longer than {MAX_NAME_BYTES} bytes"
    elif any(ord(c) < 32 for c in name):
        problem = "holds a control character"
    if problem:
        raise InputFileError(source, f"{what} {name!r} {problem}; it must be a plain file or folder name")
    return name


def safe_relative_path(rel: object, source: str | Path, what: str = "file") -> str:
    """Check that ``rel``, read from ``source``, is a relative path inside the folder of ``source``.

    Each ``/``-separated component must pass :func:`safe_name` (so no ``..``, no absolute path, no hidden
    component). Returns ``rel`` unchanged.

    Raises:
        InputFileError: one line naming ``source`` and the value.
    """
    if not isinstance(rel, str) or not rel:
        raise InputFileError(source, f"{what} must be a non-empty relative path, got {rel!r}")
    if rel.startswith("/") or "\\" in rel:
        raise InputFileError(source, f"{what} {rel!r} must be a path relative to the folder of {Path(source).name}")
    for part in rel.split("/"):
        try:
            safe_name(part, source, what)
        except InputFileError:
            raise InputFileError(
                source, f"{what} {rel!r} must stay inside the folder of {Path(source).name} (no '..', '.', '//')"
            ) from None
    return rel


# ------------------------------------------------------------------------------------------ output locks
LOCK_NAME = ".tridentnet.lock"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _read_lock(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


class OutputLock:
    """An exclusive lock on an output folder: ``<folder>/.tridentnet.lock`` holding the owner's pid and host.

    Created atomically and whole (a complete private file hard-linked onto the name, see :meth:`_create`). A
    lock whose owner is a dead process on this host (a ``kill -9``) is stale and taken over; a lock held by a
    live process, or by another host, refuses the second writer with one line. The folder is created when
    missing and removed again on release if the locked command left it empty (a failed first run leaves
    nothing behind). Two processes taking over the same stale lock at the same instant is not guarded.

    Use as a context manager::

        with OutputLock(out_dir, "dataset build"):
            ...
    """

    #: folders this process holds (resolved path → nesting depth): taking a held lock again nests.
    _held_here: dict[Path, int] = {}

    def __init__(self, folder: str | Path, command: str) -> None:
        self.folder = Path(folder)
        self.command = command
        self.path = self.folder / LOCK_NAME
        self._created_folder = False
        self._held = False
        self._nested = False

    def acquire(self) -> OutputLock:
        """Take the lock or raise :class:`~tridentnet.errors.TridentnetError` naming its owner."""
        import socket

        key = self.folder.resolve()
        mine = _read_lock(self.path) or {}
        if OutputLock._held_here.get(key, 0) > 0 and {k: mine.get(k) for k in ("pid", "host")} == self._owner_doc():
            OutputLock._held_here[key] += 1
            self._nested = self._held = True
            return self

        if self.folder.exists() and not self.folder.is_dir():
            raise InputFileError(self.folder, "exists and is not a folder; give a folder to write into")
        for parent in self.folder.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise InputFileError(parent, f"is a file, so {self.folder} cannot be created under it")
                break
        if not self.folder.exists():
            try:
                self.folder.mkdir(parents=True)
                self._created_folder = True
            except FileExistsError:
                pass
            except OSError as exc:
                raise InputFileError(self.folder, f"cannot create the output folder ({exc.strerror or exc})") from None
        host = socket.gethostname()
        body = json.dumps({**self._owner_doc(), "command": self.command}).encode()
        for _ in range(3):
            try:
                created = self._create(body)
            except OSError as exc:
                problem = f"cannot write into the output folder ({exc.strerror or exc})"
                raise InputFileError(self.folder, problem) from None
            if created:
                self._held = True
                OutputLock._held_here[key] = 1
                return self
            owner = _read_lock(self.path)
            if owner is None and not self.path.exists():
                continue  # released meanwhile
            stale = (
                owner is not None
                and owner.get("host") == host
                and isinstance(owner.get("pid"), int)
                and not _pid_alive(owner["pid"])
            )
            if stale:
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
                continue
            who = (
                f"{owner.get('command', 'a tridentnet command')} (pid {owner.get('pid')} on {owner.get('host')})"
                if owner
                else "another tridentnet command (unreadable lock file)"
            )
            raise InputFileError(
                self.folder,
                f"in use by {who}; wait for it to finish, or delete {LOCK_NAME} there if that process is gone",
            )
        raise InputFileError(self.folder, f"could not take {LOCK_NAME} (another command keeps taking it)")

    def _create(self, body: bytes) -> bool:
        """Create the lock file holding ``body`` whole, atomically; False if it exists.

        The body is written to a private file first and hard-linked into place (``link`` fails if the name
        exists), so a reader never sees a half-written lock; without hard links, ``O_EXCL`` is used.
        """
        tmp = self.folder / f"{LOCK_NAME}.{os.getpid()}.tmp"
        tmp.write_bytes(body)
        try:
            os.link(tmp, self.path)
            return True
        except FileExistsError:
            return False
        except OSError:  # a file system without hard links
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                return False
            with os.fdopen(fd, "wb") as fh:
                fh.write(body)
            return True
        finally:
            tmp.unlink(missing_ok=True)

    def release(self) -> None:
        """Remove the lock file (if still ours) and the folder if we created it and it is empty."""
        if not self._held:
            return
        self._held = False
        key = self.folder.resolve()
        OutputLock._held_here[key] = OutputLock._held_here.get(key, 1) - 1
        if self._nested:
            return
        OutputLock._held_here.pop(key, None)
        owner = _read_lock(self.path)
        if owner is not None and owner.get("pid") == os.getpid():
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
        if self._created_folder:
            with contextlib.suppress(OSError):
                self.folder.rmdir()  # only when empty

    def _owner_doc(self) -> dict[str, Any]:
        import socket

        return {"pid": os.getpid(), "host": socket.gethostname()}

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
