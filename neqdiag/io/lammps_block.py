"""The atom block of a text dump: parsing, and the checks that name the offending line.

The C block parser (:mod:`neqdiag.io._parse`) converts a well-formed block in
place in the stream buffer into a :class:`Block` (the used columns, where the
Snapshot wants them); anything it declines goes to ``np.loadtxt`` and, if that
fails too, to a line-by-line pass that says which line is wrong.
"""

import io
import re
import threading

import numpy as np

from ..snapshot import MAX_PERIODIC_IMAGES
from ..threads import get_threads
from ._parse import (HAVE_FAST_PARSER, TableError, parse_columns, parse_table, quiet, requantize, skip_lines,
                     strict_float)
from .columns import VELOCITY
from .checks import first_duplicate
from .precision import fmt_from_stats, merge_stats
from .lammps_index import _BINARY

_PIECE_MIN_ROWS = 100  # rows of a piece at least (a block of fewer than two such pieces is parsed in one call)
_FIRST_PEEK = 1 << 26  # bytes first looked at for a block; grown by half while the block goes on
_PIECE = 1 << 20  # bytes of a mapped block parsed at a time (their pages are then handed back)
_SPLIT_ROWS = 20000  # rows per thread at least (~1.8 MB of a 10-column dump) before a block is split


def _columns3(table, idx):
    """Three columns as an (N, 3) array: one strided copy when they are adjacent in the file."""
    i = idx[0]
    if idx == [i, i + 1, i + 2]:
        return np.ascontiguousarray(table[:, i:i + 3])
    return table[:, idx]


_NONZERO = re.compile(rb"^[^eE]*[1-9]")  # a mantissa digit other than 0: the token is not an exact zero


_SAMPLE_LINES = 100  # nonzero tokens of a column that _column_sample gives from the start
SPREAD_LINES = 300  # and lines it takes spread evenly over the rest
_FIRST_LINES = 400  # lines from the start it reads at most


def spread_rows(n):
    """SPREAD_LINES row numbers spread evenly over ``n`` rows (all of them where fewer), sorted: the rows whose
    printed velocities a sampled format also reads, as :func:`_column_sample` does over bytes."""
    return np.unique(np.linspace(0, n - 1, min(n, SPREAD_LINES)).astype(np.int64)) if n else np.empty(0, np.int64)


def _column_sample(raw, j, spread=SPREAD_LINES):
    """Printed tokens of column ``j`` of the lines ``raw`` to detect its precision from (the MercuryDPM and
    XYZ readers; a LAMMPS dump's format is read from every value, :func:`column_tokens`): the first
    _SAMPLE_LINES that are not an exact zero (within the first _FIRST_LINES lines), the zeros before
    them (a printed 0 tells nothing of the format, and particles at rest, e.g. frozen wall particles,
    often come first), and the column's token on ``spread`` lines spread evenly over the rest. The first values alone misread a file whose first
    particles move at exact speeds (moving-wall particles at 0.5 m/s: '0.5', read as '%.1f', gave the
    others quanta 10^5 times too large); %g strips trailing zeros, so the most digits seen anywhere decide."""
    out, nonzero, start, lines = [], 0, 0, 0
    # at most _FIRST_LINES lines from the start: a frame at rest (every value printed 0) is not split
    # line by line to its end in Python (3.8x the read of a 300k-particle MercuryDPM frame)
    while nonzero < _SAMPLE_LINES and start < len(raw) and lines < _FIRST_LINES:
        lines += 1
        stop = raw.find(b"\n", start)
        stop = len(raw) if stop < 0 else stop
        fields = raw[start:stop].split()
        start = stop + 1
        if len(fields) > j:
            out.append(fields[j])
            nonzero += _NONZERO.match(fields[j]) is not None
    rest = len(raw) - start
    for i in range(spread if rest > 0 else 0):
        at = raw.find(b"\n", start + rest * i // spread) + 1  # the line after that byte
        if at <= 0 or at >= len(raw):
            continue
        stop = raw.find(b"\n", at)
        fields = raw[at:len(raw) if stop < 0 else stop].split()
        if len(fields) > j:
            out.append(fields[j])
    return out


_TOKEN_AT = {}  # column index -> the pattern of that column's token on each line


def column_tokens(raw, j):
    """The tokens of column ``j`` of the atom lines ``raw`` (bytes), one a line: the type names of a
    ``typelabel`` or ``element`` column, which no number parser reads, or the printed velocities whose
    format the reader without the C parser reads from every value. One pattern match a line, so
    that a frame's other columns are not split into objects (a million lines would make ten million).
    A line with fewer fields gives none (the callers' parse checked that every line has them)."""
    pat = _TOKEN_AT.get(j)
    if pat is None:
        # a line's field j as its split() gives it (ASCII whitespace but the newline separates fields)
        pat = _TOKEN_AT[j] = re.compile(rb"^[^\S\n]*(?:\S+[^\S\n]+){%d}(\S+)" % j, re.M)
    return pat.findall(raw)


def _merge_extremes(pairs):
    """(min, max) over (min, max) pairs, None where a column has none."""
    pairs = [p for p in pairs if p is not None]
    return (min(p[0] for p in pairs), max(p[1] for p in pairs)) if pairs else None


class Block:
    """An atom block parsed in place: the columns used, where the Snapshot wants them.

    ``col`` maps canonical names to 1-D float arrays (views into ``pos`` / ``vel`` for
    those), ``ints`` id / type as int64. After :meth:`parse`: ``bad``, the first row
    failing the integer check of id / type (-1: none); ``nonfinite``, whether any stored
    value is inf or NaN; ``extremes``, the (min, max) of each position column; ``fmts``,
    the printed format of vx vy vz (from every token of each, as
    :func:`~neqdiag.io.precision.detect_digits` reads it) and ``quanta`` the velocity
    quantum of each value (file units), or None when the format is unknown.
    """

    def __init__(self, n, cols, names, pos_set):
        index = {c: i for i, c in enumerate(cols)}  # a repeated name: its last column, as before
        self.n = n
        self.pos = np.empty((n, 3))
        has_vel = all(c in names for c in VELOCITY)
        self.vel = np.empty((n, 3)) if has_vel else None
        self._q = np.empty((n, 3)) if has_vel else None
        self.col, self.ints, self.targets = {}, {}, [None] * len(cols)
        self.labels = None  # the tokens of a column of type names, where asked (_parse_in_place)
        self._int_cols, self._vel_cols = {}, [index[c] for c in VELOCITY] if has_vel else []
        self._pos_cols = [index[c] for c in pos_set]
        for c in names:
            j = index[c]
            if c in pos_set:
                arr, off, q = self.pos, pos_set.index(c), None
            elif has_vel and c in VELOCITY:
                arr, off, q = self.vel, VELOCITY.index(c), self._q
            else:
                arr, off, q = np.empty(n), None, None
            self.col[c] = arr if off is None else arr[:, off]
            check = {"id": 1, "type": 2}.get(c, 0)
            if check:
                self._int_cols[c] = j
                self.ints[c] = np.empty(n, dtype=np.int64)
            self.targets[j] = (arr, off or 0, 1 if off is None else 3, check, q, off or 0, 3, self.ints.get(c),
                               c in pos_set)
        self.fmts = self.quanta = self.extremes = None
        self.bad, self.nonfinite = {}, False

    def parse(self, view, release=None, threads=1):
        """Parse the block from ``view``; returns the bytes used (raises TableError).

        With ``release`` (a mapped file: ``release(stop, start)`` hands back the pages of
        bytes ``start:stop`` of ``view``), a large block is parsed in pieces of about _PIECE
        bytes and each piece's pages are handed back once parsed, so a frame's text is
        never resident all at once (a 100k-particle block is 9 MB). With ``threads`` > 1
        a large block is cut into that many ranges of rows parsed at once (see
        :meth:`_parse_split`). The result is the same as one pass: see :meth:`_parse_pieces`.
        """
        got = None
        if threads > 1 and self.n >= threads * _SPLIT_ROWS:
            got = self._parse_split(view, release, threads)
        elif release is not None and len(view) >= 2 * _PIECE and self.n >= 2 * _PIECE_MIN_ROWS:
            got = self._parse_pieces(view, release)
        else:
            return self._store(*parse_columns(view, self.n, len(self.targets), self.targets))
        if got is None:  # a range failed or ends early (see _parse_split): one pass, which names what is wrong
            got = parse_columns(view, self.n, len(self.targets), self.targets)
            if release is not None:
                release(got[0], 0)  # its pages too, also those the pieces had handed back and it read again
        return self._store(*got)

    def _parse_split(self, view, release, threads):
        """The block's rows in ``threads`` ranges parsed at once.

        The rows where the ranges start are found by counting newlines (the C parser's
        ``skip_lines``, ~15 GB/s); the first range is parsed in this thread, the others in
        threads of their own, all without the GIL, each in pieces with ``release``. Ranges
        combine as pieces do (a piece whose velocity format is not that of all the ranges'
        tokens gets its quanta again in the block's); a block that is broken or ends early is
        left to one pass (None), which then names what is wrong.
        """
        threads = min(threads, self.n)  # no empty range
        starts = [self.n * j // threads for j in range(threads)] + [self.n]
        offsets, at = [0], 0
        for j in range(1, threads):
            at, found = skip_lines(view, at, starts[j] - starts[j - 1])
            if found < starts[j] - starts[j - 1]:
                return None
            offsets.append(at)
        out, pieces = [None] * threads, [[] for _ in range(threads)]

        def work(j):
            try:
                out[j] = self._parse_pieces(view[offsets[j]:], release, starts[j], starts[j + 1] - starts[j],
                                            offsets[j], pieces=pieces[j])
            except TableError:
                out[j] = None
            except BaseException as exc:  # noqa: BLE001 - re-raised in the calling thread
                out[j] = exc

        helpers = [threading.Thread(target=work, args=(j,), daemon=True) for j in range(1, threads)]
        for t in helpers:
            t.start()
        work(0)
        for t in helpers:
            t.join()
        for got in out:
            if isinstance(got, BaseException):
                raise got
        got = self._combine(out, offsets)
        if got is not None:
            self._settle([p for ps in pieces for p in ps], got[3])
        return got

    @staticmethod
    def _piece_rows(view):
        """Rows of a first piece: about _PIECE bytes of lines as wide as the first (_PIECE_MIN_ROWS at least)."""
        head = bytes(view[:4096])  # the view runs on past the block (to the end of a mapped file)
        return max(_PIECE_MIN_ROWS, _PIECE // (head.find(b"\n") + 1 or len(head)))

    def _combine(self, parts, offsets):
        """One pass's (used, nonfinite, bad, stats, extremes) from those of consecutive ranges; None if
        a range failed or ends before the next starts."""
        if any(p is None for p in parts):
            return None
        for j in range(1, len(parts)):
            if offsets[j - 1] + parts[j - 1][0] != offsets[j]:
                return None
        bad = [next((b[c] for _, _, b, _, _ in parts if b[c] >= 0), -1) for c in range(len(self.targets))]
        ext = [_merge_extremes([p[4][c] for p in parts]) for c in range(len(self.targets))]
        return (offsets[-1] + parts[-1][0], any(p[1] for p in parts), tuple(bad),
                self._merge_stats([p[3] for p in parts]), tuple(ext))

    def _merge_stats(self, stats):
        """The printed-form statistics of each column over consecutive parts' ``stats`` (one pass's)."""
        return tuple(None if stats[0][c] is None else merge_stats(st[c] for st in stats)
                     for c in range(len(self.targets)))

    def _settle(self, pieces, stats):
        """The velocity quanta of each piece ``(first row, rows, its statistics)`` parsed in its own
        format that is not the format of ``stats`` (those of the whole block) written again in it."""
        for c in self._vel_cols:
            fmt = fmt_from_stats(stats[c])
            t = self.targets[c]
            for row, k, st in pieces:
                if fmt_from_stats(st[c]) != fmt:  # rare: a moving wall's 0.5 0.25 0.125 alone in a piece
                    requantize(t[0], t[1] + row * t[2], t[2], t[4], t[5] + row * t[6], t[6], k, stats[c])

    def _store(self, used, nonfinite, bad, stats, ext):
        self.nonfinite = nonfinite
        self.bad = {c: bad[j] for c, j in self._int_cols.items()}
        self.extremes = [ext[j] for j in self._pos_cols]
        fmts = [fmt_from_stats(stats[j]) for j in self._vel_cols]
        if fmts and all(f is not None for f in fmts):
            self.fmts, self.quanta = fmts, self._q
        return used

    def _targets_from(self, row):
        """The parser's targets for the rows from ``row`` on (offsets moved down, int columns sliced)."""
        return [None if t is None else
                (t[0], t[1] + row * t[2], t[2], t[3], t[4], t[5] + row * t[6] if t[4] is not None else t[5], t[6],
                 None if t[7] is None else t[7][row:], t[8]) for t in self.targets]

    def _parse_pieces(self, view, release, row0=0, nrows=None, base=0, pieces=None):
        """:func:`parse_columns` of rows ``row0 .. row0 + nrows`` (default: to the end) from ``view``
        (which starts with row ``row0``, at byte ``base`` of the block) in pieces of rows, combined as
        one pass gives them; one piece without ``release``. Rows and bytes returned count from the
        block's start and from ``view``'s.

        Positions, ids, the integer checks (first bad row), the non-finite flag and the
        extremes combine exactly. The velocity quanta depend on the printed format, which is
        read from every token of a column: each piece is parsed in its own, and once the
        statistics of all the pieces are merged (those of one pass) a piece whose format is
        not the merged one gets its quanta again (:meth:`_settle`). With ``pieces`` (a list)
        the pieces are appended to it for the caller to settle, with the other ranges' too.
        """
        ncols = len(self.targets)
        nrows = self.n - row0 if nrows is None else nrows
        rows = nrows if release is None else self._piece_rows(view)
        used = row = 0
        nonfinite, bad, ext, parts = False, [-1] * ncols, [None] * ncols, []
        while row < nrows:
            k = min(rows, nrows - row)
            try:
                c, nf, b, st, ex = parse_columns(view[used:], k, ncols, self._targets_from(row0 + row))
            except TableError as exc:
                raise TableError(exc.row + row0 + row, exc.col, exc.reason) from None
            parts.append((row0 + row, k, st))
            nonfinite |= nf
            bad = [b0 if b0 >= 0 else (b1 + row0 + row if b1 >= 0 else -1) for b0, b1 in zip(bad, b)]
            ext = [_merge_extremes([e0, e1]) for e0, e1 in zip(ext, ex)]
            if release is not None:
                release(base + used + c, base + used)
            used, row = used + c, row + k
            rows = max(_PIECE_MIN_ROWS, int(_PIECE * row / used))  # rows of the mean width so far
        if not parts:  # no rows (an empty range): the statistics of an empty column
            parts.append((row0, 0, parse_columns(view, 0, ncols, self._targets_from(row0))[3]))
        stats = self._merge_stats([p[2] for p in parts])
        if pieces is None:
            self._settle(parts, stats)
        else:
            pieces.extend(parts)
        return used, nonfinite, tuple(bad), stats, tuple(ext)


def _parse_in_place(stream, n, ncols, plan, labels=None):
    """Parse n atom lines straight from the stream's buffer with the C parser; None to fall back.

    ``plan`` is (file columns, canonical names to keep, position set); ``labels``: the index of a column
    of type names, whose tokens go to the block's ``labels`` (:func:`column_tokens`). The parser finds
    the line ends itself, so the lines are neither counted nor copied out first (a plain
    file is parsed in its memory map). Only a complete, well-formed block is consumed;
    anything else (a truncated or malformed block, no C parser) leaves the stream
    untouched for the line-by-line path, which reports what is wrong.
    """
    if not HAVE_FAST_PARSER or n == 0 or plan is None:
        return None
    first, _ = stream.peek_lines(1)
    line = bytes(first[: 4096])
    first.release()
    width = line.find(b"\n") + 1 or len(line)
    nbytes = min(int(width * n * 1.1) + 4096, _FIRST_PEEK)
    block = None
    while True:
        view, at_end = stream.peek_lines(nbytes)
        have = len(view)
        if n * 2 * ncols > have:  # cannot hold n lines: read on, or give up (never allocate n rows)
            view.release()
            if at_end:
                return None
            nbytes = int(max(nbytes, have) * 1.5)
            continue
        if block is None:
            block = Block(n, *plan)
        try:
            used = block.parse(view, stream.release_ahead if stream.mapped else None, threads=get_threads())
        except TableError as exc:
            view.release()
            if exc.reason == "the data end early" and not at_end:
                nbytes = int(nbytes * 1.5)
                continue
            return None
        last = view[used - 1] if used else 10
        if labels is not None and (last == 10 or at_end):
            block.labels = column_tokens(bytes(view[:used]), labels)
        view.release()
        if last != 10 and not at_end:
            return None
        stream.skip_bytes(used)
        return block


def _parse_fast(raw, n, ncols, use):
    """Parse with the C block parser (:mod:`neqdiag.io._parse`); None if it is not built or declines.

    It converts every number exactly as Python's ``float`` does; on any malformed line it
    declines, and the numpy path then names the line. Non-numeric columns (element names)
    also make it decline, since it converts every column.
    """
    if not HAVE_FAST_PARSER:
        return None
    try:
        return parse_table(raw, n, ncols)[0]
    except TableError:
        return None


def _parse_block(p, raw, ncols, use, k, start, n=None):
    """Parse the atom lines in one call; on failure find the offending line.

    Returns the table and, for each of ``use``, its column in the table (no copy of the
    columns: the C path keeps every file column, the numpy path only those used).
    """
    if not raw or raw.isspace():  # a frame with no atoms (before insertion starts, after all left)
        return np.empty((0, len(use))), list(range(len(use)))
    nl = raw.find(b"\n")
    width = len(raw[:nl].split()) if nl >= 0 else len(raw.split())
    if width == ncols and n is not None:
        data = _parse_fast(raw, n, ncols, use)
        if data is not None:
            return data, use
    try:
        with quiet():
            data = np.loadtxt(io.BytesIO(raw), dtype=np.float64, comments=None, quotechar=None,
                              usecols=use, ndmin=2)
        # usecols accepts lines with extra fields: the number of fields must match too; loadtxt skips
        # blank lines, which a dump's block never holds: the rows must be the lines read
        if width == ncols and len(raw.split()) == len(data) * ncols and (n is None or len(data) == n):
            return data, list(range(len(use)))
    except ValueError:
        pass
    for j, ln in enumerate(raw.split(b"\n")):
        if not ln.strip() and j == raw.count(b"\n"):
            continue
        if _BINARY.search(ln):
            raise p.err("not a text dump (binary or non-ASCII content)", k, start + j)
        text = ln.decode("ascii").strip()
        parts = text.split()
        if text.startswith("ITEM:") and n is not None:
            raise p.err(f"fewer atom lines than NUMBER OF ATOMS ({n}) announced: found {text[:40]!r} after "
                        f"{j} atom line(s)", k, start + j)
        if len(parts) != ncols:
            raise p.err(f"expected {ncols} columns, found {len(parts)}", k, start + j)
        for i in use:
            try:
                strict_float(parts[i])
            except ValueError:
                raise p.err(f"non-numeric value {parts[i][:30]!r} in column {i + 1}", k, start + j) from None
    raise p.err("atom lines do not parse", k, start)


def _check_finite(p, col, k, start):
    for name, v in col.items():
        bad = ~np.isfinite(v)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise p.err(f"non-finite value {float(v[j])} in column {name}", k, start + j)


def _check_positive(p, col, k, start):
    """Sizes and masses must be positive: name the first line that is not."""
    for name in ("radius", "diameter", "mass", "density"):
        if name in col and not np.all(col[name] > 0):
            j = int(np.argmax(~(col[name] > 0)))
            raise p.err(f"{name} must be positive, found {float(col[name][j])!r}", k, start + j)


def _check_integers(p, col, k, start, bad=None):
    """id and type columns must hold integers that fit int64 (a float id of 1e308 is no id).

    ``bad`` ({name: first failing row or -1}) is what the C parser found with the same test.
    """
    for name in ("id", "type"):
        v = col.get(name)
        if v is None:
            continue
        j = _first_non_integer(v, name == "type") if bad is None else bad[name]
        if j >= 0:
            kind = "a non-negative integer" if name == "type" else "an integer"
            raise p.err(f"{name} must be {kind}, found {float(v[j])!r}", k, start + j)


def _first_non_integer(v, nonnegative):
    ok = (np.abs(v) < 2.0**63) & (v == np.round(v))
    if nonnegative:
        ok &= v >= 0
    return -1 if np.all(ok) else int(np.argmax(~ok))


def _check_unique(p, ids, k, start):
    dup = first_duplicate(ids)
    if dup is not None:
        j, first = dup
        raise p.err(f"duplicated particle id {int(ids[j])} (also on line {start + first})", k, start + j)


# LAMMPS's default neighbour skin of each unit style, in that style's length unit (the `neighbor`
# command's defaults; LAMMPS 22Jul2025's `run 0` logs "master list distance cutoff = 1 + skin"
# for a pair cutoff of 1 in each): a dumped centre drifts up to half of it out of the box.
DEFAULT_SKIN = {"si": 0.001, "cgs": 0.1, "micro": 0.1, "nano": 0.1, "lj": 0.3}


def _check_inside(p, pos, box, periodic, k, start, d, extremes=None, skin=0.0, note=None):
    """Refuse particles far outside a non-periodic box; clip those that drifted out (between rebuilds).

    Between neighbour-list rebuilds LAMMPS neither re-shrinks a shrink-wrapped
    face nor deletes atoms past a fixed one, so a dumped centre may lie up to
    half the skin outside the box (a rebuild comes once an atom has moved half
    the skin). The skin is not in the dump: centres within one diameter or
    ``skin`` (the unit style's default, :data:`DEFAULT_SKIN`, where the reader
    knows the style) are moved onto the face; anything beyond both is a broken
    file, or positions and box in different units. Those moved farther than a
    diameter are passed to ``note(axis, count, distance, diameter)`` (the
    reader says so once). ``extremes``: the (min, max) of each coordinate when
    the parser has them.
    """
    if not len(pos):
        return pos
    # Each test below is monotone in the coordinate (rounding is), so the extremes decide it:
    # the per-particle pass runs only to name the line of a failure or to clip.
    for a in range(3):
        lo, hi = box[a]
        # per column: numpy's axis-0 reduce of an (N, 3) array is slow
        low, high = extremes[a] if extremes is not None else (pos[:, a].min(), pos[:, a].max())
        ends = np.array([low, high])
        if periodic[a]:
            with np.errstate(over="ignore"):
                if not np.any(np.abs(ends - lo) > MAX_PERIODIC_IMAGES * (hi - lo)):
                    continue
                far = np.abs(pos[:, a] - lo) > MAX_PERIODIC_IMAGES * (hi - lo)
            if np.any(far):
                j = int(np.argmax(far))
                raise p.err(f"{'xyz'[a]} = {pos[j, a]:.6g} lies more than {MAX_PERIODIC_IMAGES:.0e} box lengths "
                            "from the periodic box: not a position", k, start + j)
            continue
        if lo <= low and high <= hi:
            continue  # inside: nothing to refuse or clip
        dmax = float(np.max(d, initial=0.0))
        tol = max(1e-6 * max(hi - lo, abs(lo), abs(hi)), dmax)
        far = max(tol, float(skin))
        out = (pos[:, a] < lo - far) | (pos[:, a] > hi + far)
        if np.any(out):
            j = int(np.argmax(out))
            skin_note = f" or LAMMPS's default neighbour skin ({float(skin):.6g})" if skin > tol else ""
            raise p.err(f"particle outside the non-periodic box: {'xyz'[a]} = {pos[j, a]:.6g} not in "
                        f"[{lo:.6g}, {hi:.6g}] ({int(out.sum())} such particle(s), more than a diameter"
                        f"{skin_note} out: not drift between neighbour-list rebuilds)", k, start + j)
        if note is not None and (low < lo - tol or high > hi + tol):
            beyond = (pos[:, a] < lo - tol) | (pos[:, a] > hi + tol)
            note(a, int(beyond.sum()), float(max(lo - low, high - hi)), dmax)
        if np.any((pos[:, a] < lo) | (pos[:, a] > hi)):
            pos = pos.copy()
            pos[:, a] = np.clip(pos[:, a], lo, hi)
    return pos
