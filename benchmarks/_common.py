"""Small helpers for benchmark scripts: timing statistics and the JSON result file."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SHARED_DATA = Path(os.environ.get("TRIDENTNET_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def time_calls(fn: Callable[[], object], n: int, warmup: int = 3) -> np.ndarray:
    """Call ``fn`` ``warmup`` times, then ``n`` times; return each call's duration in milliseconds."""
    for _ in range(warmup):
        fn()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = (time.perf_counter() - t0) * 1e3
    return out


def summary_ms(samples_ms: np.ndarray) -> dict[str, float]:
    return {
        "median_ms": float(np.median(samples_ms)),
        "p99_ms": float(np.percentile(samples_ms, 99)),
        "mean_ms": float(np.mean(samples_ms)),
        "n": int(len(samples_ms)),
    }


def _commit() -> str:
    """The checkout's commit (with ``+dirty`` when it has uncommitted changes), or "unknown"."""
    import subprocess

    try:
        root = Path(__file__).resolve().parents[1]
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain"], cwd=root, capture_output=True, text=True).stdout
        return rev.stdout.strip() + ("+dirty" if dirty.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_result(name: str, figures: dict) -> Path:
    """Write ``benchmarks/results/<name>.json`` with the figures and the machine they came from."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    doc = {
        "benchmark": name,
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "load_average_1_5_15": list(os.getloadavg()),
        },
        "commit": _commit(),
        "figures": figures,
    }
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return path
