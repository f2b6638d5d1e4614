"""A dump cut off anywhere (a killed run): the complete frames before the cut are read, with one warning.

The dump is the bundled LAMMPS shear run (``ITEM: UNITS``, ``ITEM: TIME``, a tilted ``BOX BOUNDS xy
xz yz`` box, 300 atoms a frame), cut at every byte of frame 1's header and first atom line, written
three ways: plain, as a complete gzip file of the cut text, and as a gzip stream that itself stops
there (what a killed ``dump custom/gz`` leaves: no end marker, no trailer). The frames read must be
those of the same file cut cleanly after frame 0; both reading paths (frame by frame, and through
the frame index that ``--frames`` and ``--workers`` use) are checked. A cut inside the first frame,
and a compressed file cut before any text came out of it, are errors that say the file was cut.
"""

import bz2
import gzip
import lzma
import os
import warnings
import zlib

import pytest

from neqdiag.errors import InputError
from neqdiag.io import iter_frames
from neqdiag.io.lammps import scan_index

SHEAR = os.path.join(os.path.dirname(__file__), "..", "data", "lammps", "dump.shear.sorted.lammps")
CUT = "(the compressed stream ends early: file cut short)"


def _source():
    data = open(SHEAR, "rb").read()
    frames, _ = scan_index(SHEAR)
    return data, frames[1].offset, frames[2].offset


def _first_atom_line_end(data, start):
    """Offset just past the first atom line of the frame starting at ``start``."""
    atoms = data.index(b"ITEM: ATOMS", start)
    return data.index(b"\n", data.index(b"\n", atoms) + 1) + 1


def _write(path, text, form):
    if form == "plain":
        path.write_bytes(text)
    elif form == "gz":  # the cut text, compressed completely (the cut came before compression)
        path.write_bytes(gzip.compress(text, mtime=0))
    else:  # 'gz_cut': the gzip stream stops after the cut text (sync-flushed, so all of it decodes)
        c = zlib.compressobj(6, zlib.DEFLATED, 31)
        path.write_bytes(c.compress(text) + c.flush(zlib.Z_SYNC_FLUSH))
    return str(path)


def _read(path, indexed):
    """(snapshots, warning messages) of one file, through the frame index or frame by frame."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(iter_frames(path, frames=":" if indexed else None))
    return frames, [str(w.message) for w in caught]


@pytest.mark.parametrize("form", ["plain", "gz", "gz_cut"])
@pytest.mark.parametrize("indexed", [False, True], ids=["frame_by_frame", "indexed"])
def test_every_cut_in_the_last_frames_header_keeps_the_frames_before(tmp_path, form, indexed, same_snapshots):
    data, f1, _ = _source()
    ref, ref_warnings = _read(_write(tmp_path / "ref.dump", data[:f1], "plain"), indexed)
    assert len(ref) == 1 and ref_warnings == []
    stop = _first_atom_line_end(data, f1)
    assert stop - f1 > 300  # TIME, TIMESTEP, NUMBER OF ATOMS, a 3-line tilted box, ATOMS, one atom line
    for j in range(f1 + 1, stop + 1):
        path = _write(tmp_path / ("cut.dump" + ("" if form == "plain" else ".gz")), data[:j], form)
        frames, msgs = _read(path, indexed)
        where = f"cut after byte {j} ({data[max(f1, j - 20):j]!r})"
        assert len(msgs) == 1, (where, msgs)
        assert msgs[0].startswith(f"{path}: ") and msgs[0].endswith("; ignoring the incomplete last frame"), where
        assert (CUT in msgs[0]) == (form == "gz_cut"), (where, msgs)
        assert "frame 1" in msgs[0], (where, msgs)
        same_snapshots(frames, ref)


@pytest.mark.parametrize("form", ["plain", "gz"])
@pytest.mark.parametrize("indexed", [False, True], ids=["frame_by_frame", "indexed"])
def test_a_tail_of_nul_bytes_is_a_cut(tmp_path, form, indexed, same_snapshots):
    """A crash of the file system can leave a file its full length with its last blocks never written: NUL
    bytes from some point to the end. The frames before are read, the one the NULs start in (or the NULs after
    the last frame) left out with a warning that says so (it was 'not a text dump (binary ...)', an error,
    where the NULs began between lines). NULs followed by anything else stay that error."""
    data, f1, _ = _source()
    ref, _ = _read(_write(tmp_path / "ref.dump", data[:f1], "plain"), indexed)
    name = "nul.dump" + (".gz" if form == "gz" else "")
    atoms = _first_atom_line_end(data, f1) - 40  # inside the first atom line: the NULs are that line's rest
    for j in [f1, f1 + 1, f1 + 11, atoms]:
        path = _write(tmp_path / name, data[:j] + b"\0" * (len(data) - j), form)
        frames, msgs = _read(path, indexed)
        said = "frame 1 is truncated (1 of 300 atom lines)" if j == atoms else \
            "the file ends in NUL bytes from line"
        assert len(msgs) == 1 and said in msgs[0] and "frame 1" in msgs[0], (j, msgs)
        same_snapshots(frames, ref)
    path = _write(tmp_path / name, data[:f1] + b"\0" * 5000 + b"1\n", form)
    with pytest.raises(InputError, match=r"frame 1, line \d+: not a text dump \(binary or non-ASCII content\)"):
        _read(path, indexed)


@pytest.mark.parametrize("form", ["plain", "gz_cut"])
def test_every_cut_in_the_first_frame_is_an_error(tmp_path, form):
    data, _, _ = _source()
    for j in range(1, _first_atom_line_end(data, 0) + 1):
        path = _write(tmp_path / ("cut.dump" + ("" if form == "plain" else ".gz")), data[:j], form)
        msgs = set()
        for indexed in (False, True):
            with pytest.raises(InputError) as info:
                _read(path, indexed)
            msgs.add(str(info.value))
        assert len(msgs) == 1, (j, msgs)  # both paths say the same
        msg = msgs.pop()
        assert msg.startswith(f"{path}: ") and "frame 0" in msg and "\n" not in msg, (j, msg)
        assert msg.endswith(": the file holds no complete frame") and (CUT in msg) == (form == "gz_cut"), (j, msg)


def _compress(kind, data):
    return {"gz": lambda d: gzip.compress(d, mtime=0), "bz2": bz2.compress, "xz": lzma.compress}[kind](data)


@pytest.mark.parametrize("kind,sizes", [
    ("gz", list(range(2, 41)) + [100]),  # gzip's header is 10 bytes, deflate output starts after it
    ("bz2", [14, 100, 30000]),  # bz2 decodes nothing before its first 900 kB block is complete
    ("xz", [30, 100, 300]),
])  # not zstd: the zstandard reader ends a stream cut short as it ends a complete one (see docs/formats.md)
def test_a_compressed_dump_cut_before_its_first_frame_says_so(tmp_path, kind, sizes):
    """The stream ends early: never 'empty file' (it is not) nor a malformed header line (it is cut)."""
    data, _, _ = _source()
    whole = _compress(kind, data)
    for n in sizes:
        assert n < len(whole)
        path = tmp_path / f"cut.dump.{kind}"
        path.write_bytes(whole[:n])
        for indexed in (False, True):
            with pytest.raises(InputError) as info:
                _read(str(path), indexed)
            msg = str(info.value)
            assert msg.startswith(f"{path}: ") and msg.endswith(f"{CUT}: the file holds no complete frame"), (n, msg)
            assert "empty file" not in msg and "expected" not in msg, (n, msg)


def test_a_compressed_dump_with_nothing_decoded_says_it_ends_before_its_first_frame(tmp_path):
    data, _, _ = _source()
    path = tmp_path / "cut.dump.gz"
    path.write_bytes(gzip.compress(data, mtime=0)[:20])  # header and a few deflate bytes: no text yet
    with pytest.raises(InputError) as info:
        list(iter_frames(str(path)))
    assert str(info.value) == f"{path}: file ends before its first frame {CUT}: the file holds no complete frame"


# A header line of frame 1 shortened as the cuts above shorten it, but followed by the rest of the file:
# not a cut, a malformed line, refused with its line.
MALFORMED = [
    (b"ITEM: NUMBER OF ATOMS\n", b"I\n", "expected an 'ITEM:' line, found 'I'"),
    (b"ITEM: BOX BOUNDS xy xz yz pp pp pp\n", b"ITEM: BOX BOUNDS xy xz yz pp pp\n",
     "expected three boundary flags such as 'pp ff sm' after BOX BOUNDS, found 'xy xz yz pp pp'"),
    (b"0.0000000000000000e+00 1.0000000000000000e-02 0.0000000000000000e+00\n", b"0.0\n",
     "expected 3 numbers for the y bounds, found '0.0'"),
    (b"0.0000000000000000e+00 5.0000000000000001e-03 0.0000000000000000e+00\n",
     b"0.0000000000000000e+00 5.0000000000000001e-\n",
     "expected 3 numbers for the z bounds, found '0.0000000000000000e+00 5.0000000000000001e-'"),
]


@pytest.mark.parametrize("line,short,problem", MALFORMED)
def test_the_same_line_inside_the_file_is_an_error_by_line(tmp_path, line, short, problem):
    data, f1, f2 = _source()
    at = data.index(line, f1)
    assert at < f2
    lineno = data.count(b"\n", 0, at) + 1
    path = tmp_path / "bad.dump"
    path.write_bytes(data[:at] + short + data[at + len(line):])
    for indexed in (False, True):
        with pytest.raises(InputError) as info:
            _read(str(path), indexed)
        assert str(info.value) == f"{path}, frame 1, line {lineno}: {problem}"


# A fresh LAMMPS run whose last frame holds no atom (all deleted) and whose times print with an
# exponent (dump_modify time yes: 6e-06): a cut there can leave a value that is no number ('6e-') and
# an ITEM: ATOMS line whose column names are cut short, with no atom line to show the frame incomplete.
RUN = """units si
atom_style sphere
boundary p p p
region box block 0 0.01 0 0.01 0 0.01
create_box 1 box
create_atoms 1 random 20 4321 NULL
set type 1 diameter 0.0005
set type 1 density 2500
velocity all create 1e14 87287 dist gaussian
pair_style zero 0.001
pair_coeff * *
fix 1 all nve/sphere
timestep 1e-6
dump d all custom 2 dump.run id type x y z vx vy vz radius
dump_modify d time yes units yes
run 4
delete_atoms group all
run 2
"""


@pytest.fixture(scope="module")
def emptied_run(tmp_path_factory):
    from neqdiag.scenes.engines import run_engine

    d = tmp_path_factory.mktemp("emptied")
    (d / "in.run").write_text(RUN)
    run_engine("lammps", str(d / "in.run"), str(d), timeout=120)
    return (d / "dump.run").read_bytes()


@pytest.mark.parametrize("form", ["plain", "gz_cut"])
def test_every_cut_in_a_last_frame_without_atoms(tmp_path, emptied_run, form, same_snapshots):
    data = emptied_run
    last = data.rindex(b"ITEM: TIME\n")
    assert data[last:].split(b"\n")[:2] == [b"ITEM: TIME", b"6e-06"] and b"NUMBER OF ATOMS\n0\n" in data[last:]
    ref, _ = _read(_write(tmp_path / "ref.dump", data[:last], "plain"), False)
    assert [f.n_particles for f in ref] == [20, 20, 20]
    for j in range(last + 1, len(data)):  # the last byte is the ATOMS line's newline: that file is complete
        path = _write(tmp_path / ("cut.dump" + ("" if form == "plain" else ".gz")), data[:j], form)
        for indexed in (False, True):
            frames, msgs = _read(path, indexed)
            where = f"cut after byte {j} ({data[max(last, j - 20):j]!r}), indexed={indexed}"
            assert len(msgs) == 1 and "frame 3" in msgs[0], (where, msgs)
            assert msgs[0].endswith("; ignoring the incomplete last frame"), (where, msgs)
            same_snapshots(frames, ref)
    whole, _ = _read(_write(tmp_path / "whole.dump", data, form), False)
    assert [f.n_particles for f in whole] == [20, 20, 20, 0]


def test_one_of_several_files_cut_in_its_first_frame_is_named(tmp_path):
    """Per-step files are ordered by their first timestep, read from each file's first header: a file cut
    inside that header is an error that says so (it was 'empty file'), naming that file."""
    steps = [os.path.join(os.path.dirname(SHEAR), f"dump.shear.{s}.lammps") for s in (4000, 8000)]
    good = tmp_path / "dump.4000.lammps"
    good.write_bytes(open(steps[0], "rb").read())
    data = open(steps[1], "rb").read()
    cut = tmp_path / "dump.8000.lammps"
    cut.write_bytes(data[:data.index(b"ITEM: BOX BOUNDS") + 20])  # 'ITEM: BOX BOUNDS xy ' of 'xy xz yz pp pp pp'
    with pytest.raises(InputError) as info:
        list(iter_frames([str(good), str(cut)]))
    line = data.count(b"\n", 0, data.index(b"ITEM: BOX BOUNDS")) + 1
    assert str(info.value) == (f"{cut}: file ends inside the header of frame 0, in line {line} ('ITEM: BOX BOUNDS "
                               "xy'): the file holds no complete frame")
