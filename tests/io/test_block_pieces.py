"""A mapped atom block parsed in pieces (lammps_block.Block._parse_pieces) gives what one pass gives.

The reference is the one-pass parse of the same block (``_PIECE`` larger than the file), which
tests/io/test_parse_columns.py checks against float(), detect_digits and velocity_quantum. The
pieces are made tiny here (a few kB) so that a small dump is cut into many of them.
"""

import os
import warnings

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames, lammps_block
from neqdiag.io._parse import HAVE_FAST_PARSER, parse_columns
from neqdiag.io._stream import ByteStream
from neqdiag.io.columns import needed_columns

pytestmark = pytest.mark.skipif(not HAVE_FAST_PARSER, reason="the C parser is not built")

N = 3000  # rows: ~70 bytes each, so ~50 pieces of 4 kB
COLS = "id type x y z vx vy vz radius"


def _write(path, rows, frames=2):
    with open(path, "w") as fh:
        for k in range(frames):
            fh.write(f"ITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n{len(rows)}\nITEM: BOX BOUNDS pp pp ff\n"
                     f"0 1\n0 1\n0 1\nITEM: ATOMS {COLS}\n")
            fh.writelines(rows)


def _rows(fmt="%.9g", seed=0, rest=0, fmt_from=None, fmt2="%.4f"):
    """Rows of a dump; the first ``rest`` particles at rest; from row ``fmt_from`` on printed with ``fmt2``."""
    rng = np.random.default_rng(seed)
    x = rng.random((N, 3))
    v = rng.normal(size=(N, 3)) * 10.0 ** rng.integers(-4, 2, (N, 1))
    v[:rest] = 0.0
    out = []
    for i in range(N):
        f = fmt2 if fmt_from is not None and i >= fmt_from else fmt
        out.append(f"{i + 1} {1 + i % 3} " + " ".join(fmt % c for c in x[i]) + " " +
                   " ".join(f % c for c in v[i]) + " 0.001\n")
    return out


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(iter_frames(str(path)))


def _record_outcomes(monkeypatch, name, outcome):
    """Append to ``outcome``, at each call of ``Block.<name>``, whether it gave a result (not None)."""
    real = getattr(lammps_block.Block, name)

    def spy(self, *args):
        got = real(self, *args)
        outcome.append(got is not None)
        return got

    monkeypatch.setattr(lammps_block.Block, name, spy)


def _pieces_and_one_pass(path, monkeypatch, outcome):
    """Read ``path`` in pieces of 4 kB (recording whether each block's pieces stood) and in one pass."""
    _record_outcomes(monkeypatch, "_parse_pieces", outcome)
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)
    pieces = _read(path)
    monkeypatch.setattr(lammps_block, "_PIECE", 1 << 40)
    return pieces, _read(path)


@pytest.mark.parametrize("fmt", ["%.9g", "%g", "%.17g", "%.6f", "%.4e"])
def test_pieces_equal_one_pass(tmp_path, monkeypatch, fmt, same_snapshots):
    p = tmp_path / "a.dump"
    _write(p, _rows(fmt))
    outcome = []
    pieces, one = _pieces_and_one_pass(p, monkeypatch, outcome)
    assert outcome == [True, True]  # both blocks went through the pieces
    assert "velocity_quantum" in pieces[0].attrs
    same_snapshots(pieces, one)


@pytest.mark.parametrize("rest", [N // 2, N])
def test_particles_at_rest_first_in_pieces_as_one_pass(tmp_path, monkeypatch, rest, same_snapshots):
    """Particles at rest listed first (the first pieces hold zeros only, or the whole block does): the
    format is read from every piece's tokens, so the pieces stand and give one pass's quanta."""
    p = tmp_path / "rest.dump"
    _write(p, _rows(rest=rest))
    outcome = []
    pieces, one = _pieces_and_one_pass(p, monkeypatch, outcome)
    assert outcome == [True, True]
    same_snapshots(pieces, one)
    assert pieces[0].attrs["velocity_quantum"].tobytes() == one[0].attrs["velocity_quantum"].tobytes()


def test_a_later_piece_printed_otherwise_as_one_pass(tmp_path, monkeypatch, same_snapshots):
    """The second half printed %.4f: alone its pieces would read %.4f; the column, and so every piece's
    quanta, is %.9g (its most digits; not one number of decimals), as in one pass."""
    p = tmp_path / "mixed.dump"
    _write(p, _rows(fmt_from=N // 2))
    outcome = []
    pieces, one = _pieces_and_one_pass(p, monkeypatch, outcome)
    assert outcome == [True, True]
    same_snapshots(pieces, one)
    assert pieces[0].attrs["printed_precision"]["vx"] == "%.9g"
    assert pieces[0].attrs["velocity_quantum"].tobytes() == one[0].attrs["velocity_quantum"].tobytes()


def _error(path):
    with pytest.raises(NeqdiagError) as exc:
        _read(path)
    return str(exc.value)


@pytest.mark.parametrize("row, bad", [(2500, "3.5 1"), (2500, "7 -2"), (2999, "7 nan"), (1800, "7 1 0.5 0.5")])
def test_errors_in_a_later_piece_name_the_same_line(tmp_path, monkeypatch, row, bad):
    """A non-integer id, a negative type, a NaN position and a short line, far past the first piece:
    the messages (line numbers included) are those of one pass."""
    rows = _rows()
    fields = rows[row].split()
    repl = bad.split()
    rows[row] = " ".join(repl + fields[len(repl):]) + "\n" if len(repl) < 4 else " ".join(repl) + "\n"
    p = tmp_path / "bad.dump"
    _write(p, rows, frames=1)
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)
    pieces = _error(p)
    monkeypatch.setattr(lammps_block, "_PIECE", 1 << 40)
    assert pieces == _error(p)
    assert f"line {row + 10}" in pieces  # 9 header lines, then row 0 on line 10


def test_positions_outside_the_box_in_a_later_piece_as_in_one_pass(tmp_path, monkeypatch, same_snapshots):
    """The extremes of each position column combine over the pieces: a centre just past the fixed z
    side (within a diameter) in the last piece is clipped, one far past it refused, as in one pass."""
    rows = _rows()
    rows[N - 5] = f"{N - 4} 1 1.25 -0.5 1.0005 0.1 0.2 0.3 0.001\n"
    p = tmp_path / "out.dump"
    _write(p, rows)
    outcome = []
    pieces, one = _pieces_and_one_pass(p, monkeypatch, outcome)
    assert outcome == [True, True]
    same_snapshots(pieces, one)
    assert pieces[0].positions[N - 5].tolist() == [1.25, -0.5, 1.0]  # periodic x, y kept; z clipped
    rows[N - 5] = f"{N - 4} 1 0.5 0.5 1.5 0.1 0.2 0.3 0.001\n"
    _write(p, rows)
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)
    err = _error(p)
    monkeypatch.setattr(lammps_block, "_PIECE", 1 << 40)
    assert err == _error(p) and "outside the non-periodic box" in err


def _mapped_rss_kib(path):
    """Resident KiB of this process's mappings of ``path`` (/proc/self/smaps)."""
    total, inside = 0, False
    with open("/proc/self/smaps") as fh:
        for line in fh:
            head = line.split()
            if head and "-" in head[0] and len(head) >= 5:  # a mapping's first line
                inside = line.rstrip("\n").endswith(os.fspath(path))
            elif inside and head and head[0] == "Rss:":
                total += int(head[1])
    return total


@pytest.mark.skipif(not os.path.exists("/proc/self/smaps"), reason="needs Linux's /proc/self/smaps")
@pytest.mark.parametrize("rest", [0, N // 2])
def test_pieces_hand_back_their_pages_while_parsing(tmp_path, monkeypatch, rest):
    """At most about one piece of the mapped block is resident at any time during the parse (the
    pages of the parsed pieces are handed back), against the whole block in one pass; same values.
    Particles at rest first (``rest``) change nothing: the format is read from all the pieces.
    The file runs on past the block (a next frame), as a dump's map does."""
    piece = 1 << 16
    monkeypatch.setattr(lammps_block, "_PIECE", piece)
    p = tmp_path / "big.dump"
    rows = _rows(rest=rest) * 8  # ~1.7 MB block (ids repeat: the parse itself does not check them)
    with open(p, "w") as fh:
        fh.writelines(rows)
        fh.writelines(rows)
    cols = COLS.split()
    plan = (cols, *needed_columns(cols, need_velocity=True))
    size = os.path.getsize(p) // 2
    results = []
    for release in (True, False):
        seen = []
        with ByteStream(p) as s:
            view, _ = s.peek_lines(size)
            assert len(view) == 2 * size
            block = lammps_block.Block(len(rows), *plan)

            def spy(stop, start=0):
                seen.append(_mapped_rss_kib(p))  # before the pages of the piece just parsed go back
                s.release_ahead(stop, start)

            used = block.parse(view, spy if release else None)
            after = _mapped_rss_kib(p)
            results.append((used, block.pos.copy(), block.vel.copy(), block._q.copy(), block.ints["id"].copy()))
            view.release()
        if release:
            # the pieces: a piece, the kernel's fault-around (64 kB) and a page either side at a time
            assert len(seen) > 10 and max(seen) <= 2 * (piece + (64 << 10) + 2 * 4096) // 1024, seen
            # after the last piece: what may be left of it, its fault-around and a page either side (the
            # bound was 2 pieces, 128 kB, which the kernel's fault-around plus one page, 132 kB, passed
            # under load)
            assert after <= (piece + (64 << 10) + 2 * 4096) // 1024, after
        else:
            assert after >= 0.9 * size / 1024  # one pass: the whole block is resident
    (u1, *a1), (u2, *a2) = results
    assert u1 == u2 == size
    for x, y in zip(a1, a2):
        assert x.tobytes() == y.tobytes()


NEXT_FRAME = b"1 1 0.5 0.5 0.5 0 0 0 0.001\n" * 500  # lines after the block: a mapped view runs on


def _odd_block():
    """A block with a non-finite velocity (row 2222), a non-integer id (row 2600) and the extremes of x
    and y (row 1500), and one parse_columns call of it: (text, columns, plan, reference Block, result)."""
    rows = _rows()
    rows[2222] = "2223 1 0.5 0.5 0.5 inf 0.2 0.3 0.001\n"
    rows[2600] = "2601.5 1 0.5 0.5 0.5 0.1 0.2 0.3 0.001\n"
    rows[1500] = "1501 1 -0.25 7 0.5 0.1 0.2 0.3 0.001\n"
    buf = "".join(rows).encode()
    cols = COLS.split()
    plan = (cols, *needed_columns(cols, need_velocity=True))
    ref = lammps_block.Block(N, *plan)
    return buf, cols, plan, ref, parse_columns(buf, N, len(cols), ref.targets)


def _assert_odd_block(got, blk, ref, cols):
    """What _odd_block's rows give, and the stored arrays of ``blk`` equal to one call's, bit for bit."""
    assert got[2][cols.index("id")] == 2600 and got[1] is True
    assert got[4][cols.index("x")][0] == -0.25 and got[4][cols.index("y")][1] == 7.0
    for a, b in ((blk.pos, ref.pos), (blk.vel, ref.vel), (blk._q, ref._q), (blk.ints["id"], ref.ints["id"])):
        assert a.tobytes() == b.tobytes()


def test_pieces_combine_as_parse_columns_in_one_call(monkeypatch):
    """_parse_pieces against one parse_columns call: the bad row of an int column (offset by its
    piece), the non-finite flag, the extremes and the format statistics."""
    buf, cols, plan, ref, want = _odd_block()
    blk = lammps_block.Block(N, *plan)
    released = []
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)
    got = blk._parse_pieces(memoryview(buf + NEXT_FRAME), lambda stop, start: released.append((start, stop)))
    assert got == want
    # consecutive byte ranges, the pieces of ~4 kB (not sized from the view, which runs on)
    assert [a for a, _ in released] == [0] + [b for _, b in released[:-1]] and released[-1][1] == len(buf)
    assert len(released) > 10 and max(b - a for a, b in released) < 3 * 4096
    _assert_odd_block(got, blk, ref, cols)


# ---- a block split into ranges of rows parsed by several threads (Block._parse_split) ----------------

@pytest.fixture
def split(monkeypatch):
    """``split(threads)``: blocks of this module's size are cut into ``threads`` ranges, each parsed in
    pieces of 16 kB (the real minimum is 20000 rows per thread, the real piece 1 MiB); records per block
    whether the ranges stood (not None)."""
    from neqdiag import threads as th

    outcome = []
    _record_outcomes(monkeypatch, "_combine", outcome)
    monkeypatch.setattr(lammps_block, "_SPLIT_ROWS", 200)
    monkeypatch.setattr(lammps_block, "_PIECE", 1 << 14)

    def use(n):
        th.set_threads(n)
        return outcome

    yield use
    th.set_threads(None)


def _one_pass(path, monkeypatch):
    from neqdiag import threads as th

    n, piece = th.get_threads(), lammps_block._PIECE
    th.set_threads(1)
    monkeypatch.setattr(lammps_block, "_PIECE", 1 << 40)
    try:
        return _read(path)
    finally:
        th.set_threads(n)
        monkeypatch.setattr(lammps_block, "_PIECE", piece)


@pytest.mark.parametrize("threads", [2, 3, 4])
@pytest.mark.parametrize("piece", [4096, 1 << 14])
@pytest.mark.parametrize("fmt", ["%.9g", "%g", "%.6f"])
def test_ranges_in_threads_equal_one_pass(tmp_path, monkeypatch, split, threads, piece, fmt, same_snapshots):
    """Every value, quantum, id and check of a block parsed in 2-4 ranges at once (after a first piece,
    each range in pieces of 4 or 16 kB) is that of one pass in one thread."""
    p = tmp_path / "a.dump"
    _write(p, _rows(fmt))
    outcome = split(threads)
    monkeypatch.setattr(lammps_block, "_PIECE", piece)
    got = _read(p)
    assert outcome == [True, True]  # both blocks were split, and their ranges stood
    one = _one_pass(p, monkeypatch)
    same_snapshots(got, one)
    assert got[0].attrs["velocity_quantum"].tobytes() == one[0].attrs["velocity_quantum"].tobytes()


def test_block_under_the_rows_per_thread_is_not_split(tmp_path, monkeypatch, split, same_snapshots):
    """A block of fewer rows than _SPLIT_ROWS a thread: parsed in pieces, no ranges; same values."""
    p = tmp_path / "a.dump"
    _write(p, _rows())
    outcome = split(2)
    monkeypatch.setattr(lammps_block, "_SPLIT_ROWS", N // 2 + 1)
    got = _read(p)
    assert outcome == []
    same_snapshots(got, _one_pass(p, monkeypatch))


@pytest.mark.parametrize("threads", [2, 4])
def test_ranges_with_particles_at_rest_first(tmp_path, monkeypatch, split, threads, same_snapshots):
    """Particles at rest first (the first range holds zeros only): the format is read from all the
    ranges' tokens, so the ranges stand; each row is parsed once (no pass over the whole block
    again); same values and quanta as one pass."""
    p = tmp_path / "rest.dump"
    _write(p, _rows(rest=N // 2 + 10))
    outcome = split(threads)
    rows, real = [], lammps_block.parse_columns

    def counted(view, nrows, ncols, targets, **kw):
        rows.append(nrows)
        return real(view, nrows, ncols, targets, **kw)

    monkeypatch.setattr(lammps_block, "parse_columns", counted)
    got = _read(p)
    assert outcome == [True, True]
    assert sum(rows) == 2 * N and max(rows) < N / 5  # two frames, in pieces of 16 kB
    one = _one_pass(p, monkeypatch)
    same_snapshots(got, one)
    assert got[0].attrs["velocity_quantum"].tobytes() == one[0].attrs["velocity_quantum"].tobytes()


def test_a_later_range_printed_otherwise_as_one_pass(tmp_path, monkeypatch, split, same_snapshots):
    """The second half printed %.4f: alone its range would read %.4f; the block's format (%.9g), read
    from all the ranges, gives every range's quanta, as in one pass."""
    p = tmp_path / "mixed.dump"
    _write(p, _rows(fmt_from=N // 2))
    outcome = split(2)
    got = _read(p)
    assert outcome == [True, True]
    one = _one_pass(p, monkeypatch)
    same_snapshots(got, one)
    assert got[0].attrs["printed_precision"]["vx"] == "%.9g"
    assert got[0].attrs["velocity_quantum"].tobytes() == one[0].attrs["velocity_quantum"].tobytes()


@pytest.mark.parametrize("threads", [2, 3])
@pytest.mark.parametrize("row, bad", [(2500, "3.5 1"), (2999, "7 nan"), (1800, "7 1 0.5 0.5"), (1500, "")])
def test_errors_in_a_later_range_name_the_same_line(tmp_path, monkeypatch, split, threads, row, bad):
    """A non-integer id, a NaN position, a short line and an empty line in a later range: the messages
    (line numbers included) are those of one pass."""
    rows = _rows()
    fields = rows[row].split()
    repl = bad.split()
    rows[row] = " ".join(repl + fields[len(repl):]) + "\n" if 0 < len(repl) < 4 else " ".join(repl) + "\n"
    p = tmp_path / "bad.dump"
    _write(p, rows, frames=1)
    split(threads)
    got = _error(p)
    from neqdiag import threads as th

    th.set_threads(1)
    assert got == _error(p)
    assert f"line {row + 10}" in got


def test_a_block_cut_short_in_its_last_range(tmp_path, split):
    """NUMBER OF ATOMS larger than the lines there (the file ends in the last range): the frame is the
    truncated last frame of the file, as in one pass."""
    rows = _rows()
    p = tmp_path / "cut.dump"
    _write(p, rows, frames=2)
    with open(p, "rb+") as fh:
        fh.truncate(os.path.getsize(p) - 40 * 70)  # the second frame loses its last ~40 rows
    split(2)
    with pytest.warns(UserWarning, match="frame 1 is truncated"):
        got = list(iter_frames(str(p)))
    assert len(got) == 1 and len(got[0].positions) == N


def test_ranges_combine_as_parse_columns_in_one_call(monkeypatch):
    """_parse_split against one parse_columns call: the first bad row of an int column in a later range
    (counted from the block's start), the non-finite flag, the extremes, the bytes used (the view runs
    on into a next frame) and every stored array."""
    buf, cols, plan, ref, want = _odd_block()
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)  # ranges in pieces of ~60 rows
    for threads in (2, 3, 5):
        blk = lammps_block.Block(N, *plan)
        got = blk._parse_split(memoryview(buf + NEXT_FRAME), None, threads)
        assert got == want and got[0] == len(buf)
        _assert_odd_block(got, blk, ref, cols)


def test_an_error_in_a_helper_thread_reaches_the_caller(monkeypatch):
    """Anything but a parse error (here a MemoryError) in another range's thread is raised by the parse."""
    buf = "".join(_rows()).encode()
    cols = COLS.split()
    blk = lammps_block.Block(N, cols, *needed_columns(cols, need_velocity=True))
    real = lammps_block.parse_columns

    def failing(view, nrows, ncols, targets, **kw):
        if targets[2][1] >= 3 * (N // 2):  # x's offset: the last range (a helper thread's)
            raise MemoryError("no room")
        return real(view, nrows, ncols, targets, **kw)

    monkeypatch.setattr(lammps_block, "parse_columns", failing)
    monkeypatch.setattr(lammps_block, "_PIECE", 4096)
    with pytest.raises(MemoryError, match="no room"):
        blk._parse_split(memoryview(buf), None, 2)
