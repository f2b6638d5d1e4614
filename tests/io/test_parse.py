"""The block parser: exact conversion, C and numpy paths agree, errors located (fuzzed)."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from neqdiag.errors import NeqdiagError
from neqdiag.io._parse import HAVE_FAST_PARSER, TableError, parse_table

PATHS = [False, True] if HAVE_FAST_PARSER else [False]


def test_fast_parser_is_built():
    """The C parser builds on this project's machines (gcc is part of the platform)."""
    assert HAVE_FAST_PARSER


@pytest.mark.parametrize("fast", PATHS)
def test_exact_on_mixed_formats(fast):
    """Every value equals Python's float() of its text: %g, %.9g, %.17e, repr, fixed, huge, tiny."""
    rng = np.random.default_rng(0)
    vals = rng.normal(size=4000) * 10 ** rng.uniform(-300, 300, 4000)
    fmts = [lambda v: repr(float(v)), lambda v: "%g" % v, lambda v: "%.17e" % v, lambda v: "%.9g" % v,
            lambda v: "%.3f" % v]
    rows = [" ".join(fmts[(k + j) % 5](v) for j, v in enumerate(r)) for k, r in enumerate(vals.reshape(-1, 4))]
    buf = ("\n".join(rows) + "\n").encode()
    table, used = parse_table(buf, 1000, 4, fast=fast)
    assert used == len(buf)
    np.testing.assert_array_equal(table, [[float(t) for t in r.split()] for r in rows])


@pytest.mark.parametrize("fast", PATHS)
@pytest.mark.parametrize("text,row,reason", [
    (b"1 2 3\n4 5\n", 1, "too few values"),
    (b"1 2 3\n4 5 6 7\n", 1, "too many values"),
    (b"1 2 3\n4 x 6\n", 1, "not a number"),
    (b"1 2 3\n", 1, "end early"),
    (b"1 2 3\n4\x005 6\n", 1, "not a number"),
])
def test_errors_located(fast, text, row, reason):
    with pytest.raises(TableError, match=reason) as exc:
        parse_table(text, 2, 3, fast=fast)
    assert exc.value.row == row


@pytest.mark.parametrize("fast", PATHS)
def test_stops_after_block(fast):
    """Only nrows lines are consumed: the next frame's header is left alone."""
    buf = b"1 2\r\n3 4  \nITEM: TIMESTEP\n"
    table, used = parse_table(buf, 2, 2, fast=fast)
    assert table.tolist() == [[1, 2], [3, 4]] and buf[used:] == b"ITEM: TIMESTEP\n"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.integers(1, 4), st.integers(1, 4))
@example(b"0\x0b", 1, 1)  # a vertical tab: numpy split on it, the C parser does not (found by this test)
@example(b"\x0b0", 1, 1)  # strtod skipped a leading vertical tab
@example(b"0x10", 1, 1)  # strtod read hexadecimal, float() does not
@example(b"1_0", 1, 1)  # float() reads digit separators, the C parser does not
@example(b"nan(1)", 1, 1)
@example(b"0\xa0", 1, 1)  # a non-breaking space: numpy took it as a blank
def test_fuzz_never_crashes_and_paths_agree(data, nrows, ncols):
    """Arbitrary bytes: either a table or a TableError, the same from both parsers."""
    results = []
    for fast in PATHS:
        try:
            t, used = parse_table(data, nrows, ncols, fast=fast)
            results.append(("ok", t.tobytes(), used))
        except TableError as e:
            results.append(("err", e.row))
    if len(results) == 2 and results[0][0] == results[1][0] == "ok":
        assert results[0][1] == results[1][1]
    elif len(results) == 2:
        assert results[0][0] == results[1][0], results


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(st.floats(allow_nan=False, width=64), min_size=3, max_size=3), min_size=1, max_size=20),
       st.sampled_from(["%r", "%g", "%.9g", "%.17g", "%e"]))
def test_fuzz_round_trip(rows, fmt):
    """Printed floats parse back to what float() reads from the same text."""
    text = "".join(" ".join((repr(v) if fmt == "%r" else fmt % v) for v in r) + "\n" for r in rows)
    for fast in PATHS:
        t, _ = parse_table(text.encode(), len(rows), 3, fast=fast)
        np.testing.assert_array_equal(t, [[float(x) for x in line.split()] for line in text.splitlines()])


@pytest.mark.skipif(not HAVE_FAST_PARSER, reason="the C parser is not built (numpy path only)")
def test_skip_lines_counts_as_bytes_find():
    """skip_lines(src, start, n) lands where n successive finds of a newline land (fuzzed: blocks of 16
    bytes with 0-16 newlines, the n-th newline at every position of a block, data ending without one)."""
    from neqdiag._ext._fastparse import skip_lines

    rng = np.random.default_rng(11)
    for case in range(400):
        # short data (the 16-byte steps and the byte tail), then long runs where whole 4080-byte spans
        # are counted at once, with n around the number of newlines held
        size = int(rng.integers(0, 200)) if case < 300 else int(rng.integers(4000, 30000))
        data = bytes(np.where(rng.random(size) < rng.random(), 10, 65).astype(np.uint8))
        start = int(rng.integers(0, size + 1))
        n = int(rng.integers(0, 60)) if case < 300 else int(data.count(b"\n", start) + rng.integers(-5000, 3))
        at, found = start, 0
        while found < n:
            k = data.find(b"\n", at)
            if k < 0:
                at = len(data)
                break
            at, found = k + 1, found + 1
        assert skip_lines(data, start, n) == (at, found)


def test_strict_float_refuses_what_the_c_parser_refuses():
    """Python's float reads '1_0' as 10 (PEP 515) and strips a NBSP; the C parser refuses both, so the
    line-by-line paths that locate an error (or, for XYZ, read the block) must too."""
    from neqdiag.io._parse import strict_float

    assert strict_float("1.5e-3") == 1.5e-3 and strict_float(b" -2 ") == -2.0
    for bad in ("1_0", b"1_0", "1\xa0", "nope"):
        with pytest.raises(ValueError):
            strict_float(bad)


@pytest.mark.parametrize("name, text, message", [
    ("u.dump", "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n0 9\n0 9\n0 9\n"
               "ITEM: ATOMS id type x y z vx vy vz radius\n1 1 1 2 3 0 0 0 0.5\n2 1 4 5 6 1_0 0 0 0.5\n",
     r"u.dump, frame 0, line 11: non-numeric value '1_0' in column 6"),
    ("u.xyz", '2\nLattice="9 0 0 0 9 0 0 0 9" Origin="0 0 0" Properties=id:I:1:pos:R:3:velo:R:3:radius:R:1\n'
              "1 1 2 3 0 0 0 0.5\n2 4 5 6 1_0 0 0 0.5\n",
     r"u.xyz, frame 0, line 4: vx \(column 5\) holds '1_0', not a number"),
    ("u.yaml", "---\ncreator: LAMMPS\ntimestep: 0\nnatoms: 2\nboundary: [ p, p, p, p, p, p, ]\nbox:\n  - [ 0, 9 ]\n"
               "  - [ 0, 9 ]\n  - [ 0, 9 ]\nkeywords: [ id, type, x, y, z, vx, vy, vz, radius, ]\ndata:\n"
               "  - [ 1, 1, 1, 2, 3, 0, 0, 0, 0.5, ]\n  - [ 2, 1, 4, 5, 6, 1_0, 0, 0, 0.5, ]\n...\n",
     r"u.yaml, frame 0, line 13: value '1_0' of column vx is not a number"),
])
def test_a_number_with_an_underscore_is_refused_on_its_line(tmp_path, name, text, message):
    """'1_0' was read as 10 by the XYZ reader (silently), and the text and yaml readers blamed the block's
    first line ('atom lines do not parse') without the value."""
    from neqdiag.io import iter_frames

    (tmp_path / name).write_text(text)
    with pytest.raises(NeqdiagError, match=message):
        list(iter_frames(str(tmp_path / name)))
