"""The command line fixes glibc's mmap threshold: a freed large array leaves the resident set."""

import os
import platform
import subprocess
import sys

import pytest

# In a fresh process: free one 8 MB array (glibc then raises its threshold to 8 MB), allocate, touch and
# free another, and print how much of it stayed resident (kB of VmRSS above the level before it).
PROBE = """
import sys
import numpy as np
if sys.argv[1] == "fixed":
    from neqdiag._alloc import fixed_mmap_threshold
    assert fixed_mmap_threshold()
def rss():
    return int([l for l in open("/proc/self/status") if l.startswith("VmRSS")][0].split()[1])
a = np.ones(1 << 20); del a
base = rss()
b = np.ones(1 << 20); del b
print(rss() - base)
"""

GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"


def _stays(mode):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, env=env, check=True)
    return int(out.stdout)


def test_fixed_threshold_returns_a_frames_arrays():
    if not GLIBC:  # no such setting elsewhere: nothing is set
        from neqdiag._alloc import fixed_mmap_threshold

        assert fixed_mmap_threshold() is False
        return
    # dynamic threshold: the second 8 MB block comes from the heap and stays (nearly all its 8192 kB);
    # fixed at 1 MiB: it is mapped and unmapped, nothing of it stays (a few kB of other allocations)
    assert _stays("dynamic") > 6000
    assert _stays("fixed") < 1000


# In a fresh process: 16 heap blocks of 512 kB (below the fixed threshold) allocated, touched and freed
# twice; print the minor page faults of the second round. Returned to the system after the first round
# (trimmed), their 2048 pages fault in again; kept, they are reused as they are.
FAULTS = """
import resource, sys
import numpy as np
if sys.argv[1] in ("fixed", "default_trim"):
    from neqdiag import _alloc
    assert _alloc.fixed_mmap_threshold()
    if sys.argv[1] == "default_trim":
        assert _alloc.default_trim()
def round_():
    blocks = [np.ones(1 << 16) for _ in range(16)]
    del blocks
round_()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
round_()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode, **env_extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", FAULTS, mode], capture_output=True, text=True, env=env, check=True)
    return int(out.stdout)


@pytest.mark.skipif(not GLIBC, reason="glibc's allocator settings (elsewhere nothing is set: the test above)")
def test_fixed_threshold_keeps_the_heaps_free_top_for_the_next_frame():
    # mmap threshold fixed alone, the trim threshold stays at 128 kB: the 8 MB freed at the heap's top is
    # handed back and its 2048 pages fault in again (nearly all of them); with the trim threshold set
    # too, none of them does (a few dozen faults of other allocations)
    assert _faults("fixed", MALLOC_TRIM_THRESHOLD_="131072") > 1500
    assert _faults("fixed") < 300
    # given back (a run reading ahead): glibc's own threshold, the pages fault in again
    assert _faults("default_trim") > 1500


def test_read_ahead_gives_the_trim_threshold_back(tmp_path, monkeypatch):
    """``analyze --read-ahead`` restores glibc's trim threshold (the reader thread's arena would keep its own
    free top); a run without it keeps the fixed one."""
    from neqdiag import _alloc, cli, pipeline

    calls = []
    monkeypatch.setattr(_alloc, "default_trim", lambda: calls.append(1) or True)
    monkeypatch.setattr(pipeline, "analyze", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt))
    dump = tmp_path / "a.dump"
    dump.write_text("x")
    for flag, expected in (("--no-read-ahead", []), ("--read-ahead", [1])):
        calls.clear()
        argv = ["analyze", str(dump), "--cells", "2", "2", "2", "--restitution", "0.9", "-o",
                str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "--quiet", flag]
        assert cli.main(argv) == 130  # stopped where analysis would begin (the stand-in's Ctrl-C)
        assert calls == expected, flag


def test_user_setting_and_other_platforms_left_alone(monkeypatch):
    from neqdiag import _alloc

    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "65536")
    assert _alloc.fixed_mmap_threshold() is False
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_")
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.check=0:glibc.malloc.mmap_threshold=65536")
    assert _alloc.fixed_mmap_threshold() is False
    monkeypatch.delenv("GLIBC_TUNABLES")
    monkeypatch.setattr(_alloc.sys, "platform", "darwin")
    assert _alloc.fixed_mmap_threshold() is False


def test_console_entry_sets_it(monkeypatch):
    """``neqdiag`` (the console script) sets it before running the command."""
    from neqdiag import _alloc, cli

    calls = []
    monkeypatch.setattr(_alloc, "fixed_mmap_threshold", lambda: calls.append(1) or True)
    monkeypatch.setattr(sys, "argv", ["neqdiag"])
    with pytest.raises(SystemExit):
        cli._console()
    assert calls == [1]


@pytest.mark.parametrize("start", ["spawn", "forkserver"])
def test_workers_started_afresh_set_it_too(tmp_path, monkeypatch, start):
    """Workers that do not inherit the parent's allocator (spawn, forkserver) set it themselves when the
    command line set it in the parent."""
    import multiprocessing

    from neqdiag import _alloc, parallel

    monkeypatch.setattr(_alloc, "applied", True)
    monkeypatch.setattr(parallel, "MP_CONTEXT", multiprocessing.get_context(start))
    out = list(parallel._map(_applied_here, range(2), 2, None))
    assert out == [GLIBC, GLIBC]


def _applied_here(_):
    from neqdiag import _alloc

    return _alloc.applied
