"""How many threads a reader may use within one frame.

The text-dump reader can split a large atom block into that many row ranges and parse
them at once (the C parser runs without the GIL); the result is the same as one pass,
number for number. Default: one thread, or the environment variable ``NEQDIAG_THREADS``
(``0``: the CPUs this process may run on, at most 4). On this project's 2-vCPU machine two
threads read a text dump 0.9-1.5x as fast as one for 25-40 % more CPU time, and runs end to
end gained little or lost (docs/benchmarks.md): so it is opt-in (``--threads N``). Worker processes (``--workers``, dask) use one each unless asked.
"""

import contextlib
import os
import threading

from .errors import NeqdiagError

MAX_DEFAULT = 4  # threads of --threads 0 at most
_threads = None  # None: the default (set_threads: the whole process)
_local = threading.local()  # limited(): this thread only (two analyses in two threads keep theirs)


def _usable_cpus():
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def default_threads():
    """``NEQDIAG_THREADS`` if set (a positive integer; 0: the usable CPUs, at most 4), else 1."""
    env = os.environ.get("NEQDIAG_THREADS", "").strip()
    if not env:
        return 1
    try:
        n = int(env)
    except ValueError:
        n = -1
    if n < 0:
        raise NeqdiagError(f"NEQDIAG_THREADS: expected a positive integer or 0 (the usable CPUs), found {env!r}")
    return auto_threads() if n == 0 else n


def auto_threads():
    """The CPUs this process may run on, at most MAX_DEFAULT (``--threads 0``)."""
    return max(1, min(_usable_cpus(), MAX_DEFAULT))


def set_threads(n):
    """Set the threads per frame (a positive integer, 0: the usable CPUs up to 4; None: back to the
    default).

    >>> set_threads(1); get_threads()
    1
    >>> set_threads(None)
    """
    global _threads
    _threads = None if n is None else _checked(n)


def _checked(n):
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ValueError(f"threads: expected a positive integer or 0 (the usable CPUs), found {n!r}")
    return auto_threads() if n == 0 else int(n)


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
        _local.n = _checked(n)
    try:
        yield
    finally:
        _local.n = before
