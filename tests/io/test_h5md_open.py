"""How the H5MD reader opens a file's elements: through HDF5's low-level calls, with what h5py's objects did.

The reader opens each element (``position``, ``velocity``, ``box/edges``, ...) with the HDF5 calls h5py's
Group and Dataset objects make, less the objects (an h5py Dataset costs about 15 us to make, and a file's
first frame made about thirty). What it reads, and what it says of a damaged file, is as before: the
same snapshots, and an HDF5 error names the object h5py's object named. Steps that several elements link
to (MDAnalysis and LAMMPS write one ``step`` dataset, hard-linked into every element) are read once.
"""

import warnings

import h5py
import numpy as np
import pytest

from neqdiag import Snapshot
from neqdiag.errors import InputError
from neqdiag.io import iter_frames
from neqdiag.io.h5md import write_h5md

N, F = 20, 3
G = "particles/all"
FIELDS = ("positions", "velocities", "diameters", "box", "masses", "ids", "omegas", "periodic", "time",
          "timestep")


def _file(path):
    rng = np.random.default_rng(11)
    snaps = [Snapshot(positions=rng.random((N, 3)), velocities=rng.normal(size=(N, 3)), diameters=0.01,
                      box=[[0, 1]] * 3, timestep=10 * k, time=0.5 * k, ids=np.arange(1, N + 1)) for k in range(F)]
    write_h5md(path, snaps)
    return str(path)


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(iter_frames(str(path)))


def _same(got, ref):
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        for name in FIELDS:
            x, y = getattr(a, name), getattr(b, name)
            if isinstance(y, np.ndarray):
                assert x.dtype == y.dtype, name
                np.testing.assert_array_equal(x, y, err_msg=name)
            else:
                assert x == y or (x != x and y != y), name
        assert sorted(a.attrs) == sorted(b.attrs)


def _link_steps(path):
    """Every element's step (and time) a hard link to position's, as MDAnalysis and LAMMPS write them."""
    with h5py.File(path, "r+") as f:
        pos = f[f"{G}/position"]
        for el in [f[G][n] for n in f[G] if n not in ("position", "box")] + [f[f"{G}/box"][n] for n in f[f"{G}/box"]]:
            for part in ("step", "time"):
                del el[part]
                el[part] = pos[part]


def test_steps_linked_to_one_dataset_read_as_separate_ones(tmp_path):
    path = _file(tmp_path / "d.h5")
    ref = _read(path)
    _link_steps(path)
    with h5py.File(path) as f:  # the layout tested: one dataset under every element's step
        addr = {h5py.h5o.get_info(f[f"{G}/{n}/step"].id).addr for n in ("position", "velocity", "id", "box/edges")}
        assert len(addr) == 1
    _same(_read(path), ref)


def test_linked_steps_in_another_file_are_its_own(tmp_path):
    """An element behind an external link, in a file laid out as this one (its step dataset at the same
    address as this file's position/step): its steps are read from that file, not taken for this one's."""
    path, other = _file(tmp_path / "d.h5"), _file(tmp_path / "other.h5")
    for p in (path, other):
        _link_steps(p)
    with h5py.File(other, "r+") as f:
        f[f"{G}/position/step"][...] = f[f"{G}/position/step"][()] + 1  # no velocity at this file's steps
    with h5py.File(path, "r+") as f:
        del f[f"{G}/velocity"]
        f[f"{G}/velocity"] = h5py.ExternalLink(str(other), f"/{G}/velocity")
    with h5py.File(path) as f, h5py.File(other) as o:
        assert (h5py.h5o.get_info(f[f"{G}/velocity/step"].id).addr
                == h5py.h5o.get_info(f[f"{G}/position/step"].id).addr)
        assert f[f"{G}/velocity/step"][0] != f[f"{G}/position/step"][0]
    with pytest.raises(InputError, match=r"d.h5, frame 0: particles/all/velocity has no value at step 0"):
        _read(path)


def _failing(monkeypatch, parent, name, exc):
    """HDF5 failing to open ``name`` in the group ``parent``: ``h5py.h5o.open`` raising ``exc``, from a function
    compiled as part of h5py's own h5o module (a real HDF5 error comes from there: h5py/h5o.pyx)."""
    real = h5py.h5o.open
    ns = {"real": real, "h5py": h5py, "parent": parent.encode(), "name": name.encode(), "exc": exc}
    code = ("def open(loc, obj_name, *args, **kwargs):\n"
            "    if obj_name == name and h5py.h5i.get_name(loc) == parent:\n"
            "        raise exc('injected failure')\n"
            "    return real(loc, obj_name, *args, **kwargs)\n")
    exec(compile(code, "h5py/h5o.pyx", "exec"), ns)
    monkeypatch.setattr(h5py.h5o, "open", ns["open"])


@pytest.mark.parametrize("parent, name, said", [
    ("/", "h5md", r"d.h5: HDF5 error reading /h5md"),
    ("/particles", "all", r"d.h5: HDF5 error reading /particles/all"),
    (f"/{G}", "position", rf"d.h5: HDF5 error reading /{G}/position"),
    (f"/{G}/position", "value", rf"d.h5: HDF5 error reading /{G}/position/value"),
    (f"/{G}/position", "step", rf"d.h5: HDF5 error reading /{G}/position/step"),
    (f"/{G}/position", "time", rf"d.h5: HDF5 error reading /{G}/position/time"),
    (f"/{G}", "velocity", rf"d.h5, frame 0: HDF5 error reading /{G}/velocity"),
    (f"/{G}/velocity", "value", rf"d.h5, frame 0: HDF5 error reading /{G}/velocity/value"),
    (f"/{G}/id", "step", rf"d.h5, frame 0: HDF5 error reading /{G}/id/step"),
    (f"/{G}", "box", rf"d.h5, frame 0: HDF5 error reading /{G}/box"),
    (f"/{G}/box", "edges", rf"d.h5, frame 0: HDF5 error reading /{G}/box/edges"),
    (f"/{G}/box/neqdiag_lower", "value", rf"d.h5, frame 0: HDF5 error reading /{G}/box/neqdiag_lower/value"),
])
def test_an_hdf5_error_opening_an_object_names_it(tmp_path, monkeypatch, parent, name, said):
    """As h5py's ``group[name]`` named it in the error (the reader makes the same HDF5 calls itself)."""
    path = _file(tmp_path / "d.h5")
    _failing(monkeypatch, parent, name, RuntimeError)
    with pytest.raises(InputError, match=said + r": injected failure \(RuntimeError: a damaged file, or one not "
                                               r"completely written\)$"):
        _read(path)


@pytest.mark.parametrize("exc", [KeyError, OSError])
@pytest.mark.parametrize("parent, name", [(f"/{G}", "velocity"),
                                         (f"/{G}/velocity", "step"), (f"/{G}/position", "time")])
def test_an_element_that_cannot_be_opened_is_said(tmp_path, monkeypatch, exc, parent, name):
    """A link to nothing (KeyError) or to a file that is not there (OSError): the element it is in named."""
    path = _file(tmp_path / "d.h5")
    _failing(monkeypatch, parent, name, exc)
    element = parent if parent != f"/{G}" else f"/{G}/{name}"
    with pytest.raises(InputError, match=rf"d.h5: {element} cannot be opened \('?injected failure'?\): a link "
                                         r"to an object or a file that is not there\?"):
        _read(path)
