"""Parallel and distributed runs give the serial result: same numbers, same order."""

import distributed
import numpy as np
import pytest

from neqdiag.io.lammps import write_lammps_dump
from neqdiag.pipeline import analyze
from neqdiag.synthetic import Hole

KW = dict(cells=(8, 8, 1), restitution=0.9)


@pytest.fixture(scope="module")
def per_step_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("steps")
    sc = Hole((8, 8, 1), 25)
    paths = []
    for k in range(5):
        s = sc.sample(seed=k)
        s.timestep = 1000 * k
        p = d / f"dump.{1000 * k}.liggghts"
        write_lammps_dump(p, s)
        paths.append(str(p))
    return paths


def _same(a, b):
    sa, sb = a[1], b[1]
    assert sa["criteria"] == sb["criteria"] and sa["flags"] == sb["flags"]
    assert a[0]["timestep"].values.tolist() == b[0]["timestep"].values.tolist()
    for name in ("eps_s", "theta", "I_s", "Kn_frac", "Kn_gran", "Kn_vel", "flags"):
        np.testing.assert_array_equal(a[0][name].values, b[0][name].values)


def test_two_workers_equal_serial(per_step_files):
    _same(analyze(per_step_files, workers=2, **KW), analyze(per_step_files, **KW))


def test_dask_local_cluster_equals_serial(per_step_files):
    """--scheduler ADDRESS: the frames run on a dask.distributed LocalCluster."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        _same(analyze(per_step_files, scheduler=cluster.scheduler_address, **KW), analyze(per_step_files, **KW))


def test_single_file_frames_spread_over_workers(tmp_path):
    """One multi-frame dump: workers seek to their frames through the frame index; same result."""
    sc = Hole((8, 8, 1), 25)
    snaps = []
    for k in range(9):
        s = sc.sample(seed=k)
        s.timestep = k
        snaps.append(s)
    path = tmp_path / "multi.dump"
    write_lammps_dump(path, snaps)
    from neqdiag.parallel import frame_tasks

    tasks = frame_tasks([str(path)], format=None, reader_options={}, workers=2)
    assert len(tasks) > 1 and [t[1] for t in tasks] == sorted(t[1] for t in tasks)
    _same(analyze(path, workers=2, **KW), analyze(path, **KW))


def test_head_task_then_index_tasks_cover_every_frame_once(tmp_path):
    """The first worker streams the first frames; the index tasks start after them: every frame once, in
    order, and the result is the serial one."""
    from neqdiag.parallel import HEAD_FRAMES, frame_tasks

    sc = Hole((8, 8, 1), 25)
    n = HEAD_FRAMES + 5
    snaps = []
    for k in range(n):
        s = sc.sample(seed=k)
        s.timestep = k
        snaps.append(s)
    path = tmp_path / "multi.dump"
    write_lammps_dump(path, snaps)
    tasks = frame_tasks([str(path)], format=None, reader_options={}, workers=2, head=HEAD_FRAMES)
    frames = [info.index for t in tasks for info in t[2]]
    assert frames == list(range(HEAD_FRAMES, n)) and [t[1] for t in tasks] == [t[2][0].index for t in tasks]
    _same(analyze(str(path), workers=2, **KW), analyze(str(path), **KW))


def test_per_step_files_in_timestep_order(tmp_path):
    """dump.2000 sorts after dump.10000 by name; workers take the serial (timestep) order."""
    sc = Hole((8, 8, 1), 25)
    paths = []
    for step in (10000, 2000, 500):
        s = sc.sample(seed=step)
        s.timestep = step
        p = tmp_path / f"dump.{step}.liggghts"
        write_lammps_dump(p, s)
        paths.append(str(p))
    par, serial = analyze(sorted(paths), workers=2, **KW), analyze(sorted(paths), **KW)
    assert serial[0]["timestep"].values.tolist() == [500, 2000, 10000]
    _same(par, serial)
