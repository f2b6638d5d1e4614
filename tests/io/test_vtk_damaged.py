"""Damaged VTK XML (.vtp, .pvd) and legacy (.vtk) files: one clear line each, never a traceback, never a frame
silently lost or wrong (the fuzzing review of the VTK readers). The small files are written here, by hand, so
that each damage is exactly the one named."""

import base64
import os
import re
import warnings

import numpy as np
import pytest

from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.vtk import PvdReader

BOX = [(0, 0.01)] * 3
BOX_ARGS = ["--box", "0", "0.01", "0", "0.01", "0", "0.01"]


def _particles(n, first_id=1, seed=0):
    rng = np.random.default_rng(seed)
    return {"Points": rng.uniform(0.001, 0.009, (n, 3)), "v": rng.normal(0, 0.1, (n, 3)),
            "radius": np.full(n, 2e-4), "id": np.arange(first_id, first_id + n, dtype=np.int64)}


_VTK_TYPE = {"f8": "Float64", "i8": "Int64", "f4": "Float32", "i4": "Int32"}


def _vtp(path, arrays, *, npoints=None, mode="ascii", attrs=None, text=None):
    """Write a one-piece PolyData file: ``arrays`` name -> values ('Points' first among them), in ``mode``
    ascii, binary (inline base64) or appended (raw) / appended-base64, little-endian, UInt32 headers.
    ``npoints`` the declared NumberOfPoints (default: the points'); ``attrs`` extra DataArray attributes by name
    (strings replacing the computed ones); ``text`` replaces the ASCII text of the named arrays."""
    attrs, text = attrs or {}, text or {}
    n = len(arrays["Points"]) if npoints is None else npoints
    appended, parts = b"", {}
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        nc = 1 if a.ndim == 1 else a.shape[1]
        at = {"type": _VTK_TYPE[a.dtype.str[1:]], "Name": name, "NumberOfComponents": str(nc)}
        block = np.uint32(a.nbytes).tobytes() + a.astype(a.dtype.newbyteorder("<")).tobytes()
        if mode == "ascii":
            at["format"] = "ascii"
            body = text.get(name, " ".join(repr(x) for x in a.ravel().tolist()))
        elif mode == "binary":
            at["format"], body = "binary", base64.b64encode(block).decode()
        else:
            at["format"], at["offset"] = "appended", str(len(appended))
            appended += block if mode == "appended" else base64.b64encode(block)
            body = None
        at.update(attrs.get(name, {}))
        head = "<DataArray " + " ".join(f'{k}="{v}"' for k, v in at.items())
        parts[name] = head + ("/>" if body is None else f">{body}</DataArray>")
    point_data = "".join(v for k, v in parts.items() if k != "Points")
    doc = ('<?xml version="1.0"?>\n<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian" '
           f'header_type="UInt32">\n<PolyData>\n<Piece NumberOfPoints="{n}">\n<PointData>{point_data}</PointData>\n'
           f'<Points>{parts["Points"]}</Points>\n</Piece>\n</PolyData>\n')
    data = doc.encode()
    if mode.startswith("appended"):
        enc = "raw" if mode == "appended" else "base64"
        data += f'<AppendedData encoding="{enc}">\n_'.encode() + appended + b"\n</AppendedData>\n"
    path.write_bytes(data + b"</VTKFile>\n")
    return str(path)


def _one_line_error(capsys, argv):
    """Run the CLI: exit status 2, one stderr line without a traceback; that line."""
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("neqdiag: warning:")]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _analyze_and_info(capsys, tmp_path, path):
    """The one error line of `neqdiag analyze PATH` and of `neqdiag info PATH`, each also refusing."""
    out, summary = tmp_path / "o.nc", tmp_path / "o.json"
    a = _one_line_error(capsys, ["analyze", path, "--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(out),
                                 "--summary", str(summary), *BOX_ARGS, "--periodic", "xyz"])
    assert not out.exists() and not summary.exists() and not os.path.exists(str(out) + ".part")
    i = _one_line_error(capsys, ["info", path])
    return a, i


# -- 1. NumberOfPoints="0" with values in the arrays --------------------------------------------------------------

@pytest.mark.parametrize("mode", ["ascii", "binary", "appended", "appended-base64"])
def test_number_of_points_0_with_values_in_the_arrays_is_refused(tmp_path, capsys, mode):
    """It was read as an empty frame (before the first insertion), exit 0: the 20 particles lost without a word.
    196 or 198 for 197 values were refused already; 0 is a count like them."""
    path = _vtp(tmp_path / "p.vtp", _particles(20), npoints=0, mode=mode)
    with pytest.raises(NeqdiagError, match=r"p.vtp: Points have shape \(20, 3\), expected \(0, 3\) "
                                           r"\(NumberOfPoints=\"0\"\)"):
        list(iter_frames(path, box=BOX))
    a, i = _analyze_and_info(capsys, tmp_path, path)
    assert "NumberOfPoints=\"0\"" in a and "NumberOfPoints=\"0\"" in i
    # the point data alone holding values (no Points array) is refused too
    arrays = _particles(20)
    arrays["Points"] = np.zeros((0, 3))
    path = _vtp(tmp_path / "q.vtp", arrays, npoints=0, mode=mode)
    with pytest.raises(NeqdiagError, match=r"q.vtp: point data 'v' has 20 values for 0 points"):
        list(iter_frames(path, box=BOX))


def test_a_piece_without_particles_is_still_an_empty_frame(tmp_path):
    arrays = {k: v[:0] for k, v in _particles(5).items()}
    (s,) = list(iter_frames(_vtp(tmp_path / "e.vtp", arrays), box=BOX))
    assert s.n_particles == 0


# -- 3. ASCII values and integer attributes that do not read -----------------------------------------------------

ASCII_BAD = [
    ("a word in a Float32 array", "radius", "f4", "abc", r"DataArray 'radius' \(Float32, format=\"ascii\"\): value 4 "
     r"of 10 is 'abc', expected a number"),
    ("nan in an Int64 array", "id", "i8", "nan", r"DataArray 'id' \(Int64, format=\"ascii\"\): value 4 of 10 is "
     r"'nan', expected an integer$"),
    ("1e308 in an Int64 array", "id", "i8", "1e308", r"DataArray 'id' \(Int64, format=\"ascii\"\): value 4 of 10 "
     r"is '1e308', expected an integer$"),
    ("an id beyond 64 bits", "id", "i8", "20000000000000000000", r"DataArray 'id' \(Int64, format=\"ascii\"\): "
     r"value 4 of 10 is '20000000000000000000', expected an integer from -9223372036854775808 to "
     r"9223372036854775807 \(the range of Int64\)"),
    ("an Int32 value beyond 32 bits", "id", "i4", "99999999999", r"DataArray 'id' \(Int32, format=\"ascii\"\): "
     r"value 4 of 10 is '99999999999', expected an integer from -2147483648 to 2147483647 \(the range of Int32\)"),
]


@pytest.mark.parametrize("case,name,dtype,token,message", ASCII_BAD, ids=[c[0] for c in ASCII_BAD])
def test_ascii_value_that_is_not_of_the_array_type(tmp_path, capsys, case, name, dtype, token, message):
    """np.array(text.split(), dtype) failed with a ValueError or OverflowError traceback."""
    arrays = _particles(10)
    arrays[name] = arrays[name].astype(dtype)
    values = " ".join(repr(x) for x in arrays[name].ravel().tolist()).split()
    values[3] = token
    path = _vtp(tmp_path / "a.vtp", arrays, text={name: " ".join(values)})
    with pytest.raises(NeqdiagError, match=r"a.vtp: " + message):
        list(iter_frames(path, box=BOX))
    a, i = _analyze_and_info(capsys, tmp_path, path)
    assert re.search(message, a) and re.search(message, i), (a, i)


def test_base64_data_under_format_ascii(tmp_path):
    arrays = _particles(10)
    b64 = base64.b64encode(np.uint32(80).tobytes() + arrays["radius"].tobytes()).decode()
    path = _vtp(tmp_path / "b.vtp", arrays, text={"radius": b64})
    with pytest.raises(NeqdiagError, match=r"b.vtp: DataArray 'radius' \(Float64, format=\"ascii\"\): value 1 of 1 "
                                           r"is '\w+.*', expected a number \(base64 data\? the DataArray says "
                                           r"format=\"ascii\"\)"):
        list(iter_frames(path, box=BOX))


def test_the_first_bad_value_of_a_long_array_is_named(tmp_path):
    """The bad value is found by bisection (errors may be slow, valid files not): the first of several."""
    arrays = _particles(3000)
    values = " ".join(repr(x) for x in arrays["v"].ravel().tolist()).split()
    values[7001] = values[8500] = "x"
    path = _vtp(tmp_path / "l.vtp", arrays, text={"v": " ".join(values)})
    with pytest.raises(NeqdiagError, match=r"DataArray 'v' \(Float64, format=\"ascii\"\): value 7002 of 9000 is 'x'"):
        list(iter_frames(path, box=BOX))


ATTRIBUTES = [
    ("NumberOfPoints abc", dict(npoints="abc"), r"Piece: NumberOfPoints='abc', expected an integer >= 0"),
    ("NumberOfPoints 1e30", dict(npoints="1e30"), r"Piece: NumberOfPoints='1e30', expected an integer >= 0"),
    ("NumberOfPoints -1", dict(npoints="-1"), r"Piece: NumberOfPoints='-1', expected an integer >= 0"),
    ("NumberOfComponents 0", dict(attrs={"v": {"NumberOfComponents": "0"}}),
     r"DataArray 'v': NumberOfComponents='0', expected an integer from 1 to 2147483647"),
    ("NumberOfComponents x", dict(attrs={"v": {"NumberOfComponents": "x"}}),
     r"DataArray 'v': NumberOfComponents='x', expected an integer from 1 to 2147483647"),
    ("offset abc", dict(mode="appended", attrs={"v": {"offset": "abc"}}),
     r"DataArray 'v': offset='abc', expected an integer >= 0"),
    ("offset past 64 bits", dict(mode="appended", attrs={"v": {"offset": "99999999999999999999999"}}),
     r"DataArray 'v': data block at offset 99999999999999999999999 is truncated or corrupt"),
    ("base64 offset past the end", dict(mode="appended-base64", attrs={"v": {"offset": "123456789"}}),
     r"DataArray 'v': data block at offset 123456789 is truncated or corrupt"),
]


@pytest.mark.parametrize("case,kw,message", ATTRIBUTES, ids=[c[0] for c in ATTRIBUTES])
def test_integer_attributes_that_do_not_read(tmp_path, capsys, case, kw, message):
    """int() on the attribute failed with a ValueError traceback (NumberOfComponents="0": ZeroDivisionError)."""
    path = _vtp(tmp_path / "c.vtp", _particles(10), **kw)
    with pytest.raises(NeqdiagError, match=r"c.vtp: " + message):
        list(iter_frames(path, box=BOX))
    a, i = _analyze_and_info(capsys, tmp_path, path)
    assert re.search(message, a) and re.search(message, i), (a, i)


# -- particle ids --------------------------------------------------------------------------------------------------

def test_ids_repeated_or_not_integers_are_refused(tmp_path):
    """A repeated id in a .vtp was analysed (the other readers refuse it); float ids were cast without a check."""
    arrays = _particles(10)
    arrays["id"][7] = arrays["id"][2]
    with pytest.raises(NeqdiagError, match=r"d.vtp: duplicated particle id 3 \(point 2 and point 7 of point data "
                                           r"'id'\)"):
        list(iter_frames(_vtp(tmp_path / "d.vtp", arrays), box=BOX))
    arrays = _particles(10)
    arrays["id"] = arrays["id"].astype(float)
    arrays["id"][4] = np.nan
    with pytest.raises(NeqdiagError, match=r"f.vtp: particle id nan \(point 4 of point data 'id'\) is not an integer"):
        list(iter_frames(_vtp(tmp_path / "f.vtp", arrays), box=BOX))
    arrays["id"][4] = 5.0  # integral float ids still read
    (s,) = list(iter_frames(_vtp(tmp_path / "f.vtp", arrays), box=BOX))
    assert s.ids.dtype == np.int64 and s.ids.tolist() == list(range(1, 11))
    arrays = _particles(10)
    arrays["id"] = arrays["id"] + 2**60  # above 2**53: read as integers, not through float64
    (s,) = list(iter_frames(_vtp(tmp_path / "g.vtp", arrays), box=BOX))
    assert s.ids.tolist() == (np.arange(1, 11) + 2**60).tolist()


# -- 2. .pvd collections -------------------------------------------------------------------------------------------

def _pvd(path, body):
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n' + body + "</VTKFile>\n")
    return str(path)


def test_a_misspelled_dataset_or_one_outside_the_collection_is_refused(tmp_path, capsys):
    """Both were skipped: the collection's frame was lost without a word."""
    _vtp(tmp_path / "a.vtp", _particles(10))
    _vtp(tmp_path / "b.vtp", _particles(10, seed=1))
    bad = _pvd(tmp_path / "m.pvd", '<Collection>\n<DataSt timestep="0" part="0" file="a.vtp"/>\n'
                                   '<DataSet timestep="0.001" part="0" file="b.vtp"/>\n</Collection>\n')
    message = (r"m.pvd, line 4: element <DataSt> \(file 'a.vtp'\) is not a DataSet entry \(expected <DataSet "
               r"timestep=... file=...> in the <Collection>\): a misspelled <DataSet>\? Its file would be left out")
    with pytest.raises(NeqdiagError, match=message):
        PvdReader(bad)
    a, i = _analyze_and_info(capsys, tmp_path, bad)
    assert re.search(message, a) and re.search(message, i)
    outside = _pvd(tmp_path / "o.pvd", '<DataSet timestep="0" part="0" file="a.vtp"/>\n<Collection>\n'
                                       '<DataSet timestep="0.001" part="0" file="b.vtp"/>\n</Collection>\n')
    with pytest.raises(NeqdiagError, match=r"o.pvd, line 3: a DataSet \(file 'a.vtp'\) outside the <Collection> "
                                           r"\(in <VTKFile>\)"):
        PvdReader(outside)
    # an element that names no file loses nothing: skipped, with a warning naming it and its line
    odd = _pvd(tmp_path / "w.pvd", '<Collection>\n<Note text="hi"/>\n<DataSet timestep="0" file="a.vtp"/>\n'
                                   '</Collection>\n')
    with pytest.warns(UserWarning, match=r"w.pvd, line 4: element <Note> is not part of a .pvd collection"):
        assert len(PvdReader(odd).index()) == 1


def test_the_parts_of_one_timestep_are_one_frame(tmp_path, capsys):
    """Two DataSets with one timestep and parts 0 and 1 were two frames; ParaView reads them as the parts (blocks)
    of one time step: one frame with the particles of both."""
    a, b = _particles(12), _particles(9, first_id=13, seed=1)
    _vtp(tmp_path / "a0.vtp", a)
    _vtp(tmp_path / "a1.vtp", b)
    _vtp(tmp_path / "c.vtp", _particles(15, seed=2))
    pvd = _pvd(tmp_path / "p.pvd", '<Collection>\n<DataSet timestep="0" part="0" file="a0.vtp"/>\n'
                                   '<DataSet timestep="0" part="1" file="a1.vtp"/>\n'
                                   '<DataSet timestep="0.5" part="0" file="c.vtp"/>\n</Collection>\n')
    assert [i.time for i in PvdReader(pvd).index()] == [0.0, 0.5]
    first, second = list(iter_frames(pvd, box=BOX))
    assert first.n_particles == 21 and second.n_particles == 15 and first.time == 0.0 and second.time == 0.5
    np.testing.assert_array_equal(first.ids, np.arange(1, 22))
    np.testing.assert_array_equal(first.positions, np.concatenate([a["Points"], b["Points"]]))
    np.testing.assert_array_equal(first.velocities, np.concatenate([a["v"], b["v"]]))
    out = tmp_path / "o.nc"
    assert main(["analyze", pvd, "--cells", "2", "2", "2", "--restitution", "0.9", "-o", str(out), "--summary",
                 str(tmp_path / "o.json"), *BOX_ARGS]) == 0
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert ds.sizes["frame"] == 2 and int(ds["count"].isel(frame=0).sum()) == 21
    # the parts' ids must not repeat: the same particles twice are no parts of one time step
    _vtp(tmp_path / "a1.vtp", _particles(9, first_id=5, seed=1))
    with pytest.raises(NeqdiagError, match=r"p.pvd, frame 0 \(the parts of timestep 0 s, DataSet lines 4, 5\): "
                                           r"duplicated particle id 5 \(point 4 of a0.vtp and point 0 of a1.vtp of "
                                           r"point data 'id'\)"):
        list(iter_frames(pvd, box=BOX))
    # one file as two parts of one time step: its particles would count twice
    twice = _pvd(tmp_path / "t.pvd", '<Collection>\n<DataSet timestep="0" part="0" file="c.vtp"/>\n'
                                     '<DataSet timestep="0" part="1" file="c.vtp"/>\n</Collection>\n')
    with pytest.raises(NeqdiagError, match=r"t.pvd: file c.vtp is listed twice for timestep 0 \(DataSet lines 4 and "
                                           r"5, part 0 and part 1\)"):
        PvdReader(twice)


@pytest.mark.parametrize("entries, said", [
    ('<DataSet timestep="0" file="a.vtp"/>\n<DataSet timestep="0.5" file="a.vtp"/>\n',
     r"line 5 repeats line 4 \(file a.vtp\)"),
    ('<DataSet timestep="0" part="0" file="a.vtp"/>\n<DataSet timestep="0" part="0" file="b.vtp"/>\n',
     r"line 5 repeats line 4 \(timestep 0 s, part 0\)"),
    ('<DataSet timestep="0" file="a.vtp"/>\n<DataSet timestep="0" file="./a.vtp"/>\n',
     r"line 5 repeats line 4 \(file ./a.vtp\)"),
], ids=["one file twice", "one timestep and part twice", "one file and timestep twice"])
def test_a_repeated_entry_warns(tmp_path, entries, said):
    """Each copy was analysed without a word; as for a LAMMPS dump's repeated timestep, it still is, with a
    warning that names the entries."""
    _vtp(tmp_path / "a.vtp", _particles(10))
    _vtp(tmp_path / "b.vtp", _particles(10, seed=1))
    pvd = _pvd(tmp_path / "r.pvd", "<Collection>\n" + entries + "</Collection>\n")
    with pytest.warns(UserWarning, match=r"r.pvd: DataSet entries repeat earlier ones \(" + said + r"\): each copy "
                                         r"is analysed as a frame of its own"):
        frames = list(iter_frames(pvd, box=BOX))
    assert len(frames) == 2


def test_distinct_entries_do_not_warn(tmp_path):
    _vtp(tmp_path / "a.vtp", _particles(10))
    _vtp(tmp_path / "b.vtp", _particles(10, seed=1))
    pvd = _pvd(tmp_path / "ok.pvd", '<Collection>\n<DataSet timestep="0" group="" part="0" file="a.vtp"/>\n'
                                    '<DataSet timestep="0.5" group="" part="0" file="b.vtp"/>\n</Collection>\n')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [f.n_particles for f in iter_frames(pvd, box=BOX)] == [10, 10]


def test_a_dataset_naming_a_directory(tmp_path, capsys):
    """IsADirectoryError traceback from open()."""
    (tmp_path / "adir.vtp").mkdir()
    pvd = _pvd(tmp_path / "d.pvd", '<Collection>\n<DataSet timestep="0" file="adir.vtp"/>\n</Collection>\n')
    message = r"d.pvd: DataSet 0 \(line 4\): file .*adir.vtp: is a directory, expected a .vtp or .vtu file"
    with pytest.raises(NeqdiagError, match=message):
        PvdReader(pvd)
    a, i = _analyze_and_info(capsys, tmp_path, pvd)
    assert re.search(message, a) and re.search(message, i)


# -- 4. legacy VTK: an integer beyond 64 bits ----------------------------------------------------------------------

def _legacy(path, ids_text, id_type="long"):
    p = _particles(4)
    rows = lambda a: "\n".join(" ".join(repr(x) for x in r) for r in np.atleast_2d(a).tolist())  # noqa: E731
    path.write_text("# vtk DataFile Version 5.1\nvtk output\nASCII\nDATASET POLYDATA\n"
                    f"POINTS 4 double\n{rows(p['Points'])}\nPOINT_DATA 4\nFIELD FieldData 3\n"
                    f"v 3 4 double\n{rows(p['v'])}\nradius 1 4 double\n{rows(p['radius'])}\n"
                    f"id 1 4 {id_type}\n{ids_text}\n")
    return str(path)


def test_legacy_integer_beyond_64_bits(tmp_path, capsys):
    """'RuntimeError: generator raised StopIteration': the search for the bad token found none (Python's int()
    reads it)."""
    path = _legacy(tmp_path / "p_1.vtk", "1 2 99999999999999999999 4")
    message = (r"p_1.vtk, line 20: FIELD array 'id' \(line 19\): '99999999999999999999' \(value 3 of 4\) is out of "
               r"the range of long \(-9223372036854775808 to 9223372036854775807\)")
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(path, box=BOX))
    a, i = _analyze_and_info(capsys, tmp_path, path)
    assert re.search(message, a) and re.search(message, i)
    # an unsigned_long above 2**63 is a value of its type (it was refused as an int64): as an id it does not fit
    path = _legacy(tmp_path / "p_2.vtk", "1 2 10000000000000000000 4", "unsigned_long")
    with pytest.raises(NeqdiagError, match=r"p_2.vtk: particle id 10000000000000000000 \(point 2 of point data "
                                           r"'id'\) does not fit a 64-bit signed integer"):
        list(iter_frames(path, box=BOX))
    path = _legacy(tmp_path / "p_3.vtk", "1 2 3 1")  # a repeated id, as in the other readers
    with pytest.raises(NeqdiagError, match=r"p_3.vtk: duplicated particle id 1 \(point 0 and point 3"):
        list(iter_frames(path, box=BOX))


def test_a_repeated_liggghts_step_is_told_once(tmp_path):
    """A LIGGGHTS file listed twice: its step repeats, which the input's repeated-timestep warning tells (as
    for a LAMMPS dump); the collection does not say it again."""
    post = os.path.join(os.path.dirname(__file__), "..", "data", "liggghts", "post")
    f = os.path.abspath(os.path.join(post, "insert_4000.vtp"))
    pvd = _pvd(tmp_path / "l.pvd", f'<Collection>\n<DataSet timestep="0" file="{f}"/>\n'
                                    f'<DataSet timestep="1" file="{f}"/>\n</Collection>\n')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(iter_frames(pvd))
    said = [str(w.message) for w in caught if "repeat" in str(w.message) or "occurs" in str(w.message)]
    assert [s.timestep for s in frames] == [4000, 4000]
    assert len(said) == 1 and said[0].startswith("timestep 4000 occurs twice in the input"), said


@pytest.mark.parametrize("mode", ["ascii", "binary"])
def test_a_vtp_cut_short_says_so(tmp_path, mode):
    """A .vtp cut anywhere after its VTKFile tag (a writer killed) says the file ends inside its XML (it said
    'not a VTK XML file', the answer for a file of another kind); one damaged inside stays 'not a VTK XML file'."""
    path = _vtp(tmp_path / "a.vtp", _particles(40), mode=mode)
    data = open(path, "rb").read()
    start = data.index(b"<VTKFile")
    for j in range(start + len(b"<VTKFile") + 1, len(data) - len(b"</VTKFile>\n"), 53):
        open(path, "wb").write(data[:j])
        with pytest.raises(NeqdiagError, match=r"a\.vtp: the file ends inside its XML \(.*\): cut short\?$"):
            list(iter_frames(path, box=BOX))
    for damaged in (data.replace(b"</PointData>", b"</PointDat>"),  # inside, and on the last line of a file
                    data.replace(b"\n", b" ").replace(b"</VTKFile>", b"</VTKFil>")):  # written on one line
        open(path, "wb").write(damaged)
        with pytest.raises(NeqdiagError, match=r"a\.vtp: not a VTK XML file \(mismatched tag"):
            list(iter_frames(path, box=BOX))
