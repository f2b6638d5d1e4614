"""neqdiag.threads: the reader's threads per frame, and where each run takes them from."""

import os

import pytest

from neqdiag import parallel, threads
from neqdiag.errors import NeqdiagError
from neqdiag.io import lammps_block
from neqdiag.io.lammps import write_lammps_dump
from neqdiag.pipeline import analyze
from neqdiag.synthetic import Hole


@pytest.fixture(autouse=True)
def reset(monkeypatch):
    monkeypatch.delenv("NEQDIAG_THREADS", raising=False)
    yield
    threads.set_threads(None)


def test_default_is_one_and_zero_the_usable_cpus_up_to_four(monkeypatch):
    assert threads.get_threads() == 1
    for cpus, want in ((1, 1), (2, 2), (4, 4), (64, 4)):
        monkeypatch.setattr(threads, "_usable_cpus", lambda: cpus)
        threads.set_threads(0)
        assert threads.get_threads() == want
        with threads.limited(0):
            assert threads.get_threads() == want
    if hasattr(os, "sched_getaffinity"):  # the real count, as this process may run
        monkeypatch.undo()
        assert threads._usable_cpus() == len(os.sched_getaffinity(0))


def test_environment_variable_and_its_errors(monkeypatch):
    monkeypatch.setenv("NEQDIAG_THREADS", "3")
    assert threads.get_threads() == 3
    monkeypatch.setenv("NEQDIAG_THREADS", "0")
    monkeypatch.setattr(threads, "_usable_cpus", lambda: 2)
    assert threads.get_threads() == 2
    for bad in ("-2", "two", "1.5"):
        monkeypatch.setenv("NEQDIAG_THREADS", bad)
        with pytest.raises(NeqdiagError, match=f"NEQDIAG_THREADS: expected a positive integer or 0 .*, found '{bad}'"):
            threads.get_threads()
    threads.set_threads(2)  # an explicit setting wins over the variable
    assert threads.get_threads() == 2


def test_set_and_limited():
    threads.set_threads(3)
    with threads.limited(1):
        assert threads.get_threads() == 1
    assert threads.get_threads() == 3
    with threads.limited(None):
        assert threads.get_threads() == 3
    with pytest.raises(RuntimeError), threads.limited(2):
        raise RuntimeError
    assert threads.get_threads() == 3
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises((ValueError, TypeError)):
            threads.set_threads(bad)


@pytest.fixture
def dumps(tmp_path):
    sc = Hole((6, 6, 1), 20)
    paths = []
    for k in range(3):
        s = sc.sample(seed=k)
        s.timestep = k
        paths.append(str(tmp_path / f"dump.{k}.liggghts"))
        write_lammps_dump(paths[-1], s)
    return paths


def _parses(monkeypatch):
    """The ``threads`` of every text block parse, recorded."""
    seen, real = [], lammps_block.Block.parse

    def spy(self, view, release=None, threads=1):
        seen.append(threads)
        return real(self, view, release, threads=threads)

    monkeypatch.setattr(lammps_block.Block, "parse", spy)
    return seen


def test_serial_run_uses_the_threads_asked_for_then_restores(dumps, monkeypatch):
    seen = _parses(monkeypatch)
    threads.set_threads(2)
    analyze(dumps, cells=(6, 6, 1), restitution=0.9, threads=3)
    assert seen and set(seen) == {3}
    assert threads.get_threads() == 2
    seen.clear()
    analyze(dumps, cells=(6, 6, 1), restitution=0.9)
    assert set(seen) == {2}


@pytest.mark.parametrize("who", ["worker", "parent"])
@pytest.mark.parametrize("asked, in_workers", [(None, 1), (3, 3)])
def test_workers_use_one_thread_unless_asked(dumps, monkeypatch, asked, in_workers, who):
    """The tasks run in this process here so that their parses are seen: as a worker runs them
    (``_map`` made serial over the workers' function), and as the parent runs its own share (``_map``
    with no worker process: the parent takes every task)."""
    original = parallel._map
    if who == "worker":
        monkeypatch.setattr(parallel, "_map", lambda func, tasks, workers, scheduler, own=None, pair_of=None:
                            (func(t, pair_of(t)) for t in tasks))
    else:
        monkeypatch.setattr(parallel, "_map", lambda func, tasks, workers, scheduler, own=None, pair_of=None:
                            original(func, tasks, 1, scheduler, own=own, pair_of=pair_of))
    monkeypatch.setattr(parallel, "_shared_dir", lambda: None)
    seen = _parses(monkeypatch)
    threads.set_threads(2)
    first = len(seen)
    analyze(dumps, cells=(6, 6, 1), restitution=0.9, workers=2, threads=asked)
    in_tasks = seen[first:]
    # the parent reads the first frame for the grid (its own setting), the tasks every frame
    assert in_tasks[0] == (asked or 2) and in_tasks[1:] and set(in_tasks[1:]) == {in_workers}
    assert threads.get_threads() == 2


def test_limited_is_per_thread():
    """Two analyses in two threads of one process (a threaded dask worker, a library user) each keep
    the setting of their own ``limited``, and leave the process's as it was."""
    import threading

    threads.set_threads(3)
    inside, step = {}, threading.Barrier(2)

    def run(name, n):
        with threads.limited(n):
            step.wait()  # both are inside their block now
            inside[name] = threads.get_threads()
            step.wait()

    ts = [threading.Thread(target=run, args=(k, n)) for k, n in (("a", 1), ("b", 2))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert inside == {"a": 1, "b": 2} and threads.get_threads() == 3


def test_read_ahead_thread_parses_with_the_consumers_setting(dumps, monkeypatch):
    """--read-ahead reads in another thread: it takes the threads of the run that started it."""
    seen = _parses(monkeypatch)
    threads.set_threads(2)
    analyze(dumps, cells=(6, 6, 1), restitution=0.9, threads=1, read_ahead=True)
    assert seen and set(seen) == {1}
