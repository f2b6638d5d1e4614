import glob
import gzip
import os
import warnings

import numpy as np
import pytest

import neqdiag as nd
from neqdiag.io import iter_frames, open_dump
from neqdiag.io.lammps import write_lammps_dump

HEADER = """ITEM: TIMESTEP
{step}
ITEM: NUMBER OF ATOMS
{n}
ITEM: BOX BOUNDS pp pp ff
0 0.01
0 0.02
-0.005 0.03
ITEM: ATOMS {cols}
"""


def _write(path, frames, cols="id type x y z vx vy vz radius", rows=None):
    with open(path, "w") as fh:
        for k, r in enumerate(frames):
            fh.write(HEADER.format(step=100 * k, n=len(r), cols=cols))
            for row in r:
                fh.write(" ".join(str(v) for v in row) + "\n")


def _rows(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        out.append([i + 1, 1, *(rng.random(3) * [0.01, 0.02, 0.03]), *rng.normal(size=3), 5e-4])
    return out


def test_reads_frames_columns_any_order(tmp_path):
    """Columns are found by name; extra columns ignored; N may change between frames."""
    p = tmp_path / "a.dump"
    rows = [_rows(5), _rows(7, 1)]
    reordered = [[r[4], r[6], r[0], r[8], r[2], r[3], 42.0, r[5], r[7], r[1]] for r in rows[0]]
    _write(p, [reordered], cols="z vy id radius x y fx vx vz type")
    (s,) = list(iter_frames(p))
    np.testing.assert_allclose(s.positions[:, 2], [r[4] for r in rows[0]])
    np.testing.assert_allclose(s.velocities[:, 1], [r[6] for r in rows[0]])
    np.testing.assert_allclose(s.diameters, 1e-3)
    assert s.periodic == (True, True, False)
    p2 = tmp_path / "b.dump"
    _write(p2, rows)
    frames = list(iter_frames(p2))
    assert [f.n_particles for f in frames] == [5, 7] and [f.timestep for f in frames] == [0, 100]


def test_gzip_same_as_plain(tmp_path):
    p = tmp_path / "a.dump"
    _write(p, [_rows(20)])
    with open(p, "rb") as src, gzip.open(tmp_path / "a.dump.gz", "wb") as dst:
        dst.write(src.read())
    a = next(iter(iter_frames(p)))
    b = next(iter(iter_frames(tmp_path / "a.dump.gz")))
    np.testing.assert_array_equal(a.positions, b.positions)


def test_units_conversion_cgs(tmp_path):
    p = tmp_path / "c.dump"
    _write(p, [[[1, 1, 0.005, 0.01, 0.02, 10.0, 0, 0, 0.05]]])
    s = next(iter(iter_frames(p, units="cgs")))
    np.testing.assert_allclose(s.positions, [[5e-5, 1e-4, 2e-4]])
    np.testing.assert_allclose(s.velocities[0, 0], 0.1)
    np.testing.assert_allclose(s.diameters, 1e-3)


def test_round_trip_writer(tmp_path):
    """Our writer's dump reads back to the same snapshot (9 significant digits)."""
    s = nd.Snapshot(positions=np.random.default_rng(1).random((30, 3)), velocities=np.ones((30, 3)),
                    diameters=1e-3, box=[(0, 1)] * 3, periodic=(True, False, True), timestep=7)
    write_lammps_dump(tmp_path / "w.dump", [s, s])
    frames = list(iter_frames(tmp_path / "w.dump"))
    assert len(frames) == 2 and frames[0].periodic == (True, False, True)
    np.testing.assert_allclose(frames[1].positions, s.positions, rtol=1e-8)


@pytest.mark.parametrize("cols,needle", [
    ("id type x y z vx vy radius", "missing velocity column(s) vz; the file has: id type x y z vx vy radius"),
    ("id type vx vy vz radius", "no position columns"),
    ("id type x y z vx vy vz", "no 'radius' or 'diameter' column"),
])
def test_missing_columns_named(tmp_path, cols, needle):
    p = tmp_path / "m.dump"
    n = len(cols.split())
    _write(p, [[[1.0] * n]], cols=cols)
    with pytest.raises(nd.NeqdiagError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        list(iter_frames(p))


def test_non_numeric_value_names_line(tmp_path):
    p = tmp_path / "t.dump"
    rows = _rows(3)
    rows[1][4] = "abc"
    _write(p, [rows])
    with pytest.raises(nd.NeqdiagError, match=r"t.dump, frame 0, line 11: non-numeric"):
        list(iter_frames(p))


def test_truncated_last_frame_warns(tmp_path):
    p = tmp_path / "tr.dump"
    _write(p, [_rows(4), _rows(4)])
    text = p.read_text().splitlines(keepends=True)
    p.write_text("".join(text[:-2]))
    with pytest.warns(UserWarning, match="frame 1 is truncated"):
        frames = list(iter_frames(p))
    assert len(frames) == 1


def test_triclinic_bounding_box_to_true_box():
    """LAMMPS Howto triclinic: xlo = xlo_bound - min(0, xy, xz, xy+xz), etc.; negative tilts too."""
    from neqdiag.io.box import triclinic_from_bounds

    # true box [0, 1] x [0, 2] x [0, 3] with xy = -0.5, xz = 0.25, yz = -0.75: the bounding box is
    # x in [0 + min(0, -0.5, 0.25, -0.25), 1 + max(...)] = [-0.5, 1.25], y in [-0.75, 2]
    box, tilt = triclinic_from_bounds([[-0.5, 1.25, -0.5], [-0.75, 2.0, 0.25], [0.0, 3.0, -0.75]])
    np.testing.assert_array_equal(box, [[0, 1], [0, 2], [0, 3]])
    np.testing.assert_array_equal(tilt, [-0.5, 0.25, -0.75])


def test_sheared_particle_outside_cell_gets_remap_v_velocity(tmp_path):
    """A particle above the tilted cell (y > ly, not yet re-wrapped) is shifted by -b and its vx by -d(xy)/dt.

    Box lx = ly = lz = 1, xy = 0.2 at t = 0 and 0.3 at t = 0.1: d(xy)/dt = 1. The particle at
    (0.5, 1.1, 0.5) with v = (2, 0, 0) maps to (0.5 - 0.2, 0.1, 0.5) -> x = 0.3, vx = 2 - 1 = 1.
    """
    p = tmp_path / "tri.dump"
    text = ""
    for t, xy in ((0.0, 0.2), (0.1, 0.3)):
        text += (f"ITEM: TIME\n{t}\nITEM: TIMESTEP\n{int(t * 10)}\nITEM: NUMBER OF ATOMS\n2\n"
                 f"ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 {1 + xy} {xy}\n0 1 0\n0 1 0\n"
                 "ITEM: ATOMS id x y z vx vy vz radius\n1 0.5 1.1 0.5 2 0 0 0.01\n2 1.15 0.5 0.5 0 0 0 0.01\n")
    p.write_text(text)
    s0, s1 = list(iter_frames(p))
    np.testing.assert_allclose(s0.positions[0], [0.3, 0.1, 0.5])
    np.testing.assert_allclose(s0.velocities[0], [1.0, 0.0, 0.0])
    # particle 2 at x = 1.15, y = 0.5 lies just beyond the tilted cell along a (which spans x in
    # [0.1, 1.1] at y = 0.5): shifting by -a gives x = 0.15, with no velocity change (a is constant)
    np.testing.assert_allclose(s0.positions[1], [0.15, 0.5, 0.5])
    np.testing.assert_allclose(s0.attrs["tilt_rate"], [1.0, 0.0, 0.0])
    assert s0.attrs["remapped_particles"] == 1
    np.testing.assert_allclose(s1.positions[0], [0.2, 0.1, 0.5])  # shifted by xy = 0.3


def test_sheared_box_without_time_warns_about_velocities(tmp_path):
    p = tmp_path / "tri.dump"
    p.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS xy xz yz pp pp pp\n"
                 "0 1.2 0.2\n0 1 0\n0 1 0\nITEM: ATOMS id x y z vx vy vz radius\n1 0.5 1.1 0.5 2 0 0 0.01\n")
    with pytest.warns(UserWarning, match="without the velocity change of 'remap v'"):
        (s,) = list(iter_frames(p))
    np.testing.assert_allclose(s.positions[0], [0.3, 0.1, 0.5])


def test_not_a_dump(tmp_path):
    p = tmp_path / "x.raw"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(nd.NeqdiagError, match="cannot tell the file format"):
        open_dump(p)
    # named as a LAMMPS binary dump (.bin, which has no signature before LAMMPS 2019): its numbers are refused
    b = tmp_path / "x.bin"
    b.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(nd.NeqdiagError, match=r"x.bin, frame 0: timestep \d+ and atom count \d+ are not those of a "
                                              "LAMMPS binary dump"):
        list(nd.io.iter_frames(str(b)))


def _blocks(path):
    from neqdiag.io._stream import ByteStream
    from neqdiag.io.lammps import scan_index

    frames, _ = scan_index(path)
    with ByteStream(path) as s:
        for f in frames:
            s.seek(f.offset)
            while not s.readline().startswith(b"ITEM: ATOMS"):
                pass
            yield f, s.read_lines(f.natoms)[0]


@pytest.mark.parametrize("fmt", ["%.17g", "%g", "%20.15g", "%.6e"])
def test_fast_parse_equals_numpy_parse(tmp_path, fmt):
    """The C parser path gives bit-identical values to np.loadtxt (exact float parsing)."""
    import io as _io

    from neqdiag.io.lammps_block import _parse_fast

    rng = np.random.default_rng(7)
    table = np.column_stack([np.arange(1, 20001), rng.normal(0, 1, (20000, 3)) * 10.0 ** rng.integers(-12, 3, (20000, 3))])
    buf = _io.BytesIO()
    np.savetxt(buf, table, fmt=["%d"] + [fmt] * 3)
    raw = buf.getvalue()
    use = [3, 0, 1]  # any order, a subset
    ref = np.loadtxt(_io.BytesIO(raw), usecols=use)
    np.testing.assert_array_equal(_parse_fast(raw, 20000, 4, use)[:, use], ref)


@pytest.mark.parametrize("name", ["lammps/dump.shear.lammps", "liggghts/dump.insert.liggghts"])
def test_fast_parse_equals_numpy_parse_on_real_dumps(name):
    import io as _io

    from neqdiag.io.lammps_block import _parse_fast

    for f, raw in _blocks(os.path.join(os.path.dirname(__file__), "..", "data", name)):
        if not f.natoms:
            continue
        ncols = len(raw.split(b"\n", 1)[0].split())
        use = list(range(ncols))
        np.testing.assert_array_equal(_parse_fast(raw, f.natoms, ncols, use)[:, use],
                                      np.loadtxt(_io.BytesIO(raw), usecols=use, ndmin=2))


def test_fast_parse_declines_short_lines():
    from neqdiag.io.lammps_block import _parse_fast

    assert _parse_fast(b"1 2 3\n4 5\n", 2, 3, [0, 1, 2]) is None  # a short line
    assert _parse_fast(b"1 2 3\n4 5 x\n", 2, 3, [0, 1, 2]) is None  # not a number
    assert _parse_fast(b"1 2 3\n4 5 6\n", 2, 3, [2, 0]).tolist() == [[1, 2, 3], [4, 5, 6]]


def test_velocity_quantum_matches_the_printed_last_digit():
    """q = 10^(decimal exponent of the printed value - (digits - 1)), also at decade edges."""
    from decimal import Decimal

    from neqdiag.io.precision import velocity_quantum

    rng = np.random.default_rng(5)
    values = np.concatenate([rng.normal(size=2000) * 10.0 ** rng.integers(-300, 300, 2000),
                             [1e-3, 9.99999e-4, 1.0, 0.999999, 100.0, 99.9999, 1e-300, 1e300]])
    tokens = ["%g" % v for v in values]
    parsed = np.array([float(t) for t in tokens])
    expected = [float(f"1e{Decimal(t).adjusted() - 5}") for t in tokens]
    np.testing.assert_array_equal(velocity_quantum(parsed, ("relative", 6)), expected)


def test_box_bounds_without_flags_of_old_lammps_dumps(tmp_path):
    """Old LAMMPS dumps write 'ITEM: BOX BOUNDS' with no boundary flags: read as a fixed box ('ff ff ff'),
    said once; the numbers are those of the same frame with explicit 'ff ff ff' flags."""
    import warnings

    frame = ("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS{}\n0 1\n0 2\n0 1\n"
             "ITEM: ATOMS id type x y z vx vy vz radius\n1 1 0.1 0.2 0.3 0.5 0 0 0.01\n2 1 0.5 1.5 0.5 1 0 0 0.01\n")
    old, new = tmp_path / "old.dump", tmp_path / "new.dump"
    old.write_text(frame.format(""))
    new.write_text(frame.format(" ff ff ff"))
    with pytest.warns(UserWarning, match="without boundary flags .* taken as non-periodic, 'ff ff ff'"):
        (a,) = list(iter_frames(str(old)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (b,) = list(iter_frames(str(new)))
    assert a.periodic == b.periodic == (False, False, False) and a.attrs["boundary"] == "ff ff ff"
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.box, b.box)


def test_a_last_atom_line_without_a_line_end_that_reads_is_said(tmp_path):
    """LAMMPS ends every line: a dump whose last atom line has none was cut inside it, possibly inside its
    last number (-0.00015 of -0.000153). The frame still reads and was taken without a word; it is said now,
    with the line, on the in-place parse path, the line-by-line one, and a --frames selection alike."""
    src = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_extxyz", "off.dump")
    text = open(src, "rb").read()
    path = tmp_path / "cut.dump"
    path.write_bytes(text[:-1])  # the final newline gone
    for frames in (None, "2:3"):
        with pytest.warns(UserWarning, match=r"cut.dump: frame 2's last atom line \(line 915\) has no line end: "
                                             r"the file may be cut inside its last value"):
            got = list(iter_frames(str(path), frames=frames))
        assert got[-1].timestep == 400
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the whole file: nothing to say
        assert len(list(iter_frames(src))) == 3


def test_the_last_frame_of_a_sheared_dump_read_alone_keeps_its_tilt_rate():
    """A reader starting at the file's last frame (--frames, the last --workers task) found no next frame
    for the tilt rate: the 16 particles LAMMPS had not re-wrapped there kept velocities 0.3 m/s off (u_x,
    theta, I_s_T differed between --workers 1 and 2). The previous frame gives the rate then."""
    path = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_extxyz", "sheared.dump")
    whole = list(iter_frames(path))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 'tilt rate is unknown'
        (last,) = list(iter_frames(path, frames="3:4"))
    assert last.attrs["remapped_particles"] == 16
    np.testing.assert_array_equal(last.velocities, whole[3].velocities)
    np.testing.assert_array_equal(last.attrs["tilt_rate"], whole[3].attrs["tilt_rate"])
    # the same run's dump yaml (its reader keeps its own index of neighbour frames)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        (yaml_last,) = list(iter_frames(path.replace(".dump", ".yaml"), frames="3:4"))
    np.testing.assert_array_equal(yaml_last.velocities, whole[3].velocities)


def test_lj_units_in_a_shrink_wrapped_dump_name_the_file_and_line(tmp_path):
    """The grid over a shrink-wrapped dump's boxes converted them with the dump's 'lj' style before any
    frame was read: the error had no file or line (the reader's own says both)."""
    p = tmp_path / "lj.dump"
    p.write_text("ITEM: UNITS\nlj\nITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp ss\n0 1\n"
                 "0 1\n0 1\nITEM: ATOMS id x y z vx vy vz radius\n1 0.5 0.5 0.5 0 0 0 0.1\n")
    from neqdiag.pipeline import analyze

    with pytest.raises(nd.NeqdiagError, match=r"lj.dump, frame 0, line 2: reduced 'lj' units have no SI meaning"):
        analyze(str(p), cells=(2, 2, 2), restitution=0.9)


def test_a_sheared_run_dumped_one_file_per_step_gets_its_tilt_rates_from_the_neighbouring_files(tmp_path):
    """'dump ... step.*.dump' (one frame per file, LIGGGHTS's usual layout) of a sheared run: each file's
    reader found no other frame for the tilt rate, so every re-wrapped particle kept a velocity 0.3 m/s off
    (the warning blamed a missing time the files have). The files before and after it give the rate now,
    serially and in --workers tasks alike, the same numbers as the one-file dump; a replicate run's files
    (the same steps again) are no neighbours."""
    from neqdiag.pipeline import analyze

    src = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_extxyz", "sheared.dump")
    text = open(src).read()
    parts = ["ITEM: TIME\n" + p for p in text.split("ITEM: TIME\n")[1:]]
    for part in parts:
        step = int(part.split("ITEM: TIMESTEP\n", 1)[1].split("\n", 1)[0])
        (tmp_path / f"step.{step}.dump").write_text(part)
    whole = list(iter_frames(src))
    files = sorted(str(p) for p in tmp_path.glob("step.*.dump"))  # in name order: the reader orders by step
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 'tilt rate is unknown'
        split = list(iter_frames(files))
        last = list(iter_frames(files, frames="-1:"))
    for a, b in zip(whole, split):
        np.testing.assert_array_equal(a.velocities, b.velocities)
    np.testing.assert_array_equal(last[0].velocities, whole[-1].velocities)
    serial, _ = analyze(files, cells=(3, 3, 3), restitution=0.9, criteria=["I_s"])
    par, _ = analyze(files, cells=(3, 3, 3), restitution=0.9, criteria=["I_s"], workers=2)
    one, _ = analyze(src, cells=(3, 3, 3), restitution=0.9, criteria=["I_s"])
    for name in ("u_x", "theta", "I_s"):
        np.testing.assert_array_equal(serial[name].values, one[name].values)
        np.testing.assert_array_equal(par[name].values, one[name].values)
    # a replicate of the run beside it: the same steps, so no frame of one is the other's neighbour
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "a.dump").write_text(parts[0])
    (rep / "b.dump").write_text(parts[0])
    with pytest.warns(UserWarning, match="tilt rate is unknown"):
        list(iter_frames([str(rep / "a.dump"), str(rep / "b.dump")]))


def test_a_dump_cut_inside_its_last_value_plain_or_compressed(tmp_path):
    """Cut inside the last atom line's radius ('0.0' of '0.0005', the canonical column order's last value),
    the in-place parse stopped the whole analysis ('radius must be positive, found 0.0'); the line-by-line
    path leaves such a frame out with a warning, and so does it now. Cut inside a value that still reads,
    a compressed dump was read without a word (a plain one warned): both warn."""
    src = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_extxyz", "off.dump")
    text = open(src, "rb").read().rstrip(b"\n")
    assert text.endswith(b" 0.0005")
    for name, data, opener in (("r.dump", text[:-4], open), ("r.dump.gz", text[:-4], gzip.open)):
        with opener(tmp_path / name, "wb") as fh:
            fh.write(data)
        with pytest.warns(UserWarning, match=r"frame 2 is truncated \(its last atom line is incomplete\); ignoring "
                                             r"the incomplete last frame"):
            assert len(list(iter_frames(str(tmp_path / name)))) == 2
    cut = (text[:-len(b"0.0005")] + b"0.000512")[:-2]  # a last radius 0.000512 cut to 0.0005: it reads
    with gzip.open(tmp_path / "v.dump.gz", "wb") as fh:
        fh.write(cut)
    with pytest.warns(UserWarning, match=r"v.dump.gz: frame 2's last atom line \(line 915\) has no line end"):
        assert len(list(iter_frames(str(tmp_path / "v.dump.gz")))) == 3


def test_per_step_yaml_and_binary_dumps_of_a_sheared_run_take_the_tilt_rate_from_their_neighbours(tmp_path):
    """The same for 'dump yaml' split one document per file, and LAMMPS's own per-step binary dumps
    ('dump ... sheared.*.bin' in in.sheared): each file's frame takes its tilt rate from the file before (the
    first from the one after), as the one-file text dump's frames do; serial and --frames alike."""
    data = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_extxyz")
    whole = list(iter_frames(os.path.join(data, "sheared.dump")))
    docs = open(os.path.join(data, "sheared.yaml")).read().split("---\n")[1:]
    yaml_files = []
    for k, doc in enumerate(docs):
        yaml_files.append(str(tmp_path / f"step.{k}.yaml"))
        open(yaml_files[-1], "w").write("---\n" + doc)
    binary = sorted(glob.glob(os.path.join(data, "sheared.*.bin")))
    # yaml prints %g as the text dump does: equal; the binary dump holds the doubles the text rounds to 6
    # significant digits (5e-6 relative), and the tilt rate from unrounded boxes differs by about that much
    # of the 0.3 m/s shift (2e-6 m/s); a missing shift would be 0.3 m/s off
    for files, rtol, atol in ((yaml_files, 0, 0), (binary, 5e-6, 2e-6)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no 'tilt rate is unknown'
            got = list(iter_frames(files))
            (last,) = list(iter_frames(files, frames="-1:"))
        assert [g.timestep for g in got] == [0, 500, 1000, 1500]
        for g, w in zip(got + [last], whole + [whole[-1]]):
            o, p = np.argsort(g.ids), np.argsort(w.ids)
            np.testing.assert_allclose(g.velocities[o], w.velocities[p], rtol=rtol, atol=atol)


def test_an_error_elsewhere_in_a_last_frame_without_a_line_end_is_not_taken_for_the_cut(tmp_path):
    """A last frame without a final line end that fails to read was left out as 'truncated' whatever the
    error: a radius -0.5 on its first line dropped the frame with a warning, where the same file with the
    line end says 'line 21: radius must be positive'. Only an error on the cut (last) line is the cut's."""
    d = ("ITEM: TIMESTEP\n{s}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n0 9\n0 9\n0 9\n"
         "ITEM: ATOMS id type x y z vx vy vz radius\n1 1 1 2 3 0 0 0 {r}\n2 1 4 5 6 0 0 0 0.5\n")
    text = d.format(s=0, r=0.5) + d.format(s=1, r=-0.5)
    for name, data in (("end.dump", text), ("cut.dump", text[:-1])):
        (tmp_path / name).write_text(data)
        with pytest.raises(nd.NeqdiagError, match=rf"{name}, frame 1, line 21: radius must be positive"):
            list(iter_frames(str(tmp_path / name)))


def test_a_dt_that_contradicts_the_files_times_is_said(tmp_path):
    """--dt beside ITEM: TIME: the file's times hold (a variable step, fix dt/reset, makes step x dt wrong);
    one that disagrees with them was ignored without a word, one that agrees is not worth a word."""
    p = tmp_path / "t.dump"
    p.write_text("".join(f"ITEM: TIME\n{s * 1e-5!r}\nITEM: TIMESTEP\n{s}\nITEM: NUMBER OF ATOMS\n1\n"
                         "ITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\nITEM: ATOMS id x y z vx vy vz radius\n"
                         "1 0.5 0.5 0.5 0 0 0 0.01\n" for s in (1000, 2000)))
    with pytest.warns(UserWarning, match=r"t.dump: --dt 2e-05 s is not used for the times: the file gives them "
                                         r"\(ITEM: TIME, 1e-05 s a step\)") as caught:
        frames = list(iter_frames(p, dt=2e-5))
    assert [f.time for f in frames] == [0.01, 0.02] and len(caught) == 1  # said once per file
    # with --workers each task's reader says it: the same text (no frame in it), which the CLI shows once
    with pytest.warns(UserWarning, match="--dt 2e-05 s is not used") as later:
        list(iter_frames(p, dt=2e-5, frames="1"))  # a task that starts at frame 1
    assert [str(w.message) for w in later] == [str(w.message) for w in caught]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [f.time for f in iter_frames(p, dt=1e-5)] == [0.01, 0.02]


def _unnamed_dump(path, images, steps=(0, 100), natoms=(4, 4), compress=False):
    """A LAMMPS 'dump atom' as LAMMPS wrote it before its ITEM: ATOMS line named the columns: id type xs ys zs
    (and ix iy iz with image flags), in a box [0, 2] x [0, 4] x [0, 8]."""
    text = ""
    for step, n in zip(steps, natoms):
        text += (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 2\n0 4\n0 8\n"
                 "ITEM: ATOMS\n")
        for i in range(n):
            text += f"{i + 1} 1 {0.1 + 0.2 * i} 0.5 0.25" + (f" {i} 0 -1" if images else "") + "\n"
    if compress:
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


@pytest.mark.parametrize("images", [False, True])
@pytest.mark.parametrize("compress", [False, True])
def test_an_old_dump_atom_without_column_names_is_read_as_dump_atom(tmp_path, images, compress):
    """'ITEM: ATOMS' with no names (LAMMPS's dump atom before the line named its columns) was refused with "no
    position columns ...; the file has: " (an empty list): it is read as dump atom's id type xs ys zs (ix iy
    iz), told by the values per line, with a warning; positions are the scaled ones times the box (the
    image flags, periodic axes, leave them in it), to one rounding of the product."""
    path = _unnamed_dump(tmp_path / ("old.dump.gz" if compress else "old.dump"), images)
    with pytest.warns(UserWarning, match=r"'ITEM: ATOMS' names no columns \(a LAMMPS dump from before the names were "
                                         r"written\): read as 'dump atom', id type xs ys zs" + (" ix iy iz" if images
                                                                                               else "$")):
        frames = list(iter_frames(str(path), diameter=0.1, need_velocity=False))
    assert [f.timestep for f in frames] == [0, 100]
    i = np.arange(4)
    want = np.column_stack([(0.1 + 0.2 * i) * 2, np.full(4, 2.0), np.full(4, 2.0)])
    got = frames[1].positions[np.argsort(frames[1].ids)]
    np.testing.assert_allclose(got, want, rtol=2.3e-16, atol=0)  # scaled x box: one rounding


def test_an_unnamed_atoms_line_of_another_width_is_one_clear_error(tmp_path):
    path = tmp_path / "six.dump"
    path.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n"
                    "ITEM: ATOMS\n1 1 0.5 0.5 0.5 0.1\n")
    with pytest.raises(nd.NeqdiagError, match=r"six.dump, frame 0, line 9: 'ITEM: ATOMS' names no columns and the "
                                              r"first atom line holds 6 values: an old LAMMPS 'dump atom'"):
        list(iter_frames(str(path), diameter=0.1, need_velocity=False))


def test_an_unnamed_dump_atom_whose_first_frame_is_empty(tmp_path):
    """No atom line to tell the columns by in an empty first frame: its frame reads as empty, the next as dump
    atom."""
    path = _unnamed_dump(tmp_path / "e.dump", False, natoms=(0, 4))
    with pytest.warns(UserWarning, match="names no columns"):
        frames = list(iter_frames(str(path), diameter=0.1, need_velocity=False))
    assert [f.n_particles for f in frames] == [0, 4]
