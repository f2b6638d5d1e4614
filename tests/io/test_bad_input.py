"""Every bad-input case of issue 3: one line naming the file, frame and line, never a traceback.

Each test starts from a small valid dump (LAMMPS ``dump custom`` layout, 9 header lines, atoms
from line 10) and breaks one thing, then checks the whole message.
"""

import warnings

import numpy as np
import pytest

from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.pipeline import analyze

HEAD = ("ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp ff\n"
        "0 0.01\n0 0.01\n0 0.01\nITEM: ATOMS id type x y z vx vy vz radius\n")


def _frame(step=0, n=4, seed=0, radius=2.5e-4):
    rng = np.random.default_rng(seed)
    rows = [f"{i + 1} 1 {x:.6g} {y:.6g} {z:.6g} {u:.6g} {v:.6g} {w:.6g} {radius:g}\n"
            for i, (x, y, z, u, v, w) in enumerate(np.column_stack([rng.uniform(0.001, 0.009, (n, 3)),
                                                                    rng.normal(0, 0.1, (n, 3))]))]
    return HEAD.format(step=step, n=n) + "".join(rows)


def _raises(path, message, **kw):
    with pytest.raises(NeqdiagError) as info:
        list(iter_frames(path, **kw))
    assert str(info.value) == message
    assert "\n" not in str(info.value)


def test_truncated_last_frame_analyses_complete_frames(tmp_path):
    p = tmp_path / "t.dump"
    text = _frame(0) + _frame(100, seed=1)
    p.write_text(text[:-30])  # cut inside the last atom line of frame 1
    with pytest.warns(UserWarning, match=r"^.*t\.dump: frame 1 is truncated \(its last atom line is "
                                         r"incomplete\); ignoring the incomplete last frame$"):
        ds, summary = analyze(str(p), cells=(1, 1, 1), restitution=0.9)
    assert summary["frames"] == 1


def test_truncated_header_warns(tmp_path):
    p = tmp_path / "t.dump"
    p.write_text(_frame(0) + "ITEM: TIMESTEP\n100\nITEM: NUMBER OF ATOMS\n")
    with pytest.warns(UserWarning, match="file ends after 'ITEM: NUMBER OF ATOMS' in frame 1"):
        assert len(list(iter_frames(p))) == 1


def test_missing_column_lists_what_the_file_has(tmp_path):
    p = tmp_path / "m.dump"
    p.write_text(_frame().replace("vx vy vz radius", "vx vy radius"))
    _raises(p, f"{p}, frame 0, line 9: missing velocity column(s) vz; the file has: id type x y z vx vy radius")


def test_missing_radius_lists_what_the_file_has(tmp_path):
    p = tmp_path / "m.dump"
    p.write_text(_frame().replace(" radius\n", " mass\n"))
    _raises(p, f"{p}, frame 0, line 9: no 'radius' or 'diameter' column and no diameter given "
               "(--diameter D or --type-diameter TYPE=D); the file has: id type x y z vx vy vz mass")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_values(tmp_path, bad):
    p = tmp_path / "n.dump"
    lines = _frame().splitlines(keepends=True)
    parts = lines[11].split()
    parts[6] = bad
    lines[11] = " ".join(parts) + "\n"
    p.write_text("".join(lines))
    _raises(p, f"{p}, frame 0, line 12: non-finite value {float(bad)} in column vy")


def test_duplicated_ids(tmp_path):
    p = tmp_path / "d.dump"
    lines = _frame().splitlines(keepends=True)
    lines[12] = "2" + lines[12][1:]  # line 13 repeats the id of line 11
    p.write_text("".join(lines))
    _raises(p, f"{p}, frame 0, line 13: duplicated particle id 2 (also on line 11)")


def test_header_that_does_not_parse(tmp_path):
    p = tmp_path / "h.dump"
    p.write_text(_frame(0) + _frame(100).replace("NUMBER OF ATOMS\n4", "NUMBER OF ATOMS\nfour"))
    _raises(p, f"{p}, frame 1, line 17: expected an integer number of atoms, found 'four'")


def test_box_bounds_that_do_not_parse(tmp_path):
    p = tmp_path / "b.dump"
    p.write_text(_frame().replace("0 0.01\n0 0.01\n0 0.01", "0 0.01\n0\n0 0.01"))
    _raises(p, f"{p}, frame 0, line 7: expected 2 numbers for the y bounds, found '0'")


def test_unknown_boundary_flags(tmp_path):
    p = tmp_path / "b.dump"
    p.write_text(_frame().replace("pp pp ff", "pp pq ff"))
    _raises(p, f"{p}, frame 0, line 5: expected three boundary flags such as 'pp ff sm' after BOX BOUNDS, "
               "found 'pp pq ff'")


def test_not_an_item_line(tmp_path):
    p = tmp_path / "x.dump"
    p.write_text(_frame().replace("ITEM: NUMBER OF ATOMS", "NUMBER OF ATOMS"))
    _raises(p, f"{p}, frame 0, line 3: expected an 'ITEM:' line, found 'NUMBER OF ATOMS'", format="lammps")


def test_non_numeric_atom_value(tmp_path):
    p = tmp_path / "t.dump"
    lines = _frame().splitlines(keepends=True)
    lines[10] = lines[10].replace(lines[10].split()[3], "abc", 1)
    p.write_text("".join(lines))
    _raises(p, f"{p}, frame 0, line 11: non-numeric value 'abc' in column 4")


def test_wrong_number_of_columns(tmp_path):
    p = tmp_path / "t.dump"
    lines = _frame().splitlines(keepends=True)
    lines[9] = " ".join(lines[9].split()[:-2]) + "\n"
    p.write_text("".join(lines))
    _raises(p, f"{p}, frame 0, line 10: expected 9 columns, found 7")


def test_empty_file(tmp_path, capsys):
    p = tmp_path / "e.dump"
    p.write_text("")
    _raises(p, f"{p}: empty file: no frame found", format="lammps")
    assert main(["info", str(p)]) == 2
    assert capsys.readouterr().err == f"neqdiag: error: {p}: empty file: no frame found\n"


def test_binary_file_given_as_text(tmp_path):
    p = tmp_path / "b.dump"
    p.write_bytes(b"ITEM: TIMESTEP\n0\n" + bytes(range(256)) * 4)
    _raises(p, f"{p}, frame 0, line 3: not a text dump (binary or non-ASCII content)")


def test_binary_file_without_item_header(tmp_path):
    p = tmp_path / "b.lammpstrj"
    p.write_bytes(bytes(range(1, 256)) * 4)
    _raises(p, f"{p}, frame 0, line 1: not a text dump (binary or non-ASCII content; a LAMMPS or LIGGGHTS binary "
              "dump is read with --format lammps-binary)")


def _moved(tmp_path, z, name="o.dump", flags="ff", units=None):
    """The frame with its second particle at height z (the 'ff' axis [0, 0.01]), the z flags and ITEM: UNITS."""
    p = tmp_path / name
    lines = _frame().replace("pp pp ff", f"pp pp {flags}").splitlines(keepends=True)
    parts = lines[10].split()
    parts[4] = z
    lines[10] = " ".join(parts) + "\n"
    p.write_text((f"ITEM: UNITS\n{units}\n" if units else "") + "".join(lines))
    return p


def test_particle_outside_non_periodic_box(tmp_path):
    """Beyond a diameter (5e-4) and LAMMPS's default si skin (1e-3) outside the box: no drift between rebuilds."""
    p = _moved(tmp_path, "0.0125")
    _raises(p, f"{p}, frame 0, line 11: particle outside the non-periodic box: z = 0.0125 not in [0, 0.01] "
               "(1 such particle(s), more than a diameter or LAMMPS's default neighbour skin (0.001) out: not drift "
               "between neighbour-list rebuilds)")


@pytest.mark.parametrize("flags,why", [("fs", "re-shrinks a shrink-wrapped box only at neighbour-list rebuilds"),
                                       ("ff", "deletes atoms past a fixed face only at its next neighbour-list "
                                              "rebuild")])
def test_particle_drifted_beyond_a_diameter_within_the_skin(tmp_path, flags, why):
    """LAMMPS re-shrinks a box (or deletes atoms past a fixed face) only at a rebuild, which comes once an atom
    has moved half the skin (si default 1 mm): a 0.5 mm sphere 0.8 mm above the top is drift (probe of LAMMPS
    runs with 0.2 mm grains: 1.5 and 1.06 diameters out). It is moved onto the face, said once a read."""
    p = _moved(tmp_path, "0.0108", flags=flags)
    with pytest.warns(UserWarning, match=rf"o.dump, frame 0: 1 particle\(s\) up to 0.0008 m \(1.6 "
                                         rf"diameters\) outside the non-periodic z face \({flags}\) were moved onto "
                                         rf"it: LAMMPS {why}") as got:
        (s,) = list(iter_frames(p))
    assert len([w for w in got if "moved onto it" in str(w.message)]) == 1
    assert s.positions[1, 2] == 0.01
    # in cgs (skin 0.1 cm) the same frame reads 0.08 cm out of a 1 cm box of 0.05 cm spheres: as in si
    p = _moved(tmp_path, "0.0108", name="c.dump", flags=flags, units="cgs")
    with pytest.warns(UserWarning, match=r"up to 8e-06 m \(1.6 diameters\).* moved onto it"):
        (c,) = list(iter_frames(p))
    assert c.positions[1, 2] == pytest.approx(0.01 * 0.01)
    # beyond the default skin (1.2 mm > 1 mm) it is refused: more than any rebuild lets a centre drift
    p = _moved(tmp_path, "0.0112", name="f.dump", flags=flags)
    with pytest.raises(NeqdiagError, match=r"f.dump, frame 0, line 11: particle outside the non-periodic box: z = "
                                           r"0.0112 not in \[0, 0.01\] \(1 such particle\(s\), more than a diameter "
                                           r"or LAMMPS's default neighbour skin \(0.001\) out"):
        list(iter_frames(p))


def test_particle_within_skin_is_clipped_into_box(tmp_path):
    """A centre 1e-4 m outside an 'ff' box (less than one diameter) is drift, not an error."""
    p = tmp_path / "o.dump"
    lines = _frame().splitlines(keepends=True)
    parts = lines[10].split()
    parts[4] = "0.0101"
    lines[10] = " ".join(parts) + "\n"
    p.write_text("".join(lines))
    (s,) = list(iter_frames(p))
    assert s.positions[1, 2] == 0.01


def test_radius_in_wrong_unit(tmp_path):
    """A radius printed in mm in an SI dump: eps_s of 1000 x the real one in every cell."""
    p = tmp_path / "r.dump"
    p.write_text(_frame(n=200, radius=0.25))  # 0.25 "m" radius, meant 0.25 mm; 200 particles fill all 8 cells
    with pytest.raises(NeqdiagError) as info:
        analyze(str(p), cells=(2, 2, 2), restitution=0.9)
    msg = str(info.value)
    assert msg.startswith(f"{p}, frame 0: eps_s > 1 in 8 of 8 cells with particles (largest ")
    assert msg.endswith("the radius/diameter values are probably in the wrong unit (a diameter in a 'radius' "
                        "column, or mm in an SI dump?); check the file, --units and --diameter")


def test_general_triclinic_box_rotated_out_of_the_restricted_orientation(tmp_path):
    """The same box with a along +y: refused at the line of a (real LAMMPS and OVITO general boxes, read
    and refused, are in test_lammps_general_box.py)."""
    p = tmp_path / "g.dump"
    p.write_text(_frame().replace("BOX BOUNDS pp pp ff\n0 0.01\n0 0.01\n0 0.01",
                                  "BOX BOUNDS abc origin pp pp ff\n0 0.01 0 0\n-0.01 0 0 0\n0 0 0.01 0"))
    _raises(p, f"{p}, frame 0, line 6: general triclinic box ('BOX BOUNDS abc origin') not in LAMMPS's restricted "
               "orientation (a along +x, b in the xy plane with b_y > 0, c_z > 0): found a = (0, 0.01, 0); neqdiag "
               "bins in axis-aligned cells and does not rotate particles: write the dump without 'dump_modify "
               "triclinic/general yes' (LAMMPS then writes the restricted box, 'BOX BOUNDS xy xz yz', and coordinates "
               "in it), or rotate the system into that orientation before exporting it")


def test_lj_units_refused_without_scales(tmp_path):
    p = tmp_path / "lj.dump"
    p.write_text("ITEM: UNITS\nlj\n" + _frame())
    _raises(p, f"{p}, frame 0, line 2: reduced 'lj' units have no SI meaning: give the length, mass and time "
               "scales of one reduced unit (lj_scales / --lj-scales L M T)")
    (s,) = list(iter_frames(p, lj_scales=(1e-3, 1e-6, 1e-2)))  # with scales it reads, in SI
    assert s.units == "lj" and s.diameters[0] == pytest.approx(5e-7)


def test_cli_error_is_one_line(tmp_path, capsys):
    p = tmp_path / "d.dump"
    lines = _frame().splitlines(keepends=True)
    lines[12] = "2" + lines[12][1:]
    p.write_text("".join(lines))
    rc = main(["analyze", str(p), "--cells", "1", "1", "1", "--restitution", "0.9", "-o", str(tmp_path / "a.nc"),
               "--summary", str(tmp_path / "a.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err == f"neqdiag: error: {p}, frame 0, line 13: duplicated particle id 2 (also on line 11)\n"
    assert not (tmp_path / "a.nc").exists()


def test_a_fifo_a_socket_or_a_device_is_refused_without_blocking(tmp_path):
    """The readers open a file more than once and seek: a FIFO (`<(zcat dump.gz)`) blocked format detection
    (a .csv or .h5 FIFO hung; a .dump one lost its start and failed on 'line 1'), a socket was a traceback."""
    import os
    import socket

    fifo = tmp_path / "f.csv"
    os.mkfifo(fifo)
    _raises(str(fifo), f"{fifo}: is a pipe or FIFO, expected a dump file: write it to a file first (the readers "
                       "index a file, then seek in it)")
    sock = tmp_path / "s.dump"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock))
        _raises(str(sock), f"{sock}: is a socket, expected a dump file")
    _raises("/dev/null", "/dev/null: is a character device, expected a dump file")


@pytest.mark.parametrize("kind", ["gz", "xz", "zst"])
def test_corrupt_compressed_data_at_the_start_is_one_line(tmp_path, kind):
    """Damage in the compressed data: format detection decompressed the start unguarded (zlib.error,
    LZMAError tracebacks), zstd's errors were not caught at all (ZstdError after the last frame); now the
    reader of the extension says where the data are corrupt."""
    import gzip
    import lzma

    text = _frame(n=400).encode()
    data = bytearray(gzip.compress(text) if kind == "gz" else lzma.compress(text) if kind == "xz" else b"")
    if kind in ("gz", "xz"):
        for k in range(len(data) // 3, len(data) // 3 + 40):  # a run of bytes in the compressed body
            data[k] ^= 0x5A
    else:  # zstd frames carry no checksum by default (damage decodes to other text): bytes after the frame
        import zstandard  # the test extra io-test (pyproject)

        data = bytearray(zstandard.ZstdCompressor().compress(text) + b"garbage!garbage!")
    path = tmp_path / f"d.dump.{kind}"
    path.write_bytes(bytes(data))
    with pytest.raises(NeqdiagError, match=rf"^{path}: corrupt compressed data near byte \d+ of the decompressed "
                                           r"stream \(.+\)$"):
        list(iter_frames(str(path)))


def test_an_infinite_time_is_refused_naming_its_line(tmp_path):
    """ITEM: TIME inf (and a reader's infinite time, e.g. an npz 'time') was taken: time = [inf, 0] in the
    output, and --time-range called the frame one without a time."""
    from neqdiag.snapshot import Snapshot

    text = _frame().replace("ITEM: NUMBER OF ATOMS", "ITEM: TIME\ninf\nITEM: NUMBER OF ATOMS", 1)
    path = tmp_path / "t.dump"
    path.write_text(text)
    for kw in ({}, {"time_range": "0:1"}):
        _raises(str(path), f"{path}, frame 0, line 4: expected a finite number for the time, found 'inf'", **kw)
    with pytest.raises(NeqdiagError, match=r"time -inf s in here is not a finite number"):
        Snapshot(positions=np.zeros((1, 3)), velocities=np.zeros((1, 3)), diameters=1e-3,
                 box=[[-1, 1]] * 3, time=-np.inf, source="here")


def test_a_timestep_that_goes_down_is_said(tmp_path):
    """Two runs appended to one file, or a restart from an earlier step: analysed in file order, silently."""
    path = tmp_path / "back.dump"
    path.write_text(_frame(step=200) + _frame(step=300, seed=1) + _frame(step=100, seed=2))
    with pytest.warns(UserWarning, match=r"back.dump: the timestep goes down from 300 \(frame 1\) to 100 "
                                         r"\(frame 2\): frames are analysed in file order"):
        assert len(list(iter_frames(str(path)))) == 3


def test_a_timestep_that_goes_down_outside_a_selection_is_not_said(tmp_path):
    """--frames 0:2 of that file analyses steps 200 and 300, in order: the fall to 100 in frame 2, not analysed,
    was said all the same (the repeated-timestep warning already looked at the selection only); a selection
    that holds the fall still says it, and one whose frames fall though they are not neighbours in the file."""
    path = tmp_path / "back.dump"
    path.write_text(_frame(step=200) + _frame(step=300, seed=1) + _frame(step=100, seed=2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [s.timestep for s in iter_frames(str(path), frames="0:2")] == [200, 300]
    for sel, before, k in (("1:3", 300, 1), ("0:3:2", 200, 0)):
        with pytest.warns(UserWarning, match=rf"back.dump: the timestep goes down from {before} \(frame {k}\) to "
                                             rf"100 \(frame 2\)"):
            list(iter_frames(str(path), frames=sel))


def test_radius_and_diameter_columns_that_disagree_are_said(tmp_path):
    text = _frame().replace("vz radius\n", "vz radius diameter\n")
    lines = text.splitlines()
    for k in range(9, len(lines)):
        lines[k] += " 0.025"  # a diameter 50x twice the radius (2.5e-4 m)
    path = tmp_path / "rd.dump"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match=r"the radius and diameter columns disagree \(2 radius / diameter from "
                                         r"0.02 to 0.02\): the radius is used"):
        (s,) = list(iter_frames(str(path)))
    np.testing.assert_allclose(s.diameters, 5e-4)
