"""LAMMPS ``dump yaml`` files (tests/data/lammps_yaml, made by in.granular with LAMMPS 22Jul2025).

Each yaml file has a ``dump custom`` twin from the same run, with the same columns and frames.
"""

import gzip
import os
import shutil

import numpy as np
import pytest

from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import get_reader, iter_frames

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_yaml")
WALL = os.path.join(DATA, "wall.yaml")  # boundary p p f, omegas, no time, no units
TIMED = os.path.join(DATA, "wall_time.yaml")  # dump_modify time yes units yes thermo yes
SHRINK = os.path.join(DATA, "shrink.yaml")  # boundary p p fs
SHEARED = os.path.join(DATA, "sheared.yaml")  # triclinic, fix deform xy erate 20 remap v, time yes
STEPS = [0, 5000, 10000, 15000]
# wall.yaml: each frame is '---', 9 header lines, 200 data lines from its line 12, '...'
FRAME_LINES, FIRST_DATA = 212, 12


def _text_twin(path):
    return path[: -len(".yaml")] + ".dump"


@pytest.mark.parametrize("path", [WALL, TIMED, SHRINK, SHEARED])
def test_the_same_snapshots_as_the_text_dump_of_the_run(path):
    """Exactly the same, not within a tolerance: 'dump yaml' prints the data with the 'dump custom'
    formats (%g for floats, %d for integers), so both files hold the same characters for every value;
    the box is printed as the shortest repr in yaml, with %-1.16e (17 digits) in the text dump: both
    round-trip the same double; the time is %.16g in both. The same characters parse to the same
    doubles, and the Snapshot is built by the same code, so the printed precision (velocity_quantum),
    the tilt and its rate come out the same too."""
    yaml, text = list(iter_frames(path)), list(iter_frames(_text_twin(path)))
    assert len(yaml) == len(text) == 4
    for a, b in zip(yaml, text):
        for name in ("positions", "velocities", "diameters", "ids", "box", "omegas", "masses"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert (a.periodic, a.timestep, a.units) == (b.periodic, b.timestep, b.units)
        assert a.time == b.time or (np.isnan(a.time) and np.isnan(b.time))
        for key in ("boundary", "columns", "printed_precision", "velocity_quantum", "tilt", "tilt_rate", "types"):
            assert (key in a.attrs) == (key in b.attrs), key
            if key in a.attrs:
                np.testing.assert_array_equal(a.attrs[key], b.attrs[key], err_msg=key)
    assert [s.timestep for s in yaml] == STEPS


def test_format_from_content_and_name(tmp_path):
    assert get_reader(WALL).format == "lammps-yaml"
    plain = tmp_path / "wall.txt"  # no telling name: the content ('---', 'creator: LAMMPS')
    shutil.copy(WALL, plain)
    assert get_reader(str(plain)).format == "lammps-yaml"
    other = tmp_path / "config.yaml"  # another YAML file, chosen by its name: refused clearly
    other.write_text("name: run\nsteps: 10\n")
    with pytest.raises(NeqdiagError, match=r"config.yaml, frame 0, line 1: expected '---', the start of the YAML "
                                           r"document of frame 0, found 'name: run'"):
        list(iter_frames(str(other)))


def test_boundary_flags_box_and_omegas():
    s = next(iter(iter_frames(WALL)))
    assert s.periodic == (True, True, False) and s.attrs["boundary"] == "pp pp ff"
    np.testing.assert_array_equal(s.box, [[0, 0.01], [0, 0.01], [0, 0.02]])
    assert s.omegas.shape == (200, 3) and s.n_particles == 200
    assert np.all(s.diameters == 0.001)


def test_shrink_wrapped_axis():
    frames = list(iter_frames(SHRINK))
    assert all(f.attrs["boundary"] == "pp pp fs" and f.periodic == (True, True, False) for f in frames)
    tops = [f.box[2, 1] for f in frames]
    assert len(set(tops)) == 4  # the upper z bound follows the particles
    assert all(np.all(f.positions[:, 2] <= f.box[2, 1]) for f in frames)


def test_triclinic_box_and_its_shear_rate():
    """The 4th box row '[ xy, xz, yz ]': a bounding box to the true box, particles into the orthogonal
    cell; d(xy)/dt = erate x ly = 20 1/s x 0.01 m (in.granular)."""
    frames = list(iter_frames(SHEARED))
    np.testing.assert_allclose(frames[0].attrs["tilt"], [0.001, 0, 0])
    for f in frames:
        # xhi = xhi_bound - xy: one rounding (0.009999999999999998 for frame 0's 0.011 - 0.001)
        np.testing.assert_allclose(f.box, [[0, 0.01], [0, 0.01], [0, 0.01]], rtol=0, atol=1e-17)
        assert np.all((f.positions >= f.box[:, 0]) & (f.positions < f.box[:, 1]))
        # erate 20 x ly 0.01 from tilts printed to 16 digits and times step x dt: a few roundings (1e-16 each)
        np.testing.assert_allclose(f.attrs["tilt_rate"], [20 * 0.01, 0, 0], rtol=1e-14)


def test_time_and_units_lines_present_and_absent():
    assert all(np.isnan(s.time) for s in iter_frames(WALL))  # no time: line
    # step x dt, one rounding each way (LAMMPS's %.16g of its own product): 1e-15 relative
    assert [s.time for s in iter_frames(WALL, dt=1e-6)] == pytest.approx([k * 1e-6 for k in STEPS], rel=1e-15)
    timed = list(iter_frames(TIMED, dt=1.0))  # a 'time:' line wins over dt
    assert [s.time for s in timed] == pytest.approx([k * 1e-6 for k in STEPS], rel=1e-15)
    # units: the file says si, which wins over the caller's guess; without the line the guess is used
    assert next(iter(iter_frames(TIMED, units="cgs"))).box[2, 1] == pytest.approx(0.02, rel=1e-15)
    cgs = next(iter(iter_frames(WALL, units="cgs")))
    assert cgs.units == "cgs" and cgs.box[2, 1] == pytest.approx(0.02 * 0.01, rel=1e-15)  # cm to m: one product
    assert timed[1].attrs["thermo"] == {"Step": 5000.0, "Atoms": 200.0, "KinEng": 9.056699609291314e-05}  # as printed


def test_frames_and_time_range_select_from_the_index():
    assert [s.timestep for s in iter_frames(WALL, frames="1:3")] == [5000, 10000]
    assert [s.timestep for s in iter_frames(TIMED, time_range="0.004:0.011")] == [5000, 10000]
    assert [s.timestep for s in iter_frames(WALL, frames="-1")] == [15000]
    with pytest.raises(NeqdiagError, match="frame 0 has no time; --time-range needs a 'time:' line in the dump"):
        list(iter_frames(WALL, time_range="0:1"))


def test_a_gzipped_copy_reads_as_the_plain_file(tmp_path):
    gz = tmp_path / "wall_time.yaml.gz"
    with open(TIMED, "rb") as src, gzip.open(gz, "wb") as dst:
        dst.write(src.read())
    assert get_reader(str(gz)).format == "lammps-yaml"
    for a, b in zip(iter_frames(str(gz), frames="1:4"), iter_frames(TIMED, frames="1:4")):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.time == b.time


def _wall_text():
    with open(WALL) as fh:
        return fh.read()


def _damaged(tmp_path, edit, name="bad.yaml"):
    """wall.yaml with its lines edited by ``edit`` (a function of the list of lines)."""
    lines = _wall_text().split("\n")
    path = tmp_path / name
    path.write_text("\n".join(edit(lines)))
    return str(path)


def _set(i, text):
    def edit(lines):
        lines[i - 1] = text  # file line i
        return lines
    return edit


def _replace(i, old, new):
    def edit(lines):
        assert old in lines[i - 1]
        lines[i - 1] = lines[i - 1].replace(old, new, 1)
        return lines
    return edit


DATA_LINE = FIRST_DATA + 4  # a data line of frame 0 (particle id 16)


@pytest.mark.parametrize("edit, message", [
    (_replace(DATA_LINE, " , 0, ]", ", ]"),
     rf"frame 0, line {DATA_LINE}: expected 12 values \(keywords: id type x y z vx vy vz radius omegax omegay "
     r"omegaz\), found 11 in '- \[ 16 , 1 "),
    (_replace(DATA_LINE, " , 1 , ", " , 1 , abc"),
     rf"frame 0, line {DATA_LINE}: value 'abc0\.\d+' of column x is not a number"),
    (_replace(DATA_LINE, " ]", ""),
     rf"frame 0, line {DATA_LINE}: expected a data line '- \[ value, value, \.\.\. \]', found '- \[ 16 "),
    (_replace(DATA_LINE, " , 1 , ", " , 1 , inf , "), rf"frame 0, line {DATA_LINE}: expected 12 values"),
    (_replace(DATA_LINE, "0.00761438", "-inf"), rf"frame 0, line {DATA_LINE}: non-finite value -inf in column x"),
    (_replace(DATA_LINE, "- [ 16 ,", "- [ 173 ,"),
     rf"frame 0, line {DATA_LINE}: duplicated particle id 173 \(also on line {FIRST_DATA}\)"),
    (_replace(DATA_LINE, "- [ 16 ,", "- [ 16.5 ,"), rf"frame 0, line {DATA_LINE}: id must be an integer, found 16.5"),
    (_replace(10, "keywords", "kewords"), r"frame 0, line 11: the header of frame 0 \(from line 1\) lacks 'keywords:'"),
    (_set(4, "natoms: 2x0"), r"frame 0, line 4: expected an integer for 'natoms', found '2x0'"),
    (_set(4, "natoms: 199"), rf"frame 0, line {FIRST_DATA + 199}: more data lines than 'natoms: 199' announced: "
                             r"expected the '\.\.\.' that closes frame 0, found '- \["),
    (_set(4, "natoms: 201"), rf"frame 0, line {FIRST_DATA + 200}: fewer data lines than 'natoms: 201' announced: "
                             r"found '\.\.\.' after 200 data line\(s\)"),
    (_set(FRAME_LINES, ""),
     rf"frame 0, line {FRAME_LINES}: expected the '\.\.\.' that closes frame 0 after its 200 data lines, found ''"),
    (_set(5, "boundary: [ p, p, p, p, f, ]"), r"frame 0, line 5: expected six boundary flags such as "
                                              r"'\[ p, p, p, p, f, f, \]', found '\[ p, p, p, p, f, \]'"),
    (_set(9, "  - [ 0.02, 0 ]"), r"frame 0, line 9: the z bounds 0.02 0 do not give a finite, positive box length"),
    (_set(8, "  - [ 0, ]"), r"frame 0, line 8: expected 2 numbers '\[ v, v \]' for the y bounds, found '- \[ 0, \]'"),
    (_set(2, "creator: OVITO"), r"frame 0, line 2: expected 'creator: LAMMPS', found 'creator: 'OVITO''"),
    (_set(3, "timestep 0"), r"frame 0, line 3: expected a 'key: value' line of the frame header, found 'timestep 0'"),
])
def test_damaged_files_are_one_line_errors(tmp_path, edit, message):
    path = _damaged(tmp_path, edit)
    with pytest.raises(NeqdiagError, match=rf"^{path}, " + message):
        list(iter_frames(path))


@pytest.mark.parametrize("cut, why", [
    (lambda text: text[:-3000], r"frame 3 is truncated \(1\d\d of 200 data lines\)"),
    (lambda text: text[: text.rindex("...")], r"frame 3 is truncated \(the '\.\.\.' that closes it is missing\)"),
    # inside 'timestep: 15000', file line 3 x 212 + 3
    (lambda text: text[: text.rindex("---") + 30], r"file ends inside the header of frame 3, in line 639"),
])
def test_the_cut_last_frame_of_a_killed_run_is_left_out_with_a_warning(tmp_path, cut, why):
    path = tmp_path / "cut.yaml"
    path.write_text(cut(_wall_text()))
    with pytest.warns(UserWarning, match=rf"cut.yaml: {why}; ignoring the incomplete last frame"):
        assert [s.timestep for s in iter_frames(str(path))] == STEPS[:3]


def test_a_file_cut_inside_its_first_frame_holds_nothing_to_analyse(tmp_path):
    path = tmp_path / "cut.yaml"
    path.write_text(_wall_text()[:5000])
    with pytest.raises(NeqdiagError, match=r"cut.yaml: frame 0 is truncated \(\d+ of 200 data lines\): the file "
                                           "holds no complete frame"):
        list(iter_frames(str(path)))


def test_a_cut_gzip_stream_gives_the_frames_before_the_cut(tmp_path):
    data = gzip.compress(_wall_text().encode())
    path = tmp_path / "cut.yaml.gz"
    path.write_bytes(data[: len(data) * 2 // 3])
    with pytest.warns(UserWarning, match=r"the compressed stream ends early: file cut short\); ignoring the "
                                         "incomplete last frame"):
        frames = list(iter_frames(str(path)))
    assert 1 <= len(frames) <= 3 and [s.timestep for s in frames] == STEPS[: len(frames)]


def test_a_frame_without_atoms(tmp_path):
    """A dump of a group can have 'natoms: 0' and no data line (every particle gone, or none inserted yet)."""
    text = _wall_text()
    empty = text[: text.index("data:\n") + 6].replace("natoms: 200", "natoms: 0")
    path = tmp_path / "empty.yaml"
    path.write_text(text + empty.replace("timestep: 0", "timestep: 20000") + "...\n")
    frames = list(iter_frames(str(path)))
    assert [s.n_particles for s in frames] == [200, 200, 200, 200, 0]
    assert frames[-1].timestep == 20000 and frames[-1].positions.shape == (0, 3)


def test_info_analyze_and_convert_on_the_command_line(tmp_path, capsys):
    assert main(["info", TIMED, SHEARED]) == 0
    out = capsys.readouterr().out
    assert "wall_time.yaml: lammps-yaml, 4 frame(s), 200 particles" in out
    assert "time 0 to 0.015 s" in out and "triclinic tilt xy xz yz = 0.001 0 0 m" in out
    assert main(["analyze", WALL, "--dt", "1e-6", "--frames", "1:", "--cells", "3", "3", "4", "--restitution", "0.9",
                 "-o", str(tmp_path / "a.nc"), "--summary", str(tmp_path / "a.json"), "--quiet"]) == 0
    dump = tmp_path / "c.dump"
    assert main(["convert", TIMED, "-o", str(dump)]) == 0
    for a, b in zip(iter_frames(str(dump)), iter_frames(TIMED)):
        # values printed with 6 digits come back exactly from the 9 digits convert writes (and the
        # velocities keep their %g): the same decimal, the same double
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        assert a.time == b.time
    assert main(["analyze", str(tmp_path / "nope.yaml"), "--cells", "1", "1", "1", "-o", str(tmp_path / "b.nc")]) == 2


def test_a_shrink_wrapped_yaml_dump_gets_the_grid_of_its_text_twin():
    """boundary p p fs: the grid spans the union of the frames' boxes along z, from the frame index, as for
    the text dump (the first frame's box alone would leave later particles outside the grid)."""
    from neqdiag.pipeline import analyze

    kw = dict(cells=(3, 3, 4), restitution=0.9, reader_options={"dt": 1e-6})
    a, _ = analyze(SHRINK, **kw)
    b, _ = analyze(_text_twin(SHRINK), **kw)
    top = max(f.box[2, 1] for f in iter_frames(SHRINK))  # the last frame's: 0.037 m, the first's 0.020 m
    # cell centres lo + (k + 1/2) h: a sum and a product of the box bounds, two roundings each
    np.testing.assert_allclose(a["z"].values, (np.arange(4) + 0.5) * top / 4, rtol=1e-15)
    for c in ("x", "y", "z"):
        np.testing.assert_array_equal(a[c].values, b[c].values)
    for name in ("eps_s", "theta", "I_s", "Kn_frac", "Kn_gran", "Kn_vel"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_crlf_line_ends_read_as_lf(tmp_path):
    """LAMMPS built on Windows opens its dumps in text mode: every line ends with CR LF."""
    path = tmp_path / "win.yaml"
    path.write_bytes(_wall_text().replace("\n", "\r\n").encode())
    for a, b in zip(iter_frames(str(path)), iter_frames(WALL)):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        np.testing.assert_array_equal(a.attrs["velocity_quantum"], b.attrs["velocity_quantum"])


def test_columns_option_maps_renamed_keywords(tmp_path):
    """Velocities dumped as compute columns (keywords 'c_v[1]' ...) are mapped as for a text dump."""
    path = tmp_path / "renamed.yaml"
    path.write_text(_wall_text().replace("vx, vy, vz,", "c_v[1], c_v[2], c_v[3],"))
    with pytest.raises(NeqdiagError, match=r"renamed.yaml, frame 0, line 10: missing velocity column\(s\) vx vy vz"):
        list(iter_frames(str(path)))
    got = next(iter(iter_frames(str(path), columns={"vx": "c_v[1]", "vy": "c_v[2]", "vz": "c_v[3]"})))
    np.testing.assert_array_equal(got.velocities, next(iter(iter_frames(WALL))).velocities)


def _changed(exc, frame):
    msg = str(exc.value)
    assert "changed while being read" in msg, msg
    assert msg.startswith(f"{exc.value.path}, frame {frame}: "), msg


def test_a_file_replaced_while_read_is_an_error_naming_the_frame(tmp_path):
    """mv of another yaml dump over the one read, between two frames: the new file's bytes are not read at
    the old file's offsets (as the text reader, tests/io/test_lammps_changed.py)."""
    path = str(tmp_path / "w.yaml")
    shutil.copy(WALL, path)
    it = iter(get_reader(path)(path))
    assert next(it).timestep == STEPS[0]
    shutil.copy(TIMED, tmp_path / "new.yaml")
    os.replace(tmp_path / "new.yaml", path)
    with pytest.raises(NeqdiagError) as exc:
        next(it)
    _changed(exc, 1)
    assert "replaced" in str(exc.value)


def test_a_file_shrunk_while_read_is_an_error_naming_the_frame(tmp_path):
    """Truncated in place inside frame 2 while frame 0 is analysed: an error at frame 1 (the file shrank),
    not frames 1 and 2 read from what is left; truncated before the reading (after the index), frame 2
    was complete when indexed."""
    path = str(tmp_path / "w.yaml")
    shutil.copy(WALL, path)
    with open(WALL, "rb") as fh:
        lines = fh.readlines()
    cut = sum(len(line) for line in lines[: 2 * FRAME_LINES + FIRST_DATA + 50])  # 50 data lines into frame 2
    reader = get_reader(path)(path)
    it = iter(reader)
    assert next(it).timestep == STEPS[0]
    os.truncate(path, cut)
    with pytest.raises(NeqdiagError) as exc:
        list(it)
    _changed(exc, 1)
    assert "shrank" in str(exc.value)
    shutil.copy(WALL, path)
    reader = get_reader(path)(path)
    infos = reader.index()
    os.truncate(path, cut)
    with pytest.raises(NeqdiagError) as exc:
        list(reader.read(infos[2:]))
    _changed(exc, 2)
    assert "frame 2 was complete" in str(exc.value)
