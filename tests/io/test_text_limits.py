"""Text inputs at the edges a fuzzing campaign found (fifteenth session): each a one-line error or a
warning, not a traceback, a crash after the read or gigabytes for a small file.

Numbers of thousands of digits (Python's int() refuses strings over 4300 digits), steps past 64 bits,
one very long token, NUL bytes in a string field, lines ended by CR only, a header of thousands of names,
and frames keyed by their time alone that repeat a time.
"""

import os
import tracemalloc
import warnings

import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
YAML = os.path.join(DATA, "lammps_yaml", "wall.yaml")
PROPS = "species:S:1:pos:R:3:velo:R:3:radius:R:1"
BOX = [[0, 0.01], [0, 0.01], [0, 0.01]]


def _xyz(path, n=4, comment=None, line=None, count=None):
    """An extended XYZ frame of ``n`` particles; ``line(i)`` gives particle i's line, ``count`` the count line."""
    comment = comment or f'Lattice="0.01 0 0 0 0.01 0 0 0 0.01" Properties={PROPS} Time=0.5 Timestep=10'
    line = line or (lambda i: f"A {0.001 * (i + 1)} 0.005 0.005 0.1 -0.2 0.05 0.0002")
    rows = "".join(line(i) + "\n" for i in range(n))
    with open(path, "w") as fh:
        fh.write(f"{count if count is not None else n}\n{comment}\n{rows}")
    return str(path)


def _refused(path, match, **options):
    with pytest.raises(NeqdiagError, match=match) as exc:
        list(iter_frames(str(path), **options))
    assert "\n" not in str(exc.value) and len(str(exc.value)) < 600, str(exc.value)
    return str(exc.value)


@pytest.mark.parametrize("name", ["big.xyz", "big.dump"])
def test_a_count_of_thousands_of_digits_is_no_count(tmp_path, name):
    """The XYZ sniffer runs on any input: a 5000-digit first line made it raise ValueError (int()'s limit)
    for every format; as an XYZ count it is refused as no count, shortened in the message."""
    path = tmp_path / name
    path.write_text("1" * 5000 + "\ncomment\nA 1 2 3 4\n")
    msg = _refused(path, None)
    assert "(5000 digits)" in msg or "5000 characters" in msg, msg


def test_a_later_frames_count_of_thousands_of_digits(tmp_path):
    path = _xyz(tmp_path / "a.xyz")
    with open(path, "a") as fh:
        fh.write("2" * 5000 + "\ncomment\n")
    assert "particle count 2222" in _refused(path, "not a count")


@pytest.mark.parametrize("step, match", [("9223372036854775808", "outside 64 bits"),
                                         ("9" * 5000, "outside 64 bits"), ("-3", "non-negative")])
def test_a_step_past_64_bits_is_refused_where_it_is_read(tmp_path, step, match):
    """Timestep=2^63 was read, then the netCDF writer raised OverflowError (leaving OUT.nc.part)."""
    path = _xyz(tmp_path / "a.xyz", comment=f'Lattice="0.01 0 0 0 0.01 0 0 0 0.01" Properties={PROPS} '
                                            f"Timestep={step}")
    assert "line 2" in _refused(path, match)
    plain = tmp_path / "p.xyz"  # LAMMPS's dump xyz: "Atoms. Timestep: N"
    plain.write_text(f"2\n Atoms. Timestep: {step.lstrip('-')}\n1 0.001 0.002 0.003\n1 0.004 0.005 0.006\n")
    if not step.startswith("-"):
        _refused(plain, match, diameter=0.001, box=BOX, need_velocity=False)


def test_the_numpy_path_takes_memory_of_the_file_not_of_its_longest_token(tmp_path):
    """One value 200 kB long and a bad value elsewhere (the C parser hands the frame to numpy): the fixed-width
    token array took particles x columns x the longest token (here 100 x 9 x 200 kB = 180 MB; 4 GB for the
    campaign's 2 MB token); an object array holds the file's tokens (< 1 MB), the error is the bad value's."""
    long = "0.0005" + "0" * 200_000
    path = _xyz(tmp_path / "a.xyz", n=100, line=lambda i: f"A {0.001 + 1e-5 * i} 0.005 0.005 0.1 -0.2 0.05 "
                                                         f"{long if i == 3 else '0.0002'}" if i != 50
                else "A 0.001 0.00x5 0.005 0.1 -0.2 0.05 0.0002")
    tracemalloc.start()
    try:
        msg = _refused(path, "not a number")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "'0.00x5'" in msg and "line 53" in msg, msg
    assert peak < 30e6, peak  # 180 MB before; the file is 0.2 MB, its tokens as objects a few MB


def test_a_nul_in_a_species_name_is_refused_with_its_line(tmp_path):
    """The C parser refuses other bytes in every field; the numpy path (which a NUL sent the frame to) kept
    a species 'A\\0' as a name of its own."""
    path = _xyz(tmp_path / "a.xyz", line=lambda i: f"A{chr(0) if i == 2 else ''} 0.00{i + 1} 0.005 0.005 0.1 -0.2 "
                                                   "0.05 0.0002")
    assert "frame 0, line 5" in _refused(path, "not a text XYZ file: byte")


@pytest.mark.parametrize("kind", ["table", "xyz", "mercury", "yaml"])
def test_lines_ended_by_cr_only_are_refused_as_such(tmp_path, kind):
    """As the LAMMPS text reader says it (docs/formats.md): the file's first 'line' is the whole file; the
    table reader quoted all of it (46 kB) in a message about its columns, the others misread it."""
    if kind == "table":
        text = "x,y,z,vx,vy,vz,radius\n" + "0.001,0.002,0.003,0.1,0.2,0.3,0.0002\n" * 5
        name, options = "a.csv", {"box": BOX}
    elif kind == "xyz":
        text = open(_xyz(tmp_path / "src.xyz")).read()
        name, options = "a.xyz", {}
    elif kind == "mercury":
        text = "2 0 0 0 0 0.01 0.01 0.01\n" + "0.001 0.002 0.003 0.1 0.2 0.3 0.0002 0 0 0 0 0 0 0\n" * 2
        name, options = "a.data", {}
    else:
        text = open(YAML).read()
        name, options = "a.yaml", {}
    path = tmp_path / name
    path.write_bytes(text.replace("\n", "\r").encode())
    _refused(path, r"carriage return \(CR\) only", **options)


def test_a_header_of_thousands_of_names_is_listed_shortened(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text(",".join(f"c{i}" for i in range(2000)) + "\n" + ",".join("1" for _ in range(2000)) + "\n")
    msg = _refused(path, "no position columns", box=BOX)
    assert "... (2000 columns)" in msg


@pytest.mark.parametrize("kind", ["table", "mercury"])
def test_frames_keyed_by_time_that_repeat_a_time_are_said(tmp_path, kind):
    """Frames with times and no timesteps (a table's time column, MercuryDPM): a repeated or falling time (a
    file written twice) is warned about once, as repeated or falling timesteps are, streamed or selected."""
    if kind == "table":
        rows = "".join(f"{t},0.00{i + 1},0.005,0.005,0.1,-0.2,0.05,0.0002\n" for t in (0, 1, 0) for i in range(2))
        path, options = tmp_path / "a.csv", {"box": BOX}
        path.write_text("time,x,y,z,vx,vy,vz,radius\n" + rows)
    else:
        frame = "2 {t} 0 0 0 0.01 0.01 0.01\n" + "0.001 0.002 0.003 0.1 0.2 0.3 0.0002 0 0 0 0 0 0 0\n" * 2
        path, options = tmp_path / "a.data", {}
        path.write_text("".join(frame.format(t=t) for t in (0, 0.5, 0.25)))
    for frames in (None, "0:3"):
        with pytest.warns(UserWarning) as record:
            snaps = list(iter_frames(str(path), frames=frames, **options))
        said = [str(w.message) for w in record if "time" in str(w.message) and "twice" in str(w.message)
                or "goes down" in str(w.message)]
        assert len(snaps) == 3 and len(said) == 1, [str(w.message) for w in record]
    from neqdiag.io.info import describe

    with pytest.warns(UserWarning) as record:  # info says it too (it showed "times 0 to 0 s" silently)
        describe(str(path), **options)
    assert [str(w.message) for w in record if str(w.message) in said] == said, [str(w.message) for w in record]
    with warnings.catch_warnings():  # times that only rise: nothing said
        warnings.simplefilter("error")
        if kind == "mercury":
            path.write_text("".join(frame.format(t=t) for t in (0, 0.25, 0.5)))
            assert len(list(iter_frames(str(path)))) == 3


def test_a_utf8_species_name_still_reads(tmp_path):
    """The numpy path's check refuses control bytes (a NUL) only: a UTF-8 name, which the C parser hands
    to that path, reads as before the check."""
    path = _xyz(tmp_path / "a.xyz", line=lambda i: f"{'Fé' if i == 1 else 'A'} 0.00{i + 1} 0.005 0.005 0.1 -0.2 "
                                                   "0.05 0.0002")
    with open(path, "rb") as fh:
        assert "Fé".encode() in fh.read()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the printed velocities' floor
        (snap,) = list(iter_frames(path))
    assert snap.n_particles == 4 and len(snap.attrs["species"]) == 2  # (its name shown as ASCII, as before)
