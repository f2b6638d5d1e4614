"""Parallel and distributed runs give the serial result: same numbers, same order."""

import contextlib
import multiprocessing
import os
import re
import time

import distributed
import numpy as np
import pytest
import xarray as xr

from neqdiag import parallel
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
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


def test_two_workers_equal_serial_on_tables(tmp_path):
    """CSV tables of an in-house code: a worker's reader reads the file it was handed without indexing it
    first (it failed on its unloaded table: TypeError)."""
    sc = Hole((8, 8, 1), 25)
    paths = []
    for k in range(3):
        s = sc.sample(seed=k)
        rows = np.column_stack([np.arange(1, s.n_particles + 1), s.positions, s.velocities, s.diameters / 2])
        p = tmp_path / f"t{k}.csv"
        np.savetxt(p, rows, fmt="%.17g", delimiter=",", header="id,x,y,z,vx,vy,vz,radius", comments="")
        paths.append(str(p))
    opts = {"box": sc.grid.bounds, "periodic": sc.periodic}
    _same(analyze(paths, workers=2, reader_options=opts, **KW), analyze(paths, reader_options=opts, **KW))


@pytest.mark.parametrize("start", ["spawn", "forkserver"])
def test_workers_started_afresh_equal_serial(per_step_files, monkeypatch, start):
    """Workers that inherit nothing from the parent (macOS's and Windows' spawn, Python 3.14's forkserver)
    give the serial result too."""
    monkeypatch.setattr(parallel, "MP_CONTEXT", multiprocessing.get_context(start))
    _same(analyze(per_step_files, workers=2, **KW), analyze(per_step_files, **KW))


def test_dask_local_cluster_equals_serial(per_step_files):
    """--scheduler ADDRESS: the frames run on a dask.distributed LocalCluster."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        _same(analyze(per_step_files, scheduler=cluster.scheduler_address, **KW), analyze(per_step_files, **KW))


def test_an_in_process_cluster_is_used_by_its_address(per_step_files):
    """An inproc:// address (a library caller's LocalCluster(processes=False)) passes the address check."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("inproc://")
        _same(analyze(per_step_files, scheduler=cluster.scheduler_address, **KW), analyze(per_step_files, **KW))


def test_an_in_process_address_without_its_cluster_is_a_one_line_error(per_step_files):
    from distributed.comm.inproc import global_manager

    address = f"inproc://{global_manager.ip}/{os.getpid()}/999999"
    with pytest.raises(NeqdiagError, match=r"^--scheduler inproc://.*: no dask scheduler of this process has"):
        analyze(per_step_files, scheduler=address, **KW)


@pytest.mark.parametrize("address", ["garbage", "", "tcp://[::1", "inproc://x", "tcp://127.0.0.1:99999",
                                     "tcp://127.0.0.1:port", "nosuch://127.0.0.1:8786"])
def test_a_malformed_scheduler_address_is_a_one_line_error(per_step_files, address):
    """dask's own checks raised a bare ValueError from inside Client() (a traceback, exit 1)."""
    with pytest.raises(NeqdiagError, match=r"^--scheduler: expected an address such as tcp://HOST:PORT, "
                                           r"found " + re.escape(repr(address)) + "$"):
        analyze(per_step_files, scheduler=address, **KW)


def test_a_malformed_scheduler_address_exits_2_on_the_command_line(per_step_files, tmp_path, capsys):
    from neqdiag.cli import main

    rc = main(["analyze", per_step_files[0], "--cells", "8", "8", "1", "--restitution", "0.9", "-q",
               "-o", str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "--scheduler", "garbage"])
    err = capsys.readouterr().err
    assert rc == 2 and err == ("neqdiag: error: --scheduler: expected an address such as tcp://HOST:PORT, "
                               "found 'garbage'\n")


def test_workers_with_a_scheduler_are_refused(per_step_files, tmp_path, capsys):
    """--workers N beside --scheduler was ignored without a word: the cluster's workers run the frames."""
    from neqdiag.cli import main

    rc = main(["analyze", per_step_files[0], "--cells", "8", "8", "1", "--restitution", "0.9", "-q", "--workers", "2",
               "-o", str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "--scheduler", "tcp://h:8786"])
    err = capsys.readouterr().err
    assert rc == 2 and err == ("neqdiag: error: --workers 2 with --scheduler: the dask cluster's workers run the "
                               "frames; give one of the two\n")
    assert not (tmp_path / "o.nc.part").exists()


@contextlib.contextmanager
def _listener(reply):
    """A local TCP service that accepts connections and then says ``reply`` (bytes) and stays open, says
    nothing and stays open (None), or closes at once ("close"): its address."""
    import socket
    import threading

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    sock.settimeout(0.2)
    conns, done = [], threading.Event()

    def serve():
        while not done.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:  # the timeout: look at done again
                continue
            if reply == "close":
                conn.close()
                continue
            conns.append(conn)
            if reply:
                conn.sendall(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield "tcp://127.0.0.1:%d" % sock.getsockname()[1]
    finally:
        done.set()
        thread.join()
        for conn in conns:
            conn.close()
        sock.close()


def _bounded(call, seconds):
    """(the exception ``call()`` raised, seconds it took), run in a daemon thread: a call still running
    after ``seconds`` fails the test instead of hanging the suite."""
    import threading
    import time

    out = {}

    def run():
        try:
            call()
        except BaseException as exc:
            out["error"] = exc

    t0 = time.monotonic()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"still waiting after {seconds} s"
    return out.get("error"), time.monotonic() - t0


def test_a_silent_service_at_the_scheduler_address_is_an_error_in_bounded_time(per_step_files, monkeypatch):
    """A port that accepts the connection and never replies: Client(address, timeout=...) bounds the TCP
    connection only, and waited for ever on dask's handshake (300+ s with no message). Now the handshake
    gets the connect timeout and a grace of its own (1 + 2 s here)."""
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1, raising=False)
    with _listener(None) as address:
        exc, took = _bounded(lambda: analyze(per_step_files, scheduler=address, **KW), 12)
    assert isinstance(exc, NeqdiagError), exc
    assert str(exc) == (f"--scheduler {address}: accepts the connection but does not answer as a dask "
                        f"scheduler (no dask handshake within 3 s)")
    assert took < 8, took


@pytest.mark.parametrize("reply", [b"SSH-2.0-OpenSSH_9.6\r\nHTTP/1.1 400 Bad Request\r\n\r\n" * 10,
                                   b"HTTP/1.1 400 Bad Request\r\n", "close"])
def test_a_service_that_is_no_dask_scheduler_is_named_so(per_step_files, monkeypatch, reply):
    """Text at the address was read as a dask frame length (2.82 EiB): the command line said "out of
    memory ...; use fewer cells". One that closes the connection at once was "cannot reach" it."""
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1, raising=False)
    with _listener(reply) as address:
        exc, took = _bounded(lambda: analyze(per_step_files, scheduler=address, **KW), 12)
    assert isinstance(exc, NeqdiagError), repr(exc)
    assert str(exc) == (f"--scheduler {address}: something accepts connections there, but it does not answer "
                        f"as a dask scheduler (its reply is not dask's handshake)")


@pytest.mark.parametrize("address, said", [
    ("tls://127.0.0.1:1", "a tls:// address needs dask's TLS settings for the client"),  # was "does not answer as
    ("tcp://no-such-host.invalid:8786", "the host 'no-such-host.invalid' is not known"),  # dask", "Timed out"
])
def test_a_tls_address_without_settings_and_an_unknown_host_are_said_so(per_step_files, address, said):
    """A tls:// address without dask's TLS settings read "something accepts connections there, but it does not
    answer as a dask scheduler" (even for a closed port); a host name that does not resolve, "Timed out trying
    to connect ... after 10 s" after 10 s. Both are now said as what they are, at once."""
    exc, took = _bounded(lambda: analyze(per_step_files, scheduler=address, **KW), 30)
    assert isinstance(exc, NeqdiagError) and str(exc).startswith(f"--scheduler {address}: {said}"), repr(exc)
    assert took < 8, took  # (a name lookup may take a few seconds where a resolver is configured)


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

    tasks = list(frame_tasks([str(path)], format=None, reader_options={}, workers=2))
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
    tasks = list(frame_tasks([str(path)], format=None, reader_options={}, workers=2, head=HEAD_FRAMES))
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


def _frames(per_step_files):
    ds, _ = analyze(per_step_files[:1], **KW)
    return [(ds.isel(frame=0).drop_vars(["time", "timestep"]), 0.5, 1000)]


def test_packed_result_is_the_same_dataset_and_its_file_is_reused(per_step_files, tmp_path):
    """A task's result through the shared-memory file: an equal Dataset with writable arrays that hold no
    file or descriptor (the parent may keep thousands of frames); the file goes back for reuse at once,
    and the next task's result written over it reads back right."""
    from neqdiag.parallel import _Packed, _pack, _unpack

    out = _frames(per_step_files)
    (tmp_path / "free").mkdir()  # as parallel._shared_dir makes it
    fds = len(os.listdir("/proc/self/fd"))
    packed = _pack(out, str(tmp_path))
    assert isinstance(packed, _Packed) and len(packed.head) < 100_000  # the arrays went to the file
    back = [_unpack(packed)]
    assert [p.name for p in (tmp_path / "free").iterdir()] == [os.path.basename(packed.name)]
    for _ in range(20):  # results kept, as analyze() without a writer keeps every frame
        back.append(_unpack(_pack(out, str(tmp_path))))
    assert len(os.listdir("/proc/self/fd")) == fds and len(list((tmp_path / "free").iterdir())) == 1
    (ds, time, timestep), = back[0]
    assert (time, timestep) == (0.5, 1000)
    ref = out[0][0]
    assert list(ds.variables) == list(ref.variables) and ds.attrs.keys() == ref.attrs.keys()
    for name, var in ref.variables.items():
        np.testing.assert_array_equal(ds[name].values, var.values)
        assert ds[name].dtype == var.dtype
        assert ds[name].attrs.keys() == var.attrs.keys()  # values: some are arrays (flag_masks)
        for key, value in var.attrs.items():
            np.testing.assert_array_equal(ds[name].attrs[key], value)
    np.testing.assert_array_equal(ds.attrs["noise_floor_kappa"], ref.attrs["noise_floor_kappa"])
    ds["flags"].values[0, 0, 0] |= 1  # writable, like an unpickled array
    assert back[1][0][0]["flags"].values[0, 0, 0] == ref["flags"].values[0, 0, 0]  # its own memory

    smaller = [(ref[["eps_s", "flags"]], 1.5, 2000)]
    again = _pack(smaller, str(tmp_path))
    assert again.name == packed.name and list((tmp_path / "free").iterdir()) == []
    (ds2, time2, _), = _unpack(again)
    assert time2 == 1.5 and list(ds2.data_vars) == ["eps_s", "flags"]
    np.testing.assert_array_equal(ds2["eps_s"].values, ref["eps_s"].values)
    np.testing.assert_array_equal(ds2["flags"].values, ref["flags"].values)


def test_a_full_shared_memory_sends_results_through_the_pipe(per_step_files, tmp_path, monkeypatch):
    """No room for a task's arrays (tmpfs answers fallocate with ENOSPC, or a write comes back short): the
    task's frames themselves come back and the file is gone."""
    import errno

    from neqdiag.parallel import _pack, _write_all

    out = _frames(per_step_files)
    (tmp_path / "free").mkdir()

    def no_room(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "posix_fallocate", no_room)
    assert _pack(out, str(tmp_path)) is out
    assert [p.name for p in tmp_path.iterdir()] == ["free"]

    class Short:  # an unbuffered file that takes at most 1000 bytes a call, then none
        def __init__(self, room):
            self.got, self.room = bytearray(), room

        def write(self, view):
            n = min(1000, len(view), self.room - len(self.got))
            self.got += view[:n]
            return n

    data = np.arange(1000, dtype=np.float64)
    sink = Short(room=10_000)
    _write_all(sink, memoryview(data))
    assert bytes(sink.got) == data.tobytes()
    with pytest.raises(OSError):
        _write_all(Short(room=5000), memoryview(data))


def test_results_gone_or_cut_short_give_one_clear_error(per_step_files, tmp_path):
    from neqdiag.errors import NeqdiagError
    from neqdiag.parallel import _pack, _unpack

    out = _frames(per_step_files)
    (tmp_path / "free").mkdir()
    packed = _pack(out, str(tmp_path))
    with open(packed.name, "r+b") as fh:
        fh.truncate(100)
    with pytest.raises(NeqdiagError, match="cut short"):
        _unpack(packed)
    os.remove(packed.name)
    with pytest.raises(NeqdiagError, match="results are gone"):
        _unpack(packed)


def test_pack_falls_back_to_the_plain_result_when_the_folder_cannot_take_it(per_step_files, tmp_path):
    """No room (a missing folder stands for a full or tiny /dev/shm): the list itself comes back."""
    from neqdiag.parallel import _pack, _unpack

    out = _frames(per_step_files)
    assert _pack(out, str(tmp_path / "gone")) is out
    assert _unpack(out) is out


def test_workers_without_shared_memory_equal_serial(per_step_files, monkeypatch):
    """Where /dev/shm is missing results come through the pipe; same numbers, same order."""
    import neqdiag.parallel as parallel

    monkeypatch.setattr(parallel, "_shared_dir", lambda: None)
    _same(analyze(per_step_files, workers=2, **KW), analyze(per_step_files, **KW))


def test_workers_leave_no_shared_memory_behind(per_step_files, monkeypatch, tmp_path):
    """The run's shared-memory folder is gone after a complete run and after a stopped one."""
    import neqdiag.parallel as parallel

    made = []

    def folder():
        made.append(tmp_path / f"shm{len(made)}")
        (made[-1] / "free").mkdir(parents=True)
        return str(made[-1])

    monkeypatch.setattr(parallel, "_shared_dir", folder)
    analyze(per_step_files, workers=2, **KW)
    results = parallel.parallel_results(per_step_files, format=None, reader_options={}, cells=KW["cells"],
                                        bounds=None, workers=2)
    from neqdiag.pipeline import analyze_frame  # noqa: F401  (the workers' import, done here once)

    stream = results(dict(restitution=0.9, criteria=["I_s"]), 0)
    next(stream)
    stream.close()  # a consumer that stops early (an error in the writer, Ctrl-C)
    assert len(made) == 2 and not any(p.exists() for p in made)


@pytest.mark.parametrize("gz", [False, True])
@pytest.mark.parametrize("chunk", [1, 3])
def test_tasks_of_a_file_being_indexed_cover_every_frame_once(tmp_path, monkeypatch, gz, chunk):
    """Tasks are made while the index is scanned (plain text) or from the whole index (gzip), with frames of
    very different sizes (the chunk estimate from the first frames is then off): every frame once, in order,
    and the result is the serial one. A truncated last frame is left out with one warning."""
    import gzip

    import dataclasses

    import neqdiag.parallel as parallel

    monkeypatch.setattr(parallel, "_chunk", lambda n, workers: chunk)  # real files need > 64 frames

    snaps = []
    for k, n in enumerate([40, 40, 400, 5, 90, 2000, 40, 40, 60, 40, 40, 40]):
        s = Hole((8, 8, 1), 40).sample(seed=k)  # 40 per cell: 2560 particles; keep the first 64 n of them
        keep = slice(0, min(64 * n, len(s.positions)))
        s = dataclasses.replace(s, positions=s.positions[keep], velocities=s.velocities[keep],
                                diameters=s.diameters[keep], masses=None if s.masses is None else s.masses[keep],
                                ids=None if s.ids is None else s.ids[keep], omegas=None)
        s.timestep = k
        snaps.append(s)
    path = tmp_path / "multi.dump"
    write_lammps_dump(path, snaps)
    with open(path, "ab") as fh:  # a frame cut short by a crash of the run that wrote it
        fh.write(b"ITEM: TIMESTEP\n99\nITEM: NUMBER OF ATOMS\n10\n")
    if gz:
        with open(path, "rb") as src, gzip.open(str(path) + ".gz", "wb") as dst:
            dst.write(src.read())
        path = tmp_path / "multi.dump.gz"
    with pytest.warns(UserWarning, match="incomplete last frame"):
        tasks = list(parallel.frame_tasks([str(path)], format=None, reader_options={}, workers=2, head=1))
    assert [info.index for t in tasks for info in t[2]] == list(range(1, len(snaps)))
    if gz:  # one task: each task of a compressed file would decompress it from the start
        assert [len(t[2]) for t in tasks] == [11]
    else:
        assert [len(t[2]) for t in tasks] == [chunk] * (11 // chunk) + ([11 % chunk] if 11 % chunk else [])
    assert [t[1] for t in tasks] == [t[2][0].index for t in tasks]
    with pytest.warns(UserWarning, match="incomplete last frame"):
        par = analyze(str(path), workers=2, **KW)
    with pytest.warns(UserWarning, match="incomplete last frame"):
        serial = analyze(str(path), **KW)
    _same(par, serial)


def test_bootstrap_with_workers_equals_serial(per_step_files):
    """The bootstrap replicates ride in the frames' attrs, which travel apart from the arrays: the
    intervals of a parallel run are the serial run's."""
    par = analyze(per_step_files, workers=2, bootstrap=20, **KW)
    serial = analyze(per_step_files, bootstrap=20, **KW)
    _same(par, serial)
    assert par[1]["confidence"] == serial[1]["confidence"]
    assert par[1]["confidence"]["replicates"] == 20


def test_result_folders_of_killed_runs_are_removed(tmp_path, monkeypatch):
    """A run killed before its cleanup (SIGKILL, out of memory) leaves its folder behind with its lock
    released; the next run's setup removes it, and keeps folders whose lock a live process holds (process
    ids would not tell across containers sharing /dev/shm) and folders without a lock."""
    import subprocess
    import sys

    import neqdiag.parallel as parallel

    monkeypatch.setattr(parallel, "SHM", str(tmp_path))
    dead = tmp_path / "neqdiag-dead"
    (dead / "free").mkdir(parents=True)
    (dead / "lock").write_bytes(b"")
    (dead / "x.frames").write_bytes(b"0" * 10)
    live = tmp_path / "neqdiag-live"
    live.mkdir()
    (live / "lock").write_bytes(b"")
    holder = subprocess.Popen([sys.executable, "-c", "import fcntl, os, sys, time\n"
                               f"fd = os.open({str(live / 'lock')!r}, os.O_RDONLY)\n"
                               "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        unlocked = tmp_path / "neqdiag-setting-up"
        unlocked.mkdir()
        mine = parallel._shared_dir()
        try:
            assert not dead.exists() and live.exists() and unlocked.exists()
            assert os.path.isdir(os.path.join(mine, "free")) and os.path.exists(os.path.join(mine, "lock"))
            parallel._remove_orphans()  # another run's sweep: this run's own folder is locked
            assert os.path.isdir(mine)
        finally:
            parallel._drop_shared(mine)
        assert not os.path.exists(mine)
    finally:
        holder.kill()
        holder.wait()
    parallel._remove_orphans()
    assert not live.exists()  # its holder is gone


def test_compression_is_told_by_content_not_name(tmp_path):
    """A gzip dump without .gz in its name is one task as a compressed file (each seek would decompress
    from the start), like the same file named .gz; the plain file is cut by its index."""
    import gzip

    from neqdiag.parallel import _compressed, frame_tasks

    snaps = []
    for k in range(6):
        s = Hole((4, 4, 1), 20).sample(seed=k)
        s.timestep = k
        snaps.append(s)
    write_lammps_dump(tmp_path / "plain.dump", snaps)
    raw = (tmp_path / "plain.dump").read_bytes()
    for name in ("named.dump.gz", "unnamed.dump"):
        with gzip.open(tmp_path / name, "wb") as fh:
            fh.write(raw)
    assert _compressed(str(tmp_path / "unnamed.dump")) and not _compressed(str(tmp_path / "plain.dump"))

    def tasks(name):
        return [(t[1], None if t[2] is None else [i.index for i in t[2]]) for t in
                frame_tasks([str(tmp_path / name)], format=None, reader_options={}, workers=2)]

    assert tasks("unnamed.dump") == tasks("named.dump.gz") == [(0, None)]
    assert tasks("plain.dump") == [(k, [k]) for k in range(6)]


@pytest.fixture(scope="module")
def timed_dump(tmp_path_factory):
    """One dump of 9 frames with ITEM: TIME (dt 0.5 s): frames and times to select."""
    sc = Hole((8, 8, 1), 25)
    snaps = []
    for k in range(9):
        s = sc.sample(seed=k)
        s.timestep, s.time = k, 0.5 * k
        snaps.append(s)
    path = tmp_path_factory.mktemp("timed") / "multi.dump"
    write_lammps_dump(path, snaps)
    return str(path)


@pytest.mark.parametrize("select", [{"frames": "1:8:3"}, {"frames": "-2"}, {"time_range": "1.2:3.0"}])
def test_selected_frames_with_workers_equal_serial(timed_dump, select):
    """--frames / --time-range with --workers: the workers take the selected frames only, in order."""
    par, serial = analyze(timed_dump, workers=2, **select, **KW), analyze(timed_dump, **select, **KW)
    expect = {"1:8:3": [1, 4, 7], "-2": [7], None: [3, 4, 5, 6]}[select.get("frames")]
    assert serial[0]["timestep"].values.tolist() == expect
    _same(par, serial)


def test_frames_selected_over_several_files_with_workers(per_step_files):
    """The selection runs over all inputs together (per-step files in timestep order)."""
    par, serial = analyze(per_step_files, frames="1:", workers=2, **KW), analyze(per_step_files, frames="1:", **KW)
    assert serial[0]["timestep"].values.tolist() == [1000, 2000, 3000, 4000]
    _same(par, serial)


def test_selection_tasks_start_after_the_frames_written():
    """A resumed run: tasks cover the selected frames from number ``skip`` on, numbered as in the whole run."""
    from types import SimpleNamespace

    from neqdiag.parallel import _selection_tasks

    a, b = SimpleNamespace(path="a.dump"), SimpleNamespace(path="b.dump")
    flat = [(a, 0), (a, 1), (a, 2), (b, 0), (b, 1)]
    tasks = list(_selection_tasks(flat, 2, workers=2))
    assert [(t[0], t[1], list(t[2])) for t in tasks] == [("a.dump", 2, [2]), ("b.dump", 3, [0]), ("b.dump", 4, [1])]
    assert list(_selection_tasks(flat, 5, workers=2)) == []


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("select", [{}, {"frames": "1:"}])
def test_resumed_run_parses_only_what_is_left_and_equals_the_whole_run(timed_dump, tmp_path, monkeypatch,
                                                                       workers, select, killed_run, stop_after):
    """--resume: the frames already in the file are neither analysed nor (serial) parsed again; the
    finished file and the statistics are those of an uninterrupted run."""
    import xarray as xr

    from neqdiag.io.lammps import LammpsDumpReader
    from neqdiag.output import NetCDFFrameWriter

    out = tmp_path / "r.nc"
    killed_run(out, lambda w_: analyze(timed_dump, writer=w_, progress=stop_after(4), workers=workers, **select, **KW))
    log = tmp_path / "parsed"
    frame = LammpsDumpReader._frame

    def counted(self, p, k, info):  # forked workers inherit it, and append to the same file
        with open(log, "a") as fh:
            fh.write(f"{k if info is None else info.index}\n")
        return frame(self, p, k, info)

    monkeypatch.setattr(LammpsDumpReader, "_frame", counted)
    # the count is a patched method: workers forked from this process have it (Python 3.14's default,
    # forkserver, would start them without it)
    monkeypatch.setattr(parallel, "MP_CONTEXT", multiprocessing.get_context("fork"))
    w = NetCDFFrameWriter(out, resume=True)
    assert w.n_done == 4
    _, summary = analyze(timed_dump, writer=w, workers=workers, **select, **KW)
    w.close(success=True)
    first = 1 if select else 0
    # the first and the last frame written, compared with the file's (_check_resumed_content), the first again
    # (the grid comes from it), then only the frames not yet written
    assert sorted(int(k) for k in log.read_text().split()) == [first, first, first + 3] + list(range(first + 4, 9))
    monkeypatch.setattr(LammpsDumpReader, "_frame", frame)
    ref, ref_summary = analyze(timed_dump, **select, **KW)
    assert summary["frames"] == ref_summary["frames"] == 9 - first
    assert summary["criteria"] == ref_summary["criteria"]
    with xr.open_dataset(out) as disk:
        assert disk["timestep"].values.tolist() == list(range(first, 9))
        for name in ("eps_s", "theta", "I_s", "Kn_vel", "flags"):
            np.testing.assert_array_equal(disk[name].values, ref[name].values)


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("changed", [range(9), range(3, 9)], ids=["every_frame", "from_the_last_written"])
def test_resume_from_another_run_of_the_same_timesteps_is_refused(timed_dump, tmp_path, workers, changed, killed_run,
                                                                   stop_after):
    """Another run dumped at the same steps (another seed; or the same start, other later frames: a sweep from
    one packing) has the timesteps the resume checked: its frames were appended to the interrupted run's in
    one output, exit 0, without a word (helper-79's probe). The first and the last written frame are binned
    again and their counts compared with the file's: named where they differ."""
    from neqdiag.output import NetCDFFrameWriter

    out = tmp_path / "m.nc"
    killed_run(out, lambda w_: analyze(timed_dump, writer=w_, progress=stop_after(4), workers=workers, **KW))
    sc = Hole((8, 8, 1), 25)
    snaps = list(iter_frames(timed_dump))
    for k in changed:
        snaps[k] = sc.sample(seed=100 + k)
        snaps[k].timestep, snaps[k].time = k, 0.5 * k
    other = tmp_path / "other.dump"
    write_lammps_dump(other, snaps)
    w = NetCDFFrameWriter(out, resume=True)
    first_changed = 0 if 0 in changed else 3
    with pytest.raises(NeqdiagError, match=rf"m\.nc\.part: its frame {first_changed} \(timestep {first_changed}\) was "
                                           rf"analysed from other particles than .*other\.dump, frame {first_changed} holds "
                                           r"\(their counts differ in \d+ of 64 cells\): not the run that was interrupted"):
        analyze(str(other), writer=w, workers=workers, **KW)
    w.close(success=False)
    w = NetCDFFrameWriter(out, resume=True)  # its own inputs: resumed as before
    analyze(timed_dump, writer=w, workers=workers, **KW)
    w.close(success=True)
    assert out.exists()


@pytest.mark.parametrize("change,said", [({"cells": (4, 4, 1)}, r"cells: \[8, 8, 1\] there, \[4, 4, 1\] now"),
                                         ({"method": "volume"}, r"method: 'centre' there, 'volume' now")])
def test_resume_with_another_grid_or_mapping_says_so(timed_dump, tmp_path, killed_run, stop_after, change, said):
    """Resumed with another --cells or --method, the same particles bin to other counts: that was said as a
    frame "analysed from other particles ... not the run that was interrupted; resume with its inputs", the
    inputs being the same (a probe). The grid and mapping options are compared first, as the others are."""
    from neqdiag.output import NetCDFFrameWriter

    out = tmp_path / "g.nc"
    killed_run(out, lambda w_: analyze(timed_dump, writer=w_, progress=stop_after(4), **KW))
    w = NetCDFFrameWriter(out, resume=True)
    with pytest.raises(NeqdiagError, match=rf"g\.nc\.part: its frames were analysed with other options \({said}\); "
                                           r"resume with the options of that run"):
        analyze(timed_dump, writer=w, **{**KW, **change})
    w.close(success=False)


def test_dask_with_selected_frames_equals_serial(timed_dump):
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        _same(analyze(timed_dump, frames="::2", scheduler=cluster.scheduler_address, **KW),
              analyze(timed_dump, frames="::2", **KW))


def test_resumed_run_with_workers_and_bootstrap_equals_the_whole_run(timed_dump, tmp_path, resumed_run):
    """Workers send each frame's replicates with it; the writer stores them; the resumed run's intervals
    are the uninterrupted run's."""
    kw = dict(KW, bootstrap=3)
    resumed = resumed_run(tmp_path / "b.nc", lambda w, p: analyze(timed_dump, writer=w, progress=p, workers=2,
                                                                   **kw), 5)
    _, whole = analyze(timed_dump, **kw)
    assert resumed["confidence"] == whole["confidence"] and "note" not in whole["confidence"]
    assert resumed["criteria"] == whole["criteria"]


@pytest.mark.parametrize("workers", [1, 2])
def test_resuming_a_file_that_holds_every_frame_finishes_it(timed_dump, tmp_path, workers, resumed_run):
    """A run killed after its last frame, before the rename: --resume has nothing left to analyse and
    finishes the file with the whole run's summary (not 'no complete frame')."""
    out = tmp_path / "all.nc"
    resumed = resumed_run(out, lambda w, p: analyze(timed_dump, writer=w, progress=p, workers=workers, **KW), 9)
    _, whole = analyze(timed_dump, **KW)
    assert resumed["criteria"] == whole["criteria"] and resumed["frames"] == 9 and out.exists()


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("first, then", [({"frames": "::2"}, {}), ({}, {"frames": "1:"}),
                                         ({"time_range": "0:2"}, {"time_range": "1:4"})])
def test_resume_with_another_selection_is_refused(timed_dump, tmp_path, workers, first, then, killed_run, stop_after):
    """The frames in the partial file must be the first of those selected now: a resume with other
    --frames / --time-range would mix two series (a frame twice, out of order); it names both."""
    from neqdiag.output import NetCDFFrameWriter

    out = tmp_path / "s.nc"
    killed_run(out, lambda w_: analyze(timed_dump, writer=w_, progress=stop_after(3), workers=workers, **first, **KW))
    w = NetCDFFrameWriter(out, resume=True)
    with pytest.raises(NeqdiagError, match=r"s\.nc\.part: its 3 frame\(s\) \(timesteps .*\) are not the first "
                                           r"frames selected now .*resume with the inputs, --frames"):
        analyze(timed_dump, writer=w, workers=workers, **then, **KW)
    w.close(success=False)


def test_workers_count_the_statistics_of_their_frames(per_step_files, monkeypatch):
    """The workers count each frame's statistics; the parent only adds them (it counts none itself), and
    the summary is the serial one."""
    import neqdiag.pipeline as pipeline

    counted = []
    real = pipeline._Numbers.count

    def parent_count(self, ds):
        counted.append(1)
        return real(self, ds)

    serial = analyze(per_step_files, **KW)
    monkeypatch.setattr(pipeline._Accumulator, "count", parent_count)  # the parent's accumulator only
    two = analyze(per_step_files, workers=2, **KW)
    assert counted == []
    _same(two, serial)
    assert two[1] == serial[1]


def _slow_task(t):
    """A worker's task that takes long enough that the parent certainly runs later tasks meanwhile."""
    import time

    time.sleep(0.15)
    return [("worker", t, k) for k in range(3)]


def test_parent_analyses_later_tasks_while_a_worker_is_busy(monkeypatch):
    """With ``own`` the parent is one of the workers: while the worker is still at the next result it runs
    later tasks itself, a frame at a time and never more than OWN_AHEAD frames ahead of what it has handed
    on; the results still come in task order, every frame once."""
    made = {"now": 0, "most": 0}

    def frames(t):
        for k in range(3):
            made["now"] += 1  # frames made and not yet handed on
            made["most"] = max(made["most"], made["now"])
            yield ("parent", t, k)

    got = []
    for chunk in parallel._map(_slow_task, range(12), 2, None,
                               own=lambda t: parallel._Own(frames(t), 1)):
        for item in chunk:
            if item[0] == "parent":
                made["now"] -= 1
            got.append(item)
    assert [(t, k) for _, t, k in got] == [(t, k) for t in range(12) for k in range(3)]
    by = {who for who, _, _ in got}
    assert by == {"worker", "parent"}  # a 0.15 s task against frames made at once: both took tasks
    assert made["most"] <= parallel.OWN_AHEAD and made["now"] == 0


def test_parent_alone_takes_every_task_in_turn():
    """``workers`` = 1 with ``own``: no worker process, the parent runs the tasks in order."""
    out = parallel._map(None, range(4), 1, None, own=lambda t: parallel._Own(iter([t, t]), 1))
    assert [x for chunk in out for x in chunk] == [0, 0, 1, 1, 2, 2, 3, 3]


def _slow_task_bad_3(t):
    if t == 3:
        raise NeqdiagError("task 3: bad frame (worker)")
    return _slow_task(t)


def test_an_error_in_a_task_comes_after_the_frames_before_it(monkeypatch):
    """A bad frame raises where the serial run would: after every frame of the tasks before it, whether
    the parent (which may reach it early) or the worker ran that task; the pool is then shut down."""
    def frames(t):
        if t == 3:
            raise NeqdiagError("task 3: bad frame (parent)")
        yield from (("parent", t, k) for k in range(3))

    shut = []
    real = parallel.ProcessPoolExecutor

    class Pool(real):
        def shutdown(self, *a, **kw):
            shut.append(1)
            return super().shutdown(*a, **kw)

    monkeypatch.setattr(parallel, "ProcessPoolExecutor", Pool)
    got = []
    with pytest.raises(NeqdiagError, match="task 3: bad frame"):
        for chunk in parallel._map(_slow_task_bad_3, range(8), 2, None,
                                   own=lambda t: parallel._Own(frames(t), 1)):
            got.extend((t, k) for _, t, k in chunk)
    assert got == [(t, k) for t in range(3) for k in range(3)]
    assert shut == [1]


def test_tasks_of_a_long_plain_file_stay_small():
    """A task's results wait whole in shared memory: a plain file's tasks take at most TASK_FRAMES frames
    however long the file."""
    assert parallel._chunk(10_000, 2) == parallel.TASK_FRAMES
    assert parallel._chunk(50, 2) == 1


@pytest.mark.parametrize("small", [True, False])
def test_a_compressed_file_is_one_task_read_in_one_pass(tmp_path, monkeypatch, small):
    """A compressed dump is one task, never cut into tasks that would each decompress it from the start:
    a small one for any worker, a large one (here: any size, SMALL_COMPRESSED = 0) read by the parent
    itself, a frame at a time, with a warning that says why. Results equal the serial run's, also with
    selected frames."""
    import gzip
    import warnings

    snaps = []
    for k in range(6):
        s = Hole((8, 8, 1), 25).sample(seed=k)
        s.timestep = k
        snaps.append(s)
    plain = tmp_path / "run.dump"
    write_lammps_dump(plain, snaps)
    path = tmp_path / "run.dump.gz"
    with open(plain, "rb") as src, gzip.open(path, "wb") as dst:
        dst.write(src.read())
    if not small:
        monkeypatch.setattr(parallel, "SMALL_COMPRESSED", 0)
    tasks = list(parallel.frame_tasks([str(path)], format=None, reader_options={}, workers=2))
    assert tasks == [(str(path), 0, None, None)] and isinstance(tasks[0], parallel._Whole)
    assert isinstance(tasks[0], parallel._InParent) is not small
    if not small:  # on a dask cluster the one task goes to a dask worker (pickled as it is)
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
            _same(analyze(str(path), scheduler=cluster.scheduler_address, **KW), analyze(str(path), **KW))
    picked = list(parallel._selection_tasks([(None, None)] * 0, 0, 2))  # nothing selected: no task
    assert picked == []
    for frames in (None, "1:6:2"):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            par = analyze(str(path), workers=2, frames=frames, **KW)
        said = [str(w.message) for w in seen if "compressed, so its frames" in str(w.message)]
        assert len(said) == (0 if small else 1), said
        _same(par, analyze(str(path), frames=frames, **KW))


def test_a_workers_warnings_come_back_with_its_frames(monkeypatch):
    """What a task warns about in a worker (a cut last frame, a repeated id) goes back with its frames and
    is warned again in the parent, where the command line, a library user or a test sees it."""
    import warnings

    def frames(task, **kw):
        warnings.warn(f"{task[0]}: frame 3 is cut short", UserWarning)
        yield ("frame", task[1])

    monkeypatch.setattr(parallel, "_task_frames", frames)
    out, told = parallel._run_task(("run.dump", 3, None, None), format=None, reader_options={}, grid=None,
                                   opts={})
    assert out == [("frame", 3)] and [t[:2] for t in told] == [("run.dump: frame 3 is cut short", UserWarning)]
    assert told[0][2] == __file__ and told[0][4] in (__name__, None)  # where it was raised


def test_a_workers_warnings_before_its_error_are_given_too(monkeypatch):
    """A warning and then an error in a worker's task: the warning reaches the caller before the error,
    as in a serial run (it travels with the error)."""
    import warnings

    def boom(told):
        exc = NeqdiagError("frame 3: bad atom line")
        exc._neqdiag_told = told
        raise exc
        yield

    def frames(task, **kw):
        warnings.warn("frame 2: cut short", UserWarning)
        raise NeqdiagError("frame 3: bad atom line")
        yield

    monkeypatch.setattr(parallel, "_task_frames", frames)
    with pytest.raises(NeqdiagError) as info:
        parallel._run_task(("run.dump", 0, None, None), format=None, reader_options={}, grid=None, opts={})
    told = info.value._neqdiag_told
    assert [t[:2] for t in told] == [("frame 2: cut short", UserWarning)]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(NeqdiagError, match="bad atom line"):
            list(parallel._told_errors(boom(told)))
    assert [str(w.message) for w in seen] == ["frame 2: cut short"]


def test_warnings_raised_in_the_workers_reach_the_caller(per_step_files, monkeypatch):
    """A warning of the analysis raised inside worker processes (2 cells on a periodic axis, warned by
    every frame's criteria) reaches the caller of a --workers run, as in the serial run. The parent's own
    share is switched off here, so that every frame is a worker's."""
    import warnings

    monkeypatch.setattr(parallel, "PARENT_HELPS", False)
    for workers in (1, 2):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            analyze(per_step_files, cells=(8, 2, 1), restitution=0.9, workers=workers)
        assert any("2 cells along the periodic axis y" in str(w.message) for w in seen), workers


def test_the_parent_takes_a_whole_compressed_file_first(monkeypatch):
    """Whole compressed files: the parent takes one whenever it has none of its own, so its frames go
    straight out while the worker reads the next file (a single file starts no worker at all); a plain
    task goes to the pool."""
    submitted = []

    class Pool:
        def __init__(self, *a, **kw):
            pass

        def submit(self, func, task):
            import concurrent.futures

            submitted.append(task)
            f = concurrent.futures.Future()
            f.set_result(([("worker", task[0])], []))
            return f

        def shutdown(self, **kw):
            pass

    monkeypatch.setattr(parallel, "ProcessPoolExecutor", Pool)

    def own(task):
        return parallel._Own(iter([("parent", task[0])]), 1)

    one = [parallel._Whole(("a.gz", 0, None, None))]
    assert [x for c in parallel._map(None, one, 2, None, own=own) for x in c] == [("parent", "a.gz")]
    assert submitted == []
    tasks = [parallel._Whole((f"{k}.gz", 0, None, None)) for k in "ab"] + [("c.dump", 0, None, None)]
    got = [x for c in parallel._map(None, tasks, 2, None, own=own) for x in (c if isinstance(c, parallel._Own)
                                                                             else c[0])]
    assert got == [("parent", "a.gz"), ("worker", "b.gz"), ("worker", "c.dump")]
    assert [t[0] for t in submitted] == ["b.gz", "c.dump"]


def test_a_warning_of_the_parents_and_a_workers_frames_is_shown_once(per_step_files):
    """The same warning from frames the parent ran and from a worker's: shown once under the default filter,
    as in the serial run (the worker's is given again from the place it was raised)."""
    import warnings

    def count(workers):
        with warnings.catch_warnings(record=True) as seen:
            warnings.resetwarnings()  # the default filters: once per place and text
            warnings.simplefilter("default")
            from neqdiag import criteria

            criteria.__dict__.pop("__warningregistry__", None)
            analyze(per_step_files, cells=(8, 2, 1), restitution=0.9, workers=workers)
        return sum("2 cells along the periodic axis y" in str(w.message) for w in seen)

    assert count(1) == 1 and count(2) == 1


def test_the_pieces_of_a_compressed_per_rank_dump_are_measured_together(tmp_path, monkeypatch):
    """Gzipped per-rank pieces (one SeriesPath): their sizes added decide whether any worker may take the
    one task or the parent reads it, and the run equals the serial one."""
    import gzip
    import shutil

    from neqdiag.io.series import SeriesPath

    src = os.path.join(os.path.dirname(__file__), "data", "lammps", "pieces")
    pieces = []
    for k in range(3):
        out = tmp_path / f"dump.proc.{k}.lammps.gz"
        with open(os.path.join(src, f"dump.proc.{k}.lammps"), "rb") as fh, gzip.open(out, "wb") as dst:
            shutil.copyfileobj(fh, dst)
        pieces.append(str(out))
    series = SeriesPath(pieces, ["lammps"] * 3)
    size = sum(os.path.getsize(p) for p in pieces)
    assert parallel._compressed(series)  # by the pieces' content, whatever the series' name
    assert parallel._compressed(SeriesPath([p for p in pieces] * 2, ["lammps"] * 6))  # "... (6 files)"
    assert not isinstance(parallel._compressed_task(series, 0), parallel._InParent)
    monkeypatch.setattr(parallel, "SMALL_COMPRESSED", size - 1)
    assert isinstance(parallel._compressed_task(series, 0), parallel._InParent)
    kw = dict(cells=(4, 4, 1), restitution=0.9)
    with pytest.warns(UserWarning):
        par = analyze(pieces, workers=2, **kw)
    with pytest.warns(UserWarning):
        serial = analyze(pieces, **kw)
    _same(par, serial)


@pytest.mark.parametrize("context", ["fork", "forkserver", "spawn"])
def test_workers_of_any_start_method_exit_with_their_parent(tmp_path, context):
    """Under forkserver (Python 3.14's default on Linux) a worker's parent process is the forkserver,
    which outlives the run: a watch on getppid() never fired. The pool's maker is watched itself."""
    import signal
    import subprocess
    import sys
    import time

    code = (f"import multiprocessing, time, neqdiag.parallel as P\n"
            f"if __name__ == '__main__':\n"
            f"    P.MP_CONTEXT = multiprocessing.get_context({context!r})\n"
            f"    for r in P._map(time.sleep, iter([60] * 4), 3, None):\n"
            f"        pass\n")
    script = tmp_path / "run.py"
    script.write_text(code)

    def workers():  # live processes of multiprocessing or of the script (fork copies its command line)
        out = set()
        for d in os.listdir("/proc"):
            if d.isdigit():
                with contextlib.suppress(OSError):
                    cmd = open(f"/proc/{d}/cmdline", "rb").read()
                    if (str(script).encode() in cmd or b"multiprocessing" in cmd) and \
                            open(f"/proc/{d}/stat").read().split()[2] != "Z":
                        out.add(int(d))
        return out

    before = workers()  # other tests' pools: not this run's
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path)
    t0 = time.monotonic()
    while len(workers() - before - {proc.pid}) < 2 and time.monotonic() - t0 < 30:
        time.sleep(0.2)
    kids = workers() - before - {proc.pid}
    assert kids, "no worker started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    while kids & workers() and time.monotonic() - t0 < 5:
        time.sleep(0.1)
    alive = sorted(kids & workers())
    for k in alive:
        with contextlib.suppress(OSError):
            os.kill(k, signal.SIGKILL)
    assert not alive, alive


def test_workers_of_a_parent_killed_hard_exit(tmp_path):
    """SIGKILL (or SIGTERM from timeout/scancel) of a --workers 2 run left its worker blocked forever on a
    result nobody reads, holding the caller's pipes; now it exits within a second of its parent, and
    takes the run's result folder in /dev/shm with it."""
    import signal
    import subprocess
    import sys
    import time

    bed = os.path.join(os.path.dirname(__file__), "..", "data", "bed", "dump.bed.liggghts")
    shm_before = set(os.listdir(parallel.SHM))
    proc = subprocess.Popen([sys.executable, "-m", "neqdiag", "analyze", bed, "--cells", "20", "1", "27",
                             "--restitution", "0.9", "--bootstrap", "400", "--workers", "2", "-q",
                             "-o", str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children = f"/proc/{proc.pid}/task/{proc.pid}/children"
    kids, t0 = [], time.monotonic()
    while not kids and time.monotonic() - t0 < 60 and proc.poll() is None:
        time.sleep(0.1)
        with contextlib.suppress(OSError):
            kids = [int(k) for k in open(children).read().split()]
    assert kids, "no worker started"
    time.sleep(1.0)  # the worker at work
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    while any(os.path.exists(f"/proc/{k}") and "Z" not in open(f"/proc/{k}/stat").read().split()[2]
              for k in kids if os.path.exists(f"/proc/{k}")) and time.monotonic() - t0 < 5:
        time.sleep(0.1)
    alive = [k for k in kids if os.path.exists(f"/proc/{k}") and open(f"/proc/{k}/stat").read().split()[2] != "Z"]
    for k in alive:
        os.kill(k, signal.SIGKILL)  # not left behind by the test either
    assert not alive, alive
    # the exiting worker removed the run's folder in shared memory (it stayed until the next run's sweep);
    # folders of other live runs on this machine are locked: only an unlocked one is a leftover
    left = [d for d in set(os.listdir(parallel.SHM)) - shm_before if d.startswith("neqdiag-") and _unlocked(d)]
    parallel._remove_orphans()  # not left behind by a failing test either
    assert not left, left


def _unlocked(name):
    """Whether the result folder ``name`` in shared memory has no live run holding its lock."""
    import fcntl

    try:
        fd = os.open(os.path.join(parallel.SHM, name, "lock"), os.O_RDONLY)
    except OSError:
        return False  # gone, or being set up
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


@pytest.mark.parametrize("done", [4, 9])
def test_resumed_run_with_read_ahead_equals_the_whole_run(timed_dump, tmp_path, resumed_run, done):
    """Killed after ``done`` frames (9: all, before the rename) and resumed, both with read-ahead (the next
    frame read and binned in a thread): the uninterrupted serial run's numbers and frames."""
    out = tmp_path / f"ra{done}.nc"
    resumed = resumed_run(out, lambda w, p: analyze(timed_dump, writer=w, progress=p, read_ahead=True, **KW), done)
    whole_ds, whole = analyze(timed_dump, **KW)
    assert resumed["criteria"] == whole["criteria"] and resumed["frames"] == whole["frames"] == 9
    with xr.open_dataset(out) as got:
        assert got.sizes["frame"] == 9
        np.testing.assert_array_equal(got["I_s"].values, whole_ds["I_s"].values)


def _dies(task):
    """A worker task that ends its process without an answer, as the out-of-memory killer would."""
    if task == 2:
        os.kill(os.getpid(), 9)
    return task


def test_a_worker_that_dies_is_one_error_that_keeps_the_frames(tmp_path, monkeypatch, capsys):
    """A worker process killed mid-run (SIGKILL of its pid): the pool's BrokenProcessPool came out of the
    command line as a traceback, exit 1; now one WorkerDied error (exit 2), and OUT.nc.part is kept for
    --resume, as after an interrupt (a run stopped by bad input removes it)."""
    from neqdiag import cli, pipeline
    from neqdiag.errors import WorkerDied

    with pytest.raises(WorkerDied, match="a worker process ended abruptly"):
        list(parallel._map(_dies, range(6), 2, None))

    def analyze_then_die(*args, writer=None, **kwargs):
        open(writer.part, "w").close()  # a frame written before the worker died
        writer._nc = None
        raise WorkerDied("a worker process ended abruptly")

    monkeypatch.setattr(pipeline, "analyze", analyze_then_die)
    dump = tmp_path / "a.dump"
    dump.write_text("x")
    out = tmp_path / "o.nc"
    rc = cli.main(["analyze", str(dump), "--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(out),
                   "--summary", str(tmp_path / "o.json"), "--quiet", "--workers", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["neqdiag: error: a worker process ended abruptly"], err
    assert os.path.exists(str(out) + ".part") and not out.exists()
    # the message names the run's own partial file (it said OUT.nc.part), or that none was written (a probe)
    for done, said in ((3, f"the frames written so far are kept in {out}.part: the same command with --resume"),
                       (0, "a worker process ended abruptly; no frame was written yet")):
        def analyze_then_die(*args, writer=None, done=done, **kwargs):
            writer.n_done = done
            raise WorkerDied(f"a worker process ended abruptly; {parallel.KEPT}")

        monkeypatch.setattr(pipeline, "analyze", analyze_then_die)
        rc = cli.main(["analyze", str(dump), "--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(out),
                       "--summary", str(tmp_path / "o.json"), "--quiet", "--workers", "2", "--overwrite"])
        err = capsys.readouterr().err
        assert rc == 2 and said in err and "OUT.nc" not in err, err


def _dies_mid_answer(task):
    """A worker task killed while it writes its answer: the header of a 1 MiB message and 100 of its bytes in
    the pool's result pipe, then SIGKILL (the out-of-memory killer's signal can land inside that write)."""
    import gc
    import struct
    from multiprocessing.queues import SimpleQueue

    if task == 1:
        for q in [o for o in gc.get_objects() if isinstance(o, SimpleQueue)]:  # the pool's result queue
            writer = getattr(q, "_writer", None)
            if writer is not None and not writer.closed:
                writer._send(struct.pack("!i", 1 << 20) + b"x" * 100)
        os.kill(os.getpid(), 9)
    return task


@pytest.mark.parametrize("workers", [2, 3])
def test_a_worker_killed_mid_answer_is_one_error_not_a_hang(monkeypatch, workers):
    """The pool's reader waited for the rest of a dead worker's message for ever (the parent holds the
    pipe's write end too, so no end of file comes): the run hung instead of ending. The dead worker is
    now seen while its result is awaited, and after GRACE_S the pool is broken: the same WorkerDied."""
    from neqdiag.errors import WorkerDied

    monkeypatch.setattr(parallel, "GRACE_S", 0.5)
    # in a thread with a limit: a regression fails here instead of hanging the suite
    exc, took = _bounded(lambda: list(parallel._map(_dies_mid_answer, range(6), workers, None)), 60)
    assert isinstance(exc, WorkerDied) and "a worker process ended abruptly" in str(exc), repr(exc)
    assert took < 30  # POLL_S + GRACE_S + killing the workers: seconds, not for ever


_STUCK_SCRIPT = """
import sys
from neqdiag import cli, parallel
from neqdiag.errors import WorkerDied
sys.path.insert(0, {tests!r})
from test_parallel import _dies_mid_answer

kept = []
plain_result = parallel._result


def hiding(ex, future):
    # the pool's write end of its result pipe out of reach, as where CPython's private attribute is gone
    # (held here, so that the pipe stays open: the reader still waits)
    q = getattr(ex, "_result_queue", None)
    if q is not None and hasattr(q, "_writer"):
        kept.append(q._writer)
        del q._writer
    return plain_result(ex, future)


def main(argv=None):
    try:
        list(parallel._map(_dies_mid_answer, range(6), 2, None))
    except WorkerDied:
        print("WorkerDied", flush=True)
        if "--debug" in sys.argv:  # main re-raises with --debug: the error leaves _console
            raise
        return 2
    return 0


if __name__ == "__main__":
    parallel._result = hiding
    parallel.GRACE_S = 0.5
    cli.main = main
    cli._console()
"""


@pytest.mark.parametrize("debug", [False, True])
def test_a_broken_pool_whose_pipe_is_out_of_reach_does_not_hang_the_exit(tmp_path, debug):
    """Where the pool's result pipe cannot be closed (CPython's private attribute absent), the reader thread
    of a pool broken mid-answer stays blocked, and the interpreter, which joins it at exit, never ended
    after the WorkerDied error: the command line now ends its process with the error's status, also where
    the error leaves main (--debug re-raises it: its traceback, status 1)."""
    import subprocess
    import sys

    script = tmp_path / "stuck.py"
    script.write_text(_STUCK_SCRIPT.format(tests=os.path.dirname(os.path.abspath(__file__))))
    # 60 s: POLL_S + GRACE_S + killing two workers take seconds; the old exit waited for ever
    run = subprocess.run([sys.executable, str(script)] + ["--debug"] * debug, capture_output=True, text=True,
                         timeout=60)
    assert run.stdout.strip() == "WorkerDied", (run.returncode, run.stdout, run.stderr)
    if debug:
        assert run.returncode == 1 and "neqdiag.errors.WorkerDied" in run.stderr, (run.returncode, run.stderr)
    else:
        assert run.returncode == 2, (run.returncode, run.stderr)


def test_dask_workers_that_die_are_one_error():
    """--scheduler: a task whose dask worker dies (dask gives up after ``allowed-failures`` deaths,
    KilledWorker) is the same WorkerDied error as a pool's dead worker."""
    import dask

    from neqdiag.errors import WorkerDied

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        with pytest.raises(WorkerDied, match="the dask workers running a task died"):
            list(parallel._map(_dies, range(4), 2, client))


def test_a_dask_run_keeps_a_window_of_tasks_submitted(monkeypatch):
    """All tasks were submitted at once: with the one writer behind (a slow disk, many workers) every finished
    result waited in the cluster's memory, which grew with the batch (a probe: 40 of 40 held). Now twice the
    cluster's threads (at least 4) are out at a time; the results keep the task order; a run stopped early
    cancels what it had submitted."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        submitted = []
        real = client.submit
        monkeypatch.setattr(client, "submit", lambda *a, **k: submitted.append(a[1]) or real(*a, **k))
        it = parallel._map(abs, range(-40, 0), 2, client)
        assert next(it) == 40 and len(submitted) == parallel._dask_window(client) == 4
        assert list(it) == list(range(39, 0, -1)) and submitted == list(range(-40, 0))
        # the tasks are made as they go (a dump still being written grows, as --workers reads it): they were all
        # made from the frame index taken at the start, 20 frames of a growing dump against the others' 30
        drawn = []
        it = parallel._map(abs, (drawn.append(x) or x for x in range(-40, 0)), 2, client)
        assert next(it) == 40 and len(drawn) == 4
        it.close()
        submitted.clear()
        it = parallel._map(time.sleep, [0.3] * 20, 2, client)
        next(it)
        assert len(client.futures) <= 4  # the window (the one gathered may not be released yet)
        it.close()  # interrupted: its submitted tasks are cancelled, not left to run
        time.sleep(0.5)
        assert len(client.futures) == 0 and not any(client.processing().values())


def test_a_cluster_without_workers_is_said_then_given_up(monkeypatch):
    """dask waits for ever for a worker to run a task (all workers gone, none started, workers that cannot
    unpickle the tasks): the run hung without a word. It now says so after NO_WORKERS_WARN_S and gives up
    after NO_WORKERS_S with the one-line WorkerDied (exit 2, OUT.nc.part kept)."""
    from neqdiag.errors import WorkerDied

    for name, value in (("DASK_POLL_S", 0.2), ("NO_WORKERS_WARN_S", 0.5)):
        monkeypatch.setattr(parallel, name, value)
    monkeypatch.setenv("NEQDIAG_NO_WORKERS_S", "2")  # how long a run waits (600 s by default)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        with pytest.warns(UserWarning, match=r"has had no workers for 0.5 s: waiting for some \(start them: dask "
                                             r"worker inproc://"), \
                pytest.raises(WorkerDied, match=r"has had no workers for 2 s \(NEQDIAG_NO_WORKERS_S sets how long a "
                                                r"run waits\); the frames written so far are kept"):
            list(parallel._map(time.sleep, [0.1] * 2, 2, client))
        monkeypatch.setenv("NEQDIAG_NO_WORKERS_S", "ten minutes")
        with pytest.raises(NeqdiagError, match=r"NEQDIAG_NO_WORKERS_S must be a number of seconds >= 0 \(or inf\), "
                                               r"got 'ten minutes'"):
            list(parallel._map(time.sleep, [0.1], 2, client))


def test_dask_workers_of_another_neqdiag_are_refused(monkeypatch):
    """A worker that runs another neqdiag version (or none: its tasks would die unpickled, the error only in
    its log) is refused before any task is sent."""
    import neqdiag

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        real = neqdiag.__version__
        monkeypatch.setattr(neqdiag, "__version__", "0.0.0-other")  # this process only: the worker has its own
        with pytest.raises(NeqdiagError, match=rf"the dask worker tcp://\S+ runs neqdiag {re.escape(real)}, this "
                                               r"process 0.0.0-other: install the same version"):
            list(parallel._map(time.sleep, [0.1], 2, client))


def test_a_cancelled_dask_future_is_one_error():
    """The client's FutureCancelledError (its scheduler gone: 'scheduler-connection-lost') came out of the
    command line as a traceback, exit 1."""
    from distributed.client import FutureCancelledError

    from neqdiag.errors import WorkerDied

    with pytest.raises(WorkerDied, match=r"the dask scheduler cancelled the run's tasks \(scheduler-connection-lost\); "
                                         r"the frames written so far are kept"):
        with parallel._dead_worker():
            raise FutureCancelledError("k", "scheduler-connection-lost", "Client lost the connection.")


@contextlib.contextmanager
def _scheduler_and_worker(cwd=None):
    """A dask scheduler and one worker (started in the folder ``cwd``), each a process of its own (to be
    stopped or killed): its address."""
    import signal
    import socket
    import subprocess
    import sys

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--no-dashboard"], **quiet)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--no-nanny", "--no-dashboard"], cwd=cwd, **quiet)
    try:
        with distributed.Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        yield address, sched
    finally:
        for p in (sched, worker):
            with contextlib.suppress(OSError):
                p.send_signal(signal.SIGCONT)
                p.kill()
            p.wait(10)


@pytest.mark.parametrize("how", ["stop", "kill"])
def test_a_scheduler_stopped_or_killed_mid_run_is_one_error_in_bounded_time(monkeypatch, how):
    """SIGSTOP of the scheduler (a frozen or swapped-out machine) hung the run for ever; SIGKILL gave dask's
    tracebacks and FutureCancelledError, exit 1. Both are now the one-line WorkerDied within seconds."""
    import signal

    from neqdiag.errors import WorkerDied

    for name, value in (("DASK_POLL_S", 0.2), ("SILENT_SCHEDULER_S", 2.0)):
        monkeypatch.setattr(parallel, name, value)
    with _scheduler_and_worker() as (address, sched):
        sig = signal.SIGSTOP if how == "stop" else signal.SIGKILL
        results = parallel._map(time.sleep, [0.5] * 20, 2, address)
        next(results)  # the run under way (connected, workers checked, a task done): now the scheduler goes
        sched.send_signal(sig)
        t0 = time.monotonic()
        with pytest.raises(WorkerDied, match="dask scheduler"):
            list(results)
        assert time.monotonic() - t0 < 40  # dask's own reconnection tries last 10 s; it waited for ever


def test_a_relative_path_a_dask_worker_in_another_folder_cannot_find_is_said_so(timed_dump, tmp_path, monkeypatch):
    """A worker started in another folder looked a relative input up there: "a.dump: no such file", as if
    the file were missing. The error now says where the worker looked and what to do."""
    import shutil

    shutil.copy(timed_dump, tmp_path / "a.dump")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(tmp_path)
    with _scheduler_and_worker(cwd=str(elsewhere)) as (address, _):
        with pytest.raises(NeqdiagError, match=rf"a.dump: no such file \(a relative path, looked up by the dask "
                                               rf"worker on \S+ from its folder {re.escape(str(elsewhere))}; this "
                                               rf"process runs in {re.escape(str(tmp_path))}: give the inputs' "
                                               r"absolute paths"):
            analyze("a.dump", scheduler=address, **KW)
        ds, _ = analyze(str(tmp_path / "a.dump"), scheduler=address, **KW)  # an absolute path: found there
        assert ds.sizes["frame"] == 9
