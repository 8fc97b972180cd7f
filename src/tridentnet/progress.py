r"""Progress for long work: a tqdm bar on a terminal, one log line per stage elsewhere.

Every long loop in tridentnet reports through :func:`progress`. When stderr is a terminal it is a tqdm bar
(redrawn in place). When stderr is a file or a pipe (``make demo > log 2>&1``, a batch job) a bar's thousands
of ``\r`` redraws would fill the log, so the bar instead logs one line when it closes, e.g.
``dataset build: 4798/4798 samples in 52.3 s``, through the ``tridentnet`` logger at INFO (which the CLI
prints on stderr unless ``--quiet``).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

from tqdm import tqdm

T = TypeVar("T")

log = logging.getLogger("tridentnet.progress")

#: Set by the CLI for ``--quiet``: every bar is silent, whatever its caller asked.
_silenced = False


def silence(quiet: bool) -> None:
    """Make every bar silent (``quiet`` True) or let callers decide (False). The CLI calls this once per run."""
    global _silenced
    _silenced = bool(quiet)


def is_silenced() -> bool:
    """Whether :func:`silence` made every bar silent."""
    return _silenced


def stderr_is_terminal() -> bool:
    """True when stderr is an interactive terminal (where a redrawn bar belongs)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


class LineProgress:
    """The off-terminal bar: counts like tqdm and logs one summary line on :meth:`close` (none if ``summary`` is
    False, for loops whose caller logs its own line, e.g. one per training epoch)."""

    def __init__(
        self,
        iterable: Iterable[Any] | None = None,
        total: float | None = None,
        desc: str = "",
        unit: str = "it",
        initial: float = 0,
        summary: bool = True,
    ) -> None:
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total = total
        self.desc = desc
        self.unit = unit
        self.n = initial
        self._initial = initial
        self._postfix = ""
        self._summary = summary
        self._closed = False
        self._t0 = time.perf_counter()

    def __iter__(self) -> Iterator[Any]:
        if self.iterable is None:
            raise TypeError("LineProgress without an iterable is not iterable")
        try:
            for item in self.iterable:
                yield item
                self.n += 1
        except GeneratorExit:  # abandoned mid-way (an error in the loop's body, a break): no summary line
            self._closed = True
            raise
        finally:
            self.close()

    def update(self, n: float = 1) -> None:
        """Count ``n`` more units done."""
        self.n += n

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        """Remember ``s`` (the current stage); it ends the summary line."""
        self._postfix = str(s)

    def set_postfix(self, ordered_dict: Any = None, refresh: bool = True, **kwargs: Any) -> None:
        """Remember ``key=value`` pairs; they end the summary line."""
        items = dict(ordered_dict or {}, **kwargs)
        self._postfix = ", ".join(f"{k}={v}" for k, v in items.items())

    def close(self) -> None:
        """Log the summary line (once)."""
        if self._closed:
            return
        self._closed = True
        if not self._summary:
            return
        count = f"{self.n:g}/{self.total:g}" if self.total is not None else f"{self.n:g}"
        resumed = f" ({self._initial:g} done before)" if self._initial else ""
        tail = f" [{self._postfix}]" if self._postfix else ""
        seconds = time.perf_counter() - self._t0
        log.info("%s: %s %s%s in %.1f s%s", self.desc, count, self.unit, resumed, seconds, tail)

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:  # the stage failed: its error is the line to read, not a summary
            self._closed = True
        self.close()


class _Silent(LineProgress):
    def close(self) -> None:
        self._closed = True


def progress(
    iterable: Iterable[T] | None = None,
    *,
    total: float | None = None,
    desc: str = "",
    unit: str = "it",
    disable: bool = False,
    leave: bool = True,
    initial: float = 0,
    summary: bool = True,
) -> Any:
    """A progress bar over ``iterable`` (or counted with ``update``): tqdm on a terminal, a line per stage elsewhere.

    Args:
        iterable: items to wrap, or None to count with ``update(n)``.
        total: the expected count (default ``len(iterable)``).
        desc: what is being done, e.g. "dataset build".
        unit: what is counted, e.g. "sample".
        disable: show nothing at all (non-zero ranks; ``--quiet`` silences every bar through :func:`silence`).
        leave: on a terminal, keep the finished bar on screen.
        initial: units already done (a resumed build).
        summary: off a terminal, log the closing line (False where the caller logs its own).

    Returns:
        An object with tqdm's ``update``, ``set_postfix``, ``set_postfix_str``, ``close``, iteration and ``with``.
    """
    if disable or _silenced:
        return _Silent(iterable, total=total, desc=desc, unit=unit, initial=initial, summary=False)
    if stderr_is_terminal():
        return tqdm(
            iterable,
            total=total,
            desc=desc,
            unit=unit,
            leave=leave,
            initial=initial,
            file=sys.stderr,
            dynamic_ncols=True,
        )
    return LineProgress(iterable, total=total, desc=desc, unit=unit, initial=initial, summary=summary)
