"""MercuryDPM .data files (its particle output: a header line per time step, then one line per particle)."""

import os

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import get_reader, iter_frames, open_dump

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SORTED = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")


def _write_data(path, frames, digits=None, extra=1):
    """The frames in MercuryDPM's layout (docs: 'N time xmin ymin zmin xmax ymax zmax', then 'x y z vx vy vz
    radius q1 q2 q3 omegax omegay omegaz' and ``extra`` values more); repr (float64 exactly) or %.<digits>g."""
    fmt = (lambda v: repr(float(v))) if digits is None else (lambda v: f"{v:.{digits}g}")
    with open(path, "w") as fh:
        for s in frames:
            lo, hi = s.box[:, 0], s.box[:, 1]
            fh.write(f"{s.n_particles} {s.time!r} " + " ".join(repr(float(v)) for v in (*lo, *hi)) + "\n")
            for p, v, d in zip(s.positions, s.velocities, s.diameters):
                fh.write(" ".join(fmt(x) for x in (*p, *v, d / 2, 0, 0, 0, 0, 0, 0)) + " 0" * extra + "\n")
    return str(path)


def _frames():
    frames = list(iter_frames(SORTED))[:3]
    for k, s in enumerate(frames):
        s.time = 0.1 * (k + 1)
    return frames


def test_frames_positions_velocities_sizes_box_and_time(tmp_path):
    ref = _frames()
    path = _write_data(tmp_path / "run.data", ref)
    assert get_reader(path).format == "mercury"
    got = list(iter_frames(path, periodic=(True, True, True)))
    assert len(got) == 3
    for g, r in zip(got, ref):
        for name in ("positions", "velocities", "diameters", "box"):
            np.testing.assert_array_equal(getattr(g, name), getattr(r, name), err_msg=name)
        assert g.time == r.time and g.periodic == (True, True, True)


def test_printed_velocities_get_their_precision_floor(tmp_path):
    """MercuryDPM prints with 6 significant digits by default: each velocity gets the unit of its 6th digit."""
    (s,) = list(iter_frames(_write_data(tmp_path / "p.data", _frames()[:1], digits=6), periodic=(True,) * 3))
    assert s.attrs["printed_precision"] == {"vx": "%.6g", "vy": "%.6g", "vz": "%.6g"}
    v, q = np.abs(s.velocities[:, 0]), s.attrs["velocity_quantum"][:, 0]
    ok = v > 0
    np.testing.assert_allclose(q[ok], 10.0 ** (np.floor(np.log10(v[ok])) - 5), rtol=1e-12)


def test_a_cut_last_frame_is_left_out_with_a_warning(tmp_path):
    path = _write_data(tmp_path / "c.data", _frames())
    text = open(path).read()
    open(path, "w").write(text[: len(text) - 200])
    with pytest.warns(UserWarning, match=r"c.data: frame 2 is truncated \(\d+ of 300 particle lines\)"):
        assert len(list(iter_frames(path, periodic=(True,) * 3))) == 2


@pytest.mark.parametrize("head, message", [
    ("300 0.1 0 0 0.01 0.01\n", r"a two-dimensional MercuryDPM run"),
    ("300 0.1 0 0 0\n", r"line 1: expected a MercuryDPM time-step header 'N time xmin ymin zmin xmax ymax zmax'"),
    ("300 0.1 0 0 0 0.01 0.01 -1\n", r"line 1: header with 300 particles and domain .*: not a count and a box"),
    # a count beyond any file (an OverflowError traceback when the lines were skipped) and a damaged time
    ("99999999999999999999 0.1 0 0 0 0.01 0.01 0.01\n", r"line 1: header with 99999999999999999999 particles"),
    ("300 inf 0 0 0 0.01 0.01 0.01\n", r"line 1: header time 'inf' is not a finite number"),
])
def test_bad_headers_are_clear_errors(tmp_path, head, message):
    p = tmp_path / "b.data"
    p.write_text(head + "0.001 0.002 0.003 0.1 0.2 0.3 0.0005 0 0 0 0 0 0 0\n")
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(str(p)))


def test_analyze_on_the_command_line(tmp_path):
    from neqdiag.cli import main

    path = _write_data(tmp_path / "run.data", _frames())
    assert main(["analyze", path, "--periodic", "xyz", "--cells", "3", "3", "1", "--restitution", "0.9",
                 "-o", str(tmp_path / "a.nc"), "--summary", str(tmp_path / "a.json"), "--quiet"]) == 0


def test_the_end_of_the_file_inside_or_after_the_last_line(tmp_path):
    """The last particle line without its newline is complete (the frame was dropped as truncated); a header
    that ends the file is a cut last frame (it was a traceback: 'start outside the data')."""
    path = _write_data(tmp_path / "e.data", _frames()[:2])
    text = open(path).read()
    open(path, "w").write(text.rstrip("\n"))
    with pytest.warns(UserWarning, match=r"frame 1's last particle line \(line 602\) has no line end"):
        assert len(list(iter_frames(path, periodic=(True,) * 3))) == 2
    open(path, "w").write(text + "300 0.3 0 0 0 0.01 0.01 0.005")
    with pytest.warns(UserWarning, match=r"frame 2 is truncated \(0 of 300 particle lines\)"):
        assert len(list(iter_frames(path, periodic=(True,) * 3))) == 2
    # a last frame of one particle whose line ends the file: that line is its first and its last
    open(path, "w").write(text + "1 0.4 0 0 0 0.01 0.01 0.005\n0.001 0.002 0.003 0.1 0.2 0.3 0.0005 0 0 0 0 0 0 1")
    with pytest.warns(UserWarning, match=r"frame 2's last particle line \(line 604\) has no line end"):
        last = list(iter_frames(path, periodic=(True,) * 3))[-1]
    assert len(last.positions) == 1 and last.time == 0.4


def test_a_gzipped_data_file_reads_as_the_plain_one(tmp_path):
    import gzip

    path = _write_data(tmp_path / "run.data", _frames())
    with open(path, "rb") as src, gzip.open(str(path) + ".gz", "wb") as dst:
        dst.write(src.read())
    for a, b in zip(iter_frames(path + ".gz", periodic=(True,) * 3), iter_frames(path, periodic=(True,) * 3)):
        np.testing.assert_array_equal(a.positions, b.positions)


def test_a_value_lost_in_the_first_particle_line_blames_that_line(tmp_path):
    """The column count comes from the first line: a value missing there made the error point at the
    next, valid line ('too many values')."""
    path = _write_data(tmp_path / "f.data", _frames()[:1])
    lines = open(path).read().splitlines()
    lines[1] = lines[1].rsplit(" ", 1)[0]  # file line 2: the first particle line, one value short
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with pytest.raises(NeqdiagError, match=r"f.data, frame 0, line 2: particle line does not parse \(13 values, "
                                           r"where the next lines hold 14\)"):
        list(iter_frames(path, periodic=(True,) * 3))


def _cut_in_last_line(tmp_path, name="k.data", frames=None):
    """A file of three frames (300 particles each), and its text and last line (with its line end)."""
    path = _write_data(tmp_path / name, _frames() if frames is None else frames)
    text = open(path).read()
    return path, text, text[text.rstrip("\n").rfind("\n") + 1:]


def _read_cut(path):
    """(frames read, frames indexed, the warnings' texts), each from a reader of its own."""
    with pytest.warns(UserWarning) as got:
        frames = list(iter_frames(path, periodic=(True,) * 3))
        indexed = len(open_dump(path).index())
    return frames, indexed, [str(w.message) for w in got]


def test_a_last_frame_cut_inside_its_last_line_is_left_out_with_a_warning(tmp_path):
    """A run killed while writing a frame's last line: the file ends inside it, with fewer values, a '-' or
    '0.' where a number was. The read refused that line ('particle line does not parse', exit 2), at every
    byte of it; now the frame is left out with the warning of a frame cut earlier, and the index (what
    ``info`` counts) leaves it out too (it counted it). Every cut but the line end's alone."""
    path, text, last = _cut_in_last_line(tmp_path)
    assert last.endswith(" 0\n") and text.count("\n") == 903
    for cut in range(2, len(last)):  # the line end and 1 .. all but one of the line's characters
        open(path, "w").write(text[: len(text) - cut])
        frames, indexed, said = _read_cut(path)
        assert (len(frames), indexed) == (2, 2), cut
        want = f"{path}: frame 2 is truncated (its last particle line, line 903, is incomplete); ignoring " \
               "the incomplete last frame"
        assert said and all(s == want for s in said), (cut, said)
    # the whole line gone: a frame cut earlier, as it was
    open(path, "w").write(text[: len(text) - len(last) - 10])
    assert _read_cut(path)[2][0] == f"{path}: frame 2 is truncated (299 of 300 particle lines); ignoring the " \
                                    "incomplete last frame"


def test_a_compressed_file_cut_inside_its_last_line(tmp_path):
    import gzip

    path, text, last = _cut_in_last_line(tmp_path)
    with gzip.open(path + ".gz", "wt") as fh:
        fh.write(text[: len(text) - len(last) // 2])
    frames, indexed, said = _read_cut(path + ".gz")
    assert (len(frames), indexed) == (2, 2)
    assert "frame 2 is truncated (its last particle line, line 903, is incomplete)" in said[0]


def test_a_one_particle_last_frame_cut_between_two_values(tmp_path):
    """Its line is its first: it has fewer values than the lines of the frame before (it was read as it is,
    silently, one value short)."""
    path, text, _ = _cut_in_last_line(tmp_path)
    open(path, "w").write(text + "1 0.4 0 0 0 0.01 0.01 0.005\n0.001 0.002 0.003 0.1 0.2 0.3 0.0005 0 0 0 0 0 0")
    frames, indexed, said = _read_cut(path)
    assert (len(frames), indexed) == (3, 3)
    assert "frame 3 is truncated (its last particle line, line 905, is incomplete)" in said[0]


def test_a_last_line_without_line_end_that_reads_is_kept_with_a_note(tmp_path):
    """Every value there (the last may be cut inside: a species 12 printed as 1): kept, as the LAMMPS and
    XYZ readers keep it, with their note."""
    path, text, last = _cut_in_last_line(tmp_path)
    open(path, "w").write(text[: len(text) - 2] + "1")  # its last value (the species), 0, as a 12 cut to 1
    assert len(open(path).read().rsplit("\n", 1)[1].split()) == 14
    frames, indexed, said = _read_cut(path)
    assert (len(frames), indexed) == (3, 3)
    assert said[0] == f"{path}: frame 2's last particle line (line 903) has no line end: the file may be cut " \
                      "inside its last value (a run killed while writing); read as it is"
    np.testing.assert_array_equal(frames[2].positions, _frames()[2].positions)


def test_an_only_frame_cut_inside_its_last_line_is_a_clear_error(tmp_path):
    path, text, last = _cut_in_last_line(tmp_path, frames=_frames()[:1])
    open(path, "w").write(text[: len(text) - 8])
    for read in (lambda: list(iter_frames(path, periodic=(True,) * 3)), lambda: open_dump(path).index()):
        with pytest.raises(NeqdiagError, match=r"k.data: frame 0 is cut short \(its last particle line, line 301, "
                                               r"is incomplete\): the file holds no complete frame$"):
            read()


def test_an_error_elsewhere_in_a_frame_cut_inside_its_last_line_is_the_files_own(tmp_path):
    """Where the frame's read fails on another line first, that is the error (as for a frame that ends with
    its line end); the frame is not called cut."""
    path, text, last = _cut_in_last_line(tmp_path)
    lines = text[: len(text) - 8].split("\n")
    lines[603] = lines[603].replace(" ", " x ", 1)  # file line 604: frame 2's first particle line
    open(path, "w").write("\n".join(lines))
    assert len(open_dump(path).index()) == 3
    with pytest.raises(NeqdiagError, match=r"k.data, frame 2, line 604: particle line does not parse \(a value "
                                           r"that is not a number"):
        list(iter_frames(path, periodic=(True,) * 3))


def test_analyze_and_info_on_a_file_cut_inside_its_last_line(tmp_path, capsys):
    """The probe's case on the command line: exit 0, the complete frames analysed, and info counting them."""
    from neqdiag.cli import main

    path, text, last = _cut_in_last_line(tmp_path)
    open(path, "w").write(text[: len(text) - 6])
    assert main(["info", path]) == 0
    out, err = capsys.readouterr()
    assert "mercury, 2 frame(s), 300 particles" in out
    assert "frame 2 is truncated (its last particle line, line 903, is incomplete)" in err
    assert main(["analyze", path, "--periodic", "xyz", "--cells", "3", "3", "1", "--restitution", "0.9",
                 "-o", str(tmp_path / "a.nc"), "--summary", str(tmp_path / "a.json")]) == 0
    out, err = capsys.readouterr()
    assert "frame 2 is truncated (its last particle line, line 903, is incomplete)" in err
    assert "2 frame(s)" in out + err


def test_a_file_that_ends_inside_a_later_frames_header_line(tmp_path):
    """A run killed while writing a frame's header: too few values there (it was the error 'expected a
    MercuryDPM time-step header'), the frames before analysed; a first header so cut is still that error."""
    path, text, _ = _cut_in_last_line(tmp_path)
    open(path, "w").write(text + "300 0.4 0 0 0 0.0")
    frames, indexed, said = _read_cut(path)
    assert (len(frames), indexed) == (3, 3)
    assert said[0] == f"{path}: frame 3 is truncated (the file ends inside its header line, line 904); " \
                      "ignoring the incomplete last frame"
    open(path, "w").write("300 0.4 0 0 0")
    with pytest.raises(NeqdiagError, match=r"line 1: expected a MercuryDPM time-step header"):
        open_dump(path).index()


def test_a_radius_that_is_not_positive_is_named_as_a_number(tmp_path):
    """The message gave numpy's repr of the value (np.float64(-0.0005)), not the number."""
    frames = _frames()
    frames[0].diameters[5] = -1e-3
    path = _write_data(tmp_path / "r.data", frames[:1])
    with pytest.raises(NeqdiagError, match=r"r.data, frame 0, line 7: radius must be positive, found -0.0005$"):
        list(iter_frames(path, periodic=(True,) * 3))
