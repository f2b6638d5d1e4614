"""How many threads a reader may use within one frame.

The text-dump reader splits a large atom block into that many row ranges and parses
them at once (the C parser runs without the GIL); the result is the same as one pass,
number for number. Default: the CPUs this process may run on, at most 4 (beyond that
the parse is a small share of a frame's work), or the environment variable
``NEQDIAG_THREADS``. Worker processes (``--workers``, dask) use one each, so that
workers and threads do not compete for the same cores.
"""

import contextlib
import os
import threading

from .errors import NeqdiagError

MAX_DEFAULT = 4
_threads = None  # None: the default above (set_threads: the whole process)
_local = threading.local()  # limited(): this thread only (two analyses in two threads keep theirs)


def _usable_cpus():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def default_threads():
    """``NEQDIAG_THREADS`` if set (a positive integer), else min(usable CPUs, 4)."""
    env = os.environ.get("NEQDIAG_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise NeqdiagError(f"NEQDIAG_THREADS: expected a positive integer, found {env!r}")
        return n
    return max(1, min(_usable_cpus(), MAX_DEFAULT))


def set_threads(n):
    """Set the threads per frame (a positive integer; None: back to the default).

    >>> set_threads(1); get_threads()
    1
    >>> set_threads(None)
    """
    global _threads
    if n is not None:
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"threads: expected a positive integer, found {n!r}")
        n = int(n)
    _threads = n


def get_threads():
    """The threads a reader may use within one frame now, in this thread."""
    n = getattr(_local, "n", None)
    if n is not None:
        return n
    return _threads if _threads is not None else default_threads()


@contextlib.contextmanager
def limited(n):
    """Use ``n`` threads per frame inside the ``with`` block, in this thread (None: leave the setting
    as it is). Other threads keep theirs: a thread that reads for this one takes ``get_threads()``
    along (:class:`neqdiag.parallel.ReadAhead`)."""
    before = getattr(_local, "n", None)
    if n is not None:
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ValueError(f"threads: expected a positive integer, found {n!r}")
        _local.n = int(n)
    try:
        yield
    finally:
        _local.n = before
