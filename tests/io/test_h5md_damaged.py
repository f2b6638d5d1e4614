"""Damaged H5MD files (a fuzzing review): one-line InputErrors naming file, frame and dataset, never a
traceback and never a silently wrong result.

Each file is built here with h5py from a small file of neqdiag's writer, then damaged: an id other
than the empty-slot markers, NaN in neqdiag's velocity quanta, a unit that is no text, elements of
the wrong shape or kind, a printed-precision attribute that is no text, corrupt HDF5 metadata.
"""

import random
import warnings

import h5py
import numpy as np
import pytest

from neqdiag import Snapshot
from neqdiag.cli import main
from neqdiag.errors import InputError, NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import H5mdReader, write_h5md
from neqdiag.io.unit_strings import unit_of

N = 20
G = "particles/all"


@pytest.fixture(params=[True, False], ids=["fast", "plain"])
def fast(request, monkeypatch):
    """Both read paths of the reader (see tests/io/test_h5md_fast.py)."""
    monkeypatch.setattr(H5mdReader, "fast", request.param)
    return request.param


def _file(tmp_path, name="d.h5", frames=2):
    """``frames`` frames of N particles, ids 1..N, with neqdiag's velocity quanta and printed precision."""
    rng = np.random.default_rng(5)
    snaps = [Snapshot(positions=rng.random((N, 3)) * 0.01, velocities=rng.normal(0, 0.1, (N, 3)), diameters=1e-3,
                      box=[[0, 0.01]] * 3, periodic=(True,) * 3, timestep=100 * k, time=1e-3 * k,
                      ids=np.arange(1, N + 1),
                      attrs={"velocity_quantum": np.full((N, 3), 1e-7),
                             "printed_precision": {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}})
             for k in range(frames)]
    path = tmp_path / name
    write_h5md(path, snaps)
    return str(path)


def _replace(parent, name, data, **kw):
    attrs = dict(parent[name].attrs)
    del parent[name]
    new = parent.create_dataset(name, data=data, **kw)
    new.attrs.update(attrs)
    return new


def _edit_ids(path, edit, dtype=None, **kw):
    with h5py.File(path, "r+") as f:
        el = f[f"{G}/id"]
        ids = el["value"][()]
        ids = ids if dtype is None else ids.astype(dtype)
        edit(ids)
        _replace(el, "value", ids, **kw)


def _read(path, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(iter_frames(path, **options))


# 1. ids: only -1 and the id dataset's own fill value mark an empty slot

def test_a_negative_id_other_than_minus_one_is_refused(tmp_path, fast):
    """id -2 beside a valid position emptied its slot without a word (196 particles of 197)."""
    path = _file(tmp_path)
    _edit_ids(path, lambda ids: ids.__setitem__((0, 3), -2))
    with pytest.raises(InputError, match=r"d.h5, frame 0: particles/all/id/value: slot 3 holds id -2; expected a "
                                         r"particle id \(an integer >= 0\), or -1 for an empty slot"):
        _read(path)


def test_minus_one_and_the_fill_value_still_mark_empty_slots(tmp_path, fast):
    path = _file(tmp_path)
    _edit_ids(path, lambda ids: ids.__setitem__((1, slice(-2, None)), -1))
    assert [s.n_particles for s in _read(path)] == [N, N - 2]
    # a writer whose empty-slot marker is -2 (its id dataset's fill value, H5MD): -2 is no particle, -3 is refused
    _edit_ids(path, lambda ids: ids.__setitem__((1, slice(-3, None)), -2), fillvalue=-2)
    assert [s.n_particles for s in _read(path)] == [N, N - 3]
    _edit_ids(path, lambda ids: ids.__setitem__((1, 0), -3), fillvalue=-2)
    with pytest.raises(InputError, match=r"frame 1: particles/all/id/value: slot 0 holds id -3; .* or -1 or the "
                                         r"dataset's fill value -2 for an empty slot"):
        _read(path)


def test_a_nan_or_fractional_float_id_is_refused(tmp_path, fast):
    """A NaN id emptied its slot; 2.5 was truncated to 2."""
    path = _file(tmp_path)
    _edit_ids(path, lambda ids: ids.__setitem__((0, 3), np.nan), dtype=float)
    with pytest.raises(InputError, match=r"frame 0: particles/all/id/value: slot 3 holds id nan; expected a particle "
                                         r"id \(an integer >= 0\)"):
        _read(path)
    path = _file(tmp_path, "frac.h5")
    _edit_ids(path, lambda ids: ids.__setitem__((1, 4), 2.5), dtype=float)
    with pytest.raises(InputError, match=r"frame 1: particles/all/id/value: slot 4 holds id 2.5"):
        _read(path)
    # integral floats are ids, -1 an empty slot; with NaN as the dataset's fill value NaN is one too
    path = _file(tmp_path, "marks.h5")
    _edit_ids(path, lambda ids: ids.__setitem__((1, slice(-3, None)), [-1, np.nan, np.nan]), dtype=float,
              fillvalue=np.nan)
    got = _read(path)
    assert [s.n_particles for s in got] == [N, N - 3]
    np.testing.assert_array_equal(got[1].ids, np.arange(1, N - 2))


# 2. neqdiag's velocity quanta

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -1e-7])
def test_a_velocity_quantum_that_is_not_a_resolution_is_refused(tmp_path, fast, bad):
    """NaN in neqdiag_velocity_quantum gave theta_floor NaN in an occupied cell."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        f[f"{G}/neqdiag_velocity_quantum/value"][0, 5, 1] = bad
    with pytest.raises(InputError, match=rf"d.h5, frame 0: particles/all/neqdiag_velocity_quantum: slot 5 holds "
                                         rf"{bad!r} for vy; expected the velocity's resolution, a finite number >= 0"):
        _read(path)


def test_a_bad_quantum_in_an_empty_slot_or_minus_zero_is_no_error(tmp_path, fast):
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        q = f[f"{G}/neqdiag_velocity_quantum/value"]
        q[0, 0, 0] = -0.0
        q[1, 7, 2] = np.nan
        f[f"{G}/id/value"][1, 7] = -1
    got = _read(path)
    assert [s.n_particles for s in got] == [N, N - 1]
    assert np.all(np.isfinite(got[1].attrs["velocity_quantum"]))


# 3. tracebacks

def test_a_unit_that_is_not_utf8_names_its_dataset(tmp_path):
    assert unit_of(b"nm") == (1e-9, (1, 0, 0))
    with pytest.raises(NeqdiagError, match=r"cannot read the unit b'\\xff\\xfem': its bytes are not UTF-8 text"):
        unit_of(b"\xff\xfem")
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        f[f"{G}/position/value"].attrs["unit"] = np.bytes_(b"\xff\xfem")
    with pytest.raises(InputError, match=r"d.h5: /particles/all/position/value: its unit attribute: cannot read the "
                                         r"unit b'\\xff\\xfem'"):
        _read(path)


def test_an_id_value_without_its_frame_axis_is_refused(tmp_path, fast):
    """id/value of shape (N,) beside id/step of F steps (H5MD: a time series of one value per sample) was an
    IndexError."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        _replace(f[f"{G}/id"], "value", f[f"{G}/id/value"][0])
    with pytest.raises(InputError, match=r"frame 0: particles/all/id/value has shape \(20,\): one value per sample, "
                                         r"not one per particle; expected \(samples, 20\)"):
        _read(path)


def test_a_time_independent_id_dataset_holds_for_every_frame(tmp_path, fast):
    """H5MD's time-independent form: a plain dataset particles/all/id of shape (N,)."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        ids = f[f"{G}/id/value"][0][::-1] + 10
        del f[f"{G}/id"]
        f[f"{G}/id"] = ids
    got = _read(path)
    assert len(got) == 2
    for s in got:
        np.testing.assert_array_equal(s.ids, ids)
    with h5py.File(path, "r+") as f:
        ids[4] = -1
        _replace(f[G], "id", ids)
    assert [s.n_particles for s in _read(path)] == [N - 1, N - 1]
    with h5py.File(path, "r+") as f:
        _replace(f[G], "id", np.int64(3))
    with pytest.raises(InputError, match=r"frame 0: particles/all/id has shape \(\); expected \(20,\)"):
        _read(path)


@pytest.mark.parametrize("name, what", [("neqdiag_lower", "the lower corner"), ("neqdiag_tilt", "the tilt xy xz yz")])
def test_a_box_vector_of_the_wrong_shape_is_refused(tmp_path, name, what):
    """neqdiag_lower of shape (F, 2) was a broadcast ValueError."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        box = f[f"{G}/box"]
        if name not in box:
            box.copy(box["neqdiag_lower"], name)
            box[f"{name}/value"][...] = 0.0
        _replace(box[name], "value", box[f"{name}/value"][:, :2])
    with pytest.raises(InputError, match=rf"frame 0: particles/all/box/{name} is float64 of shape \(2,\) in this "
                                         rf"frame; expected 3 numbers \({what}\)"):
        _read(path)


@pytest.mark.parametrize("part", ["value", "step"])
def test_a_group_where_an_elements_dataset_belongs_is_refused(tmp_path, part):
    """velocity/value that is a group was an AttributeError."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        del f[f"{G}/velocity/{part}"]
        f.create_group(f"{G}/velocity/{part}")
    with pytest.raises(InputError, match=rf"d.h5: /particles/all/velocity/{part} is a group; expected a dataset "
                                         rf"\(an H5MD element's {part}\)"):
        _read(path)


def test_a_position_that_is_a_named_datatype_is_refused(tmp_path):
    """particles/all/position committed as a named datatype (neither an element group nor a dataset) was a
    TypeError ('Datatype' is not iterable); a review's fuzzing found it."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        del f[f"{G}/position"]
        f[f"{G}/position"] = np.dtype("f8")
    with pytest.raises(InputError, match=r"d.h5: particles/all/position is a Datatype, not an H5MD element"):
        _read(path)


def test_frame_times_that_are_not_numbers_are_refused(tmp_path):
    """position/time holding strings was a ValueError from float() while indexing the frames."""
    path = _file(tmp_path)
    with h5py.File(path, "r+") as f:
        _replace(f[f"{G}/position"], "time", np.array([b"a", b"b"]))
    with pytest.raises(InputError, match=r"d.h5: particles/all/position/time holds \|S1 values; expected numbers"):
        _read(path)


def test_a_printed_precision_that_is_not_text_is_left_out_with_a_warning(tmp_path):
    """An integer neqdiag_printed_precision was a ValueError; it is a label only (the quanta are the data)."""
    path = _file(tmp_path)
    assert _read(path)[0].attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}
    with h5py.File(path, "r+") as f:
        f[G].attrs["neqdiag_printed_precision"] = 3
    with pytest.warns(UserWarning, match=r"d.h5: particles/all attribute neqdiag_printed_precision is 3; expected "
                                         r"text such as 'vx=%.6g vy=%.6g vz=%.6g': not used"):
        got = list(iter_frames(path))
    assert len(got) == 2 and "printed_precision" not in got[0].attrs
    np.testing.assert_array_equal(got[0].attrs["velocity_quantum"], 1e-7)


def test_an_hdf5_error_names_the_file_and_what_was_read(tmp_path, monkeypatch):
    """An attribute HDF5 cannot decode (h5py's OSError 'ran off end of input buffer') was a traceback."""
    path = _file(tmp_path)
    real = h5py.AttributeManager.__getitem__

    def damaged(self, name):
        if name == "unit":
            raise OSError("Can't synchronously read data (ran off end of input buffer while decoding)")
        return real(self, name)

    monkeypatch.setattr(h5py.AttributeManager, "__getitem__", damaged)
    with pytest.raises(InputError, match=r"d.h5: HDF5 error reading attribute 'unit' of /particles/all/position/"
                                         r"time: Can't synchronously read data \(ran off end of input buffer while "
                                         r"decoding\) \(OSError: a damaged file, or one not completely written\)"):
        _read(path)


def test_corrupt_hdf5_metadata_is_a_one_line_error(tmp_path):
    """Bits flipped in the file's first 8 kB (superblock, group and object headers): HDF5's RuntimeErrors and
    OSErrors ('Unable to synchronously check link existence', ...) while the reader walked the file were
    tracebacks. Every damaged copy is read, or refused as an InputError."""
    raw = open(_file(tmp_path), "rb").read()
    rnd = random.Random(1)
    said = []
    for _ in range(150):
        at, bit = rnd.randrange(8192), rnd.randrange(8)
        damaged = bytearray(raw)
        damaged[at] ^= 1 << bit
        path = tmp_path / "flipped.h5"
        path.write_bytes(damaged)
        try:
            _read(str(path))
        except NeqdiagError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
            said += [str(exc)] if "HDF5 error reading" in str(exc) else []
    assert said  # the flips did reach HDF5's errors: the test tests something


@pytest.mark.parametrize("command", ["info", "analyze"])
def test_damaged_files_through_the_cli_are_one_line(tmp_path, capsys, command):
    path = _file(tmp_path)
    _edit_ids(path, lambda ids: ids.__setitem__((0, 3), -2))
    extra = (["--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"), "--summary",
              str(tmp_path / "o.json"), "-q"] if command == "analyze" else [])
    assert main([command, path, *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("neqdiag: error: ") and "slot 3 holds id -2" in err[0]
