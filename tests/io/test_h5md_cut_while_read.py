"""An H5MD file cut short while it is read: a one-line error naming file and frame, never a signal.

The reader takes uncompressed frames from the file's bytes with ``pread``, which meets the new
end of a shrunk file as a short read. (A memory map of the same bytes kills the process with
SIGBUS when a page past the new end is touched, which is why the check runs in a child process:
a regression shows as a signal there, not as a crashed test run.)
"""

import os
import subprocess
import sys
import textwrap

import numpy as np

from neqdiag import Snapshot
from neqdiag.io.h5md import write_h5md

N, F = 20_000, 4  # 480 kB of positions per frame: frames 2 and 3 lie past the cut


def _file(path):
    rng = np.random.default_rng(3)
    snaps = (Snapshot(positions=rng.random((N, 3)), velocities=rng.normal(size=(N, 3)), diameters=0.01,
                      box=[[0, 1]] * 3, timestep=k, time=0.1 * k) for k in range(F))
    write_h5md(path, snaps)
    return str(path)


CHILD = textwrap.dedent("""
    import os, sys
    from neqdiag.errors import InputError
    from neqdiag.io.h5md import H5mdReader

    path = sys.argv[1]
    with H5mdReader(path) as r:
        index = r.index()
        first = r._frame(index[0])  # the frame's chunks listed, the file's layout read
        os.truncate(path, os.path.getsize(path) // 2)  # a restarted run truncates the file
        try:
            for info in index[1:]:
                r._frame(info)
        except InputError as exc:
            print("error:", exc)
        else:
            print("no error")
""")


def test_file_cut_short_while_read_is_a_clean_error(tmp_path):
    path = _file(tmp_path / "run.h5")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    done = subprocess.run([sys.executable, "-c", CHILD, path], capture_output=True, text=True, timeout=120,
                          env=env)
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])  # -7 would be SIGBUS
    out = done.stdout.strip()
    assert out.startswith(f"error: {path}, frame ") and "the file ends inside particles/all/" in out, out
    assert out.endswith("cut short or rewritten while read"), out
    assert "\n" not in out
