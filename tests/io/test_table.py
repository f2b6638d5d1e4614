"""Column tables (CSV / whitespace) and NumPy .npz, the formats for the simplest in-house codes."""

import os
import warnings

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.io.columns import parse_mapping

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SORTED = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")
BOX = [(0, 0.01), (0, 0.01), (0, 0.005)]


def _ref():
    return list(iter_frames(SORTED, frames="0:2"))


def _rows(s):
    return np.column_stack([s.ids, s.positions, s.velocities, s.diameters])


def _frames_csv(path, header, frames, lead):
    """A CSV of the frames' rows (id, x y z, vx vy vz, diameter; repr: float64 exactly), each row after
    ``lead(frame)``."""
    with open(path, "w") as fh:
        fh.write(header + "\n")
        for s in frames:
            for r in _rows(s):
                fh.write(lead(s) + ",".join(repr(float(v)) for v in r) + "\n")
    return path


def test_csv_with_frame_column(tmp_path):
    ref = _ref()
    p = _frames_csv(tmp_path / "p.csv", "timestep,id,x,y,z,vx,vy,vz,diameter", ref, lambda s: f"{s.timestep},")
    got = list(iter_frames(str(p), box=BOX, periodic=(True, True, True)))
    assert [g.timestep for g in got] == [4000, 6000]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)  # repr() round-trips float64
        np.testing.assert_array_equal(g.velocities, r.velocities)
        assert g.periodic == (True, True, True)
        assert "velocity_quantum" in g.attrs


def test_whitespace_table_custom_names_and_units(tmp_path):
    (ref, _) = _ref()
    p = tmp_path / "p.txt"
    rows = _rows(ref)
    rows[:, 1:4] *= 100.0  # positions in cm
    rows[:, 4:7] *= 100.0  # velocities in cm/s
    rows[:, 7] *= 50.0  # radius in cm
    np.savetxt(p, rows, header="id px py pz ux uy uz r", fmt="%.17g")
    got = list(iter_frames(str(p), units="cgs", box=BOX,
                           columns={"x": "px", "y": "py", "z": "pz", "vx": "ux", "vy": "uy", "vz": "uz",
                                    "radius": "r"}))
    np.testing.assert_allclose(got[0].positions, ref.positions, rtol=1e-15)
    np.testing.assert_allclose(got[0].diameters, ref.diameters, rtol=1e-15)


def test_table_without_box_warns(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("x,y,z,vx,vy,vz,diameter\n0.001,0.002,0.003,0,0,0,0.001\n0.004,0.005,0.006,1,0,0,0.001\n")
    with pytest.warns(UserWarning, match=r"p.csv: the file carries no box; taking the particles' bounding box"):
        (s,) = list(iter_frames(str(p)))
    np.testing.assert_allclose(s.box, [[0.0005, 0.0045], [0.0015, 0.0055], [0.0025, 0.0065]])


def test_table_missing_column(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("x,y,z,vx,vy,diameter\n0.001,0.002,0.003,0,0,0.001\n")
    with pytest.raises(NeqdiagError) as info:
        list(iter_frames(str(p), box=BOX))
    assert str(info.value) == f"{p}, line 1: missing velocity column(s) vz; the file has: x y z vx vy diameter"


def test_npz_frames(tmp_path):
    ref = _ref()
    p = tmp_path / "p.npz"
    np.savez(p, positions=np.stack([s.positions for s in ref]), velocities=np.stack([s.velocities for s in ref]),
             diameters=ref[0].diameters, box=ref[0].box, periodic=np.array([True, True, True]),
             time=np.array([s.time for s in ref]), timestep=np.array([s.timestep for s in ref]))
    got = list(iter_frames(str(p)))
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)
        np.testing.assert_array_equal(g.velocities, r.velocities)
        assert g.timestep == r.timestep and g.time == r.time and g.periodic == r.periodic
    assert [g.timestep for g in iter_frames(str(p), frames="1")] == [6000]


def test_npz_missing_array(tmp_path, monkeypatch):
    """Refused with the array named, and the archive closed (its file was left open to the collector)."""
    from neqdiag.io import table

    opened = []
    load = np.load
    monkeypatch.setattr(table.np, "load", lambda *a, **k: opened.append(load(*a, **k)) or opened[-1])
    p = tmp_path / "p.npz"
    np.savez(p, positions=np.zeros((2, 3)), velocities=np.zeros((2, 3)))
    with pytest.raises(NeqdiagError) as info:
        list(iter_frames(str(p)))
    assert str(info.value) == f"{p}: no 'diameters' array; the archive has: positions velocities"
    assert len(opened) == 1 and opened[0].zip is None and opened[0].fid is None  # NpzFile.close() ran


@pytest.mark.parametrize("read_ahead", [False, True])
def test_header_only_table_is_one_clear_error_also_read_ahead(tmp_path, read_ahead):
    """No rows after the header: the reader's own message, also when the reader runs in the read-ahead
    thread and warnings are errors (no numpy 'input contained no data' warning escapes)."""
    import warnings

    from neqdiag.errors import InputError
    from neqdiag.pipeline import analyze

    p = tmp_path / "empty.csv"
    p.write_text("x,y,z,vx,vy,vz,radius\n# a comment\n\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InputError, match="no particle rows after the header"):
            analyze(str(p), cells=(2, 2, 1), restitution=0.9, read_ahead=read_ahead)


_N = 50
_RNG = np.random.default_rng(3)
_POS, _VEL = _RNG.random((_N, 3)) * 0.01, _RNG.normal(0, 0.1, (_N, 3))
_BOX = [[0, 0.01]] * 3


@pytest.mark.parametrize("arrays, message", [
    ({"positions": _POS.astype(str)}, "'positions' holds <U32 values; expected numbers"),
    ({"positions": np.array([_POS, None], dtype=object)}, "'positions' holds Python objects"),
    ({"positions": _POS.T}, r"'positions' has shape \(3, 50\); expected \(N, 3\) or \(frames, N, 3\)"),
    ({"velocities": _VEL[:10]}, r"'velocities' has shape \(10, 3\); with positions of shape \(50, 3\)"),
    ({"box": np.ravel(_BOX)}, r"'box' has shape \(6,\); .* expected \(3, 2\)"),
    ({"positions": np.stack([_POS, _POS]), "velocities": np.stack([_VEL, _VEL]), "time": 0.5},
     r"'time' has shape \(\); with positions of shape \(2, 50, 3\) expected \(2,\)"),
    ({"positions": np.stack([_POS, _POS]), "velocities": np.stack([_VEL, _VEL]), "timestep": [5]},
     r"'timestep' has shape \(1,\)"),
    ({"ids": np.arange(_N) + 0.5}, "'ids' holds float64 values; expected integers"),
    ({"ids": np.arange(2 * _N).reshape(2, _N)}, r"'ids' has shape \(2, 50\)"),
])
def test_npz_arrays_of_the_wrong_kind_or_shape_are_named(tmp_path, arrays, message):
    """Each was a raw IndexError / ufunc error / silent first row before; now the array and what was
    expected of it, exit 2 from the command line."""
    base = {"positions": _POS, "velocities": _VEL, "diameters": 1e-4, "box": _BOX}
    p = tmp_path / "bad.npz"
    np.savez(p, **{**base, **arrays})
    with pytest.raises(NeqdiagError, match=f"bad.npz: {message}"):
        list(iter_frames(str(p)))


@pytest.mark.parametrize("steps, shown", [(np.array([0, 2**64 - 5, 10], np.uint64), 2**64 - 5),
                                           (np.array([0, -7, 10]), -7)])
def test_npz_steps_out_of_range_are_refused_from_the_index(tmp_path, steps, shown):
    """A step beyond 64 bits (or below -1, 'none') in the middle: refused before any frame is read, by info
    too (which reads the first and last frames' steps only and showed '0 to 10')."""
    from neqdiag.io.info import describe

    p = tmp_path / "bad.npz"
    np.savez(p, positions=np.stack([_POS] * 3), velocities=np.stack([_VEL] * 3), diameters=1e-4, box=_BOX,
             timestep=steps)
    message = f"bad.npz, frame 1: timestep {shown} is not a step within 64 bits"
    for read in (lambda: list(iter_frames(str(p))), lambda: describe(str(p))):
        with pytest.raises(NeqdiagError, match=message):
            read()


def test_files_that_are_no_npz_archive(tmp_path):
    text = tmp_path / "t.npz"
    text.write_text("hello")
    with pytest.raises(NeqdiagError, match=r"t.npz: not a NumPy .npz archive \(not a zip file\)"):
        list(iter_frames(str(text)))
    one = tmp_path / "one.npy"
    np.save(one, _POS)
    with pytest.raises(NeqdiagError, match="one.npy: a .npy file holds one array; save an .npz archive"):
        list(iter_frames(str(one), format="npz"))


def _csv(path, ids, pre="", extra=None):
    """A CSV table of the fixed particles above, ids as given (text), an optional leading column."""
    head = ("" if extra is None else extra[0] + ",") + "id,x,y,z,vx,vy,vz,diameter\n"
    rows = [("" if extra is None else f"{extra[1][i]},") + f"{ids[i]}," + ",".join(f"{v:.17g}" for v in (*p, *v))
            + ",1e-4" for i, (p, v) in enumerate(zip(_POS, _VEL))]
    path.write_text(head + pre + "\n".join(rows) + "\n")
    return str(path)


def test_ids_and_steps_are_read_as_integers(tmp_path):
    """Ids above 2^53 (2^60 + i) and 19-digit steps stay distinct: they went through float64, which merged
    the ids into duplicates and two steps into one frame."""
    ids = [2**60 + i for i in range(_N)]
    (s,) = list(iter_frames(_csv(tmp_path / "a.csv", ids), box=_BOX))
    assert s.ids.tolist() == ids
    steps = ["1000000000000000001"] * 20 + ["1000000000000000002"] * 30
    got = list(iter_frames(_csv(tmp_path / "b.csv", range(_N), extra=("timestep", steps)), box=_BOX))
    assert [g.timestep for g in got] == [10**18 + 1, 10**18 + 2] and [g.n_particles for g in got] == [20, 30]
    (s,) = list(iter_frames(_csv(tmp_path / "c.csv", [f"{i}.0" for i in range(_N)]), box=_BOX))
    assert s.ids.tolist() == list(range(_N))  # printed as floats: integers below 2^53 are taken
    with pytest.raises(NeqdiagError, match=r"d.csv, line 2: column id holds 1e\+20, not a 64-bit integer"):
        list(iter_frames(_csv(tmp_path / "d.csv", [f"{10**20 + i}.0" for i in range(_N)]), box=_BOX))


def test_table_errors_name_the_file_line_past_comments(tmp_path):
    """Blank and comment lines before the rows: a repeated id and a NaN are reported on their own line."""
    ids = list(range(_N))
    ids[7] = 3
    path = _csv(tmp_path / "dup.csv", ids, pre="\n# a comment\n")  # rows start on line 4
    with pytest.raises(NeqdiagError, match=r"dup.csv, line 11: duplicated particle id 3 \(also on line 7\)"):
        list(iter_frames(path, box=_BOX))
    text = open(path).read().splitlines()
    text[20] = text[20].replace(text[20].split(",")[4], "nan")  # row 17: file line 21
    open(path, "w").write("\n".join(text) + "\n")
    with pytest.raises(NeqdiagError, match=r"dup.csv, line 21: non-finite value in column vx"):
        list(iter_frames(path, box=_BOX))


def test_rows_of_a_frame_that_are_not_together_are_refused(tmp_path):
    """A frame column 0, 1, 0, 1, ...: every row was its own one-particle frame (2 x 25 frames)."""
    path = _csv(tmp_path / "i.csv", range(_N), extra=("frame", [i % 2 for i in range(_N)]))
    with pytest.raises(NeqdiagError, match=r"i.csv, line 4: the rows of one frame are not together: frame 0 "
                                           r"comes back after others \(50 runs of rows for 2 values\)"):
        list(iter_frames(path, box=_BOX))


def test_npz_box_and_periodic_win_over_the_options_and_say_so(tmp_path):
    p = tmp_path / "own.npz"
    np.savez(p, positions=_POS, velocities=_VEL, diameters=1e-4, box=_BOX, periodic=[True, True, False])
    with pytest.warns(UserWarning) as caught:
        (s,) = list(iter_frames(str(p), box=[[0, 1]] * 3, periodic=(False, False, True)))
    said = " ".join(str(w.message) for w in caught)
    assert "its own 'box': --box is not used" in said and "its own 'periodic': --periodic is not used" in said
    assert s.periodic == (True, True, False) and s.box.tolist() == _BOX


def _write_table(path, header, rows, sep=",", decimal=".", prefix=b"", encoding="utf-8"):
    text = header + "\n" + "".join(sep.join(repr(float(v)).replace(".", decimal) for v in r) + "\n" for r in rows)
    path.write_bytes(prefix + text.encode(encoding))
    return str(path)


def _two_frames_rows(ref):
    """time, x y z, vx vy vz, diameter of each particle of two frames (times 0 and 0.5 s)."""
    return [[0.5 * k, *r[1:]] for k, s in enumerate(ref) for r in _rows(s)]


@pytest.mark.parametrize("name, header, sep, decimal, prefix, columns", [
    # spreadsheets of locales with a decimal comma: ';' between the fields, ',' in the numbers
    ("semicolon decimal comma", "Time;x;y;z;vx;vy;vz;diameter", ";", ",", b"", None),
    ("semicolon", "Time;x;y;z;vx;vy;vz;diameter", ";", ".", b"", None),
    # Excel's "CSV UTF-8": a byte-order mark; units in the names, with a non-ASCII one
    ("utf-8 with BOM, spaced names", "TIME,Position X (m),Position Y (m),Position Z (m),Velocity X (m/s),"
     "Velocity Y (m/s),Velocity Z (m/s),Durchmesser µ (m)", ",", ".", b"\xef\xbb\xbf",
     "x=Position X (m),y=Position Y (m),z=Position Z (m),vx=Velocity X (m/s),vy=Velocity Y (m/s),"
     "vz=Velocity Z (m/s),diameter=Durchmesser µ (m)"),
    # ParaView's "Save Data" quotes its names
    ("quoted names", '"time","Points:0","Points:1","Points:2","Velocity:0","Velocity:1","Velocity:2","d"', ",", ".",
     b"", "x=Points:0,y=Points:1,z=Points:2,vx=Velocity:0,vy=Velocity:1,vz=Velocity:2,diameter=d"),
    # tabs between names with blanks in them
    ("tabs", "Time\tPosition X\tPosition Y\tPosition Z\tvx\tvy\tvz\tdiameter", "\t", ".", b"",
     "x=Position X,y=Position Y,z=Position Z"),
])
def test_tables_as_other_codes_export_them(tmp_path, name, header, sep, decimal, prefix, columns):
    """EDEM- and Rocky-style exports (a 'Time' column, names with units, ';' and decimal commas, a BOM),
    ParaView's quoted names, tabs: each reads as the plain CSV of the same numbers, two frames split at
    the 'Time' column (whose capital T was not seen: the frames were pooled into one)."""
    from neqdiag.io.columns import parse_mapping

    ref = _ref()
    path = _write_table(tmp_path / "t.csv", header, _two_frames_rows(ref), sep, decimal, prefix)
    got = list(iter_frames(path, box=BOX, columns=parse_mapping(columns)))
    assert [g.time for g in got] == [0.0, 0.5] and [g.n_particles for g in got] == [s.n_particles for s in ref]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)  # repr() round-trips float64, ',' or '.'
        np.testing.assert_array_equal(g.velocities, r.velocities)


def test_a_row_with_other_fields_than_the_header_is_refused(tmp_path):
    """Blank-separated names with blanks in them ('Particle ID') shifted every column by one, silently."""
    p = tmp_path / "shift.txt"
    p.write_text("Particle ID x y z vx vy vz diameter\n1 0.001 0.002 0.003 0.1 0.2 0.3 0.0005\n")
    with pytest.raises(NeqdiagError, match=r"shift.txt, line 2: the header names 9 columns but this row has 8 "
                                           "fields: names with blanks in them"):
        list(iter_frames(str(p), box=BOX))


def test_a_repeated_column_name_is_refused(tmp_path):
    p = tmp_path / "dup.csv"
    p.write_text("x,y,z,vx,vy,vz,diameter,x\n0.001,0.002,0.003,0.1,0.2,0.3,0.0005,0.004\n")
    with pytest.raises(NeqdiagError, match=r"dup.csv, line 1: the header names the column 'x' twice"):
        list(iter_frames(str(p), box=BOX))


def test_a_step_and_a_time_column_give_steps_and_times(tmp_path):
    """timestep splits the frames and time gives their times (it was dropped: --time-range then said the
    table has no time column)."""
    p = _frames_csv(tmp_path / "st.csv", "timestep,time,id,x,y,z,vx,vy,vz,diameter", _ref(),
                    lambda s: f"{s.timestep},{s.timestep * 1e-6!r},")
    got = list(iter_frames(str(p), box=BOX, time_range="0.005:1"))
    assert [(g.timestep, g.time) for g in got] == [(6000, 6000 * 1e-6)]


def test_a_time_like_column_that_is_not_used_is_said(tmp_path):
    p = tmp_path / "ts.csv"
    p.write_text("Time_s,x,y,z,vx,vy,vz,diameter\n0.5,0.001,0.002,0.003,0.1,0.2,0.3,0.0005\n")
    with pytest.warns(UserWarning, match=r"the column 'Time_s' is not used to split the rows into frames \(read "
                                         r"as one frame\); to split them: --columns time='Time_s'"):
        list(iter_frames(str(p), box=BOX))


def test_units_in_the_column_names_are_read(tmp_path):
    """Exports name their units ('Position X (mm)', 'Velocity X [mm/s]', 'Time (ms)'): those columns are
    converted by them (they were taken in --units, SI: positions 1000x too large, velocities beside them in
    another unit, silently); 'Time (s)' splits the frames (it was left unused); a unit of the wrong kind is
    refused. The same numbers written in SI give the same snapshots to 2 ulp (rtol 4.5e-16): 1e3 v rounds
    once when written, x 1e-3 once more when read, and 1e-3 itself is not exact (1e-17 relative)."""
    ref = _ref()
    rows = _two_frames_rows(ref)
    si = _write_table(tmp_path / "si.csv", "time,x,y,z,vx,vy,vz,diameter", rows)
    mm = [[1e3 * r[0], *(1e3 * v for v in r[1:])] for r in rows]  # ms, mm, mm/s, mm
    named = "Time (ms),Position X (mm),Position Y (mm),Position Z (mm),Velocity X [mm/s],Velocity Y [mm/s]," \
            "Velocity Z [mm/s],Diameter (mm)"
    path = _write_table(tmp_path / "mm.csv", named, mm)
    cols = parse_mapping("x=Position X (mm),y=Position Y (mm),z=Position Z (mm),vx=Velocity X [mm/s],"
                         "vy=Velocity Y [mm/s],vz=Velocity Z [mm/s],diameter=Diameter (mm)")
    got, want = list(iter_frames(path, box=BOX, columns=cols)), list(iter_frames(si, box=BOX))
    assert [g.time for g in got] == pytest.approx([w.time for w in want], rel=1e-15) and len(got) == 2
    for g, w in zip(got, want):
        for a in ("positions", "velocities", "diameters"):
            np.testing.assert_allclose(getattr(g, a), getattr(w, a), rtol=4.5e-16, atol=0, err_msg=a)
    bad = _write_table(tmp_path / "bad.csv", "x (m/s),y,z,vx,vy,vz,diameter", [r[1:] for r in rows[:3]])
    with pytest.raises(NeqdiagError, match=r"bad.csv, line 1: the column 'x \(m/s\)' is read as x, a length, but "
                                           r"its name gives the unit 'm/s'"):
        list(iter_frames(bad, box=BOX, columns={"x": "x (m/s)"}))


@pytest.mark.parametrize("top", [
    "# exported by mycode v1\n# units: SI\nid x y z vx vy vz diameter\n",  # comments above a plain header
    "# exported by mycode v1\n# id x y z vx vy vz diameter\n",  # np.savetxt(header="...\\n...")
    "# id x y z vx vy vz diameter\n# a note\n",  # the names, then a note (the names have the row's width)
])
def test_comment_lines_above_the_header(tmp_path, top):
    """The first '#' line was taken for the header ('no position columns'; the file has: exported by ...)."""
    p = tmp_path / "c.txt"
    p.write_text(top + "1 0.001 0.002 0.003 0.1 0.2 0.3 0.0005\n2 0.004 0.005 0.001 -0.1 0.0 0.2 0.0005\n")
    (s,) = iter_frames(str(p), box=BOX)
    np.testing.assert_array_equal(s.ids, [1, 2])
    np.testing.assert_array_equal(s.positions[1], [0.004, 0.005, 0.001])
    assert s.attrs["columns"] == "id x y z vx vy vz diameter"


def test_an_empty_field_in_a_column_not_used_keeps_the_precision_sample_in_place(tmp_path):
    """'1,,0.002,...': the sample of printed tokens dropped the empty field, so vz took the diameter
    column's format (a theta floor of 2.8e-10 instead of 2.8e-20 for %.9g velocities)."""
    rng = np.random.default_rng(2)
    rows = "".join(f"{i},,{x:.9g},{y:.9g},{z:.9g},{vx:.9g},{vy:.9g},{vz:.9g},0.0005\n"
                   for i, (x, y, z, vx, vy, vz) in enumerate(np.c_[rng.uniform(0, 0.005, (50, 3)),
                                                                  rng.normal(0, 10.0 ** rng.integers(-4, 0, (50, 3)))],
                                                             start=1))
    empty, filled = tmp_path / "e.csv", tmp_path / "f.csv"
    empty.write_text("id,label,x,y,z,vx,vy,vz,diameter\n" + rows)
    filled.write_text("id,label,x,y,z,vx,vy,vz,diameter\n" + rows.replace(",,", ",7,"))
    a, b = (next(iter_frames(str(p), box=BOX)) for p in (empty, filled))
    assert a.attrs["printed_precision"] == b.attrs["printed_precision"] == {"vx": "%.9g", "vy": "%.9g", "vz": "%.9g"}
    np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])


@pytest.mark.parametrize("text, message", [
    ("x,y,z,vx,vy,vz,diameter\n# c\n0.001,0.002,0.003,0.1,0.2,0.3,0.0005\n\n0.001,0.002,,0.1,0.2,0.3,0.0005\n",
     r"m.csv, line 5: column 3 \(z\) holds '', not a number"),
    ("x y z vx vy vz diameter\n0.001 0.002 0.003 0.1 0.2 0.3 0.0005\n0.001 0.002 abc 0.1 0.2 0.3 0.0005\n",
     r"m.csv, line 3: column 3 \(z\) holds 'abc', not a number"),
])
def test_a_value_that_is_not_a_number_names_its_file_line(tmp_path, text, message):
    """loadtxt's 'at row 1, column 3' (a row among the data rows, from 0) was passed on as it was."""
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(str(p), box=BOX))


@pytest.mark.parametrize("text", [
    "# x,y,z,vx,vy,vz,diameter\n# m,m,m,m/s,m/s,m/s,m\n" + "0.001,0.002,0.003,0.1,0.2,0.3,0.0005\n" * 2,
    "x,y,z,vx,vy,vz,diameter\n" + "0.001,0.002,0.003,0.1,0.2,0.3,0.0005,\n" * 2,  # rows end with a comma
    "x\ty\tz\tvx\tvy\tvz\tdiameter\n" + "0.001 0.002 0.003 0.1 0.2 0.3 0.0005\n" * 2,  # tab header, blank rows
    "x\t\ty\t\tz\t\tvx\t\tvy\t\tvz\t\tdiameter\n" + "0.001\t\t0.002\t\t0.003\t\t0.1\t\t0.2\t\t0.3\t\t0.0005\n" * 2,
    "Time,x,y,z,vx,vy,vz,diameter\n0.1,0.001,0.002,0.003,0.1,0.2,0.3,0.0005\n0.2,0.002,0.002,0.003,0.1,0.2,0.3,0.0005\n"
    "0.3,0.003,0.002,0.003,0.1,0.2,0.3,0.0005\n",  # a 'Time' of each particle, not of the frame
])
def test_layouts_that_read_before_still_read_as_one_frame(tmp_path, text):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the per-particle 'Time' is said
        got = list(iter_frames(str(p), box=BOX))
    assert len(got) == 1 and got[0].n_particles == sum(line[:1].isdigit() for line in text.splitlines())


@pytest.mark.parametrize("sep, decimal, top", [
    (" ", ".", ""),                                   # np.savetxt without header=
    (",", ".", ""),                                   # np.savetxt(..., delimiter=",")
    (";", ",", ""),                                   # a spreadsheet of a decimal-comma locale
    ("\t", ".", "#format x_y_z_r_attrs\n# t vx vy vz\n"),  # Yade's export.textExt: a format line, no names
])
def test_a_table_without_header_line_reads_with_columns_by_number(tmp_path, sep, decimal, top):
    """Rows without a line naming the columns (np.savetxt without header=, Yade's text exports): without
    --columns a clear error that says how to name them (it was 'no position columns; the file has:
    0.0025 0.001 ...'); with --columns by number (as for old binary dumps) the two frames read as the named
    CSV of the same numbers, on the files' own line numbers."""
    from neqdiag.io.columns import parse_mapping

    ref = _ref()
    rows = _two_frames_rows(ref)
    text = top + "".join(sep.join(repr(float(v)).replace(".", decimal) for v in r) + "\n" for r in rows)
    path = tmp_path / "t.txt"
    path.write_text(text)
    with pytest.raises(NeqdiagError, match=r"t.txt, line \d: .*name (the|its) columns by number.*--columns x=1,y=2,z=3,"
                                           r"vx=4,vy=5,vz=6,radius=7"):
        list(iter_frames(str(path), box=BOX))
    by_number = parse_mapping("time=1,x=2,y=3,z=4,vx=5,vy=6,vz=7,diameter=8")
    got = list(iter_frames(str(path), box=BOX, columns=by_number))
    assert [g.time for g in got] == [0.0, 0.5] and [g.n_particles for g in got] == [s.n_particles for s in ref]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)
        np.testing.assert_array_equal(g.velocities, r.velocities)
        np.testing.assert_array_equal(g.diameters, r.diameters)
    # a bad value is named by its own line of the file (the first row is line 1 without a header)
    lines = text.splitlines(keepends=True)
    k = len(top.splitlines()) + 3
    lines[k - 1] = lines[k - 1].replace(repr(float(rows[2][3])).replace(".", decimal), "abc", 1)
    path.write_text("".join(lines))
    with pytest.raises(NeqdiagError, match=rf"line {k}: column 4 \(z\) holds 'abc'"):
        list(iter_frames(str(path), box=BOX, columns=by_number))
    # a column number past the rows' width: the numbers it has
    with pytest.raises(NeqdiagError, match="--columns diameter=9: the file has no column '9'; it has: 1 2 3 4 5 6 7 8"):
        list(iter_frames(str(path), box=BOX, columns={**by_number, "diameter": 9}))


def test_columns_by_number_on_a_table_with_names_is_refused_naming_them(tmp_path):
    path = _write_table(tmp_path / "t.csv", "x,y,z,vx,vy,vz,diameter", [[0.001] * 6 + [1e-4]])
    with pytest.raises(NeqdiagError, match="--columns x=1: the file has no column '1'; it has: x y z"):
        list(iter_frames(path, box=BOX, columns={"x": 1, "y": 2, "z": 3}))


@pytest.mark.parametrize("edit, fields", [
    (lambda r: r.replace(",", ",0.001,", 1), 8),  # a value written twice: every later column shifted
    (lambda r: r + ",0.5", 8),                    # a field too many at the end: loadtxt dropped it
    (lambda r: r.rsplit(",", 1)[0], 6),           # a field missing
])
def test_a_later_row_with_another_field_count_is_refused(tmp_path, edit, fields):
    """Only the first row's fields were counted: a row further down with one field more was read with
    its columns shifted (a velocity taken for the diameter: eps_s 266305), exit 0 without a word."""
    rows = [[0.001 * (k % 7 + 1), 0.002, 0.003, 0.1, -0.1, 0.05, 1e-4] for k in range(12)]
    path = tmp_path / "t.csv"
    _write_table(path, "x,y,z,vx,vy,vz,diameter", rows)
    lines = path.read_text().splitlines()
    lines[8] = edit(lines[8])  # file line 9
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(NeqdiagError, match=rf"t.csv, line 9: the header names 7 columns but this row has "
                                           rf"{fields} fields$"):
        list(iter_frames(str(path), box=BOX))
    lines[8] = lines[8] + " # a comment, with separators, is no field"
    lines[7] = lines[7] + ","  # a separator at the end of a row makes no field
    path.write_text("\n".join(lines[:8] + lines[9:]) + "\n")
    assert len(next(iter_frames(str(path), box=BOX)).positions) == 11


def test_a_byte_beyond_ascii_in_the_rows_is_named_by_its_line(tmp_path):
    path = tmp_path / "t.txt"
    path.write_bytes(b"x y z vx vy vz diameter\n" + b"0.001 0.002 0.003 0.1 -0.1 0.05 1e-4\n" * 3 +
                     b"0.001 0.0\xff2 0.003 0.1 -0.1 0.05 1e-4\n")
    with pytest.raises(NeqdiagError, match=r"t.txt, line 5: byte 0xff in a row of numbers"):
        list(iter_frames(str(path), box=BOX))


def test_damaged_npz_archives_and_their_content_are_one_line_errors(tmp_path):
    """A cut archive or a bad CRC were BadZipFile tracebacks; a unit style the archive names was an error
    without the file; repeated ids were accepted (every other format refuses them)."""
    rng = np.random.default_rng(0)
    arrays = dict(positions=rng.uniform(0, 0.01, (20, 3)), velocities=rng.normal(0, 0.1, (20, 3)),
                  diameters=np.full(20, 1e-3), box=np.array(_BOX), ids=np.arange(20))
    good = tmp_path / "good.npz"
    np.savez(good, **arrays)
    raw = good.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(NeqdiagError, match=r"cut.npz: not a NumPy .npz archive, or a damaged one \("):
        list(iter_frames(str(cut)))
    crc = tmp_path / "crc.npz"
    k = raw.index(b"positions.npy") + 200  # inside the stored member's data (np.savez does not compress)
    crc.write_bytes(raw[:k] + bytes([raw[k] ^ 0xFF]) + raw[k + 1:])
    with pytest.raises(NeqdiagError, match=r"crc.npz: 'positions': damaged archive member \(Bad CRC-32"):
        list(iter_frames(str(crc)))
    np.savez(tmp_path / "units.npz", units=np.array("foo"), **arrays)
    with pytest.raises(NeqdiagError, match=r"units.npz: its 'units' array: unknown unit style 'foo'"):
        list(iter_frames(str(tmp_path / "units.npz")))
    np.savez(tmp_path / "dup.npz", **{**arrays, "ids": np.r_[np.arange(19), 3]})
    with pytest.raises(NeqdiagError, match=r"dup.npz, frame 0: duplicated particle id 3 \(particles 3 and 19 "):
        list(iter_frames(str(tmp_path / "dup.npz")))
    assert len(next(iter_frames(str(good))).positions) == 20


def test_quoted_numbers_read_as_numbers(tmp_path):
    """csv.writer(quoting=csv.QUOTE_ALL) quotes every field: 'column 1 (x) holds '"0.001"', not a number'."""
    import csv

    ref = _ref()
    path = tmp_path / "q.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, quoting=csv.QUOTE_ALL)
        w.writerow(["time", "x", "y", "z", "vx", "vy", "vz", "diameter"])
        w.writerows([[repr(float(v)) for v in r] for r in _two_frames_rows(ref)])
    got = list(iter_frames(str(path), box=BOX))
    assert [g.n_particles for g in got] == [s.n_particles for s in ref]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.positions, r.positions)
        np.testing.assert_array_equal(g.velocities, r.velocities)


_LAYOUTS = {  # name: (text, --columns); each read by the C parser's path and the line-by-line one
    "comma": ("id,x,y,z,vx,vy,vz,diameter\n1,0.001,0.002,0.003,0.1,-0.2,3e-1,5e-4\n2,0.004,0.005,0.006,1,2,3,5e-4\n", None),
    "trailing comma, CRLF": ("x,y,z,vx,vy,vz,diameter,\r\n0.001,0.002,0.003,0.1,0.2,0.3,5e-4,\r\n"
                             "0.004,0.005,0.006,1,2,3,5e-4,\r\n", None),
    "blanks after commas": ("x, y, z, vx, vy, vz, diameter\n0.001, 0.002, 0.003, 0.1, 0.2, 0.3, 5e-4\n", None),
    "semicolon, decimal comma": ("x;y;z;vx;vy;vz;diameter\n0,001;0,002;0,003;0,1;0,2;0,3;0,0005\n", None),
    "tabs": ("x\ty\tz\tvx\tvy\tvz\tdiameter\n0.001\t0.002\t0.003\t0.1\t0.2\t0.3\t5e-4\n", None),
    "aligned blanks": ("x  y  z  vx  vy  vz  diameter\n 0.001  0.002  0.003  0.10  0.20  0.30  5e-4\n", None),
    "frames and big ids": ("timestep,id,x,y,z,vx,vy,vz,diameter\n5,9007199254740993,0.001,0.002,0.003,0.1,0.2,0.3,"
                           "5e-4\n6,9007199254740993,0.004,0.005,0.006,1,2,3,5e-4\n", None),
    "headerless": ("0.001 0.002 0.003 0.1 0.2 0.3 5e-4\n0.004 0.005 0.006 1 2 3 5e-4\n",
                   "x=1,y=2,z=3,vx=4,vy=5,vz=6,diameter=7"),
    "no last newline": ("x,y,z,vx,vy,vz,diameter\n0.001,0.002,0.003,0.1,0.2,0.3,5e-4", None),
    # damaged: an empty field, a blank for a separator, two separators at the end, a field too few
    "empty field": ("x,y,z,vx,vy,vz,diameter\n0.1,,0.3,1.5,2.5,3.5,0.01,0.02\n", None),
    "blank for a separator": ("x,y,z,vx,vy,vz,diameter\n0.1,0.2 0.3,1.5,2.5,3.5,0.01\n", None),
    "two at the end": ("x,y,z,vx,vy,vz,diameter\n0.1,0.2,0.3,1.5,2.5,3.5,0.01,,\n", None),
    "decimal commas joined": ("x;y;z;vx;vy;vz;diameter\n0,1;2,25 3,25;1;2;3;0,01\n", None),
}


@pytest.mark.parametrize("name", sorted(_LAYOUTS))
def test_the_c_parser_path_reads_every_table_as_the_line_by_line_path(tmp_path, monkeypatch, name):
    """Rows of numbers go to the C parser with their separators as blanks; the line-by-line path
    (np.loadtxt) is the reference: the same frames, values, ids, velocity formats, or the same error (an
    empty field once vanished as a blank and the row was read with its columns shifted, exit 0)."""
    from neqdiag.io import table

    text, columns = _LAYOUTS[name]
    path = tmp_path / "t.csv"
    path.write_bytes(text.encode())

    def read(fast):
        monkeypatch.setattr(table, "HAVE_FAST_PARSER", fast and table.HAVE_FAST_PARSER)
        try:
            got = list(iter_frames(str(path), box=BOX, columns=parse_mapping(columns)))
        except NeqdiagError as exc:
            return str(exc)
        return [(s.positions.tolist(), s.velocities.tolist(), s.diameters.tolist(), s.timestep,
                 None if s.ids is None else s.ids.tolist(), s.attrs.get("printed_precision")) for s in got]

    fast, slow = read(True), read(False)
    assert fast == slow
    assert isinstance(slow, str) == (name in ("empty field", "blank for a separator", "two at the end",
                                              "decimal commas joined"))


def test_an_index_in_brackets_is_no_unit_and_a_density_mass_follows_the_named_diameter(tmp_path):
    """'c_vel[1]' (LAMMPS-style names) was refused as a velocity 'in the unit 1'; a mass from a density
    beside 'Diameter (mm)' took the diameter in mm (1e9 too large)."""
    rows = [[0.001 * (k + 1), 0.002, 0.003, 0.1, 0.2, 0.3, 2.0, 2500.0] for k in range(4)]
    path = _write_table(tmp_path / "c.csv", "x,y,z,c_vel[1],c_vel[2],c_vel[3],Diameter (mm),density", rows)
    cols = parse_mapping("vx=c_vel[1],vy=c_vel[2],vz=c_vel[3],diameter=Diameter (mm)")
    (s,) = list(iter_frames(path, box=BOX, columns=cols))
    np.testing.assert_array_equal(s.velocities[0], [0.1, 0.2, 0.3])  # no unit: --units (SI)
    np.testing.assert_allclose(s.diameters, 2e-3, rtol=1e-15)
    np.testing.assert_allclose(s.masses, 2500.0 * np.pi * 2e-3**3 / 6, rtol=4e-16)  # kg: 1.05e-5


def test_convert_of_velocities_printed_in_a_named_unit_keeps_their_digits(tmp_path, capsys):
    """'vx (mm/s)' printed '%.3f' was written '%.3f' in m/s by convert (13.345 mm/s as 0.013): the fixed
    decimals belong to the names' unit. The values are written whole now, and the lost resolution said."""
    from neqdiag.cli import main

    rows = [[0.001 * (k + 1), 0.002, 0.003, 13.345, -0.5, 2.0, 1e-3] for k in range(4)]
    text = "x,y,z,vx (mm/s),vy (mm/s),vz (mm/s),diameter\n" + "".join(
        ",".join(f"{v:.3f}" if 3 <= j <= 5 else repr(v) for j, v in enumerate(r)) + "\n" for r in rows)
    (tmp_path / "v.csv").write_text(text)
    cols = "vx=vx (mm/s),vy=vy (mm/s),vz=vz (mm/s)"
    assert main(["convert", str(tmp_path / "v.csv"), "--columns", cols, "--box", "0", "0.01", "0", "0.01", "0",
                 "0.01", "-o", str(tmp_path / "v.dump")]) == 0
    assert "is not kept in a text dump" in capsys.readouterr().err
    (got,) = list(iter_frames(str(tmp_path / "v.dump")))
    np.testing.assert_allclose(got.velocities[0], [0.013345, -0.0005, 0.002], rtol=1e-9)


def test_fortran_double_precision_exponents_read(tmp_path):
    """In-house Fortran codes write 'D' exponents (write(*,'(7D24.16)')): each value was 'not a number'."""
    ref = _ref()[0]
    rows = "".join(" ".join(f"{v:.16E}".replace("E", "D") for v in (*p, *v, d)) + "\n"
                   for p, v, d in zip(ref.positions, ref.velocities, ref.diameters))
    path = tmp_path / "f.dat"
    path.write_text("x y z vx vy vz diameter\n" + rows)
    (got,) = list(iter_frames(str(path), box=BOX))
    np.testing.assert_array_equal(got.positions, np.array([float(f"{v:.16E}") for v in ref.positions.ravel()])
                                  .reshape(-1, 3))  # 17 significant digits: float64 exactly
    np.testing.assert_array_equal(got.positions, ref.positions)


# ---- columns named as other codes name them ------------------------------------------------------------

@pytest.mark.parametrize("header, expected", [
    # EDEM / Rocky exports: a base, a component letter, a unit
    ("ID,Position X (mm),Position Y (mm),Position Z (mm),Velocity X [m/s],Velocity Y [m/s],Velocity Z [m/s],"
     "Velocity Magnitude,Angular Velocity X,Angular Velocity Y,Angular Velocity Z,Diameter",
     {"x": "Position X (mm)", "y": "Position Y (mm)", "z": "Position Z (mm)", "vx": "Velocity X [m/s]",
      "vy": "Velocity Y [m/s]", "vz": "Velocity Z [m/s]", "omegax": "Angular Velocity X",
      "omegay": "Angular Velocity Y", "omegaz": "Angular Velocity Z", "id": "ID", "diameter": "Diameter"}),
    # ParaView's CSV export of a LIGGGHTS VTK file: components from 0
    ("id,radius,v:0,v:1,v:2,Points:0,Points:1,Points:2",
     {"x": "Points:0", "y": "Points:1", "z": "Points:2", "vx": "v:0", "vy": "v:1", "vz": "v:2"}),
    ("ID,X,Y,Z,VX,VY,VZ,RADIUS",
     {"x": "X", "y": "Y", "z": "Z", "vx": "VX", "vy": "VY", "vz": "VZ", "radius": "RADIUS", "id": "ID"}),
    ("id,x,y,z,vel_x,vel_y,vel_z,radius", {"vx": "vel_x", "vy": "vel_y", "vz": "vel_z"}),
    ("x,y,z,vel[1],vel[2],vel[3],Step,radius", {"vx": "vel[1]", "vy": "vel[2]", "vz": "vel[3]", "timestep": "Step"}),
    ("x,y,z,v1,v2,v3,radius", {"vx": "v1", "vy": "v2", "vz": "v3"}),
    ("x,y,z,lin_vel_x,lin_vel_y,lin_vel_z,radius", {"vx": "lin_vel_x", "vy": "lin_vel_y", "vz": "lin_vel_z"}),
    ("Particle Position : X [m],Particle Position : Y [m],Particle Position : Z [m],Particle Velocity : X [m/s],"
     "Particle Velocity : Y [m/s],Particle Velocity : Z [m/s],radius",
     {"x": "Particle Position : X [m]", "y": "Particle Position : Y [m]", "z": "Particle Position : Z [m]",
      "vx": "Particle Velocity : X [m/s]", "vy": "Particle Velocity : Y [m/s]", "vz": "Particle Velocity : Z [m/s]"}),
    # not guessed: u v w and 'd' (a fluid's velocity, a distance), the fluid's velocity beside the
    # particles', two vectors that could both be the velocity, a component given twice, numbers for names,
    # neqdiag's own names (never renamed), a type (often a name: text)
    ("id,x,y,z,u,v,w,d", {}),
    ("X,Y,Z,Vx,Vy,Vz,Fluid Velocity X,Fluid Velocity Y,Fluid Velocity Z,r",
     {"x": "X", "y": "Y", "z": "Z", "vx": "Vx", "vy": "Vy", "vz": "Vz", "radius": "r"}),
    # Chrono DEM-Engine's sphere CSV (DEMDynamicThread::writeCsvAsSpheres)
    ("x,y,z,r,|v|,v_x,v_y,v_z,w_x,w_y,w_z,F_x,F_y,F_z,family",
     {"vx": "v_x", "vy": "v_y", "vz": "v_z", "omegax": "w_x", "omegay": "w_y", "omegaz": "w_z", "radius": "r"}),
    ("x,y,z,vel_x,vel_y,vel_z,Velocity X,Velocity Y,Velocity Z,radius", {}),
    ("X,x (m),Y,Z,vx,vy,vz,radius", {}),
    ("1,2,3,4,5,6,7", {}),
    ("x,y,z,vx,vy,vz,c_vel[1],c_vel[2],c_vel[3],radius,Radius", {}),
    ("x,y,z,vx,vy,vz,radius,Type,Species", {}),
    ("x,y,z,vx,Velocity X,Velocity Y,Velocity Z,radius", {}),  # vx named: the vector not guessed around it
    # a size named already is not overridden by a guessed one; r beside theta is a coordinate (a drum)
    ("x,y,z,vx,vy,vz,diameter,r", {}),
    ("x,y,z,vx,vy,vz,Radius,Diameter", {"radius": "Radius", "diameter": "Diameter"}),  # both: checked to agree
    ("X,Y,Z,r,theta,vx,vy,vz", {"x": "X", "y": "Y", "z": "Z"}),
    ("xs,ys,zs,Position X,Position Y,Position Z,vx,vy,vz,radius", {}),
])
def test_names_other_codes_write_are_recognised(header, expected):
    from neqdiag.io.columns import recognise_columns

    assert recognise_columns(header.split(",")) == expected


def test_an_edem_style_export_reads_in_its_units_with_the_guess_said(tmp_path):
    """'Position X (mm)', 'Velocity X [mm/s]', 'Diameter (mm)' as EDEM exports them: read as x, vx, diameter
    converted from their units (they were refused: 'no position columns'), the mapping said once."""
    (ref, _) = _ref()
    rows = _rows(ref) * np.array([1.0] + [1e3] * 7)  # mm and mm/s
    p = tmp_path / "edem.csv"
    np.savetxt(p, rows, delimiter=",", fmt="%.17g", comments="",
               header="ID,Position X (mm),Position Y (mm),Position Z (mm),Velocity X [mm/s],Velocity Y [mm/s],"
                      "Velocity Z [mm/s],Diameter (mm)")
    with pytest.warns(UserWarning, match=r"edem.csv: reading the columns 'ID' as id, 'Position X \(mm\)' as x, .*"
                                         r"'Diameter \(mm\)' as diameter \(names as other codes write them; "
                                         r"--columns NAME=COLUMN maps them otherwise, and --columns other=COLUMN keeps a "
                                         r"column from being read\)"):
        (got,) = list(iter_frames(str(p), box=BOX))
    # %.17g of x * 1e3 and back / 1e3: two roundings, within 2 ulp of the value
    np.testing.assert_allclose(got.positions, ref.positions, rtol=4.5e-16)
    np.testing.assert_allclose(got.velocities, ref.velocities, rtol=4.5e-16)
    np.testing.assert_allclose(got.diameters, ref.diameters, rtol=4.5e-16)
    np.testing.assert_array_equal(got.ids, ref.ids)


def test_paraview_csv_names_are_read_and_columns_given_win(tmp_path):
    """ParaView's CSV export ("Points:0", "v:0", quoted); a --columns mapping of a quantity overrules the
    guess for it (the velocity from 'U:*' here), the others are still guessed."""
    (ref, _) = _ref()
    r = _rows(ref)
    p = tmp_path / "pv.csv"
    with open(p, "w") as fh:
        fh.write('"id","v:0","v:1","v:2","U:0","U:1","U:2","diameter","Points:0","Points:1","Points:2"\n')
        for row in r:
            vals = [row[0], *row[4:7], *(2 * row[4:7]), row[7], *row[1:4]]
            fh.write(",".join(repr(float(v)) for v in vals) + "\n")
    with pytest.warns(UserWarning, match=r"'v:0' as vx, 'v:1' as vy, 'v:2' as vz, 'Points:0' as x, 'Points:1' as y"):
        (got,) = list(iter_frames(str(p), box=BOX))
    np.testing.assert_array_equal(got.positions, ref.positions)
    np.testing.assert_array_equal(got.velocities, ref.velocities)
    with pytest.warns(UserWarning) as caught:
        (got,) = list(iter_frames(str(p), box=BOX, columns={"vx": "U:0", "vy": "U:1", "vz": "U:2"}))
    said = " ".join(str(w.message) for w in caught)
    assert "'Points:0' as x" in said and "as vx" not in said
    np.testing.assert_array_equal(got.velocities, 2 * ref.velocities)


def test_a_headerless_table_numbered_by_columns_gets_no_guess(tmp_path):
    """Columns named 1..N by --columns numbers: '1 2 3' is no vector to guess (here id, x, y: the positions
    left unmapped are asked for, not taken from the first three columns)."""
    (ref, _) = _ref()
    p = tmp_path / "plain.txt"
    np.savetxt(p, _rows(ref), fmt="%.17g")
    with pytest.raises(NeqdiagError, match=r"plain.txt: no position columns .*the file has: 1 2 3 4 vx vy vz diameter"):
        list(iter_frames(str(p), box=BOX, columns=parse_mapping("vx=5,vy=6,vz=7,diameter=8")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing guessed, nothing said
        got = list(iter_frames(str(p), box=BOX, columns=parse_mapping("id=1,x=2,y=3,z=4,vx=5,vy=6,vz=7,diameter=8")))
    np.testing.assert_array_equal(got[0].positions, ref.positions)


def test_a_headerless_table_s_column_errors_name_no_line_0(tmp_path):
    """Errors about the columns of a table without a header line said 'line 0' (there is no such line)."""
    p = tmp_path / "h.txt"
    p.write_text("1 2 3 4 5 6 7\n1 2 3 4 5 6 7\n")
    with pytest.raises(NeqdiagError) as err:
        list(iter_frames(str(p), box=BOX, columns=parse_mapping("x=1,y=2,z=3,vx=4,vy=5,vz=9,diameter=7")))
    assert str(err.value).endswith("h.txt: --columns vz=9: the file has no column '9'; it has: 1 2 3 4 5 6 7")


def test_a_density_column_s_unit_in_its_name_gives_the_masses(tmp_path):
    """'Density (g/cm3)' beside 'Diameter (mm)': the masses are rho pi d^3 / 6 with both converted (the
    density's unit was ignored: masses 1000x too small, silently); a density given in a unit of another
    kind is refused."""
    (ref, _) = _ref()
    rows = np.column_stack([_rows(ref)[:, :7], ref.diameters * 1e3, np.full(len(ref.ids), 2.5)])
    p = tmp_path / "rho.csv"
    np.savetxt(p, rows, delimiter=",", fmt="%.17g", comments="",
               header="id,x,y,z,vx,vy,vz,Diameter (mm),Density (g/cm3)")
    with pytest.warns(UserWarning, match="'Diameter \\(mm\\)' as diameter, 'Density \\(g/cm3\\)' as density"):
        (got,) = list(iter_frames(str(p), box=BOX))
    # 2500 kg/m^3 and d in m: a few roundings of float64 products (unit factors 1e-3, 1e3)
    np.testing.assert_allclose(got.masses, 2500.0 * np.pi * ref.diameters**3 / 6.0, rtol=1e-14)
    p.write_text(p.read_text().replace("Density (g/cm3)", "Density (m/s)", 1))
    with pytest.raises(NeqdiagError, match=r"rho.csv, line 1: the column 'Density \(m/s\)' is read as density, a "
                                           r"density, but its name gives the unit 'm/s'"):
        list(iter_frames(str(p), box=BOX))


def test_no_size_is_guessed_beside_a_given_diameter_and_a_guess_can_be_kept_out(tmp_path):
    """'r' beside --diameter was read as the radius ('--diameter is not used'): a drum's radial coordinate
    became the particles' sizes. A given diameter now stops the guess; --columns other=r keeps it out too."""
    (ref, _) = _ref()
    rows = np.column_stack([_rows(ref)[:, :7], np.full(len(ref.ids), 0.02)])
    p = tmp_path / "drum.csv"
    np.savetxt(p, rows, delimiter=",", fmt="%.17g", comments="", header="id,x,y,z,vx,vy,vz,r")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (got,) = list(iter_frames(str(p), box=BOX, diameter=0.001))
    np.testing.assert_array_equal(got.diameters, 0.001)
    with pytest.warns(UserWarning, match="'r' as radius"):
        (got,) = list(iter_frames(str(p), box=BOX))
    np.testing.assert_array_equal(got.diameters, 0.04)
    with pytest.raises(NeqdiagError, match="no 'radius' or 'diameter' column"):
        list(iter_frames(str(p), box=BOX, columns={"other": "r"}))


@pytest.mark.parametrize("unit, factor", [("kg/m³", 1.0), ("g/cm³", 1000.0), ("kg m⁻³", 1.0), ("kg·m⁻³", 1.0)])
def test_units_with_superscript_powers_are_read(unit, factor):
    """'kg/m³' as spreadsheets write it was 'not read' (warned, then taken in --units)."""
    from neqdiag.io.unit_strings import unit_of

    got, dims = unit_of(unit)
    assert dims == (-3, 1, 0) and got == pytest.approx(factor, rel=1e-15)  # one division by 1e-6 for cm³


def test_info_on_a_table_without_sizes_gives_the_particles_extent(tmp_path):
    """info read a file without sizes with a stand-in diameter of 1 (file units), so the box it took from
    the particles was widened by 0.5 m on every side of particles within 0.01 m."""
    from neqdiag.io.info import describe

    (ref, _) = _ref()
    p = tmp_path / "nosize.csv"
    np.savetxt(p, _rows(ref)[:, :7], delimiter=",", fmt="%.17g", comments="", header="id,x,y,z,vx,vy,vz")
    with pytest.warns(UserWarning, match="bounding box"):
        d = describe(str(p))
    assert d["diameters"].startswith("not in the file")
    lo, hi = ref.positions.min(axis=0), ref.positions.max(axis=0)
    # widened by half the stand-in size only: 5e-31 m
    np.testing.assert_allclose(np.array(d["box_m"]), np.column_stack([lo, hi]), rtol=0, atol=1e-30)


def test_a_type_column_of_names_says_what_to_do(tmp_path):
    p = tmp_path / "tn.csv"
    p.write_text("id,x,y,z,vx,vy,vz,type,radius\n1,0.001,0.001,0.001,0,0,0,glass,0.0001\n")
    with pytest.raises(NeqdiagError, match=r"tn.csv, line 2: column 8 \(type\) holds 'glass', not a number; a "
                                           r"table's types are integers: write them so, or keep this column out "
                                           r"\(--columns other=type\)"):
        list(iter_frames(str(p), box=BOX))
    (s,) = list(iter_frames(str(p), box=BOX, columns={"other": "type"}))  # the advice works
    assert s.n_particles == 1


def test_centres_less_than_a_diameter_outside_the_box_are_moved_onto_its_face(tmp_path):
    """As for text dumps, VTK and XYZ (skin drift between neighbour-list rebuilds, in the export of any code):
    a table's or an archive's centre less than a diameter outside a non-periodic face of --box (or of the
    archive's box) is moved onto it, with a warning naming the file (a table was refused, its error naming
    --bounds, not the --box given); two diameters out stays the grid's error, which now names --box too."""
    from neqdiag.pipeline import analyze

    rng = np.random.default_rng(3)
    n, d = 100, 1e-3
    pos = rng.uniform(0.002, 0.018, (n, 3))
    pos[5, 0] = 0.02 + 0.3 * d  # past the x face of the box [0, 0.02]
    vel = rng.normal(0, 0.1, (n, 3))
    box = [(0, 0.02)] * 3
    p = tmp_path / "chrono.csv"
    np.savetxt(p, np.column_stack([pos, vel, np.full(n, d / 2)]), delimiter=",", header="x,y,z,vx,vy,vz,r",
               comments="")
    with pytest.warns(UserWarning, match=r"chrono\.csv: particles less than a diameter outside the box along x .* "
                                         "tables carry no boundary flags: if x is periodic, pass --periodic x"):
        (s,) = list(iter_frames(str(p), box=box))
    assert s.positions[5, 0] == 0.02 and np.array_equal(np.delete(s.positions, 5, 0), np.delete(pos, 5, 0))
    (s,) = list(iter_frames(str(p), box=box, periodic=(True, False, False)))
    assert s.positions[5, 0] == pos[5, 0]  # periodic: the binning wraps it
    a = tmp_path / "a.npz"
    np.savez(a, positions=pos, velocities=vel, diameters=d, box=np.array(box), periodic=[False, False, False])
    with pytest.warns(UserWarning, match=r"a\.npz: particles less than a diameter outside the box along x "
                                         r"\(between neighbour-list rebuilds\) were moved onto its face$"):
        (s,) = list(iter_frames(str(a)))
    assert s.positions[5, 0] == 0.02
    pos[5, 0] = 0.02 + 2 * d
    np.savetxt(p, np.column_stack([pos, vel, np.full(n, d / 2)]), delimiter=",", header="x,y,z,vx,vy,vz,r",
               comments="")
    with pytest.raises(NeqdiagError, match=r"outside the non-periodic x range .* \(--bounds; or, for an input that "
                                           r"holds no box, a --box that does\)"):
        analyze(str(p), cells=(2, 2, 2), restitution=0.9, reader_options={"box": box})


def test_refusals_of_other_codes_exports_say_what_to_do(tmp_path):
    """Exports a probe wrote as other codes do, refused with no way out named: decimal commas in a tab-separated
    table (a decimal-comma locale's "Text (tab-delimited)"), per-type densities beside a 'Type' column that is not
    guessed as the types (--columns names it). Each message now says what to do, and that does it."""
    rows = np.random.default_rng(2).uniform(0.001, 0.009, (6, 3))
    p = tmp_path / "tab.txt"
    p.write_text("x\ty\tz\tvx\tvy\tvz\tradius\n" + "".join(
        "\t".join(f"{v:.4f}".replace(".", ",") for v in (*r, 0.1, 0, 0)) + "\t0,0002\n" for r in rows))
    with pytest.raises(NeqdiagError, match=r"holds '0,\d+', not a number; a decimal comma\? it is read in "
                                           r"';'-separated tables only"):
        list(iter_frames(str(p), box=[(0, 0.01)] * 3))
    q = tmp_path / "typed.csv"
    q.write_text("x,y,z,vx,vy,vz,radius,Type\n" + "".join(
        ",".join(f"{v:.6g}" for v in (*r, 0.1, 0, 0, 0.0002)) + f",{1 + k % 2}\n" for k, r in enumerate(rows)))
    with pytest.raises(NeqdiagError, match=r"per-type densities given but the file has no 'type' column \(name the "
                                           r"file's type column with --columns type=NAME\)"):
        list(iter_frames(str(q), box=[(0, 0.01)] * 3, type_density={1: 2500, 2: 3000}))
    (s,) = list(iter_frames(str(q), box=[(0, 0.01)] * 3, type_density={1: 2500, 2: 3000},
                            columns=parse_mapping("type=Type")))
    np.testing.assert_allclose(s.masses[:2], np.array([2500, 3000]) * (np.pi / 6 * 0.0004 ** 3), rtol=1e-12)


def test_quoted_fields_holding_the_separator(tmp_path):
    """RFC 4180 quotes a field that holds the separator: pandas' text column "glass, coarse", a decimal-comma
    locale's comma-separated export "0,0062". Quotes were stripped before the split, so such a field was two and
    the row refused ("the header names 9 columns but this row has 10 fields": a probe). Both read now."""
    rows = np.random.default_rng(3).uniform(0.001, 0.009, (5, 3))
    p = tmp_path / "text.csv"
    p.write_text('"ID","x","y","z","vx","vy","vz","radius","Type"\n' + "".join(
        f'"{k + 1}",' + ",".join(f'"{v:.6g}"' for v in (*r, 0.1, 0, 0, 0.0005)) + ',"glass, coarse"\n'
        for k, r in enumerate(rows)))
    (s,) = list(iter_frames(str(p), box=[(0, 0.01)] * 3))
    np.testing.assert_allclose(s.positions, np.array([[float(f"{v:.6g}") for v in r] for r in rows]), rtol=0)
    q = tmp_path / "deccomma.csv"
    q.write_text('"x","y","z","vx","vy","vz","radius"\n' + "".join(
        ",".join(f'"{v:.6g}"'.replace(".", ",") for v in (*r, 0.25, 0, 0, 0.0005)) + "\n" for r in rows))
    (t,) = list(iter_frames(str(q), box=[(0, 0.01)] * 3))
    np.testing.assert_array_equal(t.positions, s.positions)
    assert t.velocities[:, 0].tolist() == [0.25] * 5
