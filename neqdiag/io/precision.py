"""Printed and stored precision of velocities, and the floor it puts on theta.

Text dumps print floats with a finite number of digits (LAMMPS and LIGGGHTS
default ``%g``: 6 significant digits); VTK files often store float32. A
value v printed with quantum q (the unit of its last digit) carries a
rounding error uniform on [-q/2, q/2], of variance q^2 / 12. Independent
errors add to the velocity variance of a cell, so the measured granular
temperature of N particles is biased up by

    theta_floor = (1 / N) sum_i (q_ix^2 + q_iy^2 + q_iz^2) / 36

(the mean over particles of the three components' q^2 / 12, divided by 3 as
theta is). Where theta_floor is not small against theta, theta is mostly
rounding noise: such cells are flagged ``theta_unresolved``.
"""

import re

import numpy as np

try:
    from .._ext._fastcrit import theta_floor as _c_theta_floor
except ImportError:  # no compiler at install time: numpy does it
    _c_theta_floor = None

__all__ = ["detect_digits", "token_stats", "fmt_from_stats", "merge_stats", "velocity_quantum", "fixed_quantum",
           "float_quantum", "theta_floor", "UNRESOLVED_FRACTION"]

# A cell is 'unresolved' when rounding supplies more than this fraction of
# its measured theta (the bias theta_floor / theta exceeds 10 %).
UNRESOLVED_FRACTION = 0.1

_OFFSET = 340
_POW10 = np.array([float(f"1e{k}") for k in range(-_OFFSET, 309)])  # correctly rounded powers of ten
_NUMBER = re.compile(rb"^[+-]?(\d*)(?:\.(\d*))?(?:[eE]([+-]?\d+))?$")


def detect_digits(tokens):
    """How a column of printed numbers was formatted, judged from all its tokens.

    The most significant digits any token shows is the ``%g`` format's (``%g`` drops trailing
    zeros, so the longest token tells); every token with the same number of decimals and none
    with an exponent is ``%.Nf``. Tokens that are not numbers (``nan``) are passed over.

    Parameters
    ----------
    tokens : iterable of bytes
        Printed values of one column.

    Returns
    -------
    tuple
        ``('relative', p)``: p significant digits (``%g`` / ``%e``), or
        ``('fixed', d)``: d digits after the decimal point (``%f``), or
        None when no token is a number.

    Examples
    --------
    >>> detect_digits([b"0.123457", b"-1.5", b"2.5e-07"])
    ('relative', 6)
    >>> detect_digits([b"0.100000", b"12.000000"])
    ('fixed', 6)
    >>> detect_digits([b"0.5", b"0.25", b"0.0123457"])
    ('relative', 6)
    """
    return fmt_from_stats(token_stats(tokens))


def token_stats(tokens):
    """The summary of a column that :func:`fmt_from_stats` takes, over all its tokens: (any number seen,
    most significant digits, fewest and most digits after the point, any exponent); (False, 0, 0, 0,
    False) when no token is a number, as the C parser reports such a column.

    The plain tokens (``[+-]digits[.digits][(e|E)[+-]digits]``, no other byte: what a dump holds) are
    read at once with numpy; any other goes through the regular expression one at a time.
    """
    tokens = tokens if isinstance(tokens, list) else list(tokens)
    parts, rest = [], tokens
    if len(tokens) > 16:
        got = _plain_stats(tokens)
        if got is not None:
            parts.append(got[0])
            rest = [tokens[i] for i in got[1]]
    parts.append(_regex_stats(rest))
    return merge_stats(parts)


def _regex_stats(tokens):
    """:func:`token_stats` of ``tokens``, one regular-expression match each (the reference form)."""
    stats = [False, 0, 0, 0, False]  # seen, significant digits, fewest / most decimals, exponent
    for tok in tokens:
        m = _NUMBER.match(tok.strip())
        if m is None or not (m.group(1) or m.group(2)):
            continue
        whole, frac, e = m.group(1) or b"", m.group(2), m.group(3)
        dec = len(frac) if frac is not None else 0
        digits = (whole + (frac or b"")).lstrip(b"0")
        stats = [True, max(stats[1], len(digits)), min(stats[2], dec) if stats[0] else dec,
                 max(stats[3], dec) if stats[0] else dec, stats[4] or e is not None]
    return tuple(stats)


def _plain_stats(tokens):
    """(stats of the plain tokens among ``tokens``, indices of the others); None where numpy cannot
    hold them as one byte-string array (str tokens; a NUL byte, which numpy would drop at the end)."""
    try:
        if b"\0" in b"".join(tokens):
            return None
        a = np.array(tokens, dtype=np.bytes_)
    except (TypeError, ValueError, UnicodeError):  # not all bytes
        return None
    if a.ndim != 1 or a.dtype.itemsize == 0:
        return None
    n, width = len(a), a.dtype.itemsize
    # one byte position at a time over all the tokens (a row of the transposed array: long vectors),
    # as the regular expression reads a token: a sign, mantissa digits with one point at most, then
    # an exponent: e or E, a sign or not, one digit at least. A byte 0 is past the token's end.
    cols = np.ascontiguousarray(a.view(np.uint8).reshape(n, width).T)
    ok = np.ones(n, dtype=bool)
    point, started, in_exp, after_e = (np.zeros(n, dtype=bool) for _ in range(4))
    ndig, sig, dec, nexp = (np.zeros(n, dtype=np.int32) for _ in range(4))
    for k in range(width):
        c = cols[k]
        digit = (c - np.uint8(48)) < 10
        sign = (c == 43) | (c == 45)
        mant = ~in_exp & (c != 0)
        if k == 0:
            mant &= ~sign  # a leading sign
        md = mant & digit
        started |= md & (c != 48)  # from the first nonzero digit on, every digit is significant
        ndig += md
        sig += md & started
        dec += md & point
        is_point = mant & (c == 46)
        is_e = mant & ((c | np.uint8(32)) == 101)
        ok &= ~(mant & ~(digit | is_point | is_e)) & ~(is_point & point)
        point |= is_point
        ex = in_exp & (c != 0)
        ok &= ~(ex & ~digit & ~(sign & after_e))  # a sign right after the e only
        nexp += ex & digit
        after_e = is_e
        in_exp |= is_e
    ok &= (ndig > 0) & (~in_exp | (nexp > 0))
    others = np.flatnonzero(~ok)
    if not ok.any():
        return (False, 0, 0, 0, False), others
    return (True, int(sig[ok].max()), int(dec[ok].min()), int(dec[ok].max()), bool(np.any(in_exp & ok))), others


def fmt_from_stats(stats):
    """The format of a column from its summary (the C parser's and :func:`detect_digits`' decision).

    ``stats`` is (any number seen, most significant digits, fewest and most digits after the
    point, any exponent): one number of decimals, never an exponent -> ``'fixed'``.

    >>> fmt_from_stats((True, 7, 6, 6, False))
    ('fixed', 6)
    >>> fmt_from_stats((True, 9, 2, 10, True))
    ('relative', 9)
    """
    seen, sig, dmin, dmax, exp = stats
    if not seen:
        return None
    if not exp and dmin == dmax and dmin > 0:
        return ("fixed", dmin)
    return ("relative", max(sig, 1))


def merge_stats(parts):
    """The summary of a column (as :func:`fmt_from_stats` takes it) from those of consecutive pieces of it:
    what the whole column gives, field for field (fewest / most decimals over the pieces that saw a
    number; all zero where none did, as the C parser reports an empty column).

    >>> merge_stats([(True, 6, 2, 6, False), (False, 0, 0, 0, False), (True, 9, 1, 9, True)])
    (True, 9, 1, 9, True)
    """
    parts = list(parts)
    seen = [p for p in parts if p[0]]
    if not seen:
        return (False, 0, 0, 0, False)
    return (True, max(p[1] for p in parts), min(p[2] for p in seen), max(p[3] for p in seen),
            any(p[4] for p in parts))


def velocity_quantum(values, fmt):
    """Unit of the last printed digit of each value.

    An exact zero of a ``%g`` column (printed ``0``) gets 0. The values of a
    fixed-point (``%.Nf``) column all get 10^-N, its printed zeros too:
    ``0.00`` stands for any |v| < 0.005, rounded like every other value (in a
    settled bed most values print so). Only a column of zeros alone keeps 0:
    its zeros say nothing of the format (OVITO prints an exact zero ``0.0``).

    Parameters
    ----------
    values : ndarray
        Parsed values (units of the file).
    fmt : tuple
        From :func:`detect_digits`.

    Examples
    --------
    >>> velocity_quantum(np.array([0.123457, -25.0, 0.0]), ("relative", 6)).tolist()
    [1e-06, 0.0001, 0.0]
    >>> velocity_quantum(np.array([0.12, -25.0, 0.0]), ("fixed", 2)).tolist()
    [0.01, 0.01, 0.01]
    >>> velocity_quantum(np.array([0.0, -0.0]), ("fixed", 1)).tolist()
    [0.0, 0.0]
    """
    v = np.abs(np.asarray(values, dtype=np.float64))
    kind, digits = fmt
    if kind == "fixed":
        return fixed_quantum(v, digits)
    # decade of each value: floor(log10 v), corrected at the edges against correctly rounded
    # powers of ten (a printed 0.001 parses to the same double as 1e-3)
    pos = v > 0
    with np.errstate(divide="ignore"):
        d = np.floor(np.log10(np.where(pos, v, 1.0))).astype(np.int64) + _OFFSET
    np.clip(d, 1, len(_POW10) - 2, out=d)
    d -= v < _POW10[d]
    d += v >= _POW10[d + 1]
    q = _POW10[np.clip(d - (digits - 1), 0, len(_POW10) - 1)]
    return np.where(pos, q, 0.0)


def format_name(fmt):
    """The printf form of a detected format: ``('relative', 6)`` is ``'%.6g'``, ``('fixed', 2)`` ``'%.2f'``."""
    kind, digits = fmt
    return f"%.{digits}g" if kind == "relative" else f"%.{digits}f"


def printed_quanta(vel, fmts):
    """(the quantum of each value of the (N, 3) velocities ``vel`` printed in ``fmts`` (one format per
    component, as :func:`detect_digits` gives them), the formats by name: ``{'vx': '%.6g', ...}``)."""
    q = np.column_stack([velocity_quantum(vel[:, j], f) for j, f in enumerate(fmts)])
    return q, {c: format_name(f) for c, f in zip(("vx", "vy", "vz"), fmts)}


def fixed_quantum(values, digits, out=None):
    """The quanta of a ``%.<digits>f`` column (see :func:`velocity_quantum`): 10^-digits for every value,
    zeros included, unless every value is zero (0). ``out``: fill this array instead of a new one."""
    q = 10.0 ** -digits if np.any(np.abs(values) > 0) else 0.0
    if out is None:
        return np.full(np.shape(values), q)
    out[...] = q
    return out


def float_quantum(values):
    """Quantum of values stored in binary floating point: one unit in the last place.

    Rounding to the nearest representable number has an error uniform over
    one ulp, the spacing returned here (float32: 2^-23 relative).
    """
    v = np.asarray(values)
    return np.abs(np.spacing(v)).astype(np.float64)


def theta_floor(quantum, cell, n_cells):
    """Per-cell floor on theta from per-particle velocity quanta.

    Parameters
    ----------
    quantum : ndarray, shape (N, 3)
        Velocity quantum of each particle and component [m/s].
    cell : ndarray of int, shape (N,)
        Flat cell index of each particle.
    n_cells : int

    Returns
    -------
    ndarray, shape (n_cells,)
        theta_floor [m^2/s^2]; NaN in empty cells.

    Examples
    --------
    Two particles with q = 1e-6 m/s in every component: 3 q^2 / 36 = q^2 / 12.

    >>> float(theta_floor(np.full((2, 3), 1e-6), np.array([0, 0]), 1)[0]) * 12e12
    1.0
    """
    # the C kernel (neqdiag/_ext/fastcrit.c) makes the sums below in one pass over the particles,
    # in their order and with the same operations: the same bits
    if _c_theta_floor is not None and np.issubdtype(np.asarray(cell).dtype, np.integer):
        q = np.ascontiguousarray(quantum, dtype=np.float64)
        c = np.ascontiguousarray(cell, dtype=np.int64)
        if q.ndim == 2 and q.shape[1] == 3 and c.shape == (q.shape[0],):
            out, count = np.empty(int(n_cells)), np.empty(int(n_cells), dtype=np.int64)
            if _c_theta_floor(q.shape[0], q, c, int(n_cells), count, out) < 0:
                return out
            # a cell index out of range: numpy's bincount says so
    q = np.asarray(quantum, dtype=np.float64)
    # q_x^2 + q_y^2 + q_z^2 added left to right, as a sum over axis 1 does, without its slow
    # reduction over rows of three
    q2 = q[:, 0] ** 2
    q2 += q[:, 1] ** 2
    q2 += q[:, 2] ** 2
    q2 /= 36.0
    count = np.bincount(cell, minlength=n_cells)
    total = np.bincount(cell, q2, minlength=n_cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)
