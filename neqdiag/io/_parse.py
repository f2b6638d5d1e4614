"""Parse the numeric block of a text dump: C fast path, numpy fallback.

The C parser (neqdiag/_ext/fastparse.c, built at install when a compiler is
available) converts every number exactly as Python's ``float`` does and
reports where a block is malformed. Without it, numpy's ``loadtxt`` does the
same job, slower.
"""

import contextlib
import io
import re
import threading
import warnings

import numpy as np

from .precision import _POW10

try:
    from .._ext import _fastparse
except ImportError:  # no compiler at install time
    _fastparse = None
    _c_parse = None
else:
    if not hasattr(_fastparse, "parse_columns"):  # an extension built from older sources
        _fastparse = _c_parse = None
    else:
        _c_parse = _fastparse.parse_block
        # quanta come out exactly as velocity_quantum finds them: the same powers of ten
        _fastparse.set_pow10(_POW10.tobytes(), np.array([10.0 ** -d for d in range(401)]).tobytes())

__all__ = ["parse_table", "parse_columns", "requantize", "TableError", "HAVE_FAST_PARSER"]

HAVE_FAST_PARSER = _c_parse is not None


@contextlib.contextmanager
def quiet():
    """``warnings.catch_warnings()`` ignoring everything, in the main thread only.

    catch_warnings swaps the process's warning filters: in a reader thread
    (read-ahead) it could silence, or leave silenced, the main thread's
    warnings. There numpy's warnings (none are expected where this is used)
    are left to the default filters instead.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield

_BLANKS = re.compile(rb"[ \t\r]+")  # the separators of the C parser
_ODD_BLANKS = re.compile(rb"[^\x20-\x7e\t\n\r]")  # control or non-ASCII bytes: numpy/Python may take some as blanks

_REASONS = {1: "too few values", 2: "too many values", 3: "a value that is not a number",
            4: "the data end early"}


class TableError(ValueError):
    """A malformed table: ``row`` (0-based) and a ``reason``."""

    def __init__(self, row, col, reason, found=""):
        self.row, self.col, self.reason, self.found = row, col, reason, found
        super().__init__(f"row {row}: {reason}")


def _line(buf, row):
    """Text of 0-based line ``row`` of buf, for messages (short)."""
    if not isinstance(buf, bytes):  # a memoryview or bytearray (error path only: the copy is fine)
        buf = bytes(buf)
    start = 0
    for _ in range(row):
        start = buf.find(b"\n", start) + 1
        if start == 0:
            return ""
    stop = buf.find(b"\n", start)
    text = bytes(buf[start: stop if stop >= 0 else len(buf)])
    return text[:80].decode("ascii", "replace")


def strict_float(token):
    """``float(token)`` as the C parser reads numbers: Python's float also takes '1_0' (PEP 515: 10) and
    strips a vertical tab or NBSP, which the C parser refuses; raises ValueError for those too."""
    raw = token.encode("latin-1", "replace") if isinstance(token, str) else bytes(token)
    if b"_" in raw or _ODD_BLANKS.search(raw.strip(b" \t\r\n")):
        raise ValueError(f"not a number: {token!r}")
    return float(token)


def parse_table(buf, nrows, ncols, *, fast=None):
    """Parse ``nrows`` lines of ``ncols`` numbers from the start of ``buf``.

    Parameters
    ----------
    buf : bytes-like
        Text, lines separated by newlines, values by blanks.
    nrows, ncols : int
        Expected table shape.
    fast : bool, optional
        Force (True) or avoid (False) the C parser; default: use it if built.

    Returns
    -------
    table : ndarray, shape (nrows, ncols), float64
    consumed : int
        Bytes used, through the newline of the last row.

    Raises
    ------
    TableError
        With the 0-based row, the column and the reason.
    """
    use_c = HAVE_FAST_PARSER if fast is None else fast
    if use_c and not HAVE_FAST_PARSER:
        raise RuntimeError("the C parser is not built")
    out = np.empty((nrows, ncols), dtype=np.float64)
    if nrows == 0:
        return out, 0
    if use_c:
        status, consumed, row, col = _c_parse(buf, out, nrows, ncols)
        if status:
            raise TableError(row, col, _REASONS[status], _line(buf, row))
        return out, consumed
    return _numpy_parse(buf, nrows, ncols)


def _numpy_parse(buf, nrows, ncols):
    mv = bytes(buf)
    pos, ends = 0, []
    for _ in range(nrows):
        nl = mv.find(b"\n", pos)
        if nl < 0:
            if pos < len(mv):
                ends.append(len(mv))
                pos = len(mv)
            break
        ends.append(nl + 1)
        pos = nl + 1
    block = mv[:pos]
    rows = block.splitlines()
    odd = _ODD_BLANKS.search(block) is not None  # numpy and Python split on these, the C parser does not
    try:
        if odd:
            raise ValueError
        with quiet():
            table = np.loadtxt(io.BytesIO(block), dtype=np.float64, ndmin=2, comments=None)
        if table.shape == (nrows, ncols):
            return table, pos
    except ValueError:
        pass
    for k, line in enumerate(rows):
        parts = [t for t in _BLANKS.split(line) if t] if odd else line.split()
        text = line[:80].decode("ascii", "replace")
        for j, p in enumerate(parts):  # same order of checks as the C parser
            if j >= ncols:
                raise TableError(k, j, _REASONS[2], text)
            try:
                if (odd and _ODD_BLANKS.search(p)) or b"_" in p:
                    raise ValueError  # float() strips a vertical tab, NBSP, ... and reads '1_0'; C does not
                float(p)
            except ValueError:
                raise TableError(k, j, _REASONS[3], text) from None
        if len(parts) < ncols:
            raise TableError(k, len(parts), _REASONS[1], text)
    raise TableError(len(rows), 0, _REASONS[4])


def parse_columns(buf, nrows, ncols, targets):
    """Parse ``nrows`` lines of ``ncols`` fields with the C parser, storing only some columns.

    Parameters
    ----------
    buf : bytes-like
    nrows, ncols : int
    targets : list, one entry per column
        None (skip the field: any printable token) or a tuple
        ``(array, offset, stride, check, quanta, q_offset, q_stride, ints, extremes)``: the
        column goes to ``array.flat[offset + row * stride]`` (C-contiguous float64 arrays);
        ``check`` 1 asks for integers, 2 for non-negative integers; ``quanta`` (or None)
        receives the velocity quantum of each value (file units; as
        :func:`neqdiag.io.precision.velocity_quantum` with the format :func:`~neqdiag.io.precision.detect_digits`
        reads from all the column's tokens, except that a printed zero of a fixed-point column gets 0);
        ``ints`` (or None) an int64 copy of an integer column; ``extremes`` (bool) asks for the column's
        smallest and largest value. A column parsed in pieces gets each piece's own format:
        :func:`requantize` gives a piece whose format is not the column's the column's quanta.

    Returns
    -------
    consumed : int
        Bytes used, through the newline of the last row.
    nonfinite : bool
        Whether a stored value is inf or NaN.
    bad : tuple
        Per column, the first row failing its integer check (-1: none).
    stats : tuple
        Per column with quanta, (seen, significant digits, fewest / most decimals,
        exponent) over all its tokens (see :func:`neqdiag.io.precision.fmt_from_stats`).
    extremes : tuple
        Per column asked, (min, max); None for the others.

    Raises
    ------
    TableError
        As :func:`parse_table` (the reason only: the caller re-reads a broken block).
    """
    if not HAVE_FAST_PARSER:
        raise RuntimeError("the C parser is not built")
    status, consumed, row, col, nonfinite, bad, stats, ext = _fastparse.parse_columns(buf, nrows, ncols, targets)
    if status:
        raise TableError(row, col, _REASONS[status])
    return consumed, bool(nonfinite), bad, stats, ext


def requantize(values, offset, stride, quanta, q_offset, q_stride, nrows, stats):
    """Write ``quanta.flat[q_offset + i * q_stride]`` (i < ``nrows``), the quanta of the parsed values
    ``values.flat[offset + i * stride]`` in the format ``stats`` gives (the statistics of a whole column,
    :func:`neqdiag.io.precision.merge_stats` of its pieces'), as :func:`parse_columns` writes them for
    a column of that format: for a piece of the column parsed alone whose own format differs."""
    if not HAVE_FAST_PARSER:
        raise RuntimeError("the C parser is not built")
    _fastparse.requantize(values, offset, stride, quanta, q_offset, q_stride, nrows, tuple(int(x) for x in stats))


def skip_lines(buf, start, n):
    """(offset just past the ``n``-th newline at or after ``buf[start]``, newlines passed): the C
    counter (16 bytes a step); fewer than ``n`` found when the data end first."""
    if not HAVE_FAST_PARSER:
        raise RuntimeError("the C parser is not built")
    return _fastparse.skip_lines(buf, start, n)
