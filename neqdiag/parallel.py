"""Frames (or files) spread over worker processes or a dask.distributed cluster.

The parent reads the first frame to fix the grid, cuts the input into tasks
(chunks of frames of a file whose reader can seek to a frame, otherwise
whole files), and gathers the per-frame results back in the serial order, so
the statistics and the output are identical to a serial run. The first
worker starts on the first frames while the parent indexes the file.

With N processes asked for, N - 1 are workers and the parent is the N-th: whenever the next
result in order is not back yet, it analyses frames of a later task itself (a few at most) instead of
waiting, besides writing every frame: no core idles while the parent waits, and the frames it
analyses are not copied through shared memory (docs/benchmarks.md has the comparison).

A worker hands its frames' arrays to the parent through a file in shared
memory (``/dev/shm``) instead of the result pipe, which would copy each
frame's ~6 MB three times (pickle, pipe, unpickle) in two processes; the
parent reads the file back in one copy and hands it back for reuse.
"""

import collections
import contextlib
import errno
import functools
import itertools
import os
import pickle
import shutil
import sys
import tempfile
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import CancelledError
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool

try:
    import fcntl
except ImportError:  # not POSIX: results come through the pipe
    fcntl = None

from .errors import NeqdiagError, WorkerDied
from .io import _COMPRESSED as COMPRESSED
from .io import (Repeats, check_options, check_resumed, grouped, link_neighbours, neighbour_paths, open_dump,
                 order_by_timestep, parse_frames, parse_time_range, selected)
from .io._stream import compression_of
from .threads import get_threads, limited

__all__ = ["parallel_results", "frame_tasks", "ReadAhead"]


class ReadAhead:
    """Iterate ``iterable`` one item ahead: the next item is produced in a thread while this one is used.

    The pipeline iterates :func:`neqdiag.pipeline._particle_parts` so: frame
    k + 1 is parsed and binned while frame k's cells are analysed (the C
    parser, the binning kernels and numpy release the GIL). At most one item
    is pending; the iterable drops each snapshot before it reads the next, so
    two frames of particles are never alive at once. An exception from the
    iterable, warnings turned into errors included, is raised unchanged by
    the ``next()`` that asks for that item, as without read-ahead.
    ``close()`` never waits: a pending read finishes in its (daemon) thread,
    which then closes the iterable, so an interrupted run stops at once.
    """

    def __init__(self, iterable):
        self._it = iter(iterable)
        self._lock = threading.Lock()
        self._closed = False
        self._pending = False
        self._thread = None
        self._box = {}
        self._threads = get_threads()  # the consumer's parsing threads, for reads in the other thread
        self._fetch()

    def _fetch(self):
        box = self._box = {}
        self._pending = True

        def work():
            try:
                with limited(self._threads):
                    box["item"] = next(self._it)
            except StopIteration:
                pass
            except BaseException as exc:  # re-raised in the consumer's thread
                box["error"] = exc
            with self._lock:
                self._pending = False
                orphaned = self._closed
            if orphaned:  # the consumer has gone: drop the item, close the reader here
                box.clear()
                self._close_iterable()

        self._thread = threading.Thread(target=work, name="neqdiag-read-ahead", daemon=True)
        self._thread.start()

    def __iter__(self):
        return self

    def __next__(self):
        if self._thread is None:
            raise StopIteration  # ended or closed
        self._thread.join()
        box, self._thread = self._box, None
        if "error" in box:
            raise box.pop("error")
        if "item" not in box:  # the iterable ended (no thread is left: the next call stops too)
            raise StopIteration
        item = box.pop("item")
        self._fetch()
        return item

    def _close_iterable(self):
        close = getattr(self._it, "close", None)
        if close is not None:
            close()

    def close(self):
        with self._lock:
            if self._closed:
                return
            self._closed = True
            pending = self._pending
        self._box = {}
        self._thread = None
        if not pending:
            self._close_iterable()


# Frames the first worker streams from the start of the first file while the parent builds the
# frame index (a scan of the whole file): that scan then runs beside a worker instead of before all.
# Few: the parent hands out no new task while it writes the frames of a finished one.
HEAD_FRAMES = 2


def _indexable(reader):
    return hasattr(reader, "index") and hasattr(reader, "read")


def _compressed(path):
    """Whether ``path`` is compressed, from its magic bytes as the readers decide (any name); the pieces of a
    per-rank dump (a SeriesPath, whose name is no file) when any of them is."""
    pieces = getattr(path, "pieces", None)
    if pieces is not None:
        return any(_compressed(p) for p in pieces)
    try:
        return compression_of(path) is not None
    except OSError:
        return os.path.basename(path).lower().endswith(COMPRESSED)


def _chunk(n_frames, workers):
    """Frames per task of a plain file: small tasks balance the workers, at most :data:`TASK_FRAMES`."""
    return max(1, min(TASK_FRAMES, n_frames // (32 * max(1, workers))))


# Frames per task of a plain file at most. A task's results wait whole in shared memory (and are read
# back whole by the parent) until the parent takes them, ~6 MB a frame at 30^3 cells: 32 tasks per
# worker of a 10^4-frame file were 156 frames, about 1 GB a task. Opening the reader for a task costs
# well under a millisecond.
TASK_FRAMES = 4

# A compressed file is one task: reaching a frame in it means decompressing it from the start, so the
# tasks that cut one file (4 per worker until then) decompressed it again each, and 2 workers took 2.6x
# the serial time on a 50-frame .gz. Up to this size on disk a worker may take it (the parent takes such a
# task first whenever it has none of its own, see :func:`_map`); a larger one the parent reads itself, in
# one pass and a frame at a time (an :class:`_InParent` task): a worker's results wait whole in memory, and
# they can be 2 to 20 times the compressed file (many cells, small frames).
SMALL_COMPRESSED = 16 << 20


class _Whole(tuple):
    """A task (path, first frame number, entries or None, count) of a whole compressed file."""

    __slots__ = ()


class _InParent(_Whole):
    """A whole compressed file too large for a worker: the parent runs it itself."""

    __slots__ = ()


def _compressed_task(path, start, entries=None):
    """The one task of a compressed file (or of its selected ``entries``): see :data:`SMALL_COMPRESSED`."""
    task = (path, start, entries, None)
    try:  # the pieces of a per-rank dump (a SeriesPath) together
        small = sum(os.path.getsize(p) for p in getattr(path, "pieces", (path,))) <= SMALL_COMPRESSED
    except (OSError, TypeError, ValueError):
        small = False
    return _Whole(task) if small else _InParent(task)


def frame_tasks(paths, *, format, reader_options, workers=2, head=0):
    """Tasks (path, first frame number, frame index entries or None, count) covering every frame in order.

    A plain file whose reader has a frame index (``index()`` and
    ``read(entries)``) is indexed here and cut into chunks (about 32 per
    worker, at most :data:`TASK_FRAMES` frames), so that workers seek
    straight to their frames; a compressed file is one task (streamed; see
    :data:`SMALL_COMPRESSED`), other files are one task each. The first
    ``head`` frames of the first file are left out (a head task streams
    them, see :func:`parallel_results`).

    A generator: where the reader can index as it scans (``iter_index``) and
    the file is not compressed, each task is made as soon as the scan has
    passed its frames, so the workers start while the rest of the file is
    still being indexed; the frames a task takes are then estimated from the
    file's size and its first frame's.
    """
    for j, path in enumerate(paths):
        reader = open_dump(path, format=format, strict=False, **reader_options)  # checked by the parent
        if not _indexable(reader):
            yield (path, 0, None, None)
            continue
        skip = head if j == 0 else 0
        if _compressed(path):
            yield _compressed_task(path, 0) if not skip else _compressed_task(path, skip, reader.index()[skip:])
            continue
        if hasattr(reader, "iter_index"):
            yield from _streamed_tasks(path, reader.iter_index(), skip, workers)
            continue
        index = reader.index()
        chunk = _chunk(len(index) - skip, workers)
        yield from ((path, k, index[k:k + chunk], None) for k in range(skip, len(index), chunk))


def _streamed_tasks(path, entries, skip, workers):
    """Tasks cut from an index that is still being scanned (see :func:`frame_tasks`)."""
    first = next(entries, None)
    if first is None:
        return
    second = next(entries, None)
    size = os.path.getsize(path)
    per_frame = (second.offset - first.offset) if second is not None else size
    chunk = _chunk(max(1, size // max(1, per_frame)) - skip, workers)  # plain text only
    pending = []
    for info in itertools.chain([first], [second] if second is not None else [], entries):
        if info.index < skip:
            continue
        pending.append(info)
        if len(pending) == chunk:
            yield (path, pending[0].index, pending, None)
            pending = []
    if pending:
        yield (path, pending[0].index, pending, None)


def _task_frames(task, *, format, reader_options, grid, opts, neighbours=None):
    """The frames of one task analysed one at a time: (frame Dataset, time, timestep) each.

    A generator over an open reader: the parent runs it a frame at a time
    (:class:`_Own`), a worker to the end (:func:`_run_task`).
    """
    from .pipeline import _check_box, analyze_frame, frame_numbers
    from .stats import CAP, THRESHOLD

    path, start, entries, count = task
    with open_dump(path, format=format, strict=False, **reader_options) as reader:  # checked by the parent
        link_neighbours([reader], neighbours or {})  # the run's files around this one (a sheared edge frame)
        frames = iter(reader) if entries is None else reader.read(entries)
        if count is not None:
            frames = itertools.islice(frames, count)
        k = -1
        for snap in frames:  # not enumerate: its result tuple would keep the last snapshot alive
            k += 1  # while the next one is read
            _check_box(snap, grid, start + k)
            ds = analyze_frame(snap, grid, **opts)
            # the frame's statistics counted here, on data still in this core's cache: the parent,
            # which writes every frame, only adds them
            ds.attrs["_numbers"] = frame_numbers(ds, opts["criteria"], opts.get("threshold", THRESHOLD),
                                                 opts.get("cap", CAP))
            item = (ds, snap.time, snap.timestep)
            del snap, ds  # the particles go before the frame is handed on
            yield item
            del item


def _run_task(task, pair=None, *, format, reader_options, grid, opts, shared=None, threads=1, cwd=None):
    """Worker: analyse the frames of one task; returns ([(frame Dataset, time, timestep)], warnings), the
    warnings raised meanwhile as (message, category) pairs.

    With ``shared`` (a directory in shared memory) the list comes back
    packed by :func:`_pack` where that directory has room. ``threads``: the
    reader's threads per frame in this worker (:mod:`neqdiag.threads`; one by
    default, the workers themselves share the cores).
    """
    # the warnings go back with the frames (or with the error that stopped the task) and are given again
    # in the parent (a cut last frame, a repeated id, ...): a worker's own stderr is not where a library
    # user or a test looks
    with limited(threads), warnings.catch_warnings(record=True) as caught:
        try:
            out = list(_task_frames(task, format=format, reader_options=reader_options, grid=grid, opts=opts,
                                    neighbours=_pair_map(task, pair)))
        except Exception as exc:
            said = _elsewhere(exc, task[0], cwd)
            said._neqdiag_told = _told(caught)  # pickled with the exception (its __dict__)
            if said is exc:
                raise
            raise said from None
    return (out if shared is None else _pack(out, shared)), _told(caught)


def _elsewhere(exc, path, cwd):
    """``exc``, or where a relative input path is not found by a dask worker that runs in another folder
    than the parent (``cwd``), an error that says so (a worker started elsewhere: "a1.dump: no such file")."""
    if cwd is None or not isinstance(exc, NeqdiagError) or "no such file" not in str(exc) \
            or not isinstance(path, (str, os.PathLike)) or os.path.isabs(os.fspath(path)) or os.getcwd() == cwd:
        return exc
    import socket

    return NeqdiagError(f"{exc} (a relative path, looked up by the dask worker on {socket.gethostname()} from its "
                        f"folder {os.getcwd()}; this process runs in {cwd}: give the inputs' absolute paths, or start "
                        "the workers in that folder)")


def _pair_of(neighbours, task):
    """The files before and after a task's file (see :func:`neqdiag.io.neighbour_paths`), or None."""
    path = task[0]
    return neighbours.get(os.fspath(path)) if isinstance(path, (str, os.PathLike)) else None


def _pair_map(task, pair):
    """{the task's file: pair}, as :func:`neqdiag.io.link_neighbours` takes it."""
    return {os.fspath(task[0]): pair} if pair is not None else {}


def _told(caught):
    """Recorded warnings as (message, category, filename, lineno, module name): what :func:`_tell` needs to
    give each again from where it was raised."""
    if not caught:
        return []
    by_file = {getattr(m, "__file__", None): name for name, m in list(sys.modules.items())}
    return [(str(w.message), w.category, w.filename, w.lineno, by_file.get(w.filename)) for w in caught]


def _tell(told):
    """Warn again, in this process, what a worker recorded (:func:`_told`): from the same file, line and
    module registry, so that the filters and the once-per-place rule treat it as here (a warning that this
    process's own frames gave already is not shown twice)."""
    for message, category, filename, lineno, module in told:
        mod = sys.modules.get(module) if module else None
        registry = mod.__dict__.setdefault("__warningregistry__", {}) if mod is not None else None
        warnings.warn_explicit(message, category, filename, lineno, module=module, registry=registry,
                               module_globals=mod.__dict__ if mod is not None else None)


class _Own:
    """A task the parent analyses itself, a frame at a time, while a worker still has the result due
    before it (see :func:`_map`); iterating it gives the frames analysed so far, then the rest.

    An error (a bad frame) is kept and raised where the iteration reaches it: in the serial order,
    after every frame before it, as a worker's error is raised when its result is reached (and so the
    error of a serial run when two tasks fail). An interrupt is not kept.
    """

    __slots__ = ("frames", "threads", "ready", "done", "error")

    def __init__(self, frames, threads):
        self.frames, self.threads = frames, threads
        self.ready, self.done, self.error = collections.deque(), False, None

    def step(self):
        """Analyse the next frame into :attr:`ready`; False once there is none (or it failed)."""
        if not self.done:
            try:
                with limited(self.threads):  # entered per frame: a suspended generator must not hold it
                    item = next(self.frames, None)
            except Exception as exc:
                self.error, self.done, item = exc, True, None
            if item is None:
                self.done = True
            else:
                self.ready.append(item)
        return not self.done

    def __iter__(self):
        while self.ready or self.step():
            yield self.ready.popleft()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

    def close(self):
        self.frames.close()


# how the worker processes start: None is Python's default (fork on Linux before Python 3.14, forkserver
# from 3.14, spawn on macOS and Windows); the workers need nothing a fork would give them beyond speed
# (tests run them under spawn too)
MP_CONTEXT = None

SHM = "/dev/shm"
_LOCKS = {}  # run folder -> the descriptor holding its lock (see _shared_dir)


def _worker_init(fixed_alloc, parent):
    """A worker's start: the parent's allocator setting, and a watch on the parent.

    A parent killed hard (SIGKILL, or SIGTERM from ``timeout``/``scancel``, which Python does not turn
    into an exception) left its workers running forever, blocked writing a result nobody reads, holding
    the caller's output pipes (a ``$(neqdiag ...)`` never returned). A worker whose parent ``parent``
    (the process that made the pool) is gone exits within half a second, removing the run's result
    folder in shared memory (:func:`_sweep_after`).
    """
    import signal

    # a forked worker inherits the command line's SIGTERM/SIGHUP handler (neqdiag.cli.Terminated): here it
    # would print a traceback; the default ends the worker, and its parent cleans up (an ignored signal stays so)
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None and callable(signal.getsignal(sig)):
            signal.signal(sig, signal.SIG_DFL)
    # Ctrl-C reaches the whole process group: a worker interrupted in its task, or while it waits for the next,
    # died with a traceback or left the pool's shutdown waiting for it; the parent stops the workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if fixed_alloc:
        from . import _alloc

        _alloc.fixed_mmap_threshold()
    ppid = os.getppid()  # under forkserver (Python 3.14's default) the forkserver, which outlives the run

    def alive():
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            return False
        except OSError:  # another user's process now holds the number: not ours
            return False
        return os.getppid() == ppid

    def watch():
        while alive():
            time.sleep(0.5)
        _sweep_after()
        os._exit(1)

    threading.Thread(target=watch, name="neqdiag-parent-watch", daemon=True).start()


def _sweep_after():
    """A dead parent's result folder removed by its last worker to exit, not left in shared memory
    until the next run's sweep (:func:`_remove_orphans`).

    A forked worker holds the parent's lock descriptor too (the same open file, so the lock stays
    held while any of them has it open): closed here first. Each worker then tries the sweep; the
    one that closes last finds the lock free.
    """
    for fd in _LOCKS.values():
        with contextlib.suppress(OSError):
            os.close(fd)
    _LOCKS.clear()
    with contextlib.suppress(Exception):  # exiting anyway: a sweep that fails leaves it to the next run
        _remove_orphans()


def _shared_dir():
    """A private directory in shared memory for the workers' results, or None where there is none.

    The run holds an exclusive ``flock`` on ``DIR/lock`` until :func:`_drop_shared`; the kernel
    drops it when the process dies (a signal, out of memory), so a later run can tell a dead run's
    folder from a live one (:func:`_remove_orphans`), across containers that share /dev/shm too,
    where process ids do not tell.
    """
    if fcntl is None or not (os.path.isdir(SHM) and os.access(SHM, os.W_OK | os.X_OK)):
        return None
    _remove_orphans()
    try:
        directory = tempfile.mkdtemp(prefix="neqdiag-", dir=SHM)
    except OSError:
        return None
    fd = None
    try:
        os.mkdir(os.path.join(directory, "free"))  # files the parent is done with (see _claim)
        fd, tmp = tempfile.mkstemp(dir=directory, suffix=".lock")
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.rename(tmp, os.path.join(directory, "lock"))  # appears already locked
    except OSError:
        shutil.rmtree(directory, ignore_errors=True)
        if fd is not None:
            os.close(fd)
        return None
    _LOCKS[directory] = fd
    return directory


def _drop_shared(directory):
    """Remove the run's folder (results never collected included) and release its lock."""
    shutil.rmtree(directory, ignore_errors=True)
    fd = _LOCKS.pop(directory, None)
    if fd is not None:
        os.close(fd)


def _remove_orphans():
    """Remove the result folders of runs that were killed before they could (their lock is free)."""
    with contextlib.suppress(OSError):
        for entry in os.scandir(SHM):
            if not entry.name.startswith("neqdiag-") or entry.path in _LOCKS:
                continue
            try:
                fd = os.open(os.path.join(entry.path, "lock"), os.O_RDONLY)
            except OSError:  # no lock (being set up, or not ours): leave it
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # held: a live run
                os.close(fd)
                continue
            shutil.rmtree(entry.path, ignore_errors=True)
            os.close(fd)


_Packed = collections.namedtuple("_Packed", "head attrs name spans")


def _pack(frames, directory):
    """A task's frames pickled with their variables' data in a file of ``directory`` (a :class:`_Packed`),
    or ``frames`` themselves when the file cannot be written (a full or small /dev/shm, as in many
    containers).

    Pickle protocol 5 hands the arrays' buffers out of band; they are
    written back to back to the file (one copy, into shared-memory pages)
    and the pickle left is a few kB. The Datasets' own attributes travel in
    a pickle of their own: some outlive the frame in the parent (the first
    frame's, bootstrap replicates).
    """
    attrs = [ds.attrs for ds, _, _ in frames]
    buffers = []
    try:
        for ds, _, _ in frames:
            ds.attrs = {}
        head = pickle.dumps(frames, protocol=5, buffer_callback=buffers.append)
    finally:
        for (ds, _, _), a in zip(frames, attrs):
            ds.attrs = a
    raws = [buf.raw() for buf in buffers]
    total = sum(r.nbytes for r in raws)
    name = None
    try:
        name = _claim(directory)
        with open(name, "r+b", buffering=0) as fh:
            if total and hasattr(os, "posix_fallocate"):
                os.posix_fallocate(fh.fileno(), 0, total)  # no room: ENOSPC here, not a short write later
            spans, offset = [], 0
            for raw in raws:
                _write_all(fh, raw)
                spans.append((offset, raw.nbytes))
                offset += raw.nbytes
    except OSError:
        if name is not None:
            with contextlib.suppress(OSError):
                os.remove(name)
        return frames
    return _Packed(head, pickle.dumps(attrs, protocol=5), name, spans)


def _write_all(fh, raw):
    """Write all of ``raw`` (an unbuffered write may write part of it and say so)."""
    view = memoryview(raw).cast("B")
    while view.nbytes:
        n = fh.write(view)
        if not n:
            raise OSError(errno.ENOSPC, "short write")
        view = view[n:]


def _claim(directory):
    """A file for a task's arrays: one the parent is done with (its pages already allocated, so writing
    is a plain copy) or a new one."""
    free = os.path.join(directory, "free")
    with contextlib.suppress(OSError):
        for entry in os.listdir(free):
            name = os.path.join(directory, entry)
            try:
                os.rename(os.path.join(free, entry), name)  # atomic: one worker gets each file
            except OSError:
                continue
            return name
    fd, name = tempfile.mkstemp(dir=directory, suffix=".frames")
    os.close(fd)
    return name


def _release(name):
    """The parent has read a task's file: hand it back for reuse."""
    directory, entry = os.path.split(name)
    with contextlib.suppress(OSError):  # the run's folder may be gone already
        os.rename(name, os.path.join(directory, "free", entry))


def _unpack(result):
    """A task's result; a :class:`_Packed` one is read back (one copy into memory of its own: the
    arrays are views of it and writable, as unpickled ones are) and its file goes back for reuse."""
    if not isinstance(result, _Packed):
        return result
    need = max((a + n for a, n in result.spans), default=0)
    try:
        with open(result.name, "rb", buffering=0) as fh:
            data = bytearray(need)
            got = fh.readinto(data) if need else 0
    except OSError as exc:
        raise NeqdiagError(f"{result.name}: a worker's results are gone ({exc.strerror}); was "
                           f"{SHM} cleaned while the run was going on?") from None
    if got != need:
        raise NeqdiagError(f"{result.name}: a worker's results are cut short ({got} of {need} bytes)")
    _release(result.name)
    view = memoryview(data)
    frames = pickle.loads(result.head, buffers=[view[a:a + n] for a, n in result.spans])
    for (ds, _, _), attrs in zip(frames, pickle.loads(result.attrs)):
        ds.attrs = attrs
    return frames


# Seconds a --scheduler address has to accept the connection (dask's own connect timeout, with its
# retries), and then, :data:`HANDSHAKE_GRACE` seconds more at most, to answer dask's handshake.
CONNECT_TIMEOUT = 10
HANDSHAKE_GRACE = 2

NEEDS_DASK = "--scheduler needs dask.distributed: pip install 'neqdiag[dask]'"


def _client(scheduler):
    """(a dask Client for ``scheduler``, whether it is ours to close).

    ``scheduler`` is a Client (used as it is), an address, or anything else
    that ``Client()`` takes (a cluster object). An address is checked first
    (:func:`_scheduler_address`) and then asked for dask's handshake in a
    bounded wait (:func:`_check_answers`): ``Client(address, timeout=...)``
    bounds the TCP connection only, and waits for ever on a service that
    accepts and stays silent; a service that talks text has its first bytes
    read as a frame length (an allocation of exabytes, which came out as
    "out of memory ... use fewer cells").
    """
    try:
        from distributed import Client
    except ImportError:
        raise NeqdiagError(NEEDS_DASK) from None
    if isinstance(scheduler, Client):
        return scheduler, False
    if isinstance(scheduler, str):
        scheduler = _scheduler_address(scheduler)
        _check_answers(scheduler, CONNECT_TIMEOUT)
    try:
        return Client(scheduler, timeout=f"{CONNECT_TIMEOUT}s"), True
    except (OSError, TimeoutError) as exc:
        raise NeqdiagError(f"cannot reach the dask scheduler at {scheduler}: {exc}") from None


def _scheduler_address(address):
    """``address`` (a --scheduler string) if dask can connect to such an address, else a NeqdiagError.

    dask's own checks raise a bare ValueError (a traceback on the command
    line) from deep inside ``Client()``: "missing port number in address
    'garbage'", "invalid address", or "not enough values to unpack" for an
    ``inproc://`` address that is not one. An ``inproc://`` address is a
    scheduler in this very process (a library caller's
    ``LocalCluster(processes=False)``): it must name a live one.
    """
    try:
        from distributed.comm.addressing import get_address_host_port, parse_address
    except ImportError:
        raise NeqdiagError(NEEDS_DASK) from None
    bad = NeqdiagError(f"--scheduler: expected an address such as tcp://HOST:PORT, found {address!r}")
    try:
        scheme, location = parse_address(address)
        if scheme == "inproc":
            from distributed.comm.inproc import global_manager

            if global_manager.get_listener_for(location) is None:
                raise NeqdiagError(f"--scheduler {address}: no dask scheduler of this process has that address "
                                   f"(an inproc:// address is only valid in the process of its cluster)")
            return address
        _, port = get_address_host_port(address)
    except ValueError:
        raise bad from None
    if not 0 < port < 65536:
        raise bad
    return address


def _check_answers(address, timeout):
    """Raise a NeqdiagError unless a dask peer at ``address`` completes dask's handshake within ``timeout``
    seconds of connecting (``timeout`` to connect, as ``Client()`` allows, and :data:`HANDSHAKE_GRACE` more).

    Its own event loop in its own thread: the caller may be inside a
    running loop (a notebook). One connection, closed at once; the Client
    then makes its own.
    """
    if address.startswith("inproc://"):
        return  # in this process (checked by _scheduler_address): nothing foreign can be there
    import asyncio
    import socket

    from distributed.comm.addressing import get_address_host_port

    host, port = get_address_host_port(address)
    try:  # dask retries a name it cannot resolve until its timeout, then says "Timed out": said here at once
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise NeqdiagError(f"--scheduler {address}: the host {host!r} is not known ({exc.strerror})") from None

    from distributed.comm import connect
    from distributed.comm.core import CommClosedError, FatalCommClosedError

    args = {}
    with contextlib.suppress(Exception):  # TLS settings as Client() takes them (dask's config, or its loader)
        from distributed import client as dask_client
        from distributed.security import Security

        loader = getattr(dask_client, "_maybe_call_security_loader", lambda a: None)
        args = (loader(address) or Security()).get_connection_args("client")

    async def shake():
        comm = await connect(address, timeout=timeout, **args)  # (connect reads the peer's handshake)
        comm.abort()

    limit = timeout + HANDSHAKE_GRACE
    outcome = {}

    def run():
        try:
            asyncio.run(asyncio.wait_for(shake(), limit))
        except BaseException as exc:  # judged in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="neqdiag-scheduler-check", daemon=True)
    thread.start()
    thread.join(limit + 5)  # asyncio's own limit has fired long before, unless the loop itself is stuck
    exc = outcome.get("error")
    if thread.is_alive() or isinstance(exc, TimeoutError):  # before OSError: TimeoutError is one
        raise NeqdiagError(f"--scheduler {address}: accepts the connection but does not answer as a dask "
                           f"scheduler (no dask handshake within {limit:g} s)")
    if isinstance(exc, FatalCommClosedError) or (isinstance(exc, OSError) and
                                                 not isinstance(exc, CommClosedError)):
        # connect() retried until its timeout: nothing accepted the connection (or TLS refused it)
        raise NeqdiagError(f"cannot reach the dask scheduler at {address}: {exc}")
    if isinstance(exc, TypeError) and "ssl_context" in str(exc):  # tls:// without dask's TLS settings
        raise NeqdiagError(f"--scheduler {address}: a tls:// address needs dask's TLS settings for the client "
                           "(distributed.comm.tls: ca-file, client.cert, client.key in the dask configuration, e.g. "
                           "DASK_DISTRIBUTED__COMM__TLS__CA_FILE=...); none are set here")
    if isinstance(exc, Exception):
        # connected, and then the peer closed, or sent bytes that are no dask message (text read as a
        # frame length: "Unable to allocate 2.82 EiB")
        raise NeqdiagError(f"--scheduler {address}: something accepts connections there, but it does not "
                           f"answer as a dask scheduler (its reply is not dask's handshake)")
    if exc is not None:
        raise exc  # an interrupt


def _selection_tasks(flat, skip, workers):
    """Tasks (path, frame number, index entries, None) for the selected frames ``flat`` ((reader, FrameInfo)
    pairs, see :func:`neqdiag.io.selected`) from number ``skip`` on, cut as :func:`frame_tasks` cuts a file."""
    k = skip
    for reader, infos in grouped(flat[skip:]):
        if _compressed(reader.path):
            yield _compressed_task(reader.path, k, infos)
        else:
            chunk = _chunk(len(infos), workers)
            yield from ((reader.path, k + i, infos[i:i + chunk], None) for i in range(0, len(infos), chunk))
        k += len(infos)


def _read_one(reader, info):
    """The Snapshot of one index entry."""
    with reader:
        return next(iter(reader.read([info])), None)


def _file_tasks(paths, format, reader_options, workers, head):
    """Every frame of ``paths``: a head task streaming the first ``head`` frames (the first worker starts
    at once), then :func:`frame_tasks`."""
    if head:
        yield (paths[0], 0, None, head)
    yield from frame_tasks(paths, format=format, reader_options=reader_options, workers=workers, head=head)


def parallel_results(paths, *, format, reader_options, cells, bounds, workers=1, scheduler=None, frames=None,
                     time_range=None, written=None, part="", threads=None):
    """A ``results`` callable for :func:`neqdiag.pipeline.analyze_frames`.

    ``frames`` and ``time_range`` select frames over all inputs together, as
    :func:`neqdiag.io.iter_frames` does; then, and in a resumed run (``skip``
    frames already written), every input is indexed first and the workers
    take only the frames still to analyse; ``written`` (the timesteps in
    the file being resumed, ``part``) must be the first frames selected.
    ``threads``: the reader's threads per frame in each worker (default 1).
    """
    from .pipeline import _grid_for

    frames, time_range = parse_frames(frames), parse_time_range(time_range)
    if isinstance(scheduler, str):
        _scheduler_address(scheduler)  # a malformed address: refused before any input is read
    many = 64 if scheduler is not None else workers  # a cluster's workers: tasks to balance them

    def results(opts, skip):
        check_options(paths, format, reader_options)
        readers = order_by_timestep([open_dump(p, format=format, strict=len(paths) == 1, **reader_options)
                                     for p in paths])
        if frames is not None or time_range is not None or skip:
            flat = selected(readers, frames, time_range)
            check_resumed(flat, written if skip else None, part)
            first = _read_one(*flat[0]) if flat else None
            tasks, start = functools.partial(_selection_tasks, flat, skip, many), skip
            repeats = None  # selected() has told the repeated timesteps
        else:
            ordered = [r.path for r in readers]  # the serial order (per-step files by timestep)
            with open_dump(ordered[0], format=format, strict=len(paths) == 1, **reader_options) as r0:
                first = next(iter(r0), None)  # (its options checked against the batch above)
            # a head task streams the first frames while the parent indexes the rest (a compressed file
            # is one task anyway)
            plain = _indexable(readers[0]) and not _compressed(readers[0].path)
            head = HEAD_FRAMES if scheduler is None and plain else 0
            tasks, start = functools.partial(_file_tasks, ordered, format, reader_options, many, head), 0
            repeats = Repeats()  # told once every frame is back, as a serial streamed run tells them
        if first is None:
            raise NeqdiagError("no complete frame to analyse")
        grid = _grid_for(first, cells, bounds, processes=workers if scheduler is None else 1)
        neighbours = neighbour_paths([r.path for r in readers])  # the serial order of the files
        del first, readers

        shared = _shared_dir() if scheduler is None else None
        per_frame = 1 if threads is None else threads
        run = functools.partial(_run_task, format=format, reader_options=reader_options, grid=grid,
                                opts=opts, shared=shared, threads=per_frame,
                                cwd=os.getcwd() if scheduler is not None else None)
        frames_of = functools.partial(_task_frames, format=format, reader_options=reader_options, grid=grid,
                                      opts=opts, neighbours=neighbours)
        helps = scheduler is None and PARENT_HELPS
        own = (lambda task: _Own(frames_of(task), per_frame)) if helps else None
        chunks = _map(run, tasks(), workers, scheduler, own=own, pair_of=functools.partial(_pair_of, neighbours))
        try:
            k = start
            for chunk in _told_errors(chunks):
                if not isinstance(chunk, _Own):  # a worker's: its frames and the warnings they raised
                    chunk, told = chunk
                    _tell(told)
                for ds, t, timestep in _unpack(chunk):  # (not 'time': the module's name)
                    if repeats is not None:
                        repeats.add_source(ds.attrs.get("_source", ""), timestep)
                    if k >= skip:
                        yield grid, ds, t, timestep
                    k += 1
            if repeats is not None:
                repeats.warn()
            if k <= skip:  # every frame was written already (a resumed run): the grid only
                yield grid, None, None, None
        finally:
            chunks.close()  # the workers stop (running tasks finish) before their folder goes
            if shared is not None:
                _drop_shared(shared)

    return results


def _told_errors(chunks):
    """``chunks``, where a worker's error first gives again the warnings its task raised before it."""
    try:
        yield from chunks
    except Exception as exc:
        _tell(getattr(exc, "_neqdiag_told", ()))
        raise


def _warm_xarray():
    """Make one xarray Variable in the parent before forking workers.

    xarray probes for duck-array libraries on the first Variable a process makes (dask, when installed,
    costs ~0.5 s to import where :mod:`neqdiag._lazy_dask` could not make that check lazy); done once
    here, every forked worker inherits the result instead of paying it on its first frame.
    """
    import numpy as np
    import xarray as xr

    xr.Variable(("x",), np.zeros(1))


def _map(func, tasks, workers, scheduler, own=None, pair_of=None):
    """Ordered map over tasks, on processes or on a dask cluster.

    On processes at most two tasks per worker process are queued: tasks are
    made (the frame index built) while the first ones run, and finished
    results wait in the parent for at most that many tasks. With ``own``
    (``own(task)``: an :class:`_Own` over the task's frames, see :func:`_task_frames`)
    the parent is one of the ``workers``: ``workers - 1`` processes, and
    whenever the next result in order is not back yet the parent analyses
    frames of a later task itself (at most :data:`OWN_AHEAD` of them waiting),
    instead of waiting; whole compressed files it takes as they come (see :func:`_parents`). Results come in
    task order either way. ``pair_of(task)``: a second argument for ``func`` (the task's neighbouring
    files), sent with each task alone: the whole run's map in every task would grow with the square of the
    number of files.
    """
    def submit(ex, task):
        with _dead_worker():
            return ex.submit(func, task) if pair_of is None else ex.submit(func, task, pair_of(task))

    if scheduler is not None:
        client, own_client = _client(scheduler)
        quiet = _quiet_dask_client()
        pending = collections.deque()  # futures in task order: a window over the tasks (_dask_window)
        try:
            _check_workers(client)
            tasks = iter(tasks)  # made as they go (a dump still being written grows), as for --workers
            window, submitted = _dask_window(client), 0
            while True:
                while len(pending) < window:
                    task = next(tasks, None)
                    if task is None:
                        break
                    args = (task,) if pair_of is None else (task, pair_of(task))
                    pending.append(client.submit(func, *args, pure=False))
                    submitted += 1
                    if submitted % 32 == 0:  # a cluster that grew (or shrank) meanwhile
                        window = _dask_window(client)
                if not pending:
                    break
                with _dead_worker():
                    result = _dask_result(client, pending[0])
                pending.popleft()
                yield result
                del result
        finally:
            with contextlib.suppress(Exception):  # the tasks not yet gathered (an interrupted run): not left to run
                client.cancel(list(pending))
            try:
                if own_client:
                    with contextlib.suppress(Exception):  # a client whose scheduler is gone: its error was said
                        client.close()
            finally:
                quiet()
        return
    _warm_xarray()  # forked workers inherit it
    from . import _alloc

    tasks = iter(tasks)
    procs = int(workers) - (own is not None)
    # workers started afresh (spawn, forkserver) do not inherit the command line's allocator setting
    ex = ProcessPoolExecutor(max_workers=procs, mp_context=MP_CONTEXT, initializer=_worker_init,
                             initargs=(_alloc.applied, os.getpid())) if procs else None
    queued = collections.deque()  # Futures of the pool and _Own tasks of the parent, in task order
    try:
        while True:
            pooled = len(queued) - sum(isinstance(q, _Own) for q in queued)
            if ex is not None and pooled < (1 if not queued else 2 * procs):
                task = next(tasks, None)
                if task is not None:
                    queued.append(_own(task, own) if _parents(task, own, queued) else submit(ex, task))
                    continue
            elif ex is None and not queued:  # no worker process: the parent takes the tasks in turn
                task = next(tasks, None)
                if task is not None:
                    queued.append(_own(task, own))
                    continue
            if not queued:
                return
            head = queued[0]
            if own is not None and not isinstance(head, _Own) and not head.done() and _help(queued, tasks, own):
                continue
            queued.popleft()
            if not isinstance(head, _Own):
                with _dead_worker():
                    head = _result(ex, head)
            yield head
    finally:
        for q in queued:
            if isinstance(q, _Own):
                q.close()
        if ex is not None:
            # a pool broken here (_result) may keep its reader thread until the interpreter ends: not waited for
            ex.shutdown(wait=not getattr(ex, "_neqdiag_broken", False), cancel_futures=True)


# While a result is awaited, the pool's workers are looked at every POLL_S seconds; one that has died without
# the pool saying so within GRACE_S seconds breaks the pool (see _result)
POLL_S = 0.5
GRACE_S = 5.0


def _result(ex, future):
    """``future.result()``, or BrokenProcessPool where a worker process of the pool ``ex`` has died and the
    pool does not notice.

    A worker killed while it writes its result (the out-of-memory killer's SIGKILL, mid-message) leaves the
    pool's reader thread waiting for the rest of that message for ever: the parent holds the pipe's write
    end too, so no end of file comes, and the run hung. Such a pool is broken here: its workers killed and
    the parent's write end closed, so that its reader meets the end of the pipe and fails the futures as
    for any dead worker.
    """
    dead_at = None
    while True:
        try:
            return future.result(timeout=POLL_S)
        except FutureTimeout:
            pass
        now = time.monotonic()
        if dead_at is None:
            if any(p.exitcode is not None for p in _processes(ex)):
                dead_at = now
        elif now - dead_at > GRACE_S:
            if getattr(ex, "_neqdiag_broken", False):  # broken already, and still no answer: say it here
                raise BrokenProcessPool("a worker process died and the pool's reader did not end")
            _break(ex)
            dead_at = now


def _processes(ex):
    """The worker processes of the pool ``ex`` (CPython's ``_processes``: None once it is shut down)."""
    return list((getattr(ex, "_processes", None) or {}).values())


def _result_writer(ex):
    """The parent's write end of the result pipe of the pool ``ex`` (CPython's private
    ``_result_queue._writer``, 3.11 to 3.13 checked), or None where there is none."""
    return getattr(getattr(ex, "_result_queue", None), "_writer", None)


# whether a broken pool's reader thread may still be blocked (its pipe could not be closed): the
# interpreter, which joins that thread at exit, would then never end (see leave_if_stuck)
_STUCK = False


def _break(ex):
    """Kill the workers of the pool ``ex`` and close the parent's write end of its result pipe, so that the
    pool's reader thread meets the end of the pipe. Where the pipe cannot be reached (private attributes
    of CPython's ProcessPoolExecutor, absent in another version) the run still ends with WorkerDied, but
    that thread stays blocked: :func:`leave_if_stuck` then ends the command line's process."""
    global _STUCK
    ex._neqdiag_broken = True
    procs = _processes(ex)
    for p in procs:
        with contextlib.suppress(Exception):
            p.kill()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(1.0)
    writer = _result_writer(ex)
    closed = False
    if writer is not None:
        with contextlib.suppress(Exception):
            writer.close()
            closed = True
    _STUCK = _STUCK or not closed


def leave_if_stuck(status):
    """End this process now with ``status`` where a broken pool's reader thread could not be released
    (:func:`_break`): the interpreter's exit joins that thread and would wait for ever. Output is flushed
    first; every file neqdiag writes is closed (or kept as ``.part``) before this is reached. Returns
    otherwise."""
    if not _STUCK:
        return
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


# While a dask result is awaited, the scheduler is asked for its workers every DASK_POLL_S seconds: a cluster
# without workers is said after NO_WORKERS_WARN_S and given up after NO_WORKERS_S (workers may still be
# starting: a batch queue's wait; NEQDIAG_NO_WORKERS_S sets it, inf for no limit), a scheduler that does not
# answer after SILENT_SCHEDULER_S
DASK_POLL_S = 2.0
NO_WORKERS_WARN_S = 30.0
NO_WORKERS_S = 600.0
SILENT_SCHEDULER_S = 60.0


def _no_workers_limit():
    """Seconds a cluster may have no workers: NEQDIAG_NO_WORKERS_S if set (a number >= 0, or inf), else
    :data:`NO_WORKERS_S`."""
    text = os.environ.get("NEQDIAG_NO_WORKERS_S")
    if text is None or not text.strip():
        return NO_WORKERS_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value >= 0:
        raise NeqdiagError(f"NEQDIAG_NO_WORKERS_S must be a number of seconds >= 0 (or inf), got {text!r}")
    return value


KEPT = "the frames written so far are kept in OUT.nc.part: the same command with --resume continues from there"


def _dask_window(client):
    """Tasks kept submitted to a dask cluster at once: twice its threads (every worker busy, its next task
    waiting), at least 4. Submitting them all at once left every finished result in the cluster's memory
    while the one writer fell behind (a slow disk, many workers): memory grew with the batch (a probe)."""
    try:
        threads = sum(client.nthreads().values())
    except Exception:  # noqa: BLE001 - a scheduler that does not answer: _dask_result says so
        threads = 0
    return max(4, 2 * int(threads))


def _dask_result(client, future):
    """``future.result()``, watching the cluster meanwhile: dask waits for ever for a worker to run a task
    (all workers gone, none started yet, workers that cannot unpickle neqdiag's tasks) or for a scheduler
    that does not answer (stopped, swapped out); such a run hung without a word."""
    since_none = since_silent = None
    warned = False
    limit, where = _no_workers_limit(), _address(client)
    while True:
        try:
            return future.result(timeout=DASK_POLL_S)
        except TimeoutError:  # (asyncio's and concurrent.futures' are this one from Python 3.11)
            pass
        now = time.monotonic()
        try:
            workers = client.sync(client.scheduler.ncores, callback_timeout=5 * DASK_POLL_S)
        except TimeoutError:
            since_silent = since_silent or now
            if now - since_silent > SILENT_SCHEDULER_S:
                raise WorkerDied(f"the dask scheduler at {where} has not answered for {SILENT_SCHEDULER_S:g} s "
                                 f"(stopped, or its machine overloaded); {KEPT}") from None
            continue
        except OSError as exc:  # the connection is gone (CommClosedError): the scheduler died
            raise WorkerDied(f"lost the connection to the dask scheduler at {where} ({exc}); {KEPT}") from None
        since_silent = None
        if workers:
            since_none, warned = None, False
            continue
        since_none = since_none or now
        if now - since_none > limit:
            raise WorkerDied(f"the dask scheduler at {where} has had no workers for {limit:g} s "
                             f"(NEQDIAG_NO_WORKERS_S sets how long a run waits); {KEPT}")
        if now - since_none > NO_WORKERS_WARN_S and not warned:
            warned = True
            warnings.warn(f"the dask scheduler at {where} has had no workers for {NO_WORKERS_WARN_S:g} s: waiting "
                          f"for some (start them: dask worker {where}; the run gives up after {limit:g} s, "
                          "NEQDIAG_NO_WORKERS_S)", stacklevel=2)


def _address(client):
    """The address of the scheduler ``client`` talks to, for messages."""
    return getattr(getattr(client, "scheduler", None), "address", None) or "its address"


def _check_workers(client):
    """Refuse a cluster whose workers cannot import neqdiag, or run another version of it: their tasks
    would die unpickled (dask then waits for ever, the error only in the workers' logs) or give other
    numbers. Only the workers there now are asked (a cluster may start its workers later)."""
    import neqdiag

    probe = "__import__('neqdiag').__version__"  # eval: a builtin, which a worker without neqdiag can unpickle
    asked = {}

    def ask():  # in a thread: client.run has no timeout, and a stopped scheduler never answers
        try:
            asked["found"] = client.run(eval, probe, on_error="return")
        except Exception as exc:  # noqa: BLE001 (dask's own errors: said, not a traceback)
            asked["error"] = exc

    thread = threading.Thread(target=ask, name="neqdiag-worker-check", daemon=True)
    thread.start()
    thread.join(SILENT_SCHEDULER_S)
    where = _address(client)
    if thread.is_alive():
        raise NeqdiagError(f"the dask scheduler at {where} does not answer (asked for its workers' neqdiag, "
                           f"{SILENT_SCHEDULER_S:g} s)")
    if "error" in asked:
        exc = asked["error"]
        raise NeqdiagError(f"the dask workers at {where} cannot be asked for their neqdiag ({type(exc).__name__}: "
                           f"{exc})")
    found = asked["found"]
    for worker, version in sorted(found.items()):
        if isinstance(version, BaseException):
            raise NeqdiagError(f"the dask worker {worker} cannot import neqdiag ({type(version).__name__}: "
                               f"{version}): install neqdiag {neqdiag.__version__} in the workers' environment")
        if version != neqdiag.__version__:
            raise NeqdiagError(f"the dask worker {worker} runs neqdiag {version}, this process {neqdiag.__version__}: "
                               "install the same version on both sides (other versions may give other numbers)")


def _quiet_dask_client():
    """Hold back the ERROR records of dask's client (its reconnection tracebacks when the scheduler goes
    away) for the run, whose one-line error says what happened; returns the function that undoes it."""
    import logging

    log = logging.getLogger("distributed.client")
    level = log.level
    log.setLevel(logging.CRITICAL)
    return lambda: log.setLevel(level)


@contextlib.contextmanager
def _dead_worker():
    """A worker process that ended without an answer (the pool's BrokenProcessPool; dask's KilledWorker, a
    task whose workers died too often) as one :class:`~neqdiag.errors.WorkerDied`, not a traceback."""
    try:
        yield
    except BrokenProcessPool:
        raise WorkerDied("a worker process ended abruptly (killed, e.g. by the out-of-memory killer, or "
                         f"crashed); {KEPT}") from None
    except CancelledError as exc:  # dask's FutureCancelledError: the client lost its scheduler
        why = getattr(exc, "reason", None) or (str(exc).splitlines() or ["no reason given"])[0]
        raise WorkerDied(f"the dask scheduler cancelled the run's tasks ({why}); {KEPT}") from None
    except Exception as exc:
        if type(exc).__name__ != "KilledWorker":  # distributed.scheduler.KilledWorker, without importing it
            raise
        raise WorkerDied(f"the dask workers running a task died ({exc}); {KEPT}") from None


def _parents(task, own, queued):
    """Whether the parent takes ``task`` itself as it comes: a large compressed file always, a small one
    when the parent has no unfinished task of its own (its frames then go straight to the output while a
    worker reads the next file, instead of waiting behind a worker's whole file)."""
    if own is None or not isinstance(task, _Whole):
        return False
    return isinstance(task, _InParent) or not any(isinstance(q, _Own) and not q.done for q in queued)


def _own(task, own):
    """The parent's own run of ``task``; an :class:`_InParent` one (a large compressed file) is said."""
    if not isinstance(task, _InParent):
        return own(task)
    warnings.warn(f"{task[0]}: compressed, so its frames are read in one pass by the main process, not spread "
                  "over the workers (each would decompress the file from its start to reach its frames); "
                  "decompress it (gunzip, xz -d, zstd -d) to spread them", UserWarning, stacklevel=2)
    return own(task)


# whether the parent is one of the local workers (see the module's docstring); False: ``workers``
# worker processes beside a parent that only gathers and writes (kept for the benchmarks' comparison)
PARENT_HELPS = True

# frames the parent analyses ahead, at most, while a worker is still at the result due before them
OWN_AHEAD = 4


def _help(queued, tasks, own):
    """While a worker is still at the next result: analyse the next frame of the parent's earliest
    unfinished task, or start the next task as the parent's own (appended to ``queued``); False when
    :data:`OWN_AHEAD` frames wait already or no task is left (the parent then waits for the worker)."""
    mine = [q for q in queued if isinstance(q, _Own)]
    if sum(len(q.ready) for q in mine) >= OWN_AHEAD:
        return False
    for q in mine:
        if not q.done:
            q.step()
            return True
    task = next(tasks, None)
    if task is None:
        return False
    queued.append(_own(task, own))
    return True
