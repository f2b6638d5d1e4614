"""H5MD elements whose samples do not match the frames: one-line InputErrors naming the file, the element and
what was expected and found, never a frame read without the ids or sizes the others have.

H5MD gives each time-dependent element its own ``step`` and ``time``, one entry per sample of ``value``:
lengths that differ were refused for ``position`` only (a velocity, id or box ``value`` one sample longer
than its steps read without a word). An element present in the file but without a sample at a frame's step
was an error for the velocities only: the ids and sizes of that frame were silently dropped (its duplicate-id
check skipped), or the message said the file had no diameter while listing it. A file that a writer holds
open (HDF5 locks it) was "not an HDF5 file".
"""

import os
import subprocess
import sys
import warnings

import h5py
import numpy as np
import pytest

from neqdiag import Snapshot
from neqdiag.cli import main
from neqdiag.errors import InputError, NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import H5mdReader, write_h5md
from neqdiag.snapshot import NO_VELOCITIES

N, F = 20, 4
G = "particles/all"


@pytest.fixture(params=[True, False], ids=["fast", "plain"])
def fast(request, monkeypatch):
    """Both read paths of the reader (see tests/io/test_h5md_fast.py)."""
    monkeypatch.setattr(H5mdReader, "fast", request.param)
    return request.param


def _file(tmp_path, frames=F, count=lambda k: N):
    """``frames`` frames at steps 0, 10, 20, ... of ``count(k)`` particles with every element neqdiag writes:
    ids, diameters, masses, species, angular velocities, velocity quanta, box edges and lower corner."""
    rng = np.random.default_rng(3)
    snaps = []
    for k in range(frames):
        n = count(k)
        snaps.append(Snapshot(positions=rng.random((n, 3)) * 0.01, velocities=rng.normal(0, 0.1, (n, 3)),
                              diameters=1e-3, masses=np.full(n, 1e-6) if n else None,
                              omegas=rng.normal(size=(n, 3)) if n else None, box=[[0, 0.01]] * 3,
                              periodic=(True,) * 3, timestep=10 * k, time=1e-3 * k, ids=np.arange(1, n + 1),
                              attrs={"types": np.ones(n, np.int64),
                                     **({"velocity_quantum": np.full((n, 3), 1e-7)} if n else {})}))
    path = tmp_path / "d.h5"
    write_h5md(path, snaps)
    return str(path)


def _read(path, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(iter_frames(path, **options))


def _resize(path, element, parts, n):
    with h5py.File(path, "r+") as f:
        for part in parts:
            f[f"{G}/{element}/{part}"].resize(n, axis=0)


# 1. an element the file has, with no sample at a frame's step

PER_PARTICLE = ["diameter", "velocity", "mass"]  # what the analysis of a frame takes from them


@pytest.mark.parametrize("element", PER_PARTICLE)
def test_an_element_without_a_sample_at_a_frames_step_is_refused(tmp_path, fast, element):
    """Its last sample cut off (value, step and time alike: a legal H5MD sampling): frame 3 was read without its
    masses (weighted by volume, unlike the others) or said to have no diameter; sizes, masses and velocities
    are not carried over from another step (its slots may hold other particles there)."""
    path = _file(tmp_path)
    _resize(path, element, ("value", "step", "time"), F - 1)
    with pytest.raises(InputError, match=rf"d.h5, frame 3: particles/all/{element} has no value at step 30 \(its 3 "
                                         r"samples are at steps 0 to 20\): every frame of position needs one$"):
        _read(path)
    assert len(_read(path, frames=slice(0, 3))) == 3  # the frames it has a sample for read as before


def test_a_frame_without_its_velocity_quantum_has_its_precision_not_known(tmp_path, fast):
    """neqdiag's own velocity quantum is metadata of the velocities' printing, not the particles' state: a frame
    without its sample (a binary dump's frames converted beside text ones) reads with no quantum (theta_floor NaN
    there), the others with theirs; nothing of the particles is left out."""
    path = _file(tmp_path)
    _resize(path, "neqdiag_velocity_quantum", ("value", "step", "time"), F - 1)
    got = _read(path)
    assert len(got) == F and "velocity_quantum" not in got[3].attrs
    assert all("velocity_quantum" in s.attrs for s in got[:3])


def test_sizes_given_do_not_stand_in_for_a_missing_sample(tmp_path, fast):
    """With --diameter, frame 3 took the given size while the others took the file's, without a word."""
    path = _file(tmp_path)
    _resize(path, "diameter", ("value", "step", "time"), F - 1)
    with pytest.raises(InputError, match=r"frame 3: particles/all/diameter has no value at step 30"):
        _read(path, diameter=5e-4)


def test_an_element_sampled_at_other_steps_is_refused_at_the_first_frame_it_lacks(tmp_path, fast):
    """Every mass sampled one step after position's (a legal H5MD layout): no frame has its masses."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        f[f"{G}/mass/step"][...] = f[f"{G}/mass/step"][()] + 1
    with pytest.raises(InputError, match=r"d.h5, frame 0: particles/all/mass has no value at step 0 \(its 4 samples "
                                         r"are at steps 1 to 31\)"):
        _read(path)


@pytest.mark.parametrize("element", ["id", "species", "neqdiag_angular_velocity"])
def test_what_the_analysis_does_not_take_may_be_sampled_less_often(tmp_path, fast, element):
    """LAMMPS's dump h5md samples an element every N frames where asked (``species every 2``); ids (which only
    check a frame), species (without per-type sizes or densities) and angular velocities do not enter the
    analysis: a frame without its sample is read without them (the review of this session: species every 2
    was refused). With per-type sizes the species give the diameters: then they are needed."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:  # sampled at steps 0 and 20 of 0, 10, 20, 30
        el = f[f"{G}/{element}"]
        for part in ("value", "step", "time"):
            data = el[part][()][[0, 2]]
            el[part].resize(2, axis=0)
            el[part][...] = data
    got = _read(path)
    attr = {"id": "ids", "neqdiag_angular_velocity": "omegas"}.get(element)
    if attr:
        assert [getattr(s, attr) is None for s in got] == [False, True, False, True]
    else:
        assert ["types" in s.attrs for s in got] == [True, False, True, False]
    assert [s.n_particles for s in got] == [N] * F
    if element == "species":
        with pytest.raises(InputError, match=r"frame 1: particles/all/species has no value at step 10"):
            _read(path, type_density={1: 2500.0})


def test_an_element_of_one_sample_names_it(tmp_path):
    path = _file(tmp_path)
    _resize(path, "mass", ("value", "step", "time"), 1)
    with pytest.raises(InputError, match=r"frame 1: particles/all/mass has no value at step 10 \(its one sample is "
                                         r"at step 0\)"):
        _read(path)


def test_a_box_element_of_no_sample_is_refused(tmp_path):
    """A box element is sampled as often as it changes (its latest sample holds); one of no sample at all was
    an IndexError reading its first step."""
    path = _file(tmp_path)
    _resize(path, "box/neqdiag_lower", ("value", "step", "time"), 0)
    with pytest.raises(InputError, match=r"d.h5, frame 0: particles/all/box/neqdiag_lower has no value at step 0 "
                                         r"\(it holds no sample\)"):
        _read(path)


def test_a_frame_holding_no_particle_needs_no_sample(tmp_path, fast):
    """neqdiag writes no masses, angular velocities or velocity quanta for a frame of no particle (a run
    before insertion): nothing is lost there, and the file reads back as written."""
    path = _file(tmp_path, count=lambda k: 0 if k == 1 else N)
    with h5py.File(path) as f:  # the layout tested
        assert list(f[f"{G}/mass/step"]) == list(f[f"{G}/neqdiag_velocity_quantum/step"]) == [0, 20, 30]
    got = _read(path)
    assert [s.n_particles for s in got] == [N, 0, N, N]
    assert got[1].masses is None and got[1].omegas is None and "velocity_quantum" not in got[1].attrs
    np.testing.assert_array_equal(got[2].masses, 1e-6)


def test_a_frame_without_velocities_needs_no_velocity_quantum(tmp_path, fast):
    """Frame 1 written without velocities (an input that had none): neither velocity nor its resolution is
    sampled there; read without velocities (Kn_frac alone), the frame is read as written."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        for name in ("velocity", "neqdiag_velocity_quantum"):
            el = f[f"{G}/{name}"]
            for part in ("value", "step", "time"):
                data = el[part][()][[0, 2, 3]]
                del el[part]
                el[part] = data
    got = _read(path, need_velocity=False)
    assert got[1].attrs.get(NO_VELOCITIES) is True and "velocity_quantum" not in got[1].attrs
    assert "velocity_quantum" in got[2].attrs and NO_VELOCITIES not in got[2].attrs
    with pytest.raises(InputError, match=r"frame 1: particles/all/velocity has no value at step 10"):
        _read(path)


def test_an_empty_frame_without_its_diameter_sample_says_so(tmp_path):
    """No --diameter: the frame's sizes have no other source, and the message named the diameter missing
    while listing it among the group's elements."""
    path = _file(tmp_path, count=lambda k: 0 if k == 1 else N)
    with h5py.File(path, "r+") as f:
        d = f[f"{G}/diameter"]
        keep = [0, 2, 3]
        for part in ("value", "step", "time"):
            data = d[part][()][keep]
            del d[part]
            d[part] = data
    with pytest.raises(InputError, match=r"frame 1: particles/all/diameter has no value at step 10"):
        _read(path)
    assert [s.n_particles for s in _read(path, diameter=1e-3)] == [N, 0, N, N]  # a size given: nothing lost


# 2. step and value lengths of every element the reader uses (and position's time)

@pytest.mark.parametrize("element, part, n, said", [
    ("velocity", "value", F + 1, r"velocity/step has shape \(4,\); expected \(5,\), one step per sample of value"),
    ("velocity", "step", F + 1, r"velocity/step has shape \(5,\); expected \(4,\), one step per sample of value"),
    ("velocity", "step", F + 2, r"velocity/step has shape \(6,\); expected \(4,\), one step per sample of value"),
    ("id", "value", F + 1, r"id/step has shape \(4,\); expected \(5,\), one step per sample of value"),
    ("diameter", "value", F + 1, r"diameter/step has shape \(4,\); expected \(5,\), one step per sample of value"),
    ("mass", "step", F - 1, r"mass/step has shape \(3,\); expected \(4,\), one step per sample of value"),
    ("neqdiag_velocity_quantum", "value", F + 1, r"neqdiag_velocity_quantum/step has shape \(4,\); expected \(5,\)"),
    ("box/edges", "value", F + 1, r"box/edges/step has shape \(4,\); expected \(5,\), one step per sample of value"),
    ("box/neqdiag_lower", "step", F + 1, r"box/neqdiag_lower/step has shape \(5,\); expected \(4,\)"),
    ("position", "value", F + 1, r"position/step has shape \(4,\); expected \(5,\), one step per frame of value"),
    ("position", "time", F + 1, r"position/time has shape \(5,\); expected \(4,\), or a scalar \(a fixed interval\)"),
])
def test_step_and_time_lengths_that_differ_from_value_are_refused(tmp_path, fast, element, part, n, said):
    """As they were for position: a value longer than its steps lost its last samples silently, longer steps
    named samples that are not there (frames 4 and 5 of velocity/step gave frames no velocity of their
    own). The frames' times are position's: another element's time is never read (nor checked)."""
    path = _file(tmp_path)
    _resize(path, element, (part,), n)
    with pytest.raises(InputError, match=rf"d.h5: particles/all/{said}"):
        _read(path)


def test_every_frame_is_read_where_the_lengths_agree(tmp_path, fast):
    """The same file unedited, and one whose time lists are scalars (H5MD 1.1's fixed interval): no error."""
    path = _file(tmp_path)
    assert [s.timestep for s in _read(path)] == [0, 10, 20, 30]
    with h5py.File(path, "r+") as f:
        for name in ("velocity", "id", "box/edges"):
            del f[f"{G}/{name}/time"]
            f[f"{G}/{name}/time"] = 1e-3
    assert [s.timestep for s in _read(path)] == [0, 10, 20, 30]


def test_length_errors_through_the_cli_are_one_line(tmp_path, capsys):
    path = _file(tmp_path)
    _resize(path, "velocity", ("value",), F + 1)
    assert main(["analyze", path, "--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
                 "--summary", str(tmp_path / "o.json"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"neqdiag: error: {path}: particles/all/velocity/step has shape (4,); expected (5,), one step "
                   "per sample of value"]
    assert not os.path.exists(tmp_path / "o.nc")


# 3. a file a writer holds open

HOLD = ("import sys, h5py\n"
        "f = h5py.File(sys.argv[1], 'r+')\n"
        "print('open', flush=True)\n"
        "sys.stdin.read()\n")


@pytest.fixture
def held_open(tmp_path):
    """The file open for writing in another process (HDF5 locks it there; a second open in this process
    would share HDF5's open file, lock and all), until the test ends."""
    path = _file(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "HDF5_USE_FILE_LOCKING"}
    writer = subprocess.Popen([sys.executable, "-c", HOLD, path], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, env=env)
    try:
        assert writer.stdout.readline() == "open\n"
        if os.environ.get("HDF5_USE_FILE_LOCKING", "").upper() == "FALSE":
            pytest.skip("HDF5_USE_FILE_LOCKING=FALSE here: HDF5 locks nothing")
        try:
            h5py.File(path, "r").close()
        except OSError:
            pass
        else:
            pytest.skip("HDF5 does not lock files on this file system")
        yield path
    finally:
        writer.stdin.close()
        writer.wait(timeout=30)
        writer.stdout.close()


def test_a_file_locked_by_a_writer_is_said_as_such(held_open):
    """It was 'not an HDF5 file ([Errno 11] ... unable to lock file ...)'."""
    with pytest.raises(InputError, match=r"d.h5: locked by another process \(a simulation or converter still writing "
                                         r"it\?\): wait until it closes the file, or set HDF5_USE_FILE_LOCKING=FALSE "
                                         r"to read it anyway, at the risk of reading a frame half written \(.*unable "
                                         r"to lock file"):
        _read(held_open)


def test_a_locked_file_through_the_cli_is_one_line(held_open, capsys):
    assert main(["info", held_open]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"neqdiag: error: {held_open}: locked by another process")
    assert "not an HDF5 file" not in err[0]


@pytest.mark.parametrize("element", ["masses", "omegas"])
def test_the_writer_refuses_an_element_that_comes_and_goes(tmp_path, element):
    """write_h5md left an element out of a frame whose snapshot lacked it, writing a file the reader refuses
    (a frame with particles and no sample): inputs of different columns converted into one file are refused
    when written, and no file is left."""
    def frames():
        rng = np.random.default_rng(0)
        for k in range(3):
            pos = rng.random((N, 3)) * 0.01
            extra = {element: (np.full(N, 1e-6) if element == "masses" else rng.normal(0, 1, (N, 3)))} if k == 2 \
                else {}
            yield Snapshot(positions=pos, velocities=rng.normal(0, 0.1, (N, 3)), diameters=1e-3,
                           box=[[0, 0.01]] * 3, timestep=k, source=f"in, frame {k}", **extra)
    path = tmp_path / "w.h5"
    what = "masses" if element == "masses" else "angular velocities"
    with pytest.raises(NeqdiagError, match=rf"in, frame 2: has {what}, the frames before it none: an H5MD file "
                                        "holds each per-particle element at every frame"):
        write_h5md(str(path), frames())
    assert not path.exists()
