"""Loops over snapshots keep one frame alive at a time: the last one is freed before the next is read.

``for k, s in enumerate(frames)`` would keep the last snapshot alive through the next one's reading
(enumerate reuses its result tuple, which holds the previous item until the next is made), so two
frames would be in memory at once.
"""

from neqdiag.io.lammps import write_lammps_dump


def test_write_lammps_dump_frees_each_frame_before_the_next(tmp_path, tracked_frames):
    alive = []
    write_lammps_dump(tmp_path / "a.dump", tracked_frames(4, alive))
    assert alive == [0, 0, 0, 0]
    assert (tmp_path / "a.dump").read_text().count("ITEM: TIMESTEP") == 4
