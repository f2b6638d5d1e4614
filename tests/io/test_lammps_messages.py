"""Messages about broken header lines: short, on the right line; a BOM and CR-only line ends.

The inputs are the bundled real dumps (LAMMPS shear run, LIGGGHTS insertion run) with one thing
changed, or fresh LAMMPS output. Every message is one line that names the file, frame and line, says
what was expected and quotes at most about 80 characters of what was found.
"""

import os

import pytest

from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames, open_dump
from neqdiag.io.lammps import scan_index

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
SHEAR = os.path.join(DATA, "lammps", "dump.shear.sorted.lammps")  # ITEM: UNITS si on lines 1-2, 300 atoms
INSERT = os.path.join(DATA, "liggghts", "dump.insert.liggghts")
F1 = scan_index(SHEAR)[0][1].offset  # where frame 1 starts (ITEM: TIME)
QUOTE = 80  # characters of an offending line a message may quote
LONG = 400_000  # a header line padded to this many characters (the probe's long_header_line.dump)


def _error(path, **kw):
    with pytest.raises(NeqdiagError) as info:
        list(iter_frames(str(path), **kw))
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _replace_once(text, old, new, start=0):
    at = text.index(old, start)
    return text[:at] + new + text[at + len(old):], text.count("\n", 0, at) + 1


def test_a_file_with_cr_line_ends_is_refused_as_such(tmp_path, capsys):
    """The LIGGGHTS dump with every LF turned into CR (an old Mac editor): one short message at line 1,
    not the whole 65 kB file quoted as one header line."""
    p = tmp_path / "cr.dump"
    p.write_bytes(open(INSERT, "rb").read().replace(b"\n", b"\r"))
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err == (f"neqdiag: error: {p}, frame 0, line 1: the lines of this file end with a carriage return (CR) "
                   "only, not a line feed (LF or CR LF): convert its line ends first, e.g. tr '\\r' '\\n' < FILE > "
                   "NEW\n")
    crlf = tmp_path / "crlf.dump"  # CR LF (Windows) is fine: the same frames as the original
    crlf.write_bytes(open(INSERT, "rb").read().replace(b"\n", b"\r\n"))
    assert [f.n_particles for f in iter_frames(str(crlf))] == [f.n_particles for f in iter_frames(INSERT)]


def test_a_header_line_without_a_line_end_is_not_read_whole(tmp_path):
    """2 MiB with no LF at all: refused after the first 1 MiB (the header line limit), not read into one line."""
    p = tmp_path / "noline.dump"
    p.write_bytes(b"ITEM: TIMESTEP " + b"0" * (2 << 20))
    msg = _error(p)
    assert msg == (f"{p}, frame 0, line 1: expected a header line, found 1048576 bytes without a line end: not a "
                   "text dump")


# (old text in frame 1 of SHEAR, new text, expected message after 'frame 1, line L: ', quoting at most
# QUOTE characters of the new line). PAD is the padding.
PAD = "x" * LONG
LINES = [
    ("ITEM: BOX BOUNDS xy xz yz pp pp pp", f"ITEM: BOX BOUNDS xy xz yz pp pp pp {PAD}",
     "expected three boundary flags such as 'pp ff sm' after BOX BOUNDS, found "
     f"{('xy xz yz pp pp pp ' + PAD)[:QUOTE]!r}... ({LONG + 18} characters)"),
    ("ITEM: NUMBER OF ATOMS\n300\n", f"ITEM: NUMBER OF ATOMS\n{PAD}\n",
     f"expected an integer number of atoms, found {PAD[:QUOTE]!r}... ({LONG} characters)"),
    ("ITEM: NUMBER OF ATOMS\n300\n", f"ITEM: NUMBER OF ATOMS\n300 {PAD}\n",
     f"expected an integer number of atoms alone on its line, found {('300 ' + PAD)[:QUOTE]!r}... "
     f"({LONG + 4} characters)"),
    ("ITEM: TIMESTEP\n6000\n", f"{PAD}\nITEM: TIMESTEP\n6000\n",
     f"expected an 'ITEM:' line, found {PAD[:QUOTE]!r}... ({LONG} characters)"),
]


@pytest.mark.parametrize("old,new,problem", LINES, ids=["flags", "natoms", "natoms_and_text", "not_an_item"])
def test_a_long_bad_header_line_is_quoted_short(tmp_path, old, new, problem):
    text = open(SHEAR).read()
    bad, line = _replace_once(text, old, new, F1)
    if old.startswith("ITEM: NUMBER"):
        line += 1  # the value line
    p = tmp_path / "long.dump"
    p.write_text(bad)
    for kw in ({}, {"frames": ":"}):  # frame by frame, and through the frame index
        msg = _error(p, **kw)
        assert msg == f"{p}, frame 1, line {line}: {problem}"
        assert len(msg) < len(str(p)) + 250


def test_a_long_item_name_at_the_end_is_quoted_short(tmp_path):
    """The file ends after a 400 kB 'ITEM:' line: a cut last frame (warning), quoted short."""
    text = open(SHEAR).read()
    p = tmp_path / "item.dump"
    p.write_text(text[:F1] + f"ITEM: {PAD}\n")
    with pytest.warns(UserWarning) as record:
        frames = list(iter_frames(str(p)))
    assert len(frames) == 1
    (w,) = [str(r.message) for r in record]
    assert w == f"{p}: file ends after {('ITEM: ' + PAD)[:QUOTE]!r}... ({LONG + 6} characters) in frame 1; ignoring " \
                "the incomplete last frame"


def test_many_columns_are_listed_short(tmp_path):
    """An ATOMS line of 20000 column names without vz: the message names the missing one and lists the
    first ~200 characters of the columns, not 150 kB of them."""
    cols = " ".join(["id", "type", "x", "y", "z", "vx", "vy"] + [f"c_extra[{k}]" for k in range(20000)])
    p = tmp_path / "cols.dump"
    p.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n0\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n"
                 f"ITEM: ATOMS {cols}\n")
    msg = _error(p)
    assert msg.startswith(f"{p}, frame 0, line 9: missing velocity column(s) vz; the file has: {cols[:200]}... "
                          "(20007 columns)")
    assert len(msg) < len(str(p)) + 300
    msg = _error(p, columns={"vz": "c_vz"})  # a --columns mapping to a column the file lacks
    assert msg.startswith(f"{p}, frame 0, line 9: --columns vz=c_vz: the file has no column 'c_vz'; it has: "
                          f"{cols[:200]}... (20007 columns)")


def test_a_utf8_bom_before_the_first_line_is_accepted(tmp_path, same_snapshots):
    """The shear dump saved by an editor that writes a UTF-8 byte-order mark: the same frames, also when
    the reader is chosen by content (a name without a dump extension) and through the frame index."""
    data = open(SHEAR, "rb").read()
    p = tmp_path / "bom.txt"
    p.write_bytes(b"\xef\xbb\xbf" + data)
    assert type(open_dump(str(p))).__name__ == "LammpsDumpReader"
    ref = list(iter_frames(SHEAR))
    same_snapshots(list(iter_frames(str(p))), ref)
    same_snapshots(list(iter_frames(str(p), frames="::3")), list(iter_frames(SHEAR, frames="::3")))
    later = tmp_path / "bom_later.dump"  # a mark anywhere else is no start of a file: binary content
    later.write_bytes(data[:F1] + b"\xef\xbb\xbf" + data[F1:])
    line = data.count(b"\n", 0, F1) + 1
    assert _error(later) == f"{later}, frame 1, line {line}: not a text dump (binary or non-ASCII content)"


def test_header_values_with_trailing_text_are_refused(tmp_path):
    """LAMMPS writes each header value alone on its line: '300 atoms' is no count, '6000 7000' no
    timestep, '0.006 s' no time."""
    text = open(SHEAR).read()
    for old, new, what in (("ITEM: NUMBER OF ATOMS\n300\n", "ITEM: NUMBER OF ATOMS\n300 atoms\n",
                            "an integer number of atoms alone on its line, found '300 atoms'"),
                           ("ITEM: TIMESTEP\n6000\n", "ITEM: TIMESTEP\n6000 7000\n",
                            "an integer timestep alone on its line, found '6000 7000'"),
                           ("ITEM: TIME\n0.006\n", "ITEM: TIME\n0.006 s\n",
                            "a number for the time alone on its line, found '0.006 s'")):
        bad, line = _replace_once(text, old, new, F1)
        p = tmp_path / "trailing.dump"
        p.write_text(bad)
        assert _error(p) == f"{p}, frame 1, line {line + 1}: expected {what}"


METAL = """units metal
atom_style atomic
boundary p p p
region box block 0 10 0 10 0 10
create_box 1 box
create_atoms 1 random 20 4321 NULL
mass 1 1.0
velocity all create 300 87287
pair_style zero 1.0
pair_coeff * *
fix 1 all nve
dump d all custom 2 dump.metal id type x y z vx vy vz
dump_modify d units yes time yes
run 4
"""


def test_an_unknown_unit_style_names_the_units_line(tmp_path):
    """A LAMMPS 'units metal' run (dump_modify units yes): refused at line 2, where 'metal' stands, in
    every frame and also when a time selection reads the times from the frame index."""
    from neqdiag.scenes.engines import run_engine

    (tmp_path / "in.metal").write_text(METAL)
    run_engine("lammps", str(tmp_path / "in.metal"), str(tmp_path), timeout=120)
    p = tmp_path / "dump.metal"
    assert p.read_text().startswith("ITEM: UNITS\nmetal\n")
    want = (f"{p}, frame 0, line 2: unknown unit style 'metal'; expected one of cgs, micro, nano, si or lj with "
            "scales")
    assert _error(p, diameter=1.0) == want
    assert _error(p, diameter=1.0, frames="1:") == want.replace("frame 0", "frame 1")
    assert _error(p, diameter=1.0, time_range="0:1") == want
