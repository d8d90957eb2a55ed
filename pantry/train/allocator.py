"""Keep freed heap memory in the training process instead of handing it back to the kernel.

A stack of ten seeds works on tensors of a few hundred kB (10 seeds x 32 graphs x 5
objects x 50 features x 4 bytes = 320 kB per activation). glibc's malloc returns the
top of its heap to the kernel once more than its trim threshold is free there (twice the
mmap threshold, which starts at 128 kB and grows only as far as the largest block freed),
so each training step frees its activations, shrinks the heap, and the next step's
first touch of those pages takes a page fault on freshly zeroed memory: about 85 000
minor faults in ten seeds of the paper's run, measured with `getrusage`, and almost none
once the thresholds below are fixed. The values only change where memory comes from,
never what is computed: a run's bytes are the same.

glibc only; elsewhere (macOS, musl's no-op `mallopt`) this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

M_TRIM_THRESHOLD = -1  # glibc malloc.h
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20  # glibc's ceiling for it on 64-bit (DEFAULT_MMAP_THRESHOLD_MAX)
TRIM_THRESHOLD = 128 << 20  # free heap top kept before trimming: several steps' activations

_done = False


def keep_freed_memory() -> bool:
    """Fix glibc's trim and mmap thresholds for this process (once); True where they were set.

    The process then holds on to up to TRIM_THRESHOLD of free heap between steps; a
    training run's whole working set is well below that.
    """
    global _done
    if _done:
        return True
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    mmap_set = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    trim_set = mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    _done = bool(mmap_set and trim_set)
    return _done
