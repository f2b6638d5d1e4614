"""The progress display: frames done, rate and time left on a terminal; silent otherwise."""

import io
import os

from neqdiag.io import iter_frames
from neqdiag.io.h5md import write_h5md
from neqdiag.pipeline import analyze
from neqdiag.progress import Progress

BED = os.path.join(os.path.dirname(__file__), "..", "data", "bed", "dump.bed.liggghts")


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_silent_unless_a_terminal_or_when_asked():
    pipe = io.StringIO()
    p = Progress(10, stream=pipe)
    p.update()
    p.close()
    assert not p.enabled and pipe.getvalue() == ""
    tty = _Terminal()
    q = Progress(10, stream=tty, enabled=False)  # --quiet
    q.update()
    assert tty.getvalue() == ""


def test_frames_rate_and_time_left():
    p = Progress(10, stream=_Terminal(), min_interval=0)
    p.t0 -= 2.0  # 2 s ago
    p.update(4)
    line = p.line(p.t0 + 2.0)
    assert line == "neqdiag: 4/10 frames, 2.00 frames/s, 3 s left"
    p.estimated = True
    assert p.line(p.t0 + 2.0) == "neqdiag: 4/~10 frames, 2.00 frames/s, 3 s left"
    p.update(7)  # past an estimate: no time left to say
    assert p.line(p.t0 + 2.0) == "neqdiag: 11 frames, 5.50 frames/s"


def test_an_analysis_on_a_terminal_knows_how_many_frames_come(tmp_path):
    """A text dump's count is estimated from its size over its first frame's (8 for the bundled bed, whose
    frames are of one size); an H5MD file's is its index (exact). The display ends at the total."""
    kw = dict(cells=(20, 1, 27), restitution=0.9, criteria="Kn_frac")
    p = Progress(stream=_Terminal(), min_interval=0)
    analyze(BED, progress=p, **kw)
    assert (p.total, p.estimated, p.done) == (8, True, 8)
    assert "8/~8 frames" in p.stream.getvalue()
    h5 = tmp_path / "bed.h5"
    write_h5md(h5, iter_frames(BED))
    q = Progress(stream=_Terminal(), min_interval=0)
    analyze(str(h5), progress=q, **kw)
    assert (q.total, q.estimated, q.done) == (8, False, 8) and "8/8 frames" in q.stream.getvalue()


def test_a_warning_gets_a_line_of_its_own(monkeypatch):
    """A warning printed while the progress line stands ran on after its text ('... 2 s left neqdiag: warning:
    ...', a probe under a terminal): the line is blanked first, and drawn again at the next update."""
    import sys

    from neqdiag import cli

    tty = _Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    p = Progress(10, stream=tty, min_interval=0)
    p.update(3)
    show = cli._warning_printer()
    show(UserWarning("frame 3 is truncated"), UserWarning, "f.py", 1)
    p.update(1)
    p.close()
    out = tty.getvalue()
    at = out.index("neqdiag: warning: frame 3 is truncated\n")
    drawn = out[:at].split("\r")
    # the line drawn, then blanked by as many spaces as it had characters, then the cursor back at its start
    assert drawn[-3].startswith("neqdiag: 3/10 frames") and drawn[-2] == " " * len(drawn[-3]) and drawn[-1] == ""
    assert out[at:].split("\n", 1)[1].startswith("\rneqdiag: 4/10 frames") and out.endswith("\n")
