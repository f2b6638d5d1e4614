"""VTK particle files: written by the real `vtk` package (PyPI) and by LIGGGHTS dump custom/vtk."""

import glob
import importlib.util
import os
import shutil
import warnings

import numpy as np
import xarray as xr
import pytest

from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import get_reader, iter_frames
from neqdiag.io.vtk import read_vtp
from neqdiag.pipeline import analyze

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
MFIX = os.path.join(DATA, "vtk", "mfix")
INSERT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")
LIGGGHTS_VTP = os.path.join(DATA, "liggghts", "post", "insert_*.vtp")
BOX = [(0, 0.02), (0, 0.01), (0, 0.04)]  # in.insert


def _make_vtk():
    spec = importlib.util.spec_from_file_location("make_vtk", os.path.join(DATA, "vtk", "make_vtk.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write_points(data, writer, path, pos, arrays):
    """Write ``pos`` and the point-data ``arrays`` ((name, values), ...) of a vtk dataset with the vtk
    library's own ``writer``."""
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk

    pts = vtk.vtkPoints()
    pts.SetData(numpy_to_vtk(pos, deep=True))
    data.SetPoints(pts)
    for name, a in arrays:
        arr = numpy_to_vtk(np.ascontiguousarray(a), deep=True)
        arr.SetName(name)
        data.GetPointData().AddArray(arr)
    writer.SetFileName(str(path))
    writer.SetInputData(data)
    assert writer.Write() == 1


def _text_frames():
    return {f.timestep: f for f in iter_frames(INSERT)}


def test_mfix_style_pvd_times_and_values():
    """Big-endian float32 raw appended files from vtk: equal to the LIGGGHTS text frames to float32."""
    frames = list(iter_frames(os.path.join(MFIX, "PART.pvd"), box=BOX))
    assert [f.time for f in frames] == pytest.approx([0.03, 0.04, 0.05])
    text = _text_frames()
    for f, step in zip(frames, (12000, 16000, 20000)):
        r = text[step]
        assert f.n_particles == r.n_particles
        np.testing.assert_array_equal(f.ids, r.ids)
        # float32 keeps 24 bits: relative rounding 2^-24 = 6e-8
        np.testing.assert_allclose(f.positions, r.positions, rtol=6e-8)
        np.testing.assert_allclose(f.velocities, r.velocities, rtol=6e-8, atol=1e-12)
        np.testing.assert_allclose(f.diameters, r.diameters, rtol=6e-8)
        np.testing.assert_array_equal(f.box, BOX)
        q = f.attrs["velocity_quantum"]  # one float32 ulp of each component
        np.testing.assert_array_equal(q, np.abs(np.spacing(f.velocities.astype(np.float32))))


def test_vtp_glob_needs_no_pvd_and_warns_about_the_box():
    files = sorted(glob.glob(os.path.join(MFIX, "PART_*.vtp")))
    with pytest.warns(UserWarning, match=r"PART_00001.vtp: VTK files carry no box; taking the particles' "
                                         r"bounding box .* m \(give --box XLO XHI YLO YHI ZLO ZHI\)"):
        frames = list(iter_frames(files[::-1]))  # given in reverse: ordered by name number
    assert [f.n_particles for f in frames] == [180, 240, 300]
    f = frames[0]
    r = 0.5 * f.diameters.max()
    np.testing.assert_allclose(f.box[:, 0], f.positions.min(axis=0) - r)


def test_liggghts_custom_vtk_matches_its_text_dump():
    """LIGGGHTS wrote ascii vtp files in the same run as the text dump (both from in.insert)."""
    files = sorted(glob.glob(LIGGGHTS_VTP))
    frames = list(iter_frames(files[1:], box=BOX))  # insert_0.vtp holds no particle
    text = _text_frames()
    for f, step in zip(frames, (4000, 8000, 12000, 16000, 20000)):
        r = text[step]
        o = np.argsort(f.ids)
        ro = np.argsort(r.ids)
        # the text dump prints 6 significant digits, the vtp more: compare at 5e-6 relative
        np.testing.assert_allclose(f.positions[o], r.positions[ro], rtol=5e-6)
        np.testing.assert_allclose(f.velocities[o], r.velocities[ro], rtol=5e-6, atol=1e-12)
        np.testing.assert_allclose(f.diameters[o], r.diameters[ro], rtol=5e-6)
    (empty,) = list(iter_frames(files[0], box=BOX))  # insert_0.vtp: before the first insertion
    assert empty.n_particles == 0


def test_liggghts_box_from_its_bounding_box_file(recwarn):
    """LIGGGHTS writes insert_boundingBox_<step>.vtr beside insert_<step>.vtp: the box, no warning."""
    frames = list(iter_frames(sorted(glob.glob(LIGGGHTS_VTP))))
    assert [f.n_particles for f in frames] == [0, 60, 120, 180, 240, 300]
    for f in frames:
        np.testing.assert_array_equal(f.box, BOX)
    assert not [w for w in recwarn if "carry no box" in str(w.message)]
    ds, _ = analyze(sorted(glob.glob(LIGGGHTS_VTP)), cells=(4, 2, 8), restitution=0.9)
    text, _ = analyze(INSERT, cells=(4, 2, 8), restitution=0.9)  # same run, text dump
    np.testing.assert_array_equal(ds["count"].values, text["count"].values)
    # the step in each name (LIGGGHTS's, as the bounding-box file beside it shows) is the frame's timestep
    assert [f.timestep for f in frames] == [0, 4000, 8000, 12000, 16000, 20000]
    np.testing.assert_array_equal(ds["timestep"].values, text["timestep"].values)


@pytest.mark.parametrize("pattern", ["insert_*.vtp", "insert_*.vtk"])
def test_liggghts_vtk_times_from_their_steps_and_dt(pattern):
    """LIGGGHTS's custom/vtk files hold no time but name their step: --dt gives time = step x dt, as for
    the text dump of the same run (in.insert: timestep 2.5e-6 s); --dt was refused for them."""
    files = sorted(glob.glob(os.path.join(DATA, "liggghts", "post", pattern)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the .vtk files' box from the bounding-box files, said
        frames = list(iter_frames(files, dt=2.5e-6))
        untimed = list(iter_frames(files))
    text = {f.timestep: f.time for f in iter_frames(INSERT, dt=2.5e-6)}
    assert len(frames) >= 3 and [f.time for f in frames] == [text[f.timestep] for f in frames]
    assert all(np.isnan(f.time) for f in untimed)


def test_a_number_in_a_name_without_the_bounding_box_is_no_timestep():
    """MFiX's PART_00001.vtp counts files: no timestep (-1) and no step to order by (natural name order)."""
    with pytest.warns(UserWarning, match="carry no box"):
        frames = list(iter_frames(sorted(glob.glob(os.path.join(DATA, "vtk", "mfix", "PART_*.vtp")))))
    assert [f.timestep for f in frames] == [-1, -1, -1]


VARIANTS = [
    dict(dtype=np.float32, big_endian=True, header64=False, compress=False, mode="appended"),
    dict(dtype=np.float64, big_endian=False, header64=True, compress=False, mode="appended"),
    dict(dtype=np.float32, big_endian=False, header64=False, compress=True, mode="appended"),
    dict(dtype=np.float64, big_endian=True, header64=True, compress=True, mode="appended"),
    # base64 appended data: the vtk writer's default (it was refused: "only raw")
    dict(dtype=np.float64, big_endian=False, header64=False, compress=False, mode="appended-base64"),
    dict(dtype=np.float32, big_endian=True, header64=True, compress=False, mode="appended-base64"),
    dict(dtype=np.float64, big_endian=False, header64=False, compress=True, mode="appended-base64"),
    dict(dtype=np.float32, big_endian=False, header64=True, compress=True, mode="appended-base64"),
    dict(dtype=np.float64, big_endian=False, header64=False, compress=False, mode="binary"),
    dict(dtype=np.float32, big_endian=True, header64=True, compress=True, mode="binary"),
    dict(dtype=np.float64, big_endian=False, header64=False, compress=False, mode="ascii"),
]


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: "-".join(str(x) for x in v.values()).replace(
    "<class 'numpy.", "").replace("'>", ""))
def test_every_vtk_encoding_written_by_vtk(tmp_path, variant):
    make = _make_vtk()
    rng = np.random.default_rng(3)
    n = 500
    pos = rng.uniform(0, 0.01, (n, 3))
    vel = rng.normal(0, 0.3, (n, 3))
    d = rng.uniform(1e-4, 2e-4, n)
    ids = rng.permutation(n) + 1
    path = tmp_path / "p.vtp"
    make.write_vtp(path, pos, vel, d, ids, **variant)
    pts, data, _, dtypes = read_vtp(path)
    t = variant["dtype"]
    np.testing.assert_array_equal(pts, pos.astype(t))
    np.testing.assert_array_equal(data["Velocity"], vel.astype(t))
    np.testing.assert_array_equal(data["Diameter"], d.astype(t))
    np.testing.assert_array_equal(data["Particle_ID"], ids)
    (s,) = list(iter_frames(str(path), box=[(0, 0.01)] * 3))
    # float32 values have an ulp; ASCII ones their printed digits (doubles: 17, a double's own precision)
    assert ("velocity_quantum" in s.attrs) == (t == np.float32 or variant["mode"] == "ascii")


def test_truncated_appended_data(tmp_path):
    src = os.path.join(MFIX, "PART_00001.vtp")
    data = open(src, "rb").read()
    cut = data.index(b"_", data.index(b"<AppendedData")) + 200
    bad = tmp_path / "cut.vtp"
    bad.write_bytes(data[:cut])
    with pytest.raises(NeqdiagError, match=r"cut.vtp: AppendedData section is not terminated: truncated file\?"):
        list(iter_frames(str(bad), box=BOX))
    bad.write_bytes(data[:cut] + b"\n</AppendedData>\n</VTKFile>\n")
    with pytest.raises(NeqdiagError, match=r"cut.vtp: DataArray '\w+': data block at offset \d+ is truncated"):
        list(iter_frames(str(bad), box=BOX))


def test_cli_analyze_pvd_and_vtp_glob(tmp_path, capsys):
    """`neqdiag analyze run/PART.pvd` and `neqdiag analyze 'run/vtp/PART_*.vtp'` both work."""
    run = tmp_path / "run"
    shutil.copytree(MFIX, run)
    (run / "vtp").mkdir()
    for f in glob.glob(str(run / "PART_*.vtp")):
        shutil.copy(f, run / "vtp")
    box = ["--box", "0", "0.02", "0", "0.01", "0", "0.04"]
    common = ["--cells", "4", "2", "8", "--restitution", "0.9", *box]
    assert main(["analyze", str(run / "PART.pvd"), *common, "-o", str(tmp_path / "a.nc"),
                 "--summary", str(tmp_path / "a.json")]) == 0
    assert main(["analyze", str(run / "vtp" / "PART_*.vtp"), *common, "-o", str(tmp_path / "b.nc"),
                 "--summary", str(tmp_path / "b.json")]) == 0
    import xarray as xr

    a, b = xr.open_dataset(tmp_path / "a.nc"), xr.open_dataset(tmp_path / "b.nc")
    np.testing.assert_array_equal(a["count"].values, b["count"].values)
    assert a["time"].values.tolist() == pytest.approx([0.03, 0.04, 0.05])  # from the .pvd
    assert np.all(np.isnan(b["time"].values))  # these vtp files carry no time comment


def test_time_from_mfix_xml_comment(tmp_path):
    """MFiX-DEM writes the time in a comment after the XML declaration."""
    data = open(os.path.join(MFIX, "PART_00001.vtp"), "rb").read()
    p = tmp_path / "PART_00001.vtp"
    p.write_bytes(data.replace(b'<?xml version="1.0"?>\n', b'<?xml version="1.0"?>\n<!-- Time =   0.300000E-01 sec. -->\n', 1)
                  if data.startswith(b"<?xml") else b"<!-- Time =   0.300000E-01 sec. -->\n" + data)
    (s,) = list(iter_frames(str(p), box=BOX))
    assert s.time == pytest.approx(0.03)


def test_pvd_of_liggghts_files_has_their_steps_and_resumes(tmp_path, resumed_run):
    """A .pvd listing LIGGGHTS's insert_<step>.vtp: the index and the frames carry the steps of the names, and
    a run stopped after three frames resumes from the index (its timesteps agree with those written)."""
    from neqdiag.io.vtk import PvdReader

    files = sorted(glob.glob(LIGGGHTS_VTP), key=lambda f: int(f.rsplit("_", 1)[1][:-4]))
    pvd = tmp_path / "insert.pvd"
    pvd.write_text('<VTKFile type="Collection"><Collection>' + "".join(
        f'<DataSet timestep="{0.1 * k}" file="{f}"/>' for k, f in enumerate(files)) + "</Collection></VTKFile>")
    steps = [0, 4000, 8000, 12000, 16000, 20000]
    assert [info.timestep for info in PvdReader(str(pvd)).index()] == steps
    assert [f.timestep for f in iter_frames(str(pvd))] == steps

    kw = dict(cells=(4, 2, 8), restitution=0.9)
    out = tmp_path / "r.nc"
    resumed_run(out, lambda w, p: analyze(str(pvd), writer=w, progress=p, **kw), 3)  # stopped after 3 frames
    ref, _ = analyze(str(pvd), **kw)
    with xr.open_dataset(out) as disk:
        assert disk["timestep"].values.tolist() == steps
        np.testing.assert_array_equal(disk["count"].values, ref["count"].values)


def test_a_series_with_one_bounding_box_missing_keeps_its_name_order(tmp_path):
    """One insert_boundingBox_<step>.vtr missing: that file has no timestep; the series is ordered by name
    (not the others by step and that one last), with a warning that says so."""
    for f in glob.glob(os.path.join(DATA, "liggghts", "post", "insert_*")):
        if not f.endswith("insert_boundingBox_8000.vtr"):
            shutil.copy(f, tmp_path)
    with pytest.warns(UserWarning, match=r"1 of 6 inputs have no timestep \(the first: .*insert_8000.vtp\)"):
        frames = list(iter_frames(glob.glob(str(tmp_path / "insert_*.vtp")), box=BOX))
    assert [f.n_particles for f in frames] == [0, 60, 120, 180, 240, 300]
    assert [f.timestep for f in frames] == [0, 4000, -1, 12000, 16000, 20000]


def test_centres_drifted_less_than_a_diameter_outside_the_box_are_moved_onto_its_face(tmp_path):
    """LIGGGHTS re-wraps only at neighbour-list rebuilds: a centre 0.05 d past a face of a periodic axis
    that a VTK file cannot declare was refused, with advice (widen the grid) wrong for a periodic axis. As
    for text dumps, up to one diameter it is moved onto the face, with a warning naming --periodic; two
    diameters out stays an error; on an axis declared periodic nothing moves."""
    make = _make_vtk()
    rng = np.random.default_rng(4)
    n, d = 200, 2e-4
    pos = rng.uniform(0.001, 0.009, (n, 3))
    pos[7, 1] = -0.05 * d
    path = tmp_path / "p.vtp"
    make.write_vtp(path, pos, rng.normal(0, 0.1, (n, 3)), np.full(n, d), np.arange(1, n + 1),
                   dtype=np.float64, big_endian=False, header64=False, compress=False, mode="ascii")
    box = [(0, 0.01)] * 3
    # the warning names the file (it named its folder: '.' here)
    with pytest.warns(UserWarning, match=r"p\.vtp: particles less than a diameter outside the box along y .* if y "
                                         "is periodic, pass --periodic y"):
        (s,) = list(iter_frames(str(path), box=box))
    assert s.positions[7, 1] == 0.0 and np.array_equal(np.delete(s.positions, 7, 0), np.delete(pos, 7, 0))
    (s,) = list(iter_frames(str(path), box=box, periodic=(False, True, False)))
    assert s.positions[7, 1] == pos[7, 1]  # periodic: the binning wraps it
    pos[7, 1] = -2 * d
    make.write_vtp(path, pos, rng.normal(0, 0.1, (n, 3)), np.full(n, d), np.arange(1, n + 1),
                   dtype=np.float64, big_endian=False, header64=False, compress=False, mode="ascii")
    (s,) = list(iter_frames(str(path), box=box))
    assert s.positions[7, 1] == -2 * d  # left as it is: the grid refuses it
    with pytest.raises(NeqdiagError, match="outside the non-periodic y range"):
        analyze(str(path), cells=(2, 2, 2), restitution=0.9, reader_options={"box": box})


def test_liggghts_box_lets_centres_drift_its_default_skin_out(tmp_path):
    """A LIGGGHTS boundingBox file's box is the run's, re-shrunk only at neighbour-list rebuilds: 0.2 mm grains
    drift up to half the default si skin (1 mm) out of it, more than a diameter. Up to the skin they are
    moved onto the face, as in a text dump of the run; a --box (not LIGGGHTS's) keeps the diameter's limit."""
    make = _make_vtk()
    rng = np.random.default_rng(6)
    n, d = 100, 2e-4
    pos = rng.uniform(0.001, 0.009, (n, 3))
    pos[3, 2] = 0.01 + 3 * d  # 0.6 mm above the top, three diameters
    path = tmp_path / "bed_1000.vtp"
    make.write_vtp(path, pos, rng.normal(0, 0.1, (n, 3)), np.full(n, d), np.arange(1, n + 1),
                   dtype=np.float64, big_endian=False, header64=False, compress=False, mode="ascii")
    coords = "".join(f'<DataArray type="Float64" Name="Array {a}" format="ascii">0 0.01</DataArray>' for a in "xyz")
    (tmp_path / "bed_boundingBox_1000.vtr").write_text(
        '<?xml version="1.0"?>\n<VTKFile type="RectilinearGrid" version="0.1" byte_order="LittleEndian">'
        '<RectilinearGrid WholeExtent="0 1 0 1 0 1"><Piece Extent="0 1 0 1 0 1"><PointData></PointData>'
        f'<CellData></CellData><Coordinates>{coords}</Coordinates></Piece></RectilinearGrid></VTKFile>\n')
    with pytest.warns(UserWarning, match=r"bed_1000\.vtp: particles up to 0.0006 m, less than the default neighbour "
                                         r"skin, outside the box along z .* moved onto its face"):
        (s,) = list(iter_frames(str(path)))
    assert s.attrs["box_from"] == "LIGGGHTS boundingBox file" and s.positions[3, 2] == 0.01
    (s,) = list(iter_frames(str(path), box=[(0, 0.01)] * 3))
    assert s.positions[3, 2] == pos[3, 2]  # --box: left as it is, the grid refuses it (as before)


def test_velocity_as_three_scalar_arrays(tmp_path):
    """pyevtk's pointsToVTK(data={'vx': ..., 'vy': ..., 'vz': ...}) stores the velocity as three scalar point
    arrays (written here by the vtk library itself): read as the velocity (it was 'no velocity point data',
    and a --columns name the VTK reader does not know was ignored without a word)."""
    import vtk

    rng = np.random.default_rng(5)
    n = 50
    pos, vel, r = rng.uniform(0.001, 0.009, (n, 3)), rng.normal(0, 0.1, (n, 3)), np.full(n, 2e-4)
    _write_points(vtk.vtkPolyData(), vtk.vtkXMLPolyDataWriter(), tmp_path / "p.vtp", pos,
                  (("vx", vel[:, 0]), ("vy", vel[:, 1]), ("vz", vel[:, 2]), ("radius", r)))
    (s,) = iter_frames(str(tmp_path / "p.vtp"), box=[(0, 0.01)] * 3)
    np.testing.assert_array_equal(s.positions, pos)
    np.testing.assert_array_equal(s.velocities, vel)
    with pytest.raises(NeqdiagError, match=r"--columns foo: VTK point data are mapped to velocity, diameter"):
        list(iter_frames(str(tmp_path / "p.vtp"), box=[(0, 0.01)] * 3, columns={"foo": "bar"}))


@pytest.mark.parametrize("comment, time", [(b"<!-- time 0.5-->", 0.5), (b"<!-- Time = 1.5D-02 -->", 0.015),
                                           (b"<!-- time step 10 -->", None)])
def test_time_comments_of_other_writers(tmp_path, comment, time):
    """MercuryDPM writes '<!-- time 0.5-->' (no '='): the time was lost, and the comment's '--' end made the
    reader fail with a traceback once it matched; a comment without a number gives no time."""
    data = open(os.path.join(MFIX, "PART_00001.vtp"), "rb").read()
    p = tmp_path / "PART_00001.vtp"
    p.write_bytes(comment + b"\n" + data[data.index(b"<VTKFile"):])
    (s,) = list(iter_frames(str(p), box=BOX))
    assert s.time == pytest.approx(time) if time is not None else np.isnan(s.time)


def test_time_from_timevalue_field_data(tmp_path):
    """Without a time comment, the 'TimeValue' field data array (ParaView, the vtk library) gives the time."""
    data = open(os.path.join(MFIX, "PART_00001.vtp"), "rb").read()
    field = b'<FieldData><DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" format="ascii">0.25' \
            b'</DataArray></FieldData>'
    at = data.index(b"<Piece")
    p = tmp_path / "PART_00001.vtp"
    p.write_bytes(data[:at] + field + data[at:])
    (s,) = list(iter_frames(str(p), box=BOX))
    assert s.time == 0.25


def test_ascii_float32_printed_with_few_digits_gets_their_precision(tmp_path):
    """MercuryDPM writes its Float32 velocities in ASCII XML with %g (6 digits): their floor is a unit of the 6th
    digit, not the float32 ulp (~2000 times smaller at 0.1 m/s: theta_floor was underestimated 4e6 times)."""
    rng = np.random.default_rng(4)
    n = 120
    pos, vel = rng.uniform(0.001, 0.009, (n, 3)), rng.normal(0, 0.1, (n, 3))
    rows = lambda a: "\n".join(" ".join(f"{x:g}" for x in r) for r in a)  # noqa: E731
    p = tmp_path / "ChuteParticle_0.vtu"
    p.write_text('<?xml version="1.0"?>\n<!-- time 0.5-->\n<VTKFile type="UnstructuredGrid" version="0.1" '
                 f'byte_order="LittleEndian">\n<UnstructuredGrid>\n<Piece NumberOfPoints="{n}" NumberOfCells="0">\n'
                 '<Points>\n<DataArray type="Float32" Name="Position" NumberOfComponents="3" format="ascii">\n'
                 f'{rows(pos)}\n</DataArray>\n</Points>\n<PointData>\n<DataArray type="Float32" Name="Velocity" '
                 f'NumberOfComponents="3" format="ascii">\n{rows(vel)}\n</DataArray>\n<DataArray type="Float32" '
                 f'Name="Radius" format="ascii">\n{" ".join(["0.0002"] * n)}\n</DataArray>\n</PointData>\n<Cells>'
                 '</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n')
    (s,) = list(iter_frames(str(p), box=[(0, 0.01)] * 3))
    assert s.attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"} and s.time == 0.5
    v = np.abs(np.array([[float(f"{x:g}") for x in r] for r in vel], dtype=np.float32).astype(float))
    np.testing.assert_allclose(s.attrs["velocity_quantum"], 10.0 ** (np.floor(np.log10(v)) - 5), rtol=1e-6)


def test_a_velocity_component_printed_as_zeros_keeps_the_frames_precision(tmp_path):
    """LIGGGHTS's insert/pack with 'vel constant 0 0 -0.5': before the first collision every vx and vy is 0
    (printed '0'). Those zeros are exact (quantum 0) and vz keeps its %g quantum, as a text dump of the run
    gives them; the zero components had no format, which dropped the quanta of the whole frame (a probe:
    theta_floor NaN in every cell, theta_unresolved never set)."""
    rng = np.random.default_rng(5)
    n = 50
    pos = rng.uniform(0.001, 0.009, (n, 3))
    vz = -0.5 - rng.uniform(0, 0.1, n)
    rows = "\n".join(f"0 0 {v:g}" for v in vz)
    doc = ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian"><PolyData>'
           f'<Piece NumberOfPoints="{n}"><Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">'
           + " ".join(f"{x:.6g}" for x in pos.ravel()) + '</DataArray></Points><PointData>'
           f'<DataArray type="Float64" Name="v" NumberOfComponents="3" format="ascii">\n{rows}\n</DataArray>'
           f'<DataArray type="Float64" Name="radius" format="ascii">{" ".join(["0.0002"] * n)}</DataArray>'
           '</PointData></Piece></PolyData></VTKFile>\n')
    p = tmp_path / "pack_1000.vtp"
    p.write_text(doc)
    (s,) = list(iter_frames(str(p), box=[(0, 0.01)] * 3))
    q = s.attrs["velocity_quantum"]
    assert q.shape == (n, 3) and not np.any(q[:, :2])
    printed = np.abs([float(f"{v:g}") for v in vz])
    np.testing.assert_allclose(q[:, 2], 10.0 ** (np.floor(np.log10(printed)) - 5), rtol=1e-12)


def test_damaged_or_unusual_ascii_and_base64_arrays(tmp_path):
    """A no-break space between ASCII values (numbers split it as a blank: the printed-format sample did not,
    and failed with a traceback); a base64 size header that is no whole number of values (a traceback)."""
    rng = np.random.default_rng(1)
    n = 20
    vel = rng.normal(0, 0.1, (n, 3))
    text = "\u00a0".join(f"{v:.6g}" for v in vel.ravel())
    doc = ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian"><PolyData>'
           f'<Piece NumberOfPoints="{n}"><Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">'
           + " ".join(f"{x:.6g}" for x in rng.uniform(0.001, 0.009, 3 * n)) + '</DataArray></Points><PointData>'
           f'<DataArray type="Float64" Name="Velocity" NumberOfComponents="3" format="ascii">{text}</DataArray>'
           f'<DataArray type="Float64" Name="Diameter" format="ascii">{" ".join(["0.0004"] * n)}</DataArray>'
           '</PointData></Piece></PolyData></VTKFile>\n')
    p = tmp_path / "nbsp.vtp"
    p.write_bytes(doc.encode("utf-8"))
    (s,) = list(iter_frames(str(p), box=[(0, 0.01)] * 3))
    np.testing.assert_array_equal(s.velocities, [[float(f"{v:.6g}") for v in r] for r in vel])
    assert s.attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}
    bad = tmp_path / "b64.vtp"
    import base64

    payload = base64.b64encode(np.uint32(599).tobytes() + bytes(599)).decode()
    bad.write_text('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian" '
                   'header_type="UInt32"><PolyData><Piece NumberOfPoints="50"><Points><DataArray type="Float32" '
                   'NumberOfComponents="3" format="appended" offset="0"/></Points></Piece></PolyData>'
                   f'<AppendedData encoding="base64">_{payload}</AppendedData></VTKFile>\n')
    with pytest.raises(NeqdiagError, match=r"599 bytes are not a whole number of float32 values"):
        list(iter_frames(str(bad), box=[(0, 0.01)] * 3))


def test_a_time_given_with_an_equals_sign_comes_first():
    from neqdiag.io.vtk import _TIME_COMMENTS

    head = b"<!-- Runtime 12 s, Time = 0.5 -->"
    m = _TIME_COMMENTS[0].search(head) or _TIME_COMMENTS[1].search(head)
    assert float(m.group(1)) == 0.5
    assert not any(r.search(b"<!-- written by datetime 2024 -->") for r in _TIME_COMMENTS)


PVTP = os.path.join(os.path.dirname(__file__), "..", "data", "liggghts", "pvtp")


def test_parallel_pvtp_files_of_a_real_two_rank_liggghts_run_read_as_its_text_dump():
    """LIGGGHTS on two ranks writes post/pvtp_<step>.pvtp listing the pieces of the ranks that hold particles
    (none at step 0, one, then two) and the box in a .pvtr: each file is one frame of all its pieces, the
    same particles as the text dump of the same run. Tolerance: the text prints 6 significant digits (half
    a unit of the 6th: 5e-6 relative), the pieces store Float32 points (6e-8 relative) and Float64 v."""
    import glob
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the text dump's clipped centres at the walls
        text = list(iter_frames(os.path.join(PVTP, "dump.pvtp.liggghts")))
    files = sorted(glob.glob(os.path.join(PVTP, "post", "pvtp_*.pvtp")))
    assert get_reader(files[0]).format == "pvtp"
    frames = list(iter_frames(files))  # ordered by the steps in their names
    assert [s.timestep for s in frames] == [s.timestep for s in text] == [0, 4000, 8000, 12000, 16000, 20000]
    assert [s.n_particles for s in frames] == [s.n_particles for s in text] == [0, 60, 120, 180, 240, 300]
    for s, t in zip(frames, text):
        assert s.box.tolist() == t.box.tolist() == [[0, 0.02], [0, 0.01], [0, 0.04]]  # from the .pvtr
        if not s.n_particles:
            continue
        a, b = np.argsort(s.ids), np.argsort(t.ids)
        np.testing.assert_array_equal(s.ids[a], t.ids[b])
        np.testing.assert_allclose(s.positions[a], t.positions[b], rtol=5.1e-6, atol=0)
        np.testing.assert_allclose(s.velocities[a], t.velocities[b], rtol=5.1e-6, atol=1e-12)
        np.testing.assert_array_equal(s.diameters[a], t.diameters[b])


def test_a_pvtp_piece_missing_is_named(tmp_path):
    import shutil

    shutil.copytree(os.path.join(PVTP, "post"), tmp_path / "post")
    os.remove(tmp_path / "post" / "pvtp_12000_1.vtp")
    with pytest.raises(NeqdiagError, match=r"pvtp_12000.pvtp: Piece 1: file pvtp_12000_1.vtp not found"):
        list(iter_frames(str(tmp_path / "post" / "pvtp_12000.pvtp")))


def test_yade_vtkrecorder_spheres_vtu(tmp_path):
    """Yade's VTKRecorder writes spheres as an unstructured grid of vertices with point data 'radii',
    'linVelVec', 'angVelVec', 'mass', 'id', 'clumpId' (its source names them so): the sizes and velocities
    were not found ('particle diameters: not in the file', 'no velocity point data'). Written here by the
    vtk library in that layout."""
    import vtk

    rng = np.random.default_rng(8)
    n = 60
    pos, vel = rng.uniform(0.001, 0.009, (n, 3)), rng.normal(0, 0.05, (n, 3))
    grid = vtk.vtkUnstructuredGrid()
    for i in range(n):
        grid.InsertNextCell(vtk.VTK_VERTEX, 1, [i])
    writer = vtk.vtkXMLUnstructuredGridWriter()
    writer.SetDataModeToAppended()
    _write_points(grid, writer, tmp_path / "spheres.1000.vtu", pos,
                  (("radii", np.full(n, 2.5e-4)), ("mass", np.full(n, 1.6e-7)), ("id", np.arange(n, dtype=float)),
                   ("clumpId", np.full(n, -1.0)), ("linVelVec", vel), ("linVelLen", np.linalg.norm(vel, axis=1)),
                   ("angVelVec", np.zeros((n, 3)))))
    (s,) = iter_frames(str(tmp_path / "spheres.1000.vtu"), box=[(0, 0.01)] * 3)
    np.testing.assert_array_equal(s.positions, pos)
    np.testing.assert_array_equal(s.velocities, vel)
    np.testing.assert_array_equal(s.diameters, np.full(n, 5e-4))
    np.testing.assert_array_equal(s.masses, np.full(n, 1.6e-7))
    np.testing.assert_array_equal(s.ids, np.arange(n))


def test_ascii_velocities_format_sampled_over_the_whole_file(tmp_path):
    """An ASCII .vtp (the vtk writer prints doubles with up to 17 digits, 0.5 as '0.5') with moving-wall
    particles at exact speeds first: the format was read from the first 100 values ('%.1f'), giving the
    free particles quanta 0.1 m/s; with values spread over the file too, their quanta are one unit in
    their last printed digit (17 significant digits), computed here from the printed strings."""
    from decimal import Decimal

    make = _make_vtk()
    rng = np.random.default_rng(5)
    n_wall, n = 120, 1000
    vel = np.r_[np.tile([0.5, 0.25, 0.125], (n_wall, 1)), rng.normal(0, 0.01, (n - n_wall, 3))]
    pos = rng.uniform(0, 0.01, (n, 3))
    path = tmp_path / "wall.vtp"
    make.write_vtp(path, pos, vel, np.full(n, 2e-4), np.arange(1, n + 1), dtype=np.float64, big_endian=False,
                   header64=False, compress=False, mode="ascii")
    text = path.read_text()
    block = text.split('Name="Velocity"', 1)[1].split(">", 1)[1].split("</DataArray>", 1)[0]
    toks = np.array(block.split("<", 1)[0].split()).reshape(n, 3)[n_wall:]  # the values, not the InformationKey
    digits = max(len(Decimal(t).as_tuple().digits) for t in toks.ravel() if float(t) != 0)
    want = np.vectorize(lambda t: float(Decimal(1).scaleb(Decimal(t).adjusted() - digits + 1)))(toks)
    (s,) = list(iter_frames(str(path), box=[(0, 0.01)] * 3))
    np.testing.assert_array_equal(s.attrs["velocity_quantum"][n_wall:], want)


@pytest.mark.parametrize("compressor", ["LZMA", "LZ4", "ZLib"])
@pytest.mark.parametrize("mode", ["Appended", "AppendedRaw", "Binary"])
def test_every_compressor_of_vtk_s_xml_writers_reads(tmp_path, compressor, mode):
    """vtkXMLWriter offers zlib, LZ4 and LZMA (SetCompressorTypeTo...; ParaView's writers too): LZ4 and LZMA
    were refused. Blocks of 4 KiB make many blocks and a short last one (the header's last-block size),
    in raw appended data and in inline base64; the values are those written, bit for bit."""
    import vtk

    rng = np.random.default_rng(8)
    n = 3000
    pos, vel, r = rng.uniform(0.001, 0.009, (n, 3)), rng.normal(0, 0.1, (n, 3)), rng.uniform(1e-4, 2e-4, n)
    w = vtk.vtkXMLPolyDataWriter()
    getattr(w, f"SetCompressorTypeTo{compressor}")()
    getattr(w, f"SetDataModeTo{mode.replace('Raw', '')}")()
    if mode == "AppendedRaw":
        w.EncodeAppendedDataOff()
    w.SetBlockSize(4096)
    path = tmp_path / "p.vtp"
    _write_points(vtk.vtkPolyData(), w, path, pos, (("v", vel), ("radius", r), ("id", np.arange(1, n + 1))))
    assert f'compressor="vtk{compressor}DataCompressor"'.encode() in path.read_bytes()[:400]
    (s,) = iter_frames(str(path), box=[(0, 0.01)] * 3)
    np.testing.assert_array_equal(s.positions, pos)
    np.testing.assert_array_equal(s.velocities, vel)
    np.testing.assert_array_equal(s.diameters, 2 * r)
    np.testing.assert_array_equal(s.ids, np.arange(1, n + 1))


def test_a_damaged_lzma_or_lz4_block_is_named(tmp_path):
    """A damaged block of either codec is one line naming the array, as a damaged zlib block is."""
    import vtk

    rng = np.random.default_rng(9)
    n = 500
    pos = rng.uniform(0.001, 0.009, (n, 3))
    for comp in ("LZMA", "LZ4"):
        w = vtk.vtkXMLPolyDataWriter()
        getattr(w, f"SetCompressorTypeTo{comp}")()
        w.SetDataModeToAppended()
        w.EncodeAppendedDataOff()
        path = tmp_path / f"{comp}.vtp"
        _write_points(vtk.vtkPolyData(), w, path, pos, (("v", rng.normal(0, 0.1, (n, 3))), ("radius", np.full(n, 1e-4))))
        raw = bytearray(path.read_bytes())
        start = raw.index(b"<AppendedData encoding=\"raw\">\n   _") + 40
        raw[start + 40: start + 60] = b"\x00" * 20  # inside the first array's compressed data
        path.write_bytes(bytes(raw))
        with pytest.raises(NeqdiagError, match=rf"{comp}\.vtp: DataArray .*: data block at offset 0 is truncated or "
                                               "corrupt"):
            list(iter_frames(str(path), box=[(0, 0.01)] * 3))


def test_lz4_without_the_lz4_package_says_what_to_install(tmp_path, monkeypatch):
    """The standard library has no LZ4: without the lz4 package such a file is one line saying so."""
    import sys

    import vtk

    w = vtk.vtkXMLPolyDataWriter()
    w.SetCompressorTypeToLZ4()
    path = tmp_path / "p.vtp"
    _write_points(vtk.vtkPolyData(), w, path, np.full((4, 3), 0.005), (("v", np.zeros((4, 3))),
                                                                        ("radius", np.full(4, 1e-4))))
    monkeypatch.setitem(sys.modules, "lz4", None)  # import lz4 then raises ImportError
    monkeypatch.setitem(sys.modules, "lz4.block", None)
    with pytest.raises(NeqdiagError, match=r"p\.vtp: DataArray .*: LZ4 needs the lz4 package \(pip install lz4\)"):
        list(iter_frames(str(path), box=[(0, 0.01)] * 3))


def test_a_velocity_under_another_name_is_named_in_the_refusal(tmp_path):
    """Yade's VTKExporter writes the velocity as it is asked to name it (its docs' 'particleVelocity'): refused
    with the arrays listed and no way out; the message now names --columns velocity=NAME, which reads it."""
    from neqdiag.io.columns import parse_mapping

    rng = np.random.default_rng(7)
    n = 10
    arr = lambda name, values, k=1: (f'<DataArray type="Float64" Name="{name}" NumberOfComponents="{k}" '  # noqa: E731
                                     f'format="ascii">' + " ".join(f"{v:.6g}" for v in values.ravel()) + "</DataArray>")
    vel = rng.normal(0, 0.1, (n, 3))
    doc = ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian"><PolyData>'
           f'<Piece NumberOfPoints="{n}"><Points>{arr("Points", rng.uniform(0.001, 0.009, (n, 3)), 3)}</Points>'
           f'<PointData>{arr("radius", np.full(n, 2e-4))}{arr("particleVelocity", vel, 3)}</PointData></Piece>'
           '</PolyData></VTKFile>\n')
    p = tmp_path / "yade-0000.vtp"
    p.write_text(doc)
    box = [(0, 0.01)] * 3
    with pytest.raises(NeqdiagError, match=r"no velocity point data .*the file has: radius particleVelocity \(name "
                                           r"the velocity array with --columns velocity=NAME"):
        list(iter_frames(str(p), box=box))
    (s,) = list(iter_frames(str(p), box=box, columns=parse_mapping("velocity=particleVelocity")))
    np.testing.assert_allclose(s.velocities, vel, rtol=1e-5)
