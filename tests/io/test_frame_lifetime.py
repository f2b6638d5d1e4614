"""Loops over snapshots keep one frame alive at a time: the last one is freed before the next is read.

``for k, s in enumerate(frames)`` would keep the last snapshot alive through the next one's reading
(enumerate reuses its result tuple, which holds the previous item until the next is made), so two
frames would be in memory at once.
"""

import gc
import weakref

from neqdiag.io.lammps import write_lammps_dump
from neqdiag.synthetic import Hole


def _frames(n, alive):
    """Snapshots; before making each one, record which earlier ones are still alive."""
    refs = []
    for k in range(n):
        gc.collect()  # only reference counts should matter; a cycle would not keep a frame here
        alive.append(sum(r() is not None for r in refs))
        s = Hole((4, 4, 1), 20).sample(seed=k)
        s.timestep = k
        refs.append(weakref.ref(s))
        yield s
        del s


def test_write_lammps_dump_frees_each_frame_before_the_next(tmp_path):
    alive = []
    write_lammps_dump(tmp_path / "a.dump", _frames(4, alive))
    assert alive == [0, 0, 0, 0]
    assert (tmp_path / "a.dump").read_text().count("ITEM: TIMESTEP") == 4
