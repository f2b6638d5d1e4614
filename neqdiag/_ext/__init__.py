"""Optional C extensions (built by setup.py where a compiler exists), and the work memory of their callers.

Arrays of megabytes that are freshly allocated for every frame cost a page fault per 4 kB on first
touch, as much as the arithmetic of the cell-level stages on a large grid. :func:`scratch` keeps such
work arrays between calls instead, per thread, up to :data:`SCRATCH_MAX` bytes in all (the largest
grids allocate afresh, as before).
"""

import threading

import numpy as np

SCRATCH_MAX = 128 << 20  # bytes of work arrays kept per thread (a 60^3 grid needs about 60 MB)

_local = threading.local()


def scratch(name, shape, dtype=np.float64):
    """A work array called ``name`` of ``shape`` and ``dtype``, kept between calls in this thread.

    Its contents are undefined. It is handed out again on the next call with the same name, so it
    must never leave the function that asked for it (never return it, nor a view of it).
    """
    shape = tuple(int(s) for s in shape)
    dtype = np.dtype(dtype)
    kept = getattr(_local, "arrays", None)
    if kept is None:
        kept = _local.arrays = {}
    arr = kept.get(name)
    if arr is not None and arr.shape == shape and arr.dtype == dtype:
        return arr
    kept.pop(name, None)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    arr = np.empty(shape, dtype)
    if nbytes + sum(a.nbytes for a in kept.values()) <= SCRATCH_MAX:
        kept[name] = arr
    return arr
