import gc
import os
import weakref

import numpy as np
import pytest
from hypothesis import settings

DATA = os.path.join(os.path.dirname(__file__), "..", "data")


@pytest.fixture
def data_dir():
    return os.path.abspath(DATA)


# Property tests draw the same examples on every run (seeded from each test's own code): a CI run cannot
# turn red on a draw the previous one did not make. NEQDIAG_HYPOTHESIS=explore draws new ones (and keeps
# failing examples in .hypothesis/), for a fuzzing session outside CI; see tests/io/test_fuzz_reader.py.
settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("NEQDIAG_HYPOTHESIS", "deterministic"))


# tests/data holds the scripts that made the data (LAMMPS runs, vtk and MDAnalysis writers):
# not tests, and not to be imported by --doctest-modules
collect_ignore_glob = ["data/*"]


SNAPSHOT_FIELDS = ("positions", "velocities", "diameters", "masses", "ids", "omegas", "box", "time", "timestep")


def _same_snapshots(a, b):
    """Two lists of Snapshots hold the same bytes: every array field (dtype and bytes), scalars, attrs."""
    assert len(a) == len(b)
    for s, t in zip(a, b):
        for f in SNAPSHOT_FIELDS:
            x, y = getattr(s, f), getattr(t, f)
            if x is None or y is None:
                assert x is y, f
                continue
            x, y = np.asarray(x), np.asarray(y)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f
        assert s.attrs.keys() == t.attrs.keys()
        for k, v in s.attrs.items():
            if isinstance(v, np.ndarray):
                assert v.dtype == t.attrs[k].dtype and v.tobytes() == t.attrs[k].tobytes(), k
            else:
                assert v == t.attrs[k], k


@pytest.fixture
def same_snapshots():
    """:func:`_same_snapshots`, for tests that compare two reading paths bit for bit."""
    return _same_snapshots


def _tracked_frames(n, alive):
    """Synthetic snapshots; before making each one, record how many earlier ones are still alive."""
    from neqdiag.synthetic import Hole

    refs = []
    for k in range(n):
        gc.collect()  # only reference counts should matter; a cycle would not keep a frame here
        alive.append(sum(r() is not None for r in refs))
        s = Hole((4, 4, 1), 20).sample(seed=k)
        s.timestep = k
        refs.append(weakref.ref(s))
        yield s
        del s


@pytest.fixture
def tracked_frames():
    """:func:`_tracked_frames`, for tests that a loop keeps one frame alive at a time."""
    return _tracked_frames


def _killed_run(out, run):
    """Call ``run(writer)`` with a writer to ``out`` and expect it interrupted (KeyboardInterrupt): the
    writer is closed as a killed run's is, leaving ``out``.part for --resume."""
    from neqdiag.output import NetCDFFrameWriter

    w = NetCDFFrameWriter(out)
    with pytest.raises(KeyboardInterrupt):
        try:
            run(w)
        finally:
            w.close(success=False)
    return out


@pytest.fixture
def killed_run():
    """:func:`_killed_run`, for the tests of --resume."""
    return _killed_run


def _resumed_run(out, run, n):
    """``run(writer, progress)`` killed after its ``n``-th frame, then resumed from ``out``.part (which
    holds those n frames) and run to the end: the resumed run's summary."""
    from neqdiag.output import NetCDFFrameWriter

    _killed_run(out, lambda w: run(w, _StopAfter(n)))
    w = NetCDFFrameWriter(out, resume=True)
    assert w.n_done == n
    _, summary = run(w, None)
    w.close(success=True)
    return summary


@pytest.fixture
def resumed_run():
    """:func:`_resumed_run`: kill a run after n frames, resume it, get the resumed run's summary."""
    return _resumed_run


class _StopAfter:
    """A progress display whose run is interrupted (Ctrl-C) once ``n`` frames are done (written)."""

    def __init__(self, n):
        self.n = n

    def update(self):
        self.n -= 1
        if self.n == 0:
            raise KeyboardInterrupt("killed")


@pytest.fixture
def stop_after():
    """:class:`_StopAfter`: ``progress=stop_after(n)`` kills a run after its n-th frame (with killed_run)."""
    return _StopAfter
