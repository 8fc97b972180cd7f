"""retain_freed_host_memory: a loop of step-like allocations stops faulting its pages back in every step."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's malloc only"
)

# Ten "steps" that each allocate twelve 4 MB blocks and one of 40 MB (over glibc's largest mmap threshold, as the
# reference config's conv outputs), write every page, and free them all (as a training step's activations); prints
# the minor page faults of the last five steps.
_STEPS = """
import resource, sys
import numpy as np
from tridentnet.train.host_memory import retain_freed_host_memory
if sys.argv[1] == "retain":
    assert retain_freed_host_memory() and retain_freed_host_memory()
def step():
    blocks = [np.empty(1 << 20, dtype=np.float32) for _ in range(12)] + [np.empty(10 << 20, dtype=np.float32)]
    for b in blocks:
        b.fill(1.0)
for _ in range(5):
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    step()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", _STEPS, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.strip())


def test_freed_memory_is_reused_without_page_faults():
    default, retained = _faults("default"), _faults("retain")
    # 5 steps × 88 MB = 110,000 pages of 4 KiB; with glibc's defaults ~33,000 of them fault back in (measured)
    assert default > 20_000, default
    assert retained < 500, retained
