"""The one error type that reaches the user as a single line on stderr with exit code 2."""

from __future__ import annotations

from pathlib import Path


class TridentnetError(Exception):
    """A problem with the user's input (a file, a point, an option), stated in one line.

    The CLI prints ``tridentnet: error: <message>`` and exits with code 2; no traceback. Messages name
    the file or the point and the problem, e.g. ``roads.osm: not an OSM file (no <osm> root)``.
    """


class InputFileError(TridentnetError):
    """A file that is missing, unreadable or malformed; the message starts with its path."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{path}: {problem}")


def require_file(path: str | Path, what: str = "file") -> Path:
    """Return ``path`` as a Path if it is an existing readable file, else raise InputFileError."""
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, f"{what} not found")
    if not p.is_file():
        raise InputFileError(p, f"{what} is not a regular file")
    try:
        with p.open("rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise InputFileError(p, f"cannot read {what} ({exc.strerror or exc})") from exc
    return p
