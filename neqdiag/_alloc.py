"""The C allocator's setting for long runs of the command line (not set by the library itself).

glibc's malloc serves a block of at least its mmap threshold (128 KiB to start with) with a
mapping of its own, given back to the system when the block is freed. Each time it frees such
a block it raises the threshold to that block's size (up to 32 MiB), so from the second frame
on a frame's arrays (a snapshot of 10^5 particles: several blocks of 0.8-2.4 MB) come from the
heap, where freed memory stays in the resident set: a run of 50 frames then peaks about 4 MiB
higher than a run of one (docs/benchmarks.md). A fixed threshold keeps every frame's large
arrays mapped and returned when dropped; the speed measured the same.
"""

import os
import sys

M_MMAP_THRESHOLD = -3  # glibc's malloc.h
THRESHOLD = 1 << 20  # bytes: above the cell arrays of small grids, below a frame's particle arrays
applied = False  # set in this process (worker processes started afresh set it again: neqdiag.parallel)


def fixed_mmap_threshold(nbytes=THRESHOLD):
    """Fix glibc's mmap threshold at ``nbytes`` (no dynamic raise); True if set.

    Left alone where the user sets it (``MALLOC_MMAP_THRESHOLD_``, or
    ``glibc.malloc.mmap_threshold`` in ``GLIBC_TUNABLES``: glibc reads them
    at start-up), off Linux, and where the C library has no ``mallopt`` or
    refuses the value (musl's returns 0), or Python has no ctypes.
    """
    global applied
    tunables = os.environ.get("GLIBC_TUNABLES", "")
    if (not sys.platform.startswith("linux") or "MALLOC_MMAP_THRESHOLD_" in os.environ
            or "glibc.malloc.mmap_threshold" in tunables):
        return False
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt  # the process's own C library
    except (ImportError, OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    applied = bool(mallopt(M_MMAP_THRESHOLD, int(nbytes)))
    return applied
