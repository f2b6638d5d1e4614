"""Inputs that are not one frame sequence per file: per-rank pieces of one dump, replicate runs, and
runs continued from a restart (a repeated timestep). Real LAMMPS output, see
tests/data/lammps/pieces/README.md: in.pieces ran on 3 MPI ranks (mpirun -np 3) and dumped the same
frames per rank ('%'), per group of ranks (nfile 2), per rank and step, and gathered into one file."""

import glob
import multiprocessing
import os
import pickle
import re
import shutil
import warnings

import numpy as np
import pytest

from neqdiag import parallel
from neqdiag.cli import main
from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames, open_dump, order_by_timestep
from neqdiag.io.lammps import LammpsDumpReader
from neqdiag.io.series import SeriesPath, SeriesReader
from neqdiag.pipeline import analyze

D = os.path.join(os.path.dirname(__file__), "..", "data", "lammps", "pieces")
ALL = os.path.join(D, "dump.all.lammps")  # the run's frames gathered by LAMMPS into one file
LAYOUTS = {
    "rank": sorted(glob.glob(os.path.join(D, "dump.proc.*.lammps"))),  # dump ... dump.proc.%.lammps
    "nfile": sorted(glob.glob(os.path.join(D, "dump.nfile.*.lammps"))),  # dump_modify nfile 2
    "rank_and_step": sorted(glob.glob(os.path.join(D, "step", "dump.*.lammps"))),  # dump.%.*.lammps
}
REP = [os.path.join(D, "dump.rep1.lammps"), os.path.join(D, "dump.rep2.lammps")]  # in.replicas
APPEND = os.path.join(D, "dump.append.lammps")  # in.restart: dump_modify append yes after a restart
RUNS = [os.path.join(D, "dump.run2.lammps"), os.path.join(D, "dump.run1.lammps")]  # same runs, one file each
# from the input scripts: 100 atoms, dumped every 100 steps (timestep 1e-5 s, dump_modify time yes)
N_ATOMS = 100
KW = dict(cells=(3, 1, 2), restitution=0.9)


def _caught(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(x.message) for x in w]


def _same_frames(a, b):
    """Frames with the same particles in the same order, the same header and the same attrs."""
    assert len(a) == len(b)
    for s, t in zip(a, b):
        for f in ("positions", "velocities", "diameters", "ids", "box", "timestep", "time"):
            np.testing.assert_array_equal(getattr(s, f), getattr(t, f), err_msg=f)
            assert np.asarray(getattr(s, f)).dtype == np.asarray(getattr(t, f)).dtype, f
        assert s.periodic == t.periodic and s.masses is None and t.masses is None
        assert s.attrs.keys() == t.attrs.keys()
        for k, v in s.attrs.items():
            if isinstance(v, np.ndarray):
                np.testing.assert_array_equal(v, t.attrs[k], err_msg=k)
                assert v.dtype == t.attrs[k].dtype, k
            else:
                assert v == t.attrs[k], k


def test_the_fixtures_are_what_they_say():
    """The pieces really are pieces: each holds part of each frame (rank 2 none at step 0), their ids do not
    overlap, and together they are the gathered frames (read here file by file, no merging)."""
    gathered = list(iter_frames(ALL))
    assert [f.timestep for f in gathered] == [0, 100, 200, 300]
    assert all(f.n_particles == N_ATOMS for f in gathered)
    ranks = [list(iter_frames(p)) for p in LAYOUTS["rank"]]
    assert len(ranks) == 3 and [r[0].n_particles for r in ranks][2] == 0
    for k in range(4):
        parts = [r[k] for r in ranks]
        assert sum(p.n_particles for p in parts) == N_ATOMS
        assert 0 < max(p.n_particles for p in parts) < N_ATOMS
        np.testing.assert_array_equal(np.sort(np.concatenate([p.ids for p in parts])), np.sort(gathered[k].ids))


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_per_rank_pieces_are_merged_into_the_gathered_frames(layout):
    """Pieces of one dump (one file per rank, per group of ranks, per rank and step) read as the dump
    LAMMPS gathers from the same ranks: the same particles in the same order (rank 0's, then rank 1's...),
    with one warning that says they were merged."""
    paths = LAYOUTS[layout]
    frames, caught = _caught(lambda: list(iter_frames(paths[::-1])))  # any input order
    _same_frames(frames, list(iter_frames(ALL)))
    assert len(caught) == 1 and "are pieces of one dump" in caught[0] and "merged" in caught[0], caught
    name = os.path.basename(paths[0]).split(".")[0]
    assert name in caught[0]


def test_gzipped_and_h5md_pieces_are_merged_too(tmp_path):
    """The same pieces gzipped (a text dump read through its decompressed stream) and converted to H5MD
    (no text header: told from their first frames)."""
    import gzip

    from neqdiag.io.h5md import write_h5md

    gathered = list(iter_frames(ALL))
    gz, h5 = [], []
    for p in LAYOUTS["rank"]:
        name = os.path.basename(p)
        with open(p, "rb") as fh, gzip.open(tmp_path / f"{name}.gz", "wb") as out:
            shutil.copyfileobj(fh, out)
        gz.append(str(tmp_path / f"{name}.gz"))
        write_h5md(tmp_path / f"{name}.h5", list(iter_frames(p)))
        h5.append(str(tmp_path / f"{name}.h5"))
    frames, caught = _caught(lambda: list(iter_frames(gz)))
    _same_frames(frames, gathered)
    assert len(caught) == 1 and "are pieces of one dump" in caught[0]
    for select in ({}, {"frames": "1:"}):
        frames, caught = _caught(lambda: list(iter_frames(h5, **select)))
        want = gathered[1:] if select else gathered
        assert [f.timestep for f in frames] == [f.timestep for f in want]
        for f, g in zip(frames, want):
            for a in ("positions", "velocities", "diameters", "ids"):
                np.testing.assert_array_equal(getattr(f, a), getattr(g, a), err_msg=a)
        assert len(caught) == 1 and "are pieces of one dump" in caught[0]


@pytest.mark.parametrize("select", [{}, {"frames": "1:"}])
def test_many_pieces_are_read_one_file_at_a_time(monkeypatch, select):
    """Beyond the number of files kept open side by side, each frame's pieces are read one after the
    other through the frame index: the same frames."""
    from neqdiag.io import series

    monkeypatch.setattr(series, "_OPEN_AT_ONCE", 1)
    frames, _ = _caught(lambda: list(iter_frames(LAYOUTS["rank"], **select)))
    _same_frames(frames, list(iter_frames(ALL, **select)))


def test_pieces_are_told_without_parsing_any_frame_twice(monkeypatch):
    """Detection reads headers and a few atom lines of each first frame: every frame of every piece is
    parsed once, with and without a frame selection."""
    parsed = []
    frame = LammpsDumpReader._frame

    def counted(self, p, k, info):
        out = frame(self, p, k, info)
        if out is not None:
            parsed.append((os.path.basename(self.path), k if info is None else info.index))
        return out

    monkeypatch.setattr(LammpsDumpReader, "_frame", counted)
    for layout, paths in LAYOUTS.items():
        for frames in (None, "1:3"):
            parsed.clear()
            got = list(iter_frames(paths, frames=frames))
            assert len(got) == (4 if frames is None else 2)
            assert len(parsed) == len(set(parsed)), (layout, frames)
            per_frame = 2 if layout == "nfile" else 3  # files per frame
            assert len(parsed) == len(got) * per_frame, (layout, frames, parsed)


def _same_run(a, b):
    da, sa = a
    db, sb = b
    assert sa["criteria"] == sb["criteria"] and sa["flags"] == sb["flags"] and sa["frames"] == sb["frames"]
    assert da["timestep"].values.tolist() == db["timestep"].values.tolist()
    for v in ("count", "eps_s", "u_x", "theta", "theta_floor", "I_s", "Kn_frac", "Kn_gran", "Kn_vel", "flags"):
        np.testing.assert_array_equal(da[v].values, db[v].values, err_msg=v)


@pytest.mark.parametrize("select", [{}, {"frames": "1:"}, {"frames": "::2"}, {"time_range": "0.001:0.002"}])
@pytest.mark.parametrize("workers", [1, 2])
def test_pieces_analysed_serially_or_by_workers_equal_the_gathered_dump(select, workers):
    """analyze() on the pieces: serial and with workers (tasks opened by name in the workers), also with
    --frames and --time-range, gives the result of the gathered dump number for number."""
    whole = analyze(ALL, **select, **KW)
    for layout in ("rank", "rank_and_step"):
        _same_run(analyze(LAYOUTS[layout], workers=workers, **select, **KW), whole)


def test_pieces_with_workers_started_afresh_and_bootstrap(monkeypatch):
    """A worker started by spawn (nothing inherited) opens the pieces from the task's path; the bootstrap
    draws (seeded by the merged frame's source) are the serial run's."""
    monkeypatch.setattr(parallel, "MP_CONTEXT", multiprocessing.get_context("spawn"))
    kw = dict(KW, bootstrap=4, seed=2)
    a = analyze(LAYOUTS["rank"], workers=2, **kw)
    b = analyze(LAYOUTS["rank"], **kw)
    _same_run(a, b)
    assert a[1]["criteria"]["I_s"]["p_ci"] == b[1]["criteria"]["I_s"]["p_ci"]


def test_series_path_survives_pickling_and_reopens():
    path = order_by_timestep([open_dump(p) for p in LAYOUTS["nfile"]])[0].path
    assert isinstance(path, SeriesPath)
    again = pickle.loads(pickle.dumps(path))
    assert again == path and again.pieces == path.pieces and type(again) is SeriesPath
    with open_dump(again) as r:
        assert isinstance(r, SeriesReader) and [i.timestep for i in r.index()] == [0, 100, 200, 300]
        assert [i.natoms for i in r.index()] == [N_ATOMS] * 4


@pytest.mark.parametrize("workers", [1, 2])
def test_resumed_run_on_pieces_equals_the_whole_run(tmp_path, workers, resumed_run):
    paths = LAYOUTS["rank"]
    resumed = resumed_run(tmp_path / "r.nc", lambda w, p: analyze(paths, writer=w, progress=p, workers=workers,
                                                                   **KW), 2)
    _, whole = analyze(ALL, **KW)
    assert resumed["criteria"] == whole["criteria"] and resumed["frames"] == 4


def test_replicate_runs_are_pooled_not_merged_and_said_once():
    """Two replicate runs (the same steps, box and ids): frames analysed one after the other, not merged, and
    one note that they share timesteps (two copies of one run given together look the same)."""
    shared = (f"{REP[0]} and {REP[1]} hold the same timesteps (0 to 200, 3 frames): analysed as separate "
              "frames (replicate runs?); give one file to analyse it alone")
    frames, caught = _caught(lambda: list(iter_frames(REP)))
    assert caught == [shared]
    _same_frames(frames, list(iter_frames(REP[0])) + list(iter_frames(REP[1])))
    assert [f.timestep for f in frames] == [0, 100, 200, 0, 100, 200]
    (_, summary), caught = _caught(lambda: analyze(REP, **KW))
    assert summary["frames"] == 6 and not [c for c in caught if "pieces of one" in c or "occur" in c], caught
    assert caught.count(shared) == 1, caught
    (_, par), caught = _caught(lambda: analyze(REP, workers=2, frames="1:", **KW))
    assert par["frames"] == 5 and not [c for c in caught if "pieces of one" in c or "occur" in c], caught
    assert [c for c in caught if "hold the same" in c] == [shared.replace("0 to 200, 3", "100 to 200, 2")], caught


def test_whole_folder_is_three_copies_of_the_run():
    """The gathered file, the nfile pair and the per-rank triple given together: each set of pieces is
    merged, and the three copies (the same ids) are pooled like replicate runs."""
    paths = [ALL] + LAYOUTS["nfile"] + LAYOUTS["rank"]
    frames, caught = _caught(lambda: list(iter_frames(paths)))
    gathered = list(iter_frames(ALL))
    _same_frames(frames, gathered * 3)
    assert len(caught) == 2 and "and 1 more sets of files are pieces of one dump each" in caught[0]
    assert caught[1].startswith(f"{ALL}, {os.path.join(D, 'dump.nfile.{0,1}.lammps')} and "
                                f"{os.path.join(D, 'dump.proc.{0,1,2}.lammps')} hold the same timesteps (0 to 300, "
                                "4 frames): analysed as separate frames"), caught


def test_append_after_restart_warns_once_and_analyses_both_copies():
    """dump_modify append yes after a restart: step 200 twice in one file. Both frames are read and
    analysed (the same state, dumped before and after the restart), with one warning naming both."""
    frames, caught = _caught(lambda: list(iter_frames(APPEND)))
    assert [f.timestep for f in frames] == [0, 100, 200, 200, 300, 400]
    a, b = (np.argsort(f.ids) for f in frames[2:4])  # the restarted run lists the atoms in another order
    np.testing.assert_array_equal(frames[2].ids[a], frames[3].ids[b])
    np.testing.assert_array_equal(frames[2].positions[a], frames[3].positions[b])
    assert len(caught) == 1
    assert f"timestep 200 occurs twice in the input ({APPEND} frames 2 and 3)" in caught[0]
    for kw in ({}, {"workers": 2, "frames": "1:"}, {"time_range": "0:1"}):
        (_, summary), caught = _caught(lambda: analyze(APPEND, **kw, **KW))
        assert summary["frames"] == (5 if "frames" in kw else 6)
        assert len([c for c in caught if "timestep 200 occurs twice" in c]) == 1, (kw, caught)
    # a selection without the second copy repeats nothing
    (_, summary), caught = _caught(lambda: analyze(APPEND, frames=":3", **KW))
    assert summary["frames"] == 3 and not [c for c in caught if "occurs" in c]


def test_repeats_told_from_frame_sources_as_from_the_stream():
    """Repeats.add_source, for frames that come back by their source (the workers' results), says what the
    streamed read says."""
    from neqdiag.io.series import Repeats

    for paths in ([APPEND], RUNS, REP):
        frames, caught = _caught(lambda: list(iter_frames(paths)))
        rep = Repeats()
        for f in frames:
            rep.add_source(f.source, f.timestep)
        assert rep.messages() == caught


def test_restart_continued_in_another_file_warns_once():
    frames, caught = _caught(lambda: list(iter_frames(RUNS)))
    assert [f.timestep for f in frames] == [0, 100, 200, 200, 300, 400]
    assert len(caught) == 1
    assert f"timestep 200 occurs twice in the input ({RUNS[1]} frame 2, {RUNS[0]} frame 0)" in caught[0]


def test_cli_merges_a_quoted_glob_of_pieces(tmp_path, capsys):
    """neqdiag analyze 'dump.proc.*.lammps': exit 0, one warning line, the gathered dump's numbers."""
    import json

    args = ["--cells", "3", "1", "2", "--restitution", "0.9", "--quiet"]
    pattern = os.path.join(D, "dump.proc.*.lammps")
    assert main(["analyze", pattern, *args, "-o", str(tmp_path / "a.nc"), "--summary", str(tmp_path / "a.json")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len([ln for ln in err if "are pieces of one dump" in ln]) == 1, err
    assert main(["analyze", ALL, *args, "-o", str(tmp_path / "b.nc"), "--summary", str(tmp_path / "b.json")]) == 0
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    assert a["criteria"] == b["criteria"] and a["frames"] == 4


def test_shrink_wrapped_pieces(tmp_path):
    """Pieces of a dump whose z boundary is shrink-wrapped ('fs': the header's flags edited in the real
    files): the grid from the frame index of the merged frames; the result is the gathered dump's, edited
    alike."""
    def edited(p):
        out = tmp_path / os.path.basename(p)
        out.write_text(open(p).read().replace("ITEM: BOX BOUNDS pp pp ff", "ITEM: BOX BOUNDS pp pp fs"))
        return str(out)

    pieces = [edited(p) for p in LAYOUTS["rank"]]
    whole = edited(ALL)
    for kw in ({}, {"workers": 2}, {"frames": "1:"}):
        _same_run(analyze(pieces, **kw, **KW), analyze(whole, **kw, **KW))


# --- pieces that cannot be merged cleanly: made from the real pieces by cutting or editing them ----------


def _frames_text(path):
    """The file's text cut into frames (each from its first ITEM: line)."""
    text = open(path).read()
    starts = [m.start() for m in re.finditer(r"^ITEM: TIME\n", text, re.M)]
    return [text[a:b] for a, b in zip(starts, starts[1:] + [len(text)])]


def _copy_pieces(tmp_path):
    out = []
    for p in LAYOUTS["rank"]:
        shutil.copy(p, tmp_path)
        out.append(str(tmp_path / os.path.basename(p)))
    return out


def test_a_piece_cut_short_gives_the_frames_every_piece_holds(tmp_path):
    """A job killed while the ranks wrote: one piece lacks the last frame. The frames all pieces hold are
    analysed, with a warning, streamed or through the frame index."""
    paths = _copy_pieces(tmp_path)
    frames = _frames_text(paths[1])
    open(paths[1], "w").write("".join(frames[:3]))
    for select in ({}, {"frames": "0:"}):
        got, caught = _caught(lambda: list(iter_frames(paths, **select)))
        _same_frames(got, list(iter_frames(ALL))[:3])
        assert any(f"{paths[1]} end(s) after frame 2" in c and "analysing the 3 frame(s)" in c for c in caught), caught


def test_files_whose_later_frames_share_ids_are_refused(tmp_path):
    """Files that look like pieces (first frames: same step and box, no common id) but hold one id twice
    later: refused, naming both files, instead of analysed as one frame with a particle twice."""
    paths = _copy_pieces(tmp_path)
    f0, f1 = _frames_text(paths[0]), _frames_text(paths[1])
    stolen = f0[1].split("ITEM: ATOMS")[1].splitlines()[1].split()[0]  # an id of piece 0 at step 100
    lines = f1[1].splitlines(keepends=True)
    at = next(k for k, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 1
    lines[at] = " ".join([stolen] + lines[at].split()[1:]) + "\n"
    f1[1] = "".join(lines)
    open(paths[1], "w").write("".join(f1))
    with pytest.raises(NeqdiagError, match=rf"particle id {stolen} is in {re.escape(paths[0])} and in "
                                           rf"{re.escape(paths[1])} at timestep 100"):
        list(iter_frames(paths))


def test_files_with_other_timesteps_are_refused(tmp_path):
    paths = _copy_pieces(tmp_path)
    text = open(paths[1]).read()
    open(paths[1], "w").write(text.replace("ITEM: TIMESTEP\n200\n", "ITEM: TIMESTEP\n250\n"))
    for select in ({}, {"frames": "0:"}):
        with pytest.raises(NeqdiagError, match=r"frame 2 has other timesteps in its pieces \(200 in .*, 250 in .*\)"):
            list(iter_frames(paths, **select))


def _without_ids(src, out):
    """The dump ``src`` with its id column removed, written to ``out``."""
    lines, in_atoms = [], False
    for ln in open(src).read().splitlines():
        if ln.startswith("ITEM:"):
            in_atoms = ln.startswith("ITEM: ATOMS")
            lines.append(ln.replace("ITEM: ATOMS id ", "ITEM: ATOMS "))
        else:
            lines.append(" ".join(ln.split()[1:]) if in_atoms else ln)
    out.write_text("\n".join(lines) + "\n")
    return str(out)


def test_pieces_without_ids_are_merged_by_their_separate_slabs(tmp_path):
    """Without an id column the pieces of an MPI run are still told from replicates: each rank's particles
    lie in its own slab of the box (they drift out of it by less than a diameter), replicate runs fill the
    same box. Merged as with ids: the same frames as the pieces with ids give (they were analysed as
    separate half-empty frames, in the order 4000 ... 12000 then 4000 ... 12000 again)."""
    paths = [_without_ids(p, tmp_path / os.path.basename(p)) for p in LAYOUTS["rank"][:2]]
    frames, caught = _caught(lambda: list(iter_frames(paths)))
    ref = list(iter_frames(LAYOUTS["rank"][:2]))
    assert len(frames) == len(ref) == 4
    assert any("pieces of one dump" in c and "separate slabs" in c for c in caught)
    for f, r in zip(frames, ref):
        assert f.timestep == r.timestep and f.n_particles == r.n_particles
        np.testing.assert_array_equal(np.sort(f.positions, axis=0), np.sort(r.positions, axis=0))


def test_files_without_ids_that_fill_the_same_box_are_not_merged_and_say_why(tmp_path):
    """Two runs without ids over the same box (replicates: here one piece and a copy of it) cannot be told
    from pieces by ids, and their particles share the box: the frames stay separate, with a warning that
    says so and how to have them merged."""
    one = _without_ids(LAYOUTS["rank"][0], tmp_path / "a.dump")
    two = tmp_path / "b.dump"
    two.write_text(open(one).read())
    frames, caught = _caught(lambda: list(iter_frames([one, str(two)])))
    assert len(frames) == 8
    assert len(caught) == 2 and "hold no particle ids" in caught[0] and "dump an id column" in caught[0]
    assert caught[1].startswith(f"{one} and {two} hold the same timesteps (0 to 300, 4 frames)"), caught


@pytest.mark.parametrize("fault", ["missing", "other_step"])
def test_a_step_of_a_per_rank_per_step_dump_that_lacks_a_piece_is_left_out(tmp_path, fault):
    """dump.%.*: one rank's file of one step deleted (or holding another timestep): that step was analysed
    with the other ranks' particles only (or split into two partial frames), silently; now it is left out
    with one warning naming its files, and the other steps are the gathered dump's frames."""
    for p in LAYOUTS["rank_and_step"]:
        shutil.copy(p, tmp_path)
    paths = sorted(glob.glob(str(tmp_path / "dump.*.lammps")))
    whole = list(iter_frames(ALL))
    step = whole[2].timestep
    piece = next(p for p in paths if os.path.basename(p).endswith(f".{step}.lammps"))
    if fault == "missing":
        os.remove(piece)
        paths.remove(piece)
    else:
        text = open(piece).read()
        open(piece, "w").write(text.replace(f"ITEM: TIMESTEP\n{step}\n", f"ITEM: TIMESTEP\n{step + 1}\n", 1))
    got, caught = _caught(lambda: list(iter_frames(paths)))
    _same_frames(got, whole[:2] + whole[3:])
    said = [c for c in caught if "named as the pieces of a dump written per rank and step" in c]
    assert len(said) == 1 and re.search(rf"timesteps? {step}\b", said[0]) and "left out" in said[0], caught


@pytest.mark.parametrize("frames", [None, "0:"])
@pytest.mark.parametrize("kind", ["text", "gz"])
def test_an_input_removed_while_earlier_ones_are_read_is_one_line(tmp_path, frames, kind):
    """A batch's later file is opened only once the earlier ones are read: removed meanwhile, it gave
    Python's FileNotFoundError traceback (serial and --read-ahead runs; --workers said it in one line)."""
    import gzip

    def frame(step, seed):
        rows = np.random.default_rng(seed).uniform(0.001, 0.009, (50, 6))
        return (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n50\nITEM: BOX BOUNDS pp pp pp\n0 0.01\n0 0.01\n"
                "0 0.01\nITEM: ATOMS id type x y z vx vy vz radius\n"
                + "".join(f"{i + 1} 1 " + " ".join(f"{v:.6g}" for v in r) + " 0.0002\n" for i, r in enumerate(rows)))

    first, second = tmp_path / "a.dump", tmp_path / ("b.dump.gz" if kind == "gz" else "b.dump")
    first.write_text(frame(0, 1))
    with gzip.open(second, "wt") if kind == "gz" else open(second, "w") as fh:
        fh.write(frame(100, 2))
    it = iter_frames([str(first), str(second)], frames=frames)
    next(it)
    os.remove(second)
    with pytest.raises(NeqdiagError, match=rf"^{second}: no such file \(removed or moved since the run began\?\)$"):
        next(it)


def test_files_named_by_their_time_are_read_in_time_order(tmp_path):
    """Exports without timesteps (tables, VTK) follow the numbers in their names. Integers alone read out_0.001 and
    out_0.01 as a tie and put out_0.0015 after out_0.002: the frames came out of time order (0, 3, 2, 1), and
    --frames picked the wrong files, without a word (a probe). Numbers with a fraction or an exponent are
    compared by value; counts keep their natural order (PART_2 before PART_10)."""
    names = ["out_0.01.csv", "out_0.002.csv", "out_0.0015.csv", "out_0.001.csv"]
    for k, name in enumerate(sorted(names, key=lambda n: float(n[4:-4]))):
        rows = np.random.default_rng(k).uniform(0.001, 0.009, (5, 3))
        (tmp_path / name).write_text("x,y,z,vx,vy,vz,radius\n" + "".join(
            f"{x},{y},{z},{k},0,0,0.0002\n" for x, y, z in rows))
    box = [(0, 0.01)] * 3
    got = [s.velocities[0, 0] for s in iter_frames([str(tmp_path / n) for n in names], box=box)]
    assert got == [0, 1, 2, 3]
    picked = [s.velocities[0, 0] for s in iter_frames([str(tmp_path / n) for n in names], box=box, frames="0:2")]
    assert picked == [0, 1]
    from neqdiag.io import _natural_key

    assert sorted(["PART_10.vtp", "PART_2.vtp", "t1e-04.csv", "t1e-05.csv"], key=_natural_key) == \
        ["PART_2.vtp", "PART_10.vtp", "t1e-05.csv", "t1e-04.csv"]
