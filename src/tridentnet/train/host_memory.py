"""Host memory between training steps: keep what a step frees for the next one (glibc's malloc).

A CPU training step at batch 32 allocates and frees tens of megabytes of activations and their gradients
(class fractions, conv outputs; blocks of up to ~40 MB in the reference config). With glibc's defaults, malloc
serves large blocks with fresh mappings (``mmap``, over an adaptive threshold of at most 32 MiB) and returns the
freed top of the heap to the kernel after the step, so that the next step takes the same memory back page by
page: measured, ~9,000 page faults per step on the default model and ~75,000 on the reference one, 13–20 % of
a step's CPU time. :func:`retain_freed_host_memory` has malloc serve every block from the heap (no ``mmap``) and
keep up to 1 GiB of freed memory at its top (the trim threshold), so that every step reuses the pages of the one
before — as torch's caching allocator does on a GPU. The process's resident memory then stays near the peak of
one step instead of falling between steps.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
#: Freed memory at the top of the heap that stays with the process.
TRIM_THRESHOLD_BYTES = 1024 * 1024 * 1024

_applied = False


def retain_freed_host_memory() -> bool:
    """Tune glibc's malloc for repeated same-sized steps (see the module doc); once per process.

    Returns:
        True when the settings are in force (now or from an earlier call); False where the C library is not
        glibc (musl, macOS, Windows), which is left as it is.
    """
    global _applied
    if _applied:
        return True
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    no_mmap = mallopt(_M_MMAP_MAX, 0)  # every block from the heap (glibc still maps memory if the heap cannot grow)
    _applied = bool(no_mmap and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
