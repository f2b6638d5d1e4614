"""Files that share timesteps while beginning at the same one (replicate runs, or one run given twice): pooled,
said once.

Two dumps holding steps 0..19 each (two runs, a restarted run beside the first, a copy under another
name) were concatenated without a word: 40 frames, every step counted twice in p and the PDFs. Replicate
runs pooled are legitimate, so they are not refused; one warning names the files and the steps they share,
in serial and ``--workers`` runs alike (:class:`neqdiag.io.series.Repeats`, which also tells the timesteps
repeated within a file or by a run's continuation).
"""

import warnings

from neqdiag.io import iter_frames
from neqdiag.io.series import Repeats
from neqdiag.pipeline import analyze

KW = dict(cells=(2, 2, 2), restitution=0.9, criteria=["I_s"])


def _frame(step, seed=0, n=6):
    lines = [f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n"
             "0 0.01\n0 0.01\n0 0.01\nITEM: ATOMS id type x y z vx vy vz radius\n"]
    for i in range(n):
        lines.append(f"{i + 1} 1 {0.0015 * (i + 1):.4f} {0.0013 * (n - i):.4f} 0.005 "
                     f"0.{i + 1 + seed} -0.2 0.05 0.0002\n")
    return "".join(lines)


def _dump(path, steps, seed=0):
    path.write_text("".join(_frame(t, seed) for t in steps))
    return str(path)


def _caught(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(x.message) for x in w]


def test_two_runs_with_the_same_timesteps_are_said_once(tmp_path):
    a = _dump(tmp_path / "a.dump", range(0, 40, 10))
    b = _dump(tmp_path / "b.dump", range(0, 40, 10), seed=1)
    said = (f"{a} and {b} hold the same timesteps (0 to 30, 4 frames): analysed as separate frames (replicate "
            "runs?); give one file to analyse it alone")
    frames, caught = _caught(lambda: [f.timestep for f in iter_frames([a, b])])
    assert frames == [0, 10, 20, 30] * 2 and caught == [said]
    for kw in ({}, {"workers": 2}, {"frames": "1:"}, {"workers": 2, "frames": "1:"}):
        (_, summary), caught = _caught(lambda: analyze([a, b], **kw, **KW))
        assert summary["frames"] == (7 if "frames" in kw else 8), kw
        shared = [c for c in caught if "hold the same" in c]
        assert shared == ([said] if "frames" not in kw else [said.replace("(0 to 30, 4", "(10 to 30, 3")]), (kw, caught)


def test_one_file_per_step_replicates_and_continuations(tmp_path):
    """Two runs dumped one file per step: the first pair named, the others counted; a run continued in
    another file (other first timesteps) keeps its own warning alone; files of other steps say nothing."""
    a = [_dump(tmp_path / f"a.{t}.dump", [t]) for t in (0, 10, 20)]
    b = [_dump(tmp_path / f"b.{t}.dump", [t], seed=1) for t in (0, 10, 20)]
    _, caught = _caught(lambda: list(iter_frames(a + b)))
    assert caught == [f"{a[0]} and {b[0]} hold the same timestep (0); so do 2 more sets of files: analysed as "
                      "separate frames (replicate runs?); give one run's files to analyse it alone"]
    run = _dump(tmp_path / "run.dump", [0, 10, 20])
    more = _dump(tmp_path / "more.dump", [20, 30])
    _, caught = _caught(lambda: list(iter_frames([run, more])))
    assert len(caught) == 1 and caught[0].startswith("timestep 20 occurs twice in the input"), caught
    _, caught = _caught(lambda: list(iter_frames([run, _dump(tmp_path / "next.dump", [30, 40])])))
    assert caught == []


def test_repeats_from_sources_say_the_same():
    """add_source (the frames that --workers tasks send back) gives the message the stream gives."""
    rep = Repeats()
    for name in ("x.dump", "y.dump"):
        for k, t in enumerate((5, 6, 7)):
            rep.add_source(f"{name}, frame {k}", t)
    assert rep.messages() == ["x.dump and y.dump hold the same timesteps (5 to 7, 3 frames): analysed as separate "
                              "frames (replicate runs?); give one file to analyse it alone"]
