"""LAMMPS / LIGGGHTS binary dumps (``*.bin``): real files from LAMMPS (2 MPI ranks) and LIGGGHTS 3.8.0,
read against the text dumps the same runs wrote of the same frames."""

import gzip
import os
import shutil
import struct
import warnings

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import get_reader, iter_frames

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
BIN = os.path.join(DATA, "lammps", "binary")  # in.binary: LAMMPS on 2 ranks, a tilting sheared box
SHEAR_BIN = os.path.join(BIN, "dump.shear.bin")
SHEAR_TXT = os.path.join(BIN, "dump.shear.txt.lammps")  # the same frames with %.17g: the doubles exactly
LIGGGHTS_BIN = os.path.join(DATA, "liggghts", "dump.insert.bin")  # old format: no column names
LIGGGHTS_TXT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")
LIGGGHTS_COLUMNS = "id=1,type=2,x=3,y=4,z=5,vx=6,vy=7,vz=8,radius=9,mass=10"  # its in.insert's dump command


def _by_id(s):
    return np.argsort(s.ids)


def test_binary_frames_are_the_text_frames_bit_for_bit():
    """A revision-2 binary dump (column names, unit style, time; 2 chunks per frame, one per rank; a tilted
    box that fix deform flips) reads as its 17-digit text twin: every array, the box, the tilt and its rate,
    the time. Only the printed precision differs: exact doubles carry none."""
    assert get_reader(SHEAR_BIN).format == "lammps-binary"
    binary, text = list(iter_frames(SHEAR_BIN)), list(iter_frames(SHEAR_TXT))
    assert len(binary) == len(text) == 4
    for a, b in zip(binary, text):
        for name in ("positions", "velocities", "diameters", "masses", "ids", "box"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert (a.timestep, a.time, a.periodic, a.units) == (b.timestep, b.time, b.periodic, b.units)
        np.testing.assert_array_equal(a.attrs["tilt"], b.attrs["tilt"])
        np.testing.assert_array_equal(a.attrs["tilt_rate"], b.attrs["tilt_rate"])
        assert a.attrs["remapped_particles"] == b.attrs["remapped_particles"]
        np.testing.assert_array_equal(a.attrs["types"], b.attrs["types"])
        assert "velocity_quantum" not in a.attrs and "velocity_quantum" in b.attrs


def test_dump_atom_binary_scaled_positions():
    """``dump atom`` to a .bin file: id type xs ys zs (scaled by the tilted box), no velocities: positions
    equal the text twin's to the rounding of xs * L + lo (a few ulp of 8 mm: 1e-17 m)."""
    with pytest.warns(UserWarning, match="frame 1: 1 particle.* shifted by a lattice vector .* tilt rate is unknown"):
        atom = list(iter_frames(os.path.join(BIN, "dump.atom.bin"), diameter=0.0005, need_velocity=False))
    text = list(iter_frames(SHEAR_TXT))
    for a, b in zip(atom, text):
        assert a.timestep == b.timestep and a.n_particles == b.n_particles == 120
        np.testing.assert_allclose(a.positions[_by_id(a)], b.positions[_by_id(b)], rtol=0, atol=1e-17)


def test_per_rank_binary_pieces_merge_into_the_whole_dump():
    """``dump ... dump.proc.%.bin`` on 2 ranks: the two files are merged frame by frame into the gathered dump."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 'pieces of one dump' notice
        merged = list(iter_frames([os.path.join(BIN, f"dump.proc.{r}.bin") for r in (0, 1)]))
    whole = list(iter_frames(SHEAR_BIN))
    assert len(merged) == len(whole)
    for a, b in zip(merged, whole):
        assert a.timestep == b.timestep and a.n_particles == b.n_particles
        np.testing.assert_array_equal(a.positions[_by_id(a)], b.positions[_by_id(b)])
        np.testing.assert_array_equal(a.velocities[_by_id(a)], b.velocities[_by_id(b)])


def test_liggghts_binary_needs_its_column_names_and_then_reads_as_its_text_dump():
    """LIGGGHTS 3.8.0 writes the old format (no magic string, no column names): without --columns the
    error says how to name them; with them the frames are the text dump's, to its %g printing (6
    significant digits: at most half a unit of the 6th digit of each value)."""
    with pytest.raises(NeqdiagError, match=r"dump.insert.bin, frame 0: a binary dump without column names "
                                           r"\(LIGGGHTS, or LAMMPS before 2019\): name its 10 columns .* --columns "
                                           r"id=1,type=2,x=3,y=4,z=5,vx=6,vy=7,vz=8,radius=9,mass=10"):
        list(iter_frames(LIGGGHTS_BIN))
    from neqdiag.io.columns import parse_mapping

    binary = list(iter_frames(LIGGGHTS_BIN, columns=parse_mapping(LIGGGHTS_COLUMNS)))
    text = list(iter_frames(LIGGGHTS_TXT))
    assert [s.timestep for s in binary] == [s.timestep for s in text] == list(range(0, 20001, 4000))
    assert binary[0].n_particles == 0
    assert binary[1].attrs["columns"] == ("id type x y z vx vy vz radius mass (as --columns names them: the file "
                                          "holds no names)")
    for a, b in zip(binary[1:], text[1:]):
        np.testing.assert_array_equal(a.box, b.box)
        for name in ("positions", "velocities", "diameters", "masses"):
            x, y = getattr(a, name)[_by_id(a)], getattr(b, name)[_by_id(b)]
            np.testing.assert_array_less(np.abs(x - y), 5e-6 * np.abs(y) + 1e-300, err_msg=name)


def test_liggghts_binary_analyses_on_the_command_line(tmp_path):
    from neqdiag.cli import main

    out = tmp_path / "a.nc"
    assert main(["analyze", LIGGGHTS_BIN, "--columns", LIGGGHTS_COLUMNS, "--cells", "2", "1", "4", "--restitution",
                 "0.9", "-o", str(out), "--summary", str(tmp_path / "a.json"), "--quiet"]) == 0
    import xarray as xr

    with xr.open_dataset(out) as ds:
        assert ds.sizes["frame"] == 6


def test_analysis_of_the_binary_dump_is_that_of_its_text_twin():
    """The same particles give the same fields; only the precision floor of theta differs (none for exact
    doubles, 1e-17 relative from the text's 17 digits), far below every theta here."""
    from neqdiag.pipeline import analyze

    a, _ = analyze(SHEAR_BIN, cells=(3, 3, 1), restitution=0.9)
    b, _ = analyze(SHEAR_TXT, cells=(3, 3, 1), restitution=0.9)
    for name in ("eps_s", "u_x", "theta", "I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_frac", "Kn_gran", "Kn_vel"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    np.testing.assert_array_equal(a["flags"].values, b["flags"].values)
    assert float(b["theta_floor"].max()) < 1e-12 * float(b["theta"].min())


def test_frame_selection_reads_only_the_frames_asked():
    got = list(iter_frames(SHEAR_BIN, frames="1:3"))
    assert [s.timestep for s in got] == [3000, 4000]


# --- files made here from the real one: other byte order, cut short, damaged --------------------------------


def _frames_of(path):
    """The frames of a revision-2 file as (header fields, chunks of doubles), read by this test's own
    walk of the layout (LAMMPS src/dump_custom.cpp header_binary*, tools/binary2txt.cpp)."""
    raw, at, frames = open(path, "rb").read(), 0, []

    def take(fmt):
        nonlocal at
        v = struct.unpack_from("<" + fmt, raw, at)
        at += struct.calcsize("<" + fmt)
        return v

    while at < len(raw):
        (marker,) = take("q")
        magic = raw[at:at - marker]
        at -= marker
        endian, revision, step, natoms, tri = take("iiqqi")
        boundary = take("6i")
        box = take("9d" if tri == 1 else "6d")
        (size_one,) = take("i")
        (nu,) = take("i")
        units = raw[at:at + nu]
        at += nu
        (has_time,) = take("b")
        time = take("d") if has_time else ()
        (nc,) = take("i")
        cols = raw[at:at + nc]
        at += nc
        (nchunk,) = take("i")
        chunks = []
        for _ in range(nchunk):
            (n,) = take("i")
            chunks.append(np.frombuffer(raw, "<f8", n, at))
            at += 8 * n
        frames.append(dict(magic=magic, revision=revision, step=step, natoms=natoms, tri=tri, boundary=boundary,
                           box=box, size_one=size_one, units=units, time=time, cols=cols, chunks=chunks))
    return frames


def _write(path, frames, order="<"):
    with open(path, "wb") as fh:
        _write_to(fh, frames, order)


def _write_to(fh, frames, order="<"):
    for f in frames:
        w = lambda fmt, *v: fh.write(struct.pack(order + fmt, *v))  # noqa: E731
        w("q", -len(f["magic"]))
        fh.write(f["magic"])
        w("iiqqi", 1, f["revision"], f["step"], f["natoms"], f["tri"])
        w("6i", *f["boundary"])
        w(f"{len(f['box'])}d", *f["box"])
        w("i", f["size_one"])
        w("i", len(f["units"]))
        fh.write(f["units"])
        w("b", len(f["time"]))
        if f["time"]:
            w("d", *f["time"])
        w("i", len(f["cols"]))
        fh.write(f["cols"])
        w("i", len(f["chunks"]))
        for c in f["chunks"]:
            w("i", len(c))
            fh.write(np.asarray(c, order + "f8").tobytes())


def test_the_walk_of_this_test_reads_the_real_file_whole():
    frames = _frames_of(SHEAR_BIN)
    assert len(frames) == 4 and all(len(f["chunks"]) == 2 for f in frames)
    assert frames[0]["magic"] == b"DUMPCUSTOM" and frames[0]["units"] == b"si" and frames[1]["units"] == b""


def test_big_endian_file_reads_as_the_little_endian_one(tmp_path):
    """A file from a big-endian machine (the marker, the endian flag and every number in that order)."""
    big = tmp_path / "be.bin"
    _write(big, _frames_of(SHEAR_BIN), order=">")
    assert get_reader(str(big)).format == "lammps-binary"  # found by content, not only by name
    for a, b in zip(iter_frames(str(big)), iter_frames(SHEAR_BIN)):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.velocities, b.velocities)
        assert a.time == b.time and a.timestep == b.timestep


def test_a_truncated_last_frame_is_left_out_with_a_warning(tmp_path):
    cut = tmp_path / "cut.bin"
    raw = open(SHEAR_BIN, "rb").read()
    cut.write_bytes(raw[:len(raw) - 100])
    with pytest.warns(UserWarning, match=r"cut.bin: frame 3 is truncated \(the file ends at byte \d+, inside it\); "
                                         "ignoring the incomplete last frame"):
        assert [s.timestep for s in iter_frames(str(cut))] == [2000, 3000, 4000]
    first = tmp_path / "first.bin"
    first.write_bytes(raw[:300])
    with pytest.raises(NeqdiagError, match="first.bin: the file ends inside its first frame"):
        list(iter_frames(str(first)))


def test_a_tail_of_nul_bytes_is_a_cut(tmp_path):
    """A crash of the file system can leave the file its length with its last blocks never written (zeros).
    Zeros from inside a frame to the end, a whole atom row or more (no real row is all zero: its radius, id
    and mass are not), cut the file there with a warning; it read as values (frame 3: 'duplicated particle id
    0'). In the first frame it is the error that no frame is complete; a few zero bytes are a last row's
    values, read and checked as such."""
    raw = open(SHEAR_BIN, "rb").read()
    from neqdiag.io.lammps_binary import LammpsBinaryReader

    offsets = [f.offset for f in LammpsBinaryReader(SHEAR_BIN).index()]
    path = tmp_path / "z.bin"
    for j, frames in [(offsets[3] + 5, 3), ((offsets[3] + len(raw)) // 2, 3), (offsets[2] - 1, 1),
                      (len(raw) - 200, 3)]:
        path.write_bytes(raw[:j] + bytes(len(raw) - j))
        with pytest.warns(UserWarning, match=r"z.bin: the file ends in NUL bytes from byte \d+ on, in frame "
                                             rf"{frames} \(blocks a crash .*\); ignoring the incomplete last frame"):
            got = list(iter_frames(str(path)))
        assert [s.timestep for s in got] == [2000, 3000, 4000][:frames]
    path.write_bytes(raw[:500] + bytes(len(raw) - 500))
    with pytest.raises(NeqdiagError, match=r"z.bin: the file ends in NUL bytes from byte \d+ on, in frame 0 .*: the "
                                           "file holds no complete frame"):
        list(iter_frames(str(path)))
    path.write_bytes(raw[:-8] + bytes(8))  # the last row's last value (its mass) 0: that row's own error
    with pytest.raises(NeqdiagError, match=r"frame 3: mass must be positive, found 0.0"):
        list(iter_frames(str(path)))


def test_damaged_headers_are_clear_errors(tmp_path):
    frames = _frames_of(SHEAR_BIN)[:2]
    bad = dict(frames[1], natoms=frames[1]["natoms"] + 5)  # the chunks hold 120 atoms, the header says 125
    path = tmp_path / "count.bin"
    _write(path, [frames[0], bad])
    with pytest.raises(NeqdiagError, match=r"count.bin, frame 1: (its chunks hold 120 atoms; the header says 125|"
                                           r"a chunk of)"):
        list(iter_frames(str(path)))
    path = tmp_path / "names.bin"
    _write(path, [dict(frames[0], cols=b"id type x y z")])
    with pytest.raises(NeqdiagError, match=r"names.bin, frame 0: 5 column names \(id type x y z\) for 10 values "
                                           r"per atom \(byte 0\)"):
        list(iter_frames(str(path)))
    path = tmp_path / "grid.bin"
    _write(path, [dict(frames[0], magic=b"DUMPGRID")])
    with pytest.raises(NeqdiagError, match=r"grid.bin, frame 0: header names the format b'DUMPGRID'; expected one of "
                                           "DUMPCUSTOM, DUMPATOM"):
        list(iter_frames(str(path)))
    noise = tmp_path / "noise.bin"
    noise.write_bytes(np.random.default_rng(3).bytes(5000))
    with pytest.raises(NeqdiagError, match="noise.bin"):
        list(iter_frames(str(noise)))


def test_compressed_binary_dump_is_refused_with_a_reason(tmp_path):
    gz = tmp_path / "dump.shear.bin.gz"
    with open(SHEAR_BIN, "rb") as src, gzip.open(gz, "wb") as dst:
        shutil.copyfileobj(src, dst)
    with pytest.raises(NeqdiagError, match="a compressed binary dump: decompress it first"):
        list(iter_frames(str(gz)))


def test_general_triclinic_header_reads_as_the_restricted_one(tmp_path):
    """``dump_modify triclinic/general yes`` writes triclinic = 2 and the edge vectors a, b, c and the origin
    instead of the bounding box and tilts. The real file's restricted box (a along x, b in the xy plane)
    written that way reads as the original: the same box, tilt and particles."""
    frames = []
    for f in _frames_of(SHEAR_BIN):
        xlo_b, xhi_b, ylo_b, yhi_b, zlo_b, zhi_b, xy, xz, yz = f["box"]
        xlo, xhi = xlo_b - min(0, xy, xz, xy + xz), xhi_b - max(0, xy, xz, xy + xz)  # LAMMPS Howto triclinic
        ylo, yhi = ylo_b - min(0, yz), yhi_b - max(0, yz)
        a, b, c = (xhi - xlo, 0, 0), (xy, yhi - ylo, 0), (xz, yz, zhi_b - zlo_b)
        frames.append(dict(f, tri=2, box=(*a, *b, *c, xlo, ylo, zlo_b)))
    general = tmp_path / "general.bin"
    _write(general, frames)
    for g, r in zip(iter_frames(str(general)), iter_frames(SHEAR_BIN)):
        np.testing.assert_allclose(g.box, r.box, rtol=0, atol=1e-18)
        np.testing.assert_allclose(g.attrs["tilt"], r.attrs["tilt"], rtol=0, atol=1e-18)
        np.testing.assert_allclose(g.positions, r.positions, rtol=0, atol=1e-17)


@pytest.mark.parametrize("column, value, message", [
    (0, 7.5, r"id must be an integer, found 7.5 \(atom 3\)"),
    (1, -1.0, r"type must be a non-negative integer, found -1.0 \(atom 3\)"),
    (2, np.nan, r"non-finite value nan in column x \(atom 3\)"),
    (8, 0.0, r"radius must be positive, found 0.0 \(atom 3\)"),
])
def test_bad_values_name_the_frame_and_atom(tmp_path, column, value, message):
    frames = _frames_of(SHEAR_BIN)[:1]
    chunk = frames[0]["chunks"][0].copy().reshape(-1, frames[0]["size_one"])
    chunk[2, column] = value
    frames[0]["chunks"][0] = chunk.reshape(-1)
    path = tmp_path / "bad.bin"
    _write(path, frames)
    with pytest.raises(NeqdiagError, match=r"bad.bin, frame 0: " + message):
        list(iter_frames(str(path)))


def test_repeated_id_names_both_atoms(tmp_path):
    frames = _frames_of(SHEAR_BIN)[:1]
    chunk = frames[0]["chunks"][0].copy().reshape(-1, frames[0]["size_one"])
    chunk[4, 0] = chunk[1, 0]
    frames[0]["chunks"][0] = chunk.reshape(-1)
    path = tmp_path / "dup.bin"
    _write(path, frames)
    with pytest.raises(NeqdiagError, match=rf"dup.bin, frame 0: duplicated particle id {int(chunk[1, 0])} \(also "
                                           r"atom 2\) \(atom 5\)"):
        list(iter_frames(str(path)))


def test_a_shrink_wrapped_binary_dump_gets_the_grid_of_its_text_twin():
    """boundary p s m: the box follows the particles, so the grid spans the union of the frames' boxes, from
    the frame index (headers only), for a binary dump as for a text one (the binary got the first frame's
    box, and a later frame's particles fell outside it: an error)."""
    from neqdiag.pipeline import analyze

    shrink = os.path.join(BIN, "shrink")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # 2 cells along the periodic x
        a, _ = analyze(os.path.join(shrink, "dump.shrink.bin"), cells=(2, 2, 2), restitution=0.9)
        b, _ = analyze(os.path.join(shrink, "dump.shrink.txt.lammps"), cells=(2, 2, 2), restitution=0.9)
    for c in ("x", "y", "z"):
        np.testing.assert_array_equal(a[c].values, b[c].values)
    for name in ("eps_s", "theta", "I_s", "Kn_frac", "Kn_gran", "Kn_vel"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_time_range_bounds_take_the_frames_on_them():
    """The binary's times are LAMMPS's doubles (step 400 x 1e-6 s = 0.00039999999999999996), its text twin's
    the 16 printed digits (0.0004): --time-range 0.0004:0.0008 takes the same 3 frames from both (the
    binary lost its first); the bounds allow 1e-12 of themselves for that rounding."""
    shrink = os.path.join(BIN, "shrink")
    got = [[s.timestep for s in iter_frames(os.path.join(shrink, f), time_range="0.0004:0.0008")]
           for f in ("dump.shrink.bin", "dump.shrink.txt.lammps")]
    assert got[0] == got[1] == [400, 600, 800]


def test_time_range_without_times_says_how_to_get_them():
    from neqdiag.io.columns import parse_mapping

    with pytest.raises(NeqdiagError, match=r"has no time; --time-range needs the time in the dump \(dump_modify "
                                           r"time yes; LAMMPS since 2019\) or --dt"):
        list(iter_frames(LIGGGHTS_BIN, columns=parse_mapping(LIGGGHTS_COLUMNS), time_range="0:1"))


def test_info_of_a_binary_dump_without_column_names():
    """`neqdiag info` says what the headers of an old binary dump hold, and how to name its columns."""
    from neqdiag.io.info import describe, format_info

    text = format_info(describe(LIGGGHTS_BIN))
    assert "lammps-binary, 6 frame(s), 0 to 300 particles" in text and "timesteps 0 to 20000" in text
    assert "columns: 10 without names (name them in the order of the dump command: --columns" in text
    assert "box [0, 0.02] x [0, 0.01] x [0, 0.04] m; periodic: none" in text


def test_a_damaged_middle_frame_is_an_error_not_a_truncation(tmp_path):
    """A length in frame 2's header that points past the end (a damaged file, not a cut one) was taken for a
    truncated last frame: frames 2 and 3 were dropped with a warning. Text lengths are bounded, and a frame
    whose chunks run past the end though the bytes left would hold it is called damaged."""
    frames = _frames_of(SHEAR_BIN)
    path = tmp_path / "mid.bin"
    _write(path, frames)
    raw = bytearray(path.read_bytes())
    at = sum(len(_one(f)) for f in frames[:2])  # frame 2's start
    units_len = at + 8 + 10 + 8 + 16 + 4 + 24 + 72 + 4  # marker, magic, endian+revision, step+natoms, tri, bounds...
    raw[units_len:units_len + 4] = (500000).to_bytes(4, "little")
    path.write_bytes(bytes(raw))
    with pytest.raises(NeqdiagError, match=r"mid.bin, frame 2: the length of the unit style is 500000 bytes; "
                                           r"expected 0 to 64 \(a damaged header\)"):
        list(iter_frames(str(path)))
    # chunks that hold fewer values than the header says: named, not read as a shorter frame
    bad = [dict(f) for f in frames]
    bad[1]["chunks"] = [bad[1]["chunks"][0], bad[1]["chunks"][1][:-10]]  # frame 1 ten values short
    path = tmp_path / "short.bin"
    _write(path, bad)
    with pytest.raises(NeqdiagError, match=r"short.bin, frame 1: its chunks hold 119 atoms; the header says 120"):
        list(iter_frames(str(path)))


def _one(frame):
    import io as _io

    buf = _io.BytesIO()
    _write_to(buf, [frame])
    return buf.getvalue()


def test_info_on_a_text_dump_and_its_binary_twin_describes_both(capsys):
    """Both begin at the same step in the same box, so they were taken for per-rank pieces of one dump, and
    the probe of the binary one (no column names) failed the whole command; pieces share one format."""
    from neqdiag.cli import main

    assert main(["info", LIGGGHTS_TXT, LIGGGHTS_BIN]) == 0
    out = capsys.readouterr().out
    assert f"{LIGGGHTS_TXT}: lammps," in out and f"{LIGGGHTS_BIN}: lammps-binary," in out


def test_empty_ranks_at_the_end_of_a_frame_are_no_nul_tail(tmp_path):
    """LAMMPS writes one chunk per MPI rank, an empty rank's as a count of 0; a DEM run's top ranks are often
    empty, so a valid file can end in hundreds of zero bytes (40 empty ranks: 160). Those are no crash tail: every
    frame is read, without a warning (the first version of the NUL rule dropped the last frame, and refused a
    one-frame file). A header whose atom count the chunks do not hold stays that error, zeros after it or not."""
    frames = _frames_of(SHEAR_BIN)
    for f in frames:
        f["chunks"] = list(f["chunks"]) + [np.empty(0)] * 40
    path = tmp_path / "ranks.bin"
    _write(path, frames)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert [s.timestep for s in iter_frames(str(path))] == [2000, 3000, 4000, 5000]
        _write(path, frames[:1])
        assert [s.timestep for s in iter_frames(str(path))] == [2000]
    frames[-1] = dict(frames[-1], natoms=frames[-1]["natoms"] + 5)
    _write(path, frames)
    with pytest.raises(NeqdiagError, match=r"frame 3: its chunks hold 120 atoms; the header says 125"):
        list(iter_frames(str(path)))
