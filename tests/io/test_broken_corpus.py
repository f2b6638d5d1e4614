"""Every file of tests/data/broken through ``neqdiag analyze``: one line, no traceback, no output left.

The expectations below are those of tests/data/broken/README.md. Each case runs in-process
under a hard time limit (SIGALRM) and an address-space limit (RLIMIT_AS), so a hang or an
attempt to allocate for a bogus NUMBER OF ATOMS fails the test instead of the machine.
"""

import contextlib
import os
import resource
import signal

import h5py
import numpy as np
import pytest

from neqdiag.cli import main
from neqdiag.io.h5md import write_h5md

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


FUZZED = os.path.join(os.path.dirname(__file__), "..", "data", "fuzzed")
BOX = ["--box", "0", "0.01", "0", "0.01", "0", "0.01"]

# The reduced inputs of the fifteenth session's fuzzing campaigns (tests/data/fuzzed/README.md): each is one
# line naming the file the fault is in, with no traceback and no output left behind, under the same limits.
# file (in tests/data/fuzzed) -> (options, the file named, text the message contains)
FUZZED_CASES = {
    "D01_vtp_lz4_size_overflow.vtp": (BOX, None, "DataArray 'Points': data block at offset 0 is truncated or corrupt"),
    "D01_vtp_nblocks_2p63_appended.vtp": (BOX, None, "data block at offset 0 is truncated or corrupt"),
    "D01_vtp_nblocks_2p63_inline.vtp": (BOX, None, "data block at offset 0 is truncated or corrupt"),
    "D02_vtp_duplicate_array_name.vtp": (BOX, None, "point data 'v' appears twice in Piece 0"),
    "D02_vtp_two_pieces_components.vtp": (BOX, None, "point data 'v' has 1 and 3 components in different Pieces"),
    "D03_npz_uint64_timestep.npz": ([], None, "frame 0: timestep 9223372036854775813 is not a step within 64 bits"),
    "D04_npz_zero_particles_nobox.npz": ([], None, "frame 0: a frame without particles needs a box"),
    "D05_npz_huge_declared_shape.npz": ([], None, "'positions' declares 3298534883328 values of float64 in shape "
                                                  "(1099511627776, 3) but its member holds 108 bytes"),
    "D07_bin_nan_time.bin": ([], None, "frame 1: time nan is not a finite number"),
    "D08_pvd_timestep/c.pvd": (BOX, None, "DataSet 1: timestep 'inf' is not a finite time"),
    "D08_pvd_timestep/c_nan.pvd": (BOX, None, "DataSet 1: timestep 'nan' is not a finite time"),
    "D09_vtr_bbox_empty/run_100.vtp": ([], "run_boundingBox_100.vtr", "the x Coordinates array of the LIGGGHTS "
                                                                      "bounding box is empty"),
    "D10_vtr_bbox_nan/run_100.vtp": ([], "run_boundingBox_100.vtr", "LIGGGHTS bounding box [[nan, nan], [0.0, 0.01], "
                                                                    "[0.0, 0.01]]: expected finite bounds"),
    "D10_vtr_bbox_degenerate/run_100.vtp": ([], "run_boundingBox_100.vtr", "[[0.0, 0.0], [0.0, 0.01], [0.0, 0.01]]: "
                                                                           "expected finite bounds"),
    "D10_npz_nan_box_z.npz": ([], None, "box [[0.0, 0.01], [0.0, 0.01], [0.0, nan]]: expected finite bounds"),
    "D11_vtp_byte_order_unknown.vtp": (BOX, None, "byte_order='Little' is not LittleEndian or BigEndian"),
    "D12_npz_bool_box.npz": ([], None, "'box' holds bool values; expected numbers"),
    # the repeated bounding-box warning's closing line came after the error line; now before it
    "D13_npz_two_frames_nobox.npz": ([], None, "frame 1: 2 particle(s) lie outside the non-periodic y range"),
    "table_cr_only_comma.txt": (BOX, None, "line 1: the lines of this file end with a carriage return (CR) only"),
    "xyz_timestep_2p63.xyz": ([], None, "line 2: the comment line does not parse as extended XYZ: "
                                        "Timestep='9223372036854775808': a step outside 64 bits"),
}


def _fuzzed_files():
    out = []
    for entry in sorted(os.listdir(FUZZED)):
        full = os.path.join(FUZZED, entry)
        if os.path.isdir(full):
            out += [f"{entry}/{f}" for f in sorted(os.listdir(full)) if f.endswith((".pvd", ".vtp"))
                    and not f.startswith("p")]  # a collection's or a box file's particle file, not the parts
        elif not entry.endswith(".md"):
            out.append(entry)
    return out


def test_every_fuzzed_file_has_an_expectation_and_a_readme_row():
    assert sorted(FUZZED_CASES) == _fuzzed_files()
    with open(os.path.join(FUZZED, "README.md")) as fh:
        text = fh.read()
    assert not [c for c in FUZZED_CASES if f"`{c.split('/')[0]}" not in text]


def _check(capsys, argv, path, named, text, tmp_path):
    with guarded():
        rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("neqdiag: error:")]
    assert rc == 2 and len(errors) == 1 and "Traceback" not in "\n".join(err), err
    assert err[-1] == errors[0], err  # the error ends the output (no warning's summary after it)
    where = os.path.join(os.path.dirname(path), named) if named else path
    assert errors[0].startswith(f"neqdiag: error: {where}") and text in errors[0], errors[0]
    assert not [f for f in os.listdir(tmp_path) if f.startswith("o.")]  # no output left behind


@pytest.mark.parametrize("case", sorted(FUZZED_CASES))
def test_a_fuzzed_input_is_one_line_naming_its_file(case, tmp_path, capsys):
    options, named, text = FUZZED_CASES[case]
    path = os.path.join(FUZZED, case)
    argv = ["analyze", path, "--cells", "3", "3", "3", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
            "--summary", str(tmp_path / "o.json"), "-q", *options]
    _check(capsys, argv, path, named, text, tmp_path)
    if options == BOX or not options:  # and the info command on it (its own reading of the header, the box)
        with guarded():
            main(["info", path, *options])
        assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("edit, named", [("nan nan", "run_boundingBox_100.vtr"), ("-1e300 1e300", "run_boundingBox_100.vtr"),
                                         (None, None)])
def test_a_box_beyond_1e100_m_names_where_it_came_from(tmp_path, capsys, edit, named):
    """A LIGGGHTS box file (or --box) with bounds of +-1e300 passed the box check and was refused by the
    Snapshot naming the particle file; the box check now holds the Snapshot's limit too."""
    import shutil

    folder = tmp_path / "b"
    shutil.copytree(os.path.join(FUZZED, "D10_vtr_bbox_nan"), folder)
    vtr = folder / "run_boundingBox_100.vtr"
    vtr.write_text(vtr.read_text().replace("nan nan", edit or "0 0.01"))
    path = str(folder / "run_100.vtp")
    options = [] if edit else ["--box", "0", "0.01", "0", "0.01", "-1e300", "1e300"]
    argv = ["analyze", path, "--cells", "3", "3", "3", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
            "--summary", str(tmp_path / "o.json"), "-q", *options]
    with guarded():
        rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    if named:
        assert err[0].startswith(f"neqdiag: error: {folder / named}: LIGGGHTS bounding box"), err
    else:
        assert err[0].startswith("neqdiag: error: --box must give finite") and "within 1e100 m" in err[0], err


@pytest.mark.parametrize("fault", ["uint64_step", "huge_declared_count"])
def test_damaged_h5md_headers(tmp_path, capsys, fault):
    """A uint64 step past int64 (read, then the netCDF writer raised OverflowError and left OUT.nc.part); a
    position declaring 2^34 particles (unwritten chunks) beside 4-particle ids: 512 GiB were asked for before
    the count check (now the check comes first)."""
    from neqdiag.snapshot import Snapshot

    rng = np.random.default_rng(1)
    snaps = [Snapshot(positions=rng.uniform(0, 0.01, (4, 3)), velocities=rng.normal(0, 0.1, (4, 3)),
                      diameters=np.full(4, 0.001), box=np.array([[0, 0.01]] * 3), periodic=(True, True, True),
                      timestep=10 * k, time=1e-3 * k, ids=np.arange(1, 5)) for k in range(2)]
    path = str(tmp_path / "d.h5")
    write_h5md(path, snaps)
    with h5py.File(path, "r+") as f:
        pos = f["particles/all/position"]
        if fault == "uint64_step":  # every element's steps (they are compared)
            for el in f["particles/all"].values():
                if isinstance(el, h5py.Group) and "step" in el and el["step"].shape == (2,):
                    del el["step"]
                    el["step"] = np.array([0, 2**63 + 5], dtype=np.uint64)
            text, frame = "timestep 9223372036854775813 is not a step within 64 bits", 1
        else:
            del pos["value"]
            pos.create_dataset("value", shape=(2, 2**34, 3), chunks=(1, 1024, 3), dtype="f8")
            text, frame = "has (4,) values in this frame; position has 17179869184 particles", 0
    argv = ["analyze", path, "--cells", "3", "3", "3", "--restitution", "0.9", "-o", str(tmp_path / "o.nc"),
            "--summary", str(tmp_path / "o.json"), "-q"]
    _check(capsys, argv, path, None, f"frame {frame}", tmp_path)
    with guarded():
        main(argv)
    assert text in capsys.readouterr().err
