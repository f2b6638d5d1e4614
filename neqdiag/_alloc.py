"""The C allocator's setting for long runs of the command line (not set by the library itself).

glibc's malloc serves a block of at least its mmap threshold (128 KiB to start with) with a
mapping of its own, given back to the system when the block is freed. Each time it frees such
a block it raises the threshold to that block's size (up to 32 MiB), so from the second frame
on a frame's arrays (a snapshot of 10^5 particles: several blocks of 0.8-2.4 MB) come from the
heap, where freed memory stays in the resident set: a run of 50 frames then peaks about 4 MiB
higher than a run of one (docs/benchmarks.md). A fixed threshold keeps every frame's large
arrays mapped and returned when dropped.

Fixing the mmap threshold also stops glibc's raise of its trim threshold (which follows the
mmap threshold when that is dynamic), leaving it at 128 KiB: the heap's free top was then
handed back to the system after nearly every frame and touched afresh by the next (page
faults: 7.7 ms of system time a 100k-particle frame against 2.9 ms with the trim threshold
set too; 50 frames 2.85-2.98 s against 3.07-3.17 s, the peak memory +0.6 %, fifteenth
session). So the trim threshold is fixed as well, at ``TRIM``: the heap keeps up to that much
free at its top. That raises no peak: the heap's high-water mark is the same, a frame's
free space is only kept for the next frame instead of being returned and faulted in again.
Not so with ``--read-ahead``: the reader thread allocates in a malloc arena of its own, which
keeps its free top too, besides the main arena's, and 50 frames peaked at 158-173 MiB against
155 MiB with glibc's trim threshold (the CLI calls :func:`default_trim` for such runs).
"""

import os
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
THRESHOLD = 1 << 20  # bytes: above the cell arrays of small grids, below a frame's particle arrays
TRIM = 64 << 20  # bytes: what glibc's dynamic rule (twice the mmap threshold) reaches at its largest, 32 MiB
DEFAULT_TRIM = 128 << 10  # bytes: glibc's own trim threshold
applied = False  # set in this process (worker processes started afresh set it again: neqdiag.parallel)
trim_set = False  # the trim threshold set by fixed_mmap_threshold (and not given back by default_trim)


def _mallopt():
    """The C library's ``mallopt``, or None (not glibc on Linux, no ctypes)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt  # the process's own C library
    except (ImportError, OSError, AttributeError):
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return mallopt


def fixed_mmap_threshold(nbytes=THRESHOLD):
    """Fix glibc's mmap threshold at ``nbytes`` (no dynamic raise) and its trim threshold at
    ``TRIM``; True if the mmap threshold is set.

    Left alone where the user sets it (``MALLOC_MMAP_THRESHOLD_``, or
    ``glibc.malloc.mmap_threshold`` in ``GLIBC_TUNABLES``: glibc reads them
    at start-up), off Linux, and where the C library has no ``mallopt`` or
    refuses the value (musl's returns 0), or Python has no ctypes. The trim
    threshold is likewise left to a user who sets it (``MALLOC_TRIM_THRESHOLD_``,
    ``glibc.malloc.trim_threshold``).
    """
    global applied, trim_set
    tunables = os.environ.get("GLIBC_TUNABLES", "")
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or "glibc.malloc.mmap_threshold" in tunables:
        return False
    mallopt = _mallopt()
    if mallopt is None:
        return False
    applied = bool(mallopt(M_MMAP_THRESHOLD, int(nbytes)))
    if applied and "MALLOC_TRIM_THRESHOLD_" not in os.environ and "glibc.malloc.trim_threshold" not in tunables:
        trim_set = bool(mallopt(M_TRIM_THRESHOLD, TRIM))
    return applied


def default_trim():
    """glibc's own trim threshold again where :func:`fixed_mmap_threshold` set it (a run with a second
    thread that allocates: see the module's note); True if it was given back."""
    global trim_set
    mallopt = _mallopt() if trim_set else None
    if mallopt is None:
        return False
    trim_set = not mallopt(M_TRIM_THRESHOLD, DEFAULT_TRIM)
    return not trim_set
