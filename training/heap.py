"""Keep freed memory in the process heap, so that a request's large tensors do not fault in fresh pages.

A request of the default policy allocates and frees about 11 MB in blocks of 0.1-5 MB (grasp crops, the
quality network's activations). glibc serves such blocks with ``mmap`` and returns them to the kernel on
``free`` (or trims the heap's top), so every request touched them as new pages: about 2,800 minor page
faults and 4-5 ms of CPU per request on the 2-vCPU development VM (bench/results/latency.md). With the
thresholds below they come from the heap and stay there between requests: the same values, no faults.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's maximum on 64-bit: blocks below it come from the heap
TRIM_THRESHOLD_BYTES = 64 << 20  # free memory at the heap's top kept up to this much

_done: bool | None = None


def retain_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds for this process (once; later calls return the first result).

    Process-wide and harmless elsewhere: only where memory is kept changes, never a value. False where the
    C library is not glibc (macOS, musl) or refused; nothing is changed then."""
    global _done
    if _done is not None:
        return _done
    _done = False
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _done = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
    return _done
