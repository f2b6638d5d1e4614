"""Every file of tests/data/broken through ``neqdiag analyze``: one line, no traceback, no output left.

The expectations below are those of tests/data/broken/README.md. Each case runs in-process
under a hard time limit (SIGALRM) and an address-space limit (RLIMIT_AS), so a hang or an
attempt to allocate for a bogus NUMBER OF ATOMS fails the test instead of the machine.
"""

import contextlib
import os
import resource
import signal

import pytest

from neqdiag.cli import main

BROKEN = os.path.join(os.path.dirname(__file__), "..", "data", "broken")
TIME_LIMIT_S = 20  # a case takes well under a second; only a hang comes near this
MEMORY_HEADROOM = 1 << 30  # 1 GiB above the process's current address space; every input here is < 20 kB

# file -> (exit code, frame named in the message or None, text the message contains)
CASES = {
    "truncated_mid_line.dump": (0, 1, "frame 1 is truncated (its last atom line is incomplete); ignoring the "
                                      "incomplete last frame"),
    "truncated_mid_frame.dump": (0, 1, "frame 1 is truncated (2 of 4 atom lines); ignoring the incomplete last frame"),
    "truncated_only_frame.dump": (2, 0, "frame 0 is truncated (its last atom line is incomplete): the file holds "
                                        "no complete frame"),
    "truncated_in_header.dump": (0, 1, "file ends after 'ITEM: NUMBER OF ATOMS' in frame 1; ignoring"),
    "missing_timestep.dump": (2, 0, "header lacks 'ITEM: TIMESTEP' (frame header from line 1)"),
    "missing_number_of_atoms.dump": (2, 0, "header lacks 'ITEM: NUMBER OF ATOMS' (frame header from line 1)"),
    "missing_box_bounds.dump": (2, 0, "header lacks 'ITEM: BOX BOUNDS' (frame header from line 1)"),
    "missing_atoms_item.dump": (2, 0, "line 9: header lacks 'ITEM: ATOMS' (frame header from line 1): found the "
                                      "number line"),
    "missing_box_line.dump": (2, 0, "line 8: expected 2 numbers for the z bounds, found 'ITEM: ATOMS"),
    "too_few_columns.dump": (2, 0, "line 12: expected 9 columns, found 7"),
    "too_many_columns.dump": (2, 0, "line 11: expected 9 columns, found 11"),
    "text_in_numeric_column.dump": (2, 0, "line 12: non-numeric value 'abc' in column 4"),
    "text_in_id_column.dump": (2, 0, "line 11: non-numeric value 'x1' in column 1"),
    "dump_local.dump": (2, 0, "line 9: 'ITEM: ENTRIES c_pair[1] c_pair[2]': this is a 'dump local' file"),
    "nul_bytes.dump": (2, 0, "line 11: not a text dump (binary or non-ASCII content)"),
    "nul_bytes_in_header.dump": (2, 0, "line 2: not a text dump (binary or non-ASCII content)"),
    "zero_atoms_only_frame.dump": (0, 0, "1 of 1 frame(s) hold no particle in the grid"),
    "natoms_fewer_than_lines.dump": (2, 0, "line 14: more atom lines than NUMBER OF ATOMS (4) announced: expected "
                                           "the 'ITEM:' header of frame 1, found '5 1 "),
    "natoms_more_than_lines.dump": (2, 0, "line 14: fewer atom lines than NUMBER OF ATOMS (5) announced: found "
                                          "'ITEM: TIMESTEP' after 4 atom line(s)"),
    "natoms_huge.dump": (2, 0, "frame 0 is truncated (4 of 1000000000000000 atom lines): the file holds no "
                               "complete frame"),
    "natoms_negative.dump": (2, 0, "line 4: expected a non-negative number of atoms, found '-4'"),
    "huge_velocity_inf.dump": (2, 0, "line 11: non-finite value inf in column vx"),
    "huge_positions_1e308.dump": (2, 0, "line 11: x = 1e+308 lies more than 1e+09 box lengths from the periodic "
                                        "box: not a position"),
    "huge_box_1e308.dump": (2, 0, "line 6: the x bounds -1e+308 1e+308 do not give a finite, positive box length"),
    "huge_box_edge_1e308.dump": (2, 0, "line 6: the x bounds 0 1e+308 lie beyond 1e+100 (wrong units?)"),
    "nan_position.dump": (2, 0, "line 13: non-finite value nan in column y"),
    "negative_radius.dump": (2, 0, "line 12: radius must be positive, found -0.00025"),
    "zero_radius.dump": (2, 0, "line 12: radius must be positive, found 0.0"),
    "duplicate_ids.dump": (2, 0, "line 13: duplicated particle id 2 (also on line 11)"),
    "inverted_box.dump": (2, 0, "line 7: the y bounds 0.01 0 do not give a finite, positive box length"),
    "timestep_not_integer.dump": (2, 0, "line 2: expected an integer timestep, found '1.5e3'"),
    "binary_file.dump": (2, 0, "line 1: not a text dump (binary or non-ASCII content; a LAMMPS or LIGGGHTS binary "
                               "dump is read with --format lammps-binary)"),
    "empty_file.dump": (2, None, "empty file: no frame found"),
    "gzip_cut_short.dump.gz": (0, 1, "frame 1 is truncated (1 of 4 atom lines) (the compressed stream ends early: "
                                     "file cut short); ignoring the incomplete last frame"),
    "gzip_cut_in_first_frame.dump.gz": (2, 0, "(the compressed stream ends early: file cut short): the file holds "
                                              "no complete frame"),
    "gzip_bad_crc.dump.gz": (2, None, "corrupt compressed data near byte 866 of the decompressed stream (CRC check "
                                      "failed"),
    "h5md_no_h5md_group.h5md": (2, None, "not an H5MD file: no 'h5md' group"),
    "h5md_position_without_value.h5md": (2, None, "particles/all/position is not a time-dependent H5MD element "
                                                  "('value' missing)"),
    "h5md_position_shape_F_N_2.h5md": (2, None, "particles/all/position/value has shape (2, 4, 2); expected "
                                                "(frames, particles, 3)"),
    "h5md_velocity_other_N.h5md": (2, 0, "particles/all/velocity has (7, 3) values in this frame; position has 4 "
                                         "particles, so expected (4, 3)"),
    "h5md_box_edges_missing.h5md": (2, 0, "particles/all/box has no 'edges'"),
    "h5md_position_text_dtype.h5md": (2, None, "particles/all/position/value holds |S8 values; expected numbers"),
    "h5md_step_longer_than_value.h5md": (2, None, "particles/all/position/step has shape (5,); expected (2,), one "
                                                  "step per frame of value"),
    "h5md_cut_short.h5md": (2, None, "not an HDF5 file (Unable to synchronously open file (truncated file"),
}


def _address_space():
    with open("/proc/self/status") as fh:
        kb = next(int(line.split()[1]) for line in fh if line.startswith("VmSize:"))
    return kb * 1024


@contextlib.contextmanager
def guarded(seconds=TIME_LIMIT_S, headroom=MEMORY_HEADROOM):
    """Fail (not hang, not swap) if the body runs longer than ``seconds`` or allocates > ``headroom``."""
    def alarm(signum, frame):
        raise TimeoutError(f"still running after {seconds} s: a hang")

    old_handler = signal.signal(signal.SIGALRM, alarm)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _address_space() + headroom
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, old_handler)


def _files():
    return sorted(f for f in os.listdir(BROKEN) if not f.endswith((".md", ".py")))


def test_every_corpus_file_has_an_expectation():
    """The table above and the folder hold the same files (a new file needs its expected behaviour)."""
    assert sorted(CASES) == _files()


def test_readme_lists_every_file():
    with open(os.path.join(BROKEN, "README.md")) as fh:
        text = fh.read()
    missing = [f for f in _files() if f"`{f}`" not in text]
    assert not missing


def run_analyze(path, out_dir, extra=()):
    argv = ["analyze", path, "--cells", "3", "3", "2", "--restitution", "0.9", "-o", str(out_dir / "o.nc"),
            "--summary", str(out_dir / "o.json"), "-q", "--bootstrap", "5", *extra]
    with guarded():
        return main(argv)


@pytest.mark.parametrize("name", sorted(CASES))
def test_broken_file(name, tmp_path, capsys):
    rc_want, frame, text = CASES[name]
    path = os.path.abspath(os.path.join(BROKEN, name))
    rc = run_analyze(path, tmp_path)
    err = capsys.readouterr().err
    # the corpus' dumps hold no times (no ITEM: TIME): that note aside
    lines = [line for line in err.splitlines() if "frame(s) have no time (their input holds none" not in line]
    assert rc == rc_want, err
    assert len(lines) == 1, err  # one line: no traceback, no second warning
    kind = "error" if rc == 2 else "warning"
    assert lines[0].startswith(f"neqdiag: {kind}: ")
    assert path in lines[0]
    if frame is not None:
        assert f"frame {frame}" in lines[0]
    assert text in lines[0]
    left = sorted(os.listdir(tmp_path))
    assert left == ([] if rc == 2 else ["o.json", "o.nc"])  # never a .part, never a half output


def test_failed_frame_after_good_ones_leaves_no_part_file(tmp_path, capsys):
    """Frame 0 is analysed and written to OUT.nc.part before frame 1 proves broken: the .part goes too."""
    path = os.path.join(BROKEN, "natoms_fewer_than_lines.dump")
    assert run_analyze(path, tmp_path) == 2
    assert os.listdir(tmp_path) == []
    capsys.readouterr()


DATA = os.path.join(os.path.dirname(__file__), "..", "data")


@pytest.mark.parametrize("rel,extra", [
    ("lammps/dump.plug.lammps", ()),
    ("lammps/dump.shear.lammps.gz", ()),
    ("liggghts/dump.insert.liggghts", ("--structures", "bubbles")),
    ("h5md/shear.mdanalysis.h5md", ("--diameter", "5e5")),  # nm, the unit of its positions
])
def test_bundled_data_through_the_cli_is_quiet(rel, extra, tmp_path, capsys):
    """The real dumps give exit 0 and no RuntimeWarning (an error under pytest, so it would show as a
    traceback here); the only stderr lines are the documented 'neqdiag: warning:' ones."""
    rc = run_analyze(os.path.join(DATA, rel), tmp_path, extra)
    err = capsys.readouterr().err
    assert rc == 0, err
    assert all(line.startswith("neqdiag: warning: ") for line in err.splitlines()), err
    assert "RuntimeWarning" not in err
