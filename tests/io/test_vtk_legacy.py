"""Legacy VTK (.vtk) particle files: written by LIGGGHTS dump custom/vtk (ASCII and binary) and by the `vtk` package.

The LIGGGHTS files come from the same run as the text dump and the .vtp files beside them
(tests/data/liggghts/in.insert: dumps d1 to d4); expected values come from those, from a plain numpy
parse of the text dump, and from vtk's own legacy reader, never from the reader under test.
"""

import glob
import os
import re
import shutil
from decimal import Decimal
import warnings

import numpy as np
import pytest
import xarray as xr

from neqdiag.cli import main
from neqdiag.errors import InputError, NeqdiagError
from neqdiag.io import get_reader, iter_frames
from neqdiag.io.vtk_legacy import LegacyVtkReader, read_legacy_vtk
from neqdiag.pipeline import analyze

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "liggghts")
POST = os.path.join(DATA, "post")
INSERT = os.path.join(DATA, "dump.insert.liggghts")
SERIES = {"ascii": os.path.join(POST, "insert_*.vtk"), "binary": os.path.join(POST, "bin", "insert_*.vtk")}
STEPS = [0, 4000, 8000]
COUNTS = [0, 60, 120]
BOX = [(0, 0.02), (0, 0.01), (0, 0.04)]  # in.insert
BBOX_WARNING = r"insert_boundingBox_\*\.vtk: LIGGGHTS bounding-box files hold no particles: left out of the inputs"


def _text_dump(path=INSERT):
    """{step: columns} of a LIGGGHTS text dump, parsed with plain numpy (not neqdiag)."""
    lines = open(path).read().split("\n")
    out, k = {}, 0
    while k < len(lines) and lines[k].startswith("ITEM: TIMESTEP"):
        step, n = int(lines[k + 1]), int(lines[k + 3])
        cols = lines[k + 8].split()[2:]
        rows = np.array([ln.split() for ln in lines[k + 9: k + 9 + n]], dtype=float).reshape(n, len(cols))
        out[step] = {c: rows[:, i] for i, c in enumerate(cols)}
        k += 9 + n
    return out


def _by_id(s):
    o = np.argsort(s.ids)
    return s.ids[o], s.positions[o], s.velocities[o], s.diameters[o], s.masses[o]


def _read_series(kind):
    with pytest.warns(UserWarning, match=BBOX_WARNING):  # the glob matches LIGGGHTS's bounding-box files too
        return list(iter_frames(sorted(glob.glob(SERIES[kind]))[::-1]))  # any order: sorted by step


@pytest.mark.parametrize("kind", ["ascii", "binary"])
def test_liggghts_vtk_series_equals_its_vtp_series_and_text_dump(kind, recwarn):
    frames = _read_series(kind)
    assert [f.timestep for f in frames] == STEPS  # from the names, the bounding-box files being there
    assert [f.n_particles for f in frames] == COUNTS
    for f in frames:
        np.testing.assert_array_equal(f.box, BOX)  # from insert_boundingBox_<step>.vtk
        assert f.attrs.get("box_from", "LIGGGHTS boundingBox file") == "LIGGGHTS boundingBox file"
    assert not [w for w in recwarn if "carry no box" in str(w.message)]
    text = _text_dump()
    for f, step in zip(frames[1:], STEPS[1:]):
        (vtp,) = list(iter_frames(os.path.join(POST, f"insert_{step}.vtp")))
        ids, pos, vel, d, m = _by_id(f)
        vids, vpos, vvel, vd, vm = _by_id(vtp)
        np.testing.assert_array_equal(ids, vids)
        if kind == "binary":  # the same float32 positions and float64 values, bit for bit
            np.testing.assert_array_equal(pos, vpos)
            np.testing.assert_array_equal(vel, vvel)
            np.testing.assert_array_equal(d, vd)
            np.testing.assert_array_equal(m, vm)
        else:  # VTK prints float with %g (6 digits), double with %.11g; the vtp holds every digit
            np.testing.assert_allclose(pos, vpos, rtol=6e-6)
            np.testing.assert_allclose(vel, vvel, rtol=5e-11, atol=1e-300)
            np.testing.assert_allclose(d, vd, rtol=5e-11)
            np.testing.assert_allclose(m, vm, rtol=5e-11)
        t = text[step]
        # the text dump prints %g: 6 significant digits
        o = _assert_as_text(ids, pos, vel, d, m, t, rtol_pos=6e-6, rtol=5e-6)
        np.testing.assert_array_equal(f.attrs["types"][np.argsort(f.ids)], t["type"][o])


def _assert_as_text(ids, pos, vel, d, m, t, *, rtol_pos, rtol):
    """A frame's columns sorted by id (:func:`_by_id`) against the text dump's ``t`` of the same step, positions
    within ``rtol_pos``, velocities, diameters and masses within ``rtol``; returns the text's id order."""
    o = np.argsort(t["id"])
    np.testing.assert_array_equal(ids, t["id"][o])
    np.testing.assert_allclose(pos, np.column_stack([t["x"], t["y"], t["z"]])[o], rtol=rtol_pos)
    np.testing.assert_allclose(vel, np.column_stack([t["vx"], t["vy"], t["vz"]])[o], rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(d, 2 * t["radius"][o], rtol=rtol)
    np.testing.assert_allclose(m, t["mass"][o], rtol=rtol)
    return o


@pytest.mark.parametrize("kind", ["ascii", "binary"])
def test_liggghts_files_read_as_vtk_itself_reads_them(kind):
    """Every array of every LIGGGHTS .vtk file, bit for bit as vtk's own legacy reader gives it."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    files = [f for f in glob.glob(SERIES[kind]) if "boundingBox" not in f]
    assert len(files) == 3
    for path in files:
        pts, data, _ = read_legacy_vtk(path)
        r = vtk.vtkPolyDataReader()
        r.SetFileName(path)
        r.Update()
        out = r.GetOutput()
        ref = out.GetPoints()
        if ref is None or out.GetNumberOfPoints() == 0:
            assert pts.shape == (0, 3)
            continue
        np.testing.assert_array_equal(pts, vtk_to_numpy(ref.GetData()))
        assert pts.dtype == np.float32  # POINTS n float
        pd = out.GetPointData()
        names = sorted(pd.GetArrayName(k) for k in range(pd.GetNumberOfArrays()))
        assert sorted(data) == names == ["id", "mass", "radius", "type", "v"]
        for name in names:
            np.testing.assert_array_equal(data[name], vtk_to_numpy(pd.GetArray(name)), err_msg=name)


def test_analysis_of_the_vtk_series_equals_that_of_the_text_dump():
    kw = dict(cells=(4, 2, 8), restitution=0.9)
    ref, _ = analyze(INSERT, frames="0:3", **kw)  # steps 0, 4000, 8000 of the same run
    for kind in SERIES:
        with pytest.warns(UserWarning, match=BBOX_WARNING):
            ds, _ = analyze(sorted(glob.glob(SERIES[kind])), **kw)
        assert ds["timestep"].values.tolist() == STEPS == ref["timestep"].values.tolist()
        np.testing.assert_array_equal(ds["count"].values, ref["count"].values)
        np.testing.assert_allclose(ds["eps_s"].values, ref["eps_s"].values, rtol=2e-5)


def test_cli_glob_with_bounding_boxes_serial_and_two_workers(tmp_path, capsys):
    """`neqdiag analyze 'post/insert_*.vtk'`: the bounding-box files the glob matches are left out, one warning."""
    common = ["--cells", "4", "2", "8", "--restitution", "0.9", "--overwrite"]
    for name, extra in (("serial", []), ("workers", ["--workers", "2"])):
        with warnings.catch_warnings():  # each run as in a fresh process: warnings not yet shown
            warnings.simplefilter("default")
            rc = main(["analyze", SERIES["ascii"], *common, *extra, "-o", str(tmp_path / f"{name}.nc"),
                       "--summary", str(tmp_path / f"{name}.json")])
        err = capsys.readouterr().err
        assert rc == 0, err
        # once per opening of the inputs: the parallel planner opens them a second time, repeating the same line
        assert len(re.findall(BBOX_WARNING, err)) in ((1,) if name == "serial" else (1, 2)), err
        assert "Traceback" not in err and "carry no box" not in err
    with xr.open_dataset(tmp_path / "serial.nc") as a, xr.open_dataset(tmp_path / "workers.nc") as b:
        np.testing.assert_array_equal(a["count"].values, b["count"].values)
        assert a["timestep"].values.tolist() == b["timestep"].values.tolist() == STEPS


NAMED = os.path.join(POST, "named")  # in.insert's dumps named as in the LIGGGHTS manual: 'dump*.vtk', 'tmp.dump*.vtp'


@pytest.mark.parametrize("pattern, box_pattern", [("dump*.vtk", r"dumpboundingBox_\*\.vtk"),
                                                  ("tmp.dump*.vtp", None)])
def test_liggghts_files_named_as_in_its_manual_find_their_box_and_step(pattern, box_pattern, recwarn):
    """LIGGGHTS writes the box of 'dump*.vtk' to 'dumpboundingBox_<step>.vtk' (of 'tmp.dump*.vtp' to
    'tmp.dumpboundingBox_<step>.vtr'): the box word goes where the '*' was, with no '_' before it. Only
    '<name>_boundingBox_<step>' was known: the glob stopped at the empty first frame ('no box'), with --box it
    took the box files for particle files, and the steps were lost. Now the frames equal those of
    insert_*.vtk / insert_*.vtp, which the same run wrote (real LIGGGHTS 3.8.0 files, in.insert)."""
    files = sorted(glob.glob(os.path.join(NAMED, pattern)))
    frames = list(iter_frames(files))
    if box_pattern is not None:  # the legacy box files match the glob too: left out, said once
        assert any(re.search(box_pattern + ": LIGGGHTS bounding-box files hold no particles: left out of the inputs "
                             r"\(each one gives the box of its dump<step>\.vtk\)", str(w.message)) for w in recwarn)
    assert not [w for w in recwarn if "carry no box" in str(w.message)]
    assert [f.timestep for f in frames] == STEPS and [f.n_particles for f in frames] == COUNTS
    ext = pattern[-4:]
    for f, step in zip(frames, STEPS):
        np.testing.assert_array_equal(f.box, BOX)
        (ref,) = list(iter_frames(os.path.join(POST, f"insert_{step}{ext}")))
        for a, b in zip(_by_id(f), _by_id(ref)) if f.n_particles else ():
            np.testing.assert_array_equal(a, b)  # the same run, format and digits: the same values


@pytest.mark.parametrize("prefix", ["run2", "boundingBox_run"])
def test_a_box_file_after_digits_or_the_box_word_in_the_dump_name(tmp_path, prefix):
    """'run2*.vtk' gives run24000.vtk and run2boundingBox_4000.vtk (the step follows a digit of the name: the
    whole run of digits was taken as the step, 'runboundingBox_24000.vtk' looked for, and the box and step lost);
    a dump named 'boundingBox_run*.vtp' gives boundingBox_runboundingBox_4000.vtr (a name holding the box word
    was taken for a box file). in.insert's files under those names read as under their own."""
    for f in os.listdir(NAMED):
        shutil.copy(os.path.join(NAMED, f), tmp_path / f.replace("dump", prefix, 1))
    for ext in (".vtk", ".vtp"):
        files = sorted(str(p) for p in tmp_path.glob(f"*{ext}") if "boundingBox_" not in p.name[len(prefix):])
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no 'carry no box'
            frames = list(iter_frames(files))
        assert [f.timestep for f in frames] == STEPS and [f.n_particles for f in frames] == COUNTS, ext
        for f in frames:
            np.testing.assert_array_equal(f.box, BOX)


def test_liggghts_atom_vtk_xml_in_a_vtk_file_is_read():
    """LIGGGHTS's 'dump atom/vtk' writes VTK XML (an UnstructuredGrid with radii, velocity_lin, ...) to files
    named .vtk: they went to the legacy reader by their name ("expected '# vtk DataFile Version'"), and
    velocity_lin was not taken as the velocity. Now read as XML, frame for frame as the text dump of the same
    run (in.insert) at its %g digits (no box file: --box; no step in it: the steps from the names are not
    known, -1)."""
    files = sorted(glob.glob(os.path.join(POST, "atomvtk", "insert_*.vtk")), key=lambda p: int(re.findall(r"\d+", p)[-1]))
    frames = list(iter_frames(files, box=BOX))
    assert [f.n_particles for f in frames] == COUNTS and [f.timestep for f in frames] == [-1] * 3
    text = _text_dump()
    for f, step in zip(frames[1:], STEPS[1:]):
        # both print %g (6 digits) of the same doubles: within half a unit of the 6th digit of each
        _assert_as_text(*_by_id(f), text[step], rtol_pos=1e-5, rtol=1e-5)


def _printed_quantum(token, sig=11):
    """One unit in the ``sig``-th significant digit of a printed value (%.11g: VTK's format for doubles; %g drops
    trailing zeros, so the digits shown may be fewer), from its text alone; 0 for an exact zero."""
    d = Decimal(token)
    return 0.0 if d == 0 else float(Decimal(1).scaleb(d.adjusted() - (sig - 1)))


def test_ascii_velocities_carry_their_printed_precision_binary_doubles_none():
    """VTK prints doubles with %.11g: the quantum of each velocity is one unit in its 11th digit; the binary file
    stores them whole (no quantum, as the .vtp path for float64)."""
    path = os.path.join(POST, "insert_8000.vtk")
    text = open(path).read()
    block = text.split("\nv 3 120 double\n", 1)[1].split("\nradius ", 1)[0].split()
    assert len(block) == 360
    expected = np.array([_printed_quantum(t) for t in block]).reshape(120, 3)
    nonzero = expected[expected > 0]
    # the digits printed: at most 11 significant ones, and 11 for most values
    digits = [len(t.lstrip("-").replace(".", "").split("e")[0].lstrip("0")) for t in block if float(t) != 0]
    assert max(digits) == 11 and len(nonzero) > 100
    (s,) = list(iter_frames(path))
    assert s.attrs["printed_precision"] == {"vx": "%.11g", "vy": "%.11g", "vz": "%.11g"}
    np.testing.assert_allclose(s.attrs["velocity_quantum"], expected, rtol=1e-12)
    (b,) = list(iter_frames(os.path.join(POST, "bin", "insert_8000.vtk")))
    assert "velocity_quantum" not in b.attrs and "printed_precision" not in b.attrs
    # the XML file of the same frame prints them with 17 digits: their quantum is as small as a double's
    (v,) = list(iter_frames(os.path.join(POST, "insert_8000.vtp")))
    assert v.attrs["printed_precision"] == {"vx": "%.17g", "vy": "%.17g", "vz": "%.17g"}
    assert np.all(v.attrs["velocity_quantum"] <= 1e-16 * np.abs(v.velocities) + 1e-300)


def _poly(n, dtype, rng, grid="poly"):
    """A particle snapshot as a vtk data set: Velocity as VECTORS, Diameter as SCALARS, Particle_ID a FIELD
    array, a string array, dataset field data, cell data and component names (a METADATA block)."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import numpy_to_vtk

    pos, vel = rng.uniform(0, 0.01, (n, 3)), rng.normal(0, 0.3, (n, 3))
    d, ids = rng.uniform(1e-4, 2e-4, n), rng.permutation(n) + 1
    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(pos, dtype=dtype), deep=True))
    ds = vtk.vtkPolyData() if grid == "poly" else vtk.vtkUnstructuredGrid()
    ds.SetPoints(pts)
    cells = vtk.vtkCellArray()
    for i in range(n):
        cells.InsertNextCell(1)
        cells.InsertCellPoint(i)
    ds.SetVerts(cells) if grid == "poly" else ds.SetCells(vtk.VTK_VERTEX, cells)
    v = numpy_to_vtk(np.ascontiguousarray(vel, dtype=dtype), deep=True)
    v.SetName("Velocity")
    v.SetComponentName(0, "u x")
    ds.GetPointData().SetVectors(v)
    a = numpy_to_vtk(np.ascontiguousarray(d, dtype=dtype), deep=True)
    a.SetName("Diameter")
    ds.GetPointData().SetScalars(a)
    a = numpy_to_vtk(ids.astype(np.int64), deep=True)
    a.SetName("Particle_ID")
    ds.GetPointData().AddArray(a)
    s = vtk.vtkStringArray()
    s.SetName("element")
    for k in range(n):
        s.InsertNextValue(["Glass", "St eel", "", "x" * 70][k % 4])
    ds.GetPointData().AddArray(s)
    t = vtk.vtkDoubleArray()
    t.SetName("TIME")
    t.InsertNextValue(0.25)
    ds.GetFieldData().AddArray(t)
    c = numpy_to_vtk(np.arange(n, dtype=np.float64), deep=True)
    c.SetName("cell value")
    ds.GetCellData().AddArray(c)
    return ds, pos, vel, d, ids


def _write(ds, path, version, binary):
    vtk = pytest.importorskip("vtk")
    w = vtk.vtkPolyDataWriter() if isinstance(ds, vtk.vtkPolyData) else vtk.vtkUnstructuredGridWriter()
    w.SetFileName(str(path))
    w.SetInputData(ds)
    w.SetFileTypeToBinary() if binary else w.SetFileTypeToASCII()
    w.SetFileVersion(version)
    assert w.Write() == 1


VARIANTS = [(version, binary, dtype, grid) for version in (42, 51) for binary in (False, True)
            for dtype in (np.float32, np.float64) for grid in ("poly",)] + [
    (42, True, np.float64, "unstructured"), (51, False, np.float32, "unstructured")]


@pytest.mark.parametrize("version,binary,dtype,grid", VARIANTS,
                         ids=lambda v: {np.float32: "f4", np.float64: "f8"}.get(v, str(v)))
def test_every_legacy_layout_written_by_vtk(tmp_path, version, binary, dtype, grid):
    """VTK 8 (file version 4.2: cell sizes inline) and VTK 9 (5.1: OFFSETS/CONNECTIVITY) layouts, ASCII and
    binary, float32 and float64, POLYDATA and UNSTRUCTURED_GRID: the values written come back."""
    rng = np.random.default_rng(version + binary + (dtype == np.float32))
    ds, pos, vel, d, ids = _poly(300, dtype, rng, grid)
    path = tmp_path / "p.vtk"
    _write(ds, path, version, binary)
    head = open(path, "rb").read(200)
    assert head.startswith(f"# vtk DataFile Version {version // 10}.{version % 10}".encode())
    assert (b"\nBINARY\n" in head) == binary
    (s,) = list(iter_frames(str(path), box=[(0, 0.01)] * 3))
    sig = 6 if dtype == np.float32 else 11  # ASCII: VTK prints float with %g, double with %.11g

    def stored(x):
        x = x.astype(dtype)
        if binary:
            return x
        return np.array([float(f"{v:.{sig}g}") for v in x.astype(np.float64).ravel()]).astype(dtype).reshape(x.shape)

    np.testing.assert_array_equal(s.positions, stored(pos))
    np.testing.assert_array_equal(s.velocities, stored(vel))
    np.testing.assert_array_equal(s.diameters, stored(d))
    np.testing.assert_array_equal(s.ids, ids)
    assert s.attrs["point_data"] == "Diameter Velocity Particle_ID"  # the strings skipped, cell data not here
    q = s.attrs.get("velocity_quantum")
    if dtype == np.float32 and binary:  # one float32 ulp, as for .vtp files
        np.testing.assert_array_equal(q, np.abs(np.spacing(vel.astype(np.float32))).astype(np.float64))
    elif not binary:  # printed %g (float) or %.11g (double): one unit in the 6th or 11th digit
        v = np.abs(stored(vel).astype(np.float64))
        expected = 10.0 ** (np.floor(np.log10(v)) - (sig - 1))
        np.testing.assert_allclose(q, expected, rtol=1e-9)
        assert s.attrs["printed_precision"]["vx"] == f"%.{sig}g"
    else:
        assert q is None


def test_box_and_timestep_come_from_the_bounding_box_files(tmp_path, recwarn):
    """Without insert_boundingBox_<step>.vtk: no timestep, the particles' bounding box with a warning (or --box),
    and the snapshot before the first insertion needs --box; one missing: name order, with a warning."""
    for f in glob.glob(os.path.join(POST, "insert_*.vtk")):
        if "boundingBox" not in f:
            shutil.copy(f, tmp_path)
    files = sorted(glob.glob(str(tmp_path / "insert_*.vtk")))
    with pytest.raises(InputError, match=r"insert_0\.vtk: no particles \(POINTS 0\) and no box \(give --box\)"):
        list(iter_frames(files))
    with pytest.warns(UserWarning, match=r"insert_4000.vtk: VTK files carry no box; taking the particles' bounding "
                                         r"box .* m \(give --box XLO XHI YLO YHI ZLO ZHI\)"):
        (s,) = list(iter_frames(str(tmp_path / "insert_4000.vtk")))
    assert s.timestep == -1
    r = 0.5 * s.diameters.max()
    np.testing.assert_allclose(s.box[:, 0], s.positions.min(axis=0) - r)
    np.testing.assert_allclose(s.box[:, 1], s.positions.max(axis=0) + r)
    recwarn.clear()
    frames = list(iter_frames(files, box=BOX))
    assert [f.n_particles for f in frames] == COUNTS and [f.timestep for f in frames] == [-1, -1, -1]
    assert not [w for w in recwarn if "carry no box" in str(w.message)]
    for f in frames:
        np.testing.assert_array_equal(f.box, BOX)
    shutil.copy(os.path.join(POST, "insert_boundingBox_0.vtk"), tmp_path)
    shutil.copy(os.path.join(POST, "insert_boundingBox_8000.vtk"), tmp_path)
    with pytest.warns(UserWarning, match=r"1 of 3 inputs have no timestep \(the first: .*insert_4000.vtk\)"):
        frames = list(iter_frames(files[::-1], box=BOX))
    assert [f.timestep for f in frames] == [0, -1, 8000]


def test_a_bounding_box_file_is_no_particle_file(tmp_path, capsys):
    shutil.copy(os.path.join(POST, "insert_boundingBox_4000.vtk"), tmp_path)
    alone = str(tmp_path / "insert_boundingBox_4000.vtk")
    with pytest.raises(InputError, match=r"insert_boundingBox_4000.vtk: a LIGGGHTS bounding-box file \(DATASET "
                                         r"RECTILINEAR_GRID\), not particle data, and the particle file "
                                         r"insert_4000.vtk is not beside it"):
        list(iter_frames(alone))
    # with its particle file beside it, `neqdiag info` on it says what it is, on one line, and goes on
    assert main(["info", os.path.join(POST, "insert_boundingBox_4000.vtk")]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out == [f"{os.path.join(POST, 'insert_boundingBox_4000.vtk')}: vtk, no frame of particles (a LIGGGHTS "
                   "bounding-box file: the box of its particle file)"]


def test_a_broken_bounding_box_file_is_named(tmp_path):
    shutil.copy(os.path.join(POST, "insert_4000.vtk"), tmp_path)
    box = open(os.path.join(POST, "insert_boundingBox_4000.vtk"), "rb").read()
    (tmp_path / "insert_boundingBox_4000.vtk").write_bytes(box[: box.index(b"Z_COORDINATES 2 double\n") + 25])
    with pytest.raises(InputError, match=r"insert_boundingBox_4000.vtk, line 11: the file ends after 1 of the 2 "
                                         r"values of Z_COORDINATES \(line 10\): truncated file\?"):
        list(iter_frames(str(tmp_path / "insert_4000.vtk")))
    (s,) = list(iter_frames(str(tmp_path / "insert_4000.vtk"), box=BOX))  # --box: the file is not needed
    assert s.timestep == 4000 and s.n_particles == 60


def test_info_on_a_vtk_file(capsys):
    assert main(["info", os.path.join(POST, "insert_4000.vtk")]) == 0
    out = capsys.readouterr().out
    assert "insert_4000.vtk: vtk, 1 frame(s), 60 particles" in out
    assert "timesteps 4000 to 4000" in out
    assert "box [0, 0.02] x [0, 0.01] x [0, 0.04] m" in out
    assert get_reader(os.path.join(POST, "bin", "insert_4000.vtk")) is LegacyVtkReader


# -- bad input: one line, naming the file, what was expected and what was found ------------------------------

def _ascii():
    return open(os.path.join(POST, "insert_4000.vtk"), "rb").read()


def _binary():
    return open(os.path.join(POST, "bin", "insert_4000.vtk"), "rb").read()


def _sub(data, old, new):
    assert data.count(old) == 1, old
    return data.replace(old, new)


BAD = [
    ("ascii cut in the v array", lambda: _ascii()[: _ascii().index(b"\nv 3 60 double\n") + 300],
     r"line \d+: the file ends after \d+ of the 180 values of FIELD array 'v' \(line 70\): truncated file\?"),
    ("ascii cut in its last value", lambda: _ascii().rstrip()[:-2],
     r"line \d+: the file ends inside the last of the 60 values of FIELD array 'radius' \(line 92\) \('0\.00', no "
     r"newline after it\): truncated file\?"),
    ("ascii cut between arrays", lambda: _ascii()[: _ascii().index(b"\nv 3 60 double\n") + 1],
     r"the file ends after 3 of the 5 arrays of FIELD 'FieldData' \(line 45\): truncated file\?"),
    ("binary cut in the v array", lambda: _binary()[: _binary().index(b"\nv 3 60 double\n") + 500],
     r"the file ends inside the binary data of FIELD array 'v' \(line \d+\): expected 1440 bytes, found 485: "
     r"truncated file\? \(byte \d+\)"),
    ("ascii POINTS count too small", lambda: _sub(_ascii(), b"POINTS 60 float", b"POINTS 59 float"),
     r"line 25: expected a keyword \(POINTS, .*\) after the 177 values of POINTS \(line 5\), found '0\.\d+ "),
    ("ascii POINTS count too large", lambda: _sub(_ascii(), b"POINTS 60 float", b"POINTS 61 float"),
     r"line 27: POINTS \(line 5\): expected 183 numbers, found 'VERTICES' after 180 of them"),
    ("binary POINTS count too large", lambda: _sub(_binary(), b"POINTS 60 float", b"POINTS 61 float"),
     r"expected a keyword \(POINTS, .*\) after the 183 values of POINTS \(line 5\), found ' 60' \(byte \d+\)"),
    ("ascii VERTICES offsets count wrong", lambda: _sub(_ascii(), b"VERTICES 61 60", b"VERTICES 60 60"),
     r"line 35: expected 'CONNECTIVITY type' in VERTICES, found '60 '"),
    ("ascii POINT_DATA count", lambda: _sub(_ascii(), b"POINT_DATA 60", b"POINT_DATA 59"),
     r"line 44: POINT_DATA 59 does not match POINTS 60: expected POINT_DATA 60, one value per point"),
    ("binary POINT_DATA count", lambda: _sub(_binary(), b"POINT_DATA 60", b"POINT_DATA 61"),
     r"POINT_DATA 61 does not match POINTS 60: expected POINT_DATA 60, one value per point \(byte \d+\)"),
    ("FIELD array tuples", lambda: _sub(_ascii(), b"\nv 3 60 double", b"\nv 3 59 double"),
     r"line 70: FIELD array 'v' \(line 70\) has 59 tuples, expected 60 \(POINT_DATA 60\)"),
    ("FIELD array count", lambda: _sub(_ascii(), b"FIELD FieldData 5", b"FIELD FieldData 6"),
     r"the file ends after 5 of the 6 arrays of FIELD 'FieldData' \(line 45\): truncated file\?"),
    ("structured points", lambda: _sub(_ascii(), b"DATASET POLYDATA", b"DATASET STRUCTURED_POINTS"),
     r"line 4: DATASET STRUCTURED_POINTS is not particle data: expected DATASET POLYDATA \(or UNSTRUCTURED_GRID\)"),
    ("unknown dataset", lambda: _sub(_binary(), b"DATASET POLYDATA", b"DATASET PARTICLES"),
     r"line 4: DATASET PARTICLES is not particle data: expected DATASET POLYDATA"),
    ("no DATASET", lambda: _sub(_ascii(), b"DATASET POLYDATA", b"POLYDATA"),
     r"line 4: expected 'DATASET POLYDATA' after ASCII/BINARY, found 'POLYDATA'"),
    ("not ASCII or BINARY", lambda: _sub(_ascii(), b"\nASCII\n", b"\nTEXT\n"),
     r"line 3: expected ASCII or BINARY on line 3, found 'TEXT'"),
    ("not a legacy file", lambda: b"hello\n" + _ascii(),
     r"line 1: not a legacy VTK file: expected '# vtk DataFile Version x.x' on line 1, found 'hello'"),
    ("a word for a number", lambda: _sub(_ascii(), b"\nradius 1 60 double\n0.0005 ", b"\nradius 1 60 double\nabc "),
     r"line 93: FIELD array 'radius' \(line 92\): expected 60 numbers, found 'abc' after 0 of them"),
    ("a float for an int", lambda: _sub(_ascii(), b"\nid 1 60 int\n30 ", b"\nid 1 60 int\n30.5 "),
     r"line 47: FIELD array 'id' \(line 46\): expected 60 integers, found '30\.5' after 0 of them"),
    ("unknown data type", lambda: _sub(_ascii(), b"\nv 3 60 double", b"\nv 3 60 quad"),
     r"line 70: FIELD array 'v' \(line 70\): unknown data type 'quad' \(expected one of char, double, float, "),
    ("header cut short", lambda: _sub(_ascii(), b"\nv 3 60 double", b"\nv 3 60"),
     r"line 70: expected 'arrayName numComponents numTuples dataType', found 'v 3 60'"),
    ("NaN velocity", lambda: _sub(_ascii(), b"\nv 3 60 double\n0 ", b"\nv 3 60 double\nnan "),
     r"frame 0: non-finite velocities \(first at particle index 0\)"),
    ("title only", lambda: b"# vtk DataFile Version 5.1\n",
     r"line 2: the file ends after line 1: expected a title, ASCII or BINARY and DATASET: truncated file\?"),
    ("empty", lambda: b"", r"empty file"),
    ("lines ended by CR only", lambda: _ascii().replace(b"\n", b"\r"),  # was 'the file ends after line 1'
     r"line 1: the lines of this file end with a carriage return \(CR\) only"),
]


@pytest.mark.parametrize("case,make,message", BAD, ids=[b[0] for b in BAD])
def test_bad_legacy_input_gives_one_line(tmp_path, capsys, case, make, message):
    path = tmp_path / "insert_4000.vtk"
    path.write_bytes(make())
    out, summary = tmp_path / "o.nc", tmp_path / "o.json"
    rc = main(["analyze", str(path), "--box", "0", "0.02", "0", "0.01", "0", "0.04", "--cells", "2", "1", "2",
               "--restitution", "0.9", "-o", str(out), "--summary", str(summary)])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"neqdiag: error: {path}"), lines[0]
    assert re.search(message, lines[0]), lines[0]
    assert not out.exists() and not summary.exists() and not os.path.exists(str(out) + ".part")


def test_vtp_reader_and_pvd_say_what_a_legacy_file_is(tmp_path):
    path = os.path.join(POST, "insert_4000.vtk")
    with pytest.raises(InputError, match=r"insert_4000.vtk: a legacy VTK file \('# vtk DataFile Version' on line "
                                         r"1\), not VTK XML: read it as format vtk \(--format vtk\)"):
        list(iter_frames(path, format="vtp"))
    pvd = tmp_path / "p.pvd"
    pvd.write_text(f'<VTKFile type="Collection"><Collection><DataSet timestep="0" file="{path}"/></Collection>'
                   "</VTKFile>")
    with pytest.raises(InputError, match=r"p.pvd: DataSet 0: file .*insert_4000.vtk is legacy VTK, which a .pvd "
                                         r"collection does not index \(expected .vtp or .vtu files\)"):
        list(iter_frames(str(pvd)))


@pytest.mark.parametrize("kind", ["ascii", "binary"])
def test_every_cut_of_a_file_is_refused_or_complete(tmp_path, kind):
    """A file cut anywhere (a killed job) gives a one-line InputError naming it, or, where only the final newline
    went, the whole snapshot: never a traceback, never a partial or shifted array."""
    data = _ascii() if kind == "ascii" else _binary()
    (full,) = list(iter_frames(os.path.join(POST, "insert_4000.vtk" if kind == "ascii" else "bin/insert_4000.vtk"),
                               box=BOX))
    # also every line cut at its end, just before its newline: an array's header line without its newline
    # (`POINTS 60 double` as the file's last bytes) put the cursor past the end (a numpy ValueError traceback)
    line_ends = {k for k in range(len(data)) if data[k] == 10}
    cuts = sorted(set(range(1, len(data), 37)) | {len(data) - k for k in range(1, 12)} | line_ends
                  | {data.index(m) + k for m in (b"POINT_DATA", b"\nv 3", b"VERTICES", b"radius") for k in (-1, 0, 3)})
    refused = 0
    for cut in cuts:
        path = tmp_path / "insert_4000.vtk"
        path.write_bytes(data[:cut])
        try:
            (s,) = list(iter_frames(str(path), box=BOX))
        except NeqdiagError as exc:
            msg = str(exc)
            assert msg.startswith(str(path)) and "\n" not in msg, (cut, msg)
            assert "found -" not in msg, (cut, msg)  # a byte count of what is there: never negative
            refused += 1
            continue
        assert data[cut:].strip() == b"", cut  # complete but for trailing whitespace
        np.testing.assert_array_equal(s.positions, full.positions)
        np.testing.assert_array_equal(s.velocities, full.velocities)
        np.testing.assert_array_equal(s.diameters, full.diameters)
        np.testing.assert_array_equal(s.ids, full.ids)
    assert refused >= len(cuts) - 2
