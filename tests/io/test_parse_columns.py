"""The in-place column parser (fastparse.parse_columns) against straightforward references.

References: Python's float() of each token, neqdiag.io.precision (detect_digits on all the
tokens of a column, velocity_quantum), numpy's astype / min / max, and the whole-table parser.
"""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from neqdiag.io._parse import HAVE_FAST_PARSER, TableError, parse_columns, parse_table, requantize
from neqdiag.io.precision import _regex_stats, detect_digits, fmt_from_stats, merge_stats, token_stats, velocity_quantum

pytestmark = pytest.mark.skipif(not HAVE_FAST_PARSER, reason="the C parser is not built")

FORMATS = {
    "%g": lambda v: "%g" % v, "%.9g": lambda v: "%.9g" % v, "%.17g": lambda v: "%.17g" % v,
    "%e": lambda v: "%e" % v, "%.3e": lambda v: "%.3E" % v, "repr": lambda v: repr(float(v)), "%.6f": lambda v: "%.6f" % v,
    "%+.4f": lambda v: "%+.4f" % v,
}


def _values(rng, n):
    """Velocity-like values, with zeros, -0, exact powers of ten and their neighbours."""
    v = rng.normal(size=n) * 10.0 ** rng.integers(-8, 4, n)
    special = [0.0, -0.0, 1e-3, 0.001, 100.0, -1e-5, 9.999999999e-4, 1.0000000001e-2, 1e22, 1e-22, 5e-324]
    v[: len(special)] = special
    return v


def _targets(n, ncols, keep, vel=()):
    arrays = {j: np.full(n, np.nan) for j in keep}
    quanta = {j: np.full(n, np.nan) for j in vel}
    targets = [None] * ncols
    for j in keep:
        targets[j] = (arrays[j], 0, 1, 0, quanta.get(j), 0, 1, None, True)
    return targets, arrays, quanta


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_values_quanta_and_format_as_the_references(fmt):
    """Stored columns equal float(); quanta equal velocity_quantum with detect_digits of all the lines."""
    rng = np.random.default_rng(len(fmt))
    n = 700
    vals = _values(rng, n)
    toks = [FORMATS[fmt](v) for v in vals]
    names = [f"name{k}" for k in range(n)]  # a text column, skipped
    text = "".join(f"{k + 1} {nm} {t}\t{t}  \r\n" for k, (nm, t) in enumerate(zip(names, toks))).encode()
    targets, arrays, quanta = _targets(n, 4, keep=[0, 2, 3], vel=[2])
    used, nonfinite, bad, stats, ext = parse_columns(text, n, 4, targets)
    assert used == len(text) and not nonfinite and bad == (-1,) * 4
    floats = np.array([float(t) for t in toks])
    np.testing.assert_array_equal(arrays[2], floats)
    np.testing.assert_array_equal(arrays[3], floats)
    np.testing.assert_array_equal(arrays[0], np.arange(1, n + 1))
    want = detect_digits([t.encode() for t in toks])
    assert fmt_from_stats(stats[2]) == want and tuple(stats[2]) == token_stats([t.encode() for t in toks])
    # the kernel leaves 0 for a printed zero of a fixed-point column: the reader gives it the column's
    # quantum once the whole block is known (io.lammps, fixed_quantum: only a column of zeros keeps 0)
    ref = velocity_quantum(floats, want)
    np.testing.assert_array_equal(quanta[2], np.where(floats != 0, ref, 0.0) if want[0] == "fixed" else ref)
    assert ext[2] == (floats.min(), floats.max()) and ext[1] is None


@pytest.mark.parametrize("head", [["0.5"], ["0.5", "0.25", "0.125"], ["1.5e-05", "2"]])
def test_format_read_from_every_line(head):
    """A column's format is that of all its tokens, not of its first ones: 150 short values (a moving
    wall's 0.5, which alone reads as %.1f; 0.5 0.25 0.125, as %.3g; ...) then 50 of 9 digits are all
    %.9g, whose quantum is one unit in the 9th digit, the short values' too (here 0.5 gets 1e-9)."""
    toks = (head * 150)[:150] + ["0.123456789", "-12.3456789"] * 25
    text = "".join(t + "\n" for t in toks).encode()
    targets, arrays, quanta = _targets(200, 1, keep=[0], vel=[0])
    _, _, _, stats, _ = parse_columns(text, 200, 1, targets)
    assert fmt_from_stats(stats[0]) == ("relative", 9) == detect_digits([t.encode() for t in toks])
    np.testing.assert_array_equal(quanta[0], velocity_quantum(arrays[0], ("relative", 9)))
    assert quanta[0][0] == {"0.5": 1e-9, "1.5e-05": 1e-13}[head[0]]


@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_pieces_requantized_as_one_call(fmt):
    """Consecutive pieces parsed alone each get their own format (the first, 0.5 only, %.1f); merging
    their statistics gives one call's, and requantize, for the pieces whose format is not the merged
    one, gives the quanta of one call, bit for bit."""
    rng = np.random.default_rng(3 + len(fmt))
    n = 600
    toks = [FORMATS[fmt](v) for v in _values(rng, n)]
    toks[:120] = ["0.5"] * 120  # a prefix that alone reads as another format
    text = "".join(f"{t} 1\n" for t in toks).encode()
    one, arrays, q_one = _targets(n, 2, keep=[0], vel=[0])
    want = parse_columns(text, n, 2, one)[3]
    v, q = np.full(n, np.nan), np.full(n, np.nan)
    pieces, used = [], 0
    for a, b in ((0, 100), (100, 101), (101, 450), (450, n)):
        t = [(v, a, 1, 0, q, a, 1, None, False), None]
        c, _, _, st, _ = parse_columns(memoryview(text)[used:], b - a, 2, t)
        used += c
        pieces.append((a, b - a, st[0]))
    assert fmt_from_stats(pieces[0][2]) == ("fixed", 1) and q[0] == 0.1
    merged = merge_stats(p[2] for p in pieces)
    assert merged == tuple(want[0])
    for a, k, st in pieces:
        if fmt_from_stats(st) != fmt_from_stats(merged):
            requantize(v, a, 1, q, a, 1, k, merged)
    assert v.tobytes() == arrays[0].tobytes() and q.tobytes() == q_one[0].tobytes()


_TOKEN = st.one_of(
    st.from_regex(rb"\A[+-]?[0-9]{0,4}(\.[0-9]{0,4})?([eE][+-]?[0-9]{1,3})?\Z"),
    st.from_regex(rb"\A-?0?[0-9]{0,12}\.[0-9]{0,12}(e-?[0-9]{1,2})?\Z"),  # past 15 digits: the slow way
    st.sampled_from([b"nan", b"-inf", b"1e", b"1.2.3", b".", b"+", b"0x10", b"1_0", b"--1", b"1e+-2", b"\xb51"]),
    st.binary(min_size=1, max_size=6),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(_TOKEN, min_size=1, max_size=60))
@example([b"0.5"] * 20 + [b"0.123457"])
@example([b"1.50", b"-0.25", b"nan"] * 7)
def test_token_stats_as_the_regular_expression(tokens):
    """token_stats (numpy, all the tokens at once) reads each column as the regular expression of
    precision.py does one token at a time, and so does the C parser for the tokens it takes."""
    assert token_stats(tokens) == _regex_stats(tokens)
    assert token_stats(tokens * 3) == _regex_stats(tokens)  # over 16 tokens: the numpy path
    plain = [t for t in tokens if not any(c in t for c in b" \t\r\n\x0b\x0c\x00") and t.strip()]
    text = b"".join(t + b"\n" for t in plain)
    targets, _, _ = _targets(len(plain), 1, keep=[0], vel=[0])
    try:
        stats = parse_columns(text, len(plain), 1, targets)[3]
    except TableError:
        return  # a token that is not a number to the C parser (or float())
    assert tuple(stats[0]) == _regex_stats(plain)


def test_integer_checks_ints_and_nonfinite():
    text = b"1 0\n2 3\n3.5 1\n4 -1\n1e19 2\n6 inf\n"
    ids, types = np.empty(6), np.empty(6)
    ii, ti = np.empty(6, np.int64), np.empty(6, np.int64)
    targets = [(ids, 0, 1, 1, None, 0, 1, ii, False), (types, 0, 1, 2, None, 0, 1, ti, False)]
    _, nonfinite, bad, _, _ = parse_columns(text, 6, 2, targets)
    assert bad == (2, 3) and nonfinite  # 3.5 is no id; -1 no type; inf flagged
    np.testing.assert_array_equal(ii[:2], [1, 2])
    np.testing.assert_array_equal(ti[:4], [0, 3, 1, -1])


def test_strided_targets_fill_an_n_by_3_array():
    text = b"".join(b"%d %d.25 %d.5 %d.75\n" % (k, k, k, k) for k in range(50))
    pos = np.empty((50, 3))
    targets = [None] + [(pos, a, 3, 0, None, 0, 3, None, False) for a in range(3)]
    parse_columns(text, 50, 4, targets)
    np.testing.assert_array_equal(pos, np.arange(50)[:, None] + [0.25, 0.5, 0.75])


def test_skipped_columns_refuse_control_and_non_ascii_bytes():
    """A skipped token may be any printable text, not a byte that numpy or Python would split on."""
    targets, _, _ = _targets(1, 2, keep=[1])
    parse_columns(b"Cu 1\n", 1, 2, targets)
    for odd in (b"C\x0bu 1\n", b"C\xa0u 1\n", b"C\x00u 1\n"):
        with pytest.raises(TableError, match="not a number"):
            parse_columns(odd, 1, 2, targets)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.integers(1, 4), st.integers(1, 3))
@example(b"1 2\n3 4", 2, 2)  # unterminated last line
@example(b"0.1234567890123456 1\n" * 3, 3, 2)  # 16 digits: past the one-operation path
@example(b"  +.5e-3\t-7.\r\n1E+22 -0\n", 2, 2)
def test_fuzz_same_as_the_whole_table_parser(data, nrows, ncols):
    """With every column stored, parse_columns accepts and refuses exactly what parse_table does."""
    try:
        want, used_want = parse_table(data, nrows, ncols, fast=True)
    except TableError as e:
        want = e
    table = np.empty((nrows, ncols))
    targets = [(table, j, ncols, 0, None, 0, 1, None, False) for j in range(ncols)]
    try:
        used, *_ = parse_columns(data, nrows, ncols, targets)
    except TableError as e:
        assert isinstance(want, TableError) and (e.row, e.col, e.reason) == (want.row, want.col, want.reason)
        return
    assert not isinstance(want, TableError) and used == used_want
    assert table.tobytes() == want.tobytes()
