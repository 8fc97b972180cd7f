"""Host memory between training steps: keep what a step frees for the next one (glibc's malloc).

A CPU training step at batch 32 allocates and frees tens of megabytes of activations and their gradients
(class fractions, conv outputs). With glibc's defaults, malloc serves blocks over its (adaptive) mmap threshold
with fresh mappings and returns the freed top of the heap to the kernel after the step, so that the next step
takes the same memory back page by page: measured on the default model, ~9,000 page faults per step and 15–20 %
of its CPU time. :func:`retain_freed_host_memory` sets the mmap threshold to glibc's maximum (32 MiB: smaller
blocks come from the heap) and the trim threshold to 1 GiB (freed memory up to that stays with the process), so
that every step reuses the pages of the one before — as torch's caching allocator does on a GPU. The process's
resident memory then stays near the peak of one step instead of falling between steps.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

#: glibc's ``mallopt`` parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: The largest mmap threshold glibc accepts on 64-bit (HEAP_MAX_SIZE / 2).
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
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
    mmap_set = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    _applied = bool(mmap_set and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _applied
