"""Argument types and options shared by every ``tridentnet`` subcommand (a leaf: imports only the standard library).

Each type is an ``argparse`` ``type=`` callable: it returns the parsed value or raises
:class:`argparse.ArgumentTypeError`, which the CLI prints as one line naming the option, with exit code 2.
Paths use ``type=pathlib.Path`` directly.

Conventions of the command line (``docs/architecture.md``, "The command line"):

- The one thing a command reads is positional (``osm-info FILE``, ``dataset info DATASET``, ``world import
  lanelet2 FILE``); everything else, outputs included, is an option (``--out``, ``--world``, ``--data``, ``--run``).
- Results go to stdout; progress, "wrote ..." lines and warnings go to stderr; ``--quiet`` silences the latter
  (warnings stay).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

#: Options whose value is a comma-separated list of numbers that may start with a minus sign (southern or western
#: coordinates, e.g. ``--start -33.86,151.2``); argparse would take such a value for an option.
COORDINATE_OPTIONS = ("--start", "--goal", "--origin")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, counts where 0 means "none")."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (batch sizes, worker and sample counts)."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def finite_float(text: str) -> float:
    """A finite number (no nan, no inf)."""
    return _float(text)


def positive_float(text: str) -> float:
    """A finite number > 0 (distances, radii)."""
    value = _float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative number, got {text}")
    return value


def _lat_lon_values(text: str, form: str, sizes: tuple[int, ...]) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in sizes:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {form}")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {form} with numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: values must be finite")
    if not (-90.0 <= values[0] <= 90.0 and -180.0 <= values[1] <= 180.0):
        raise argparse.ArgumentTypeError(
            f"{text!r}: latitude must be in [-90, 90] and longitude in [-180, 180] (degrees)"
        )
    return values


def lat_lon(text: str) -> tuple[float, float]:
    """``LAT,LON`` in degrees (WGS84) → (lat_deg, lon_deg)."""
    lat, lon = _lat_lon_values(text, "LAT,LON", (2,))
    return lat, lon


def lat_lon_heading(text: str) -> tuple[float, float, float | None]:
    """``LAT,LON[,HEADING_DEG]`` → (lat_deg, lon_deg, compass heading in degrees clockwise from north, or None)."""
    values = _lat_lon_values(text, "LAT,LON[,HEADING_DEG]", (2, 3))
    return values[0], values[1], (values[2] if len(values) == 3 else None)


def add_quiet(parser: argparse.ArgumentParser) -> None:
    """Add ``--quiet``: no progress bars and no "wrote ..." lines on stderr (results and warnings stay)."""
    parser.add_argument("--quiet", action="store_true", help="no progress or 'wrote ...' lines on stderr")


def join_negative_coordinates(argv: Sequence[str]) -> list[str]:
    """``["--start", "-33.8,151.2"]`` → ``["--start=-33.8,151.2"]`` so argparse reads it as the option's value."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in COORDINATE_OPTIONS and nxt is not None and nxt.startswith("-") and _is_number_list(nxt):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _is_number_list(text: str) -> bool:
    try:
        [float(v) for v in text.split(",")]
    except ValueError:
        return False
    return True
