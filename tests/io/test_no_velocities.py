"""Inputs without velocities (read for Kn_frac alone) are marked, so that u and theta are not made of the
zeros standing in for them: every reader that can leave velocities out sets ``NO_VELOCITIES``, and a file
with velocities does not."""

import warnings

import h5py
import numpy as np
import pytest

from neqdiag.io import iter_frames
from neqdiag.io.h5md import write_h5md
from neqdiag.snapshot import NO_VELOCITIES

RNG = np.random.default_rng(3)
N = 50
POS = RNG.uniform(0.001, 0.009, (N, 3))
VEL = RNG.normal(0, 0.1, (N, 3))
BOX = [(0, 0.01)] * 3


def _lammps(path, with_v):
    cols = "id type x y z" + (" vx vy vz" if with_v else "") + " radius"
    rows = [" ".join([str(i + 1), "1", *(f"{c:.9g}" for c in POS[i]), *(f"{c:.9g}" for c in VEL[i] if with_v),
                      "0.0005"]) for i in range(N)]
    path.write_text(f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{N}\nITEM: BOX BOUNDS ff ff ff\n"
                    + "0 0.01\n" * 3 + f"ITEM: ATOMS {cols}\n" + "\n".join(rows) + "\n")
    return path, {}


def _table(path, with_v):
    head = "x,y,z," + ("vx,vy,vz," if with_v else "") + "radius"
    rows = [",".join(f"{c:.9g}" for c in (*POS[i], *(VEL[i] if with_v else ()), 0.0005)) for i in range(N)]
    path = path.with_suffix(".csv")
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path, {"box": BOX}


def _xyz(path, with_v):
    props = "species:S:1:pos:R:3" + (":vel:R:3" if with_v else "") + ":radius:R:1"
    rows = [" ".join(["Fe", *(f"{c:.9g}" for c in POS[i]), *(f"{c:.9g}" for c in VEL[i] if with_v), "0.0005"])
            for i in range(N)]
    path = path.with_suffix(".xyz")
    path.write_text(f'{N}\nLattice="0.01 0 0 0 0.01 0 0 0 0.01" pbc="F F F" Properties={props}\n'
                    + "\n".join(rows) + "\n")
    return path, {}


def _h5md(path, with_v):
    src, _ = _lammps(path.with_suffix(".dump"), True)
    out = path.with_suffix(".h5")
    write_h5md(out, list(iter_frames(src)))
    if not with_v:
        with h5py.File(out, "r+") as f:
            del f["particles/all/velocity"]
            del f["particles/all/neqdiag_velocity_quantum"]
    return out, {}


def _vtp(path, with_v):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk

    data = vtk.vtkPolyData()
    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(POS.copy(), deep=True))
    data.SetPoints(pts)
    for name, a in (("radius", np.full(N, 0.0005)),) + ((("v", VEL.copy()),) if with_v else ()):
        arr = numpy_to_vtk(np.ascontiguousarray(a), deep=True)
        arr.SetName(name)
        data.GetPointData().AddArray(arr)
    out = path.with_suffix(".vtp")
    w = vtk.vtkXMLPolyDataWriter()
    w.SetFileName(str(out))
    w.SetInputData(data)
    assert w.Write() == 1
    return out, {"box": BOX}


@pytest.mark.parametrize("make", [_lammps, _table, _xyz, _h5md, _vtp], ids=lambda f: f.__name__[1:])
def test_readers_mark_an_input_without_velocities(tmp_path, make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file without times, a table without types: not the point here
        without, opts = make(tmp_path / "a", False)
        (s,) = list(iter_frames(str(without), need_velocity=False, **opts))
        with_v, opts = make(tmp_path / "b", True)
        (t,) = list(iter_frames(str(with_v), need_velocity=False, **opts))
    assert s.attrs.get(NO_VELOCITIES) is True and not np.any(s.velocities)
    assert NO_VELOCITIES not in t.attrs and np.any(t.velocities)
    np.testing.assert_allclose(s.positions, t.positions, rtol=1e-8)  # the same particles (9 printed digits)


def test_kn_frac_without_velocities_leaves_u_and_theta_undefined(tmp_path):
    """A 'dump atom'-like file analysed for Kn_frac: u and theta are NaN (they were 0, written as measured,
    and every occupied cell was flagged zero_theta); Kn_frac is that of the same particles with velocities."""
    from neqdiag.pipeline import analyze

    kw = dict(cells=(2, 2, 2), restitution=0.9, criteria=["Kn_frac"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no times in these files
        a, sa = analyze(str(_lammps(tmp_path / "a.dump", False)[0]), **kw)
        b, sb = analyze(str(_lammps(tmp_path / "b.dump", True)[0]), **kw)
    for name in ("u_x", "u_y", "u_z", "theta_x", "theta_y", "theta_z", "theta"):
        assert np.all(np.isnan(a[name].values)) and np.all(np.isfinite(b[name].values)), name
        assert "no velocities" in a[name].attrs["comment"]
    # theta_floor is NaN too (its long_name's "not known" would read as float64 velocities): said why
    assert np.all(np.isnan(a["theta_floor"].values)) and "no velocities" in a["theta_floor"].attrs["comment"]
    assert "comment" not in b["theta_floor"].attrs
    np.testing.assert_array_equal(a["Kn_frac"].values, b["Kn_frac"].values)
    np.testing.assert_array_equal(a["eps_s"].values, b["eps_s"].values)
    assert sa["flags"]["zero_theta"] == 0 and sa["flags"] == sb["flags"]


@pytest.mark.parametrize("suffix", [".h5", ".dump"])
def test_written_without_velocities_they_stay_absent(tmp_path, suffix):
    """write_h5md and write_lammps_dump leave velocities out where the snapshots have none (they wrote the
    zeros standing in for them, which read back as measured velocities)."""
    from neqdiag.errors import NeqdiagError
    from neqdiag.io.lammps import write_lammps_dump

    src, _ = _lammps(tmp_path / "a.dump", False)
    snaps = list(iter_frames(str(src), need_velocity=False))
    out = tmp_path / f"b{suffix}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (write_h5md if suffix == ".h5" else write_lammps_dump)(out, snaps)
        (back,) = list(iter_frames(str(out), need_velocity=False))
    assert back.attrs.get(NO_VELOCITIES) is True
    np.testing.assert_array_equal(back.positions, snaps[0].positions)
    with pytest.raises(NeqdiagError, match="velocit"):  # a reader asked for velocities finds none
        list(iter_frames(str(out)))
