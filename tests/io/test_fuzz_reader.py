"""Fuzz the whole text-dump reader (header parser, frame index, block parser, checks) and the analysis.

Valid small dumps are mutated (bytes flipped, deleted, inserted; lines deleted, repeated,
swapped; numbers replaced by huge, tiny, NaN, negative or text values; files cut short; gzip
streams cut short). Reading the result must give snapshots, a NeqdiagError, or one of the
documented UserWarnings; what reads must analyse without a crash or a RuntimeWarning (pytest
turns those into errors). Any other exception is a crasher: the ones found are kept as
regression files in tests/data/broken/ and as the explicit examples below.

The CI budget is about 15 s (``max_examples`` below). A longer session outside CI::

    NEQDIAG_HYPOTHESIS=explore NEQDIAG_FUZZ_EXAMPLES=20000 python -m pytest tests/io/test_fuzz_reader.py \
        -p no:cacheprovider

(without ``NEQDIAG_HYPOTHESIS=explore`` every run draws the same examples: tests/conftest.py).
"""

import gzip
import os
import tempfile
import warnings

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from neqdiag.errors import NeqdiagError
from neqdiag.io import iter_frames
from neqdiag.pipeline import analyze

N_EXAMPLES = int(os.environ.get("NEQDIAG_FUZZ_EXAMPLES", "2500"))  # about 15 s on one core

HEAD = ("ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS {flags}\n"
        "0 0.01\n0 0.01\n0 0.01\nITEM: ATOMS id type x y z vx vy vz radius\n")


def _dump(n=(4, 3), flags="pp pp ff", seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k, m in enumerate(n):
        out.append(HEAD.format(step=100 * k, n=m, flags=flags))
        for i in range(m):
            x = rng.uniform(0.001, 0.009, 3)
            v = rng.normal(0, 0.1, 3)
            out.append(f"{i + 1} 1 " + " ".join(f"{t:.6g}" for t in (*x, *v)) + " 0.00025\n")
    return "".join(out).encode()


BASES = [_dump(), _dump((2,), "ff ff ff", 1), _dump((0, 5), "pp pp pp", 2)]
NUMBERS = [b"1e400", b"-1e400", b"1e308", b"-1e308", b"1e-320", b"nan", b"-nan", b"inf", b"0", b"-0", b"-1",
           b"1e15", b"9999999999999999999999", b"abc", b"", b"1,5", b"0x10", b"+", b"1e", b"--1", b"\x00",
           b"\xff", b"1.5e3", b"4294967297", b"-4"]


@st.composite
def values(draw):
    """Keep the layout, replace atom values: by special texts or any float (subnormal, huge, negative)."""
    lines = draw(st.sampled_from(BASES)).split(b"\n")
    atoms = [i for i, ln in enumerate(lines) if len(ln.split()) == 9 and not ln.startswith(b"ITEM")]
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.sampled_from(atoms))
        words = lines[i].split(b" ")
        j = draw(st.integers(0, 8))
        words[j] = draw(st.sampled_from(NUMBERS) | st.floats(width=64).map(lambda v: repr(v).encode())
                        | st.floats(width=32).map(lambda v: (b"%g" % v)))
        lines[i] = b" ".join(words)
    return b"\n".join(lines), draw(st.sampled_from(["plain", "gz"])), 0


@st.composite
def mutated(draw):
    if draw(st.booleans()):
        return draw(values())
    data = bytearray(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "delete", "insert", "cut", "line_del", "line_dup", "line_swap",
                                   "number", "number", "number"]))
        lines = data.split(b"\n")
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "delete" and data:
            i = draw(st.integers(0, len(data) - 1))
            del data[i: i + draw(st.integers(1, 20))]
        elif op == "insert":
            i = draw(st.integers(0, len(data)))
            data[i:i] = draw(st.binary(min_size=1, max_size=12) | st.sampled_from([b"\n", b" ", b"ITEM: ", b"\r\n"]))
        elif op == "cut":
            data = data[: draw(st.integers(0, len(data)))]
        elif op in ("line_del", "line_dup", "line_swap") and len(lines) > 1:
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if op == "line_del":
                del lines[i]
            elif op == "line_dup":
                lines.insert(i, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = bytearray(b"\n".join(lines))
        elif op == "number":
            i = draw(st.integers(0, len(lines) - 1))
            words = lines[i].split(b" ")
            j = draw(st.integers(0, len(words) - 1))
            words[j] = draw(st.sampled_from(NUMBERS))
            lines[i] = b" ".join(words)
            data = bytearray(b"\n".join(lines))
    return bytes(data), draw(st.sampled_from(["plain", "plain", "plain", "gz", "gz_cut"])), draw(st.integers(0, 10**6))


_DIR = tempfile.mkdtemp(prefix="neqdiag-fuzz-")


def _write(data, kind, cut):
    path = os.path.join(_DIR, "f.dump" + (".gz" if kind != "plain" else ""))
    if kind != "plain":
        data = gzip.compress(data, mtime=0)
        if kind == "gz_cut":
            data = data[: cut % (len(data) + 1)]
    with open(path, "wb") as fh:
        fh.write(data)
    return path


def check_reader(data, kind="plain", cut=0):
    """Read and analyse one input; only NeqdiagError and UserWarnings may come out."""
    path = _write(data, kind, cut)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # documented warnings (truncated last frame, ...)
        warnings.simplefilter("error", RuntimeWarning)
        try:
            frames = list(iter_frames(path, format="lammps"))
        except NeqdiagError as exc:
            assert "\n" not in str(exc)
            return
        try:
            analyze(path, cells=(2, 1, 1), restitution=0.9, format="lammps")
        except NeqdiagError as exc:
            assert "\n" not in str(exc)
        for s in frames:
            assert np.isfinite(s.positions).all() and np.isfinite(s.velocities).all()
            assert (s.diameters > 0).all()


# Crashers the fuzzers found, kept as explicit examples (the corpus files show the same cases; see
# tests/data/broken/README.md for when each was found)
@settings(max_examples=N_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          database=None)
@given(mutated())
@example((_dump().replace(b"id type x y z vx vy vz radius\n1 1 ", b"id type x y z vx vy vz radius\n1 1 7 8 ", 1),
          "plain", 0))  # extra fields on a line were accepted when the fast parser declined
@example((BASES[0], "gz_cut", 300))  # gzip cut short: EOFError from gzip
@example((BASES[0][:-1] + b"\xff", "gz", 0))  # corrupt content inside a gzip
@example((BASES[0].replace(b"NUMBER OF ATOMS\n4", b"NUMBER OF ATOMS\n1000000000000000"), "plain", 0))  # MemoryError
@example((BASES[0].replace(b"0 0.01\n0 0.01\n0 0.01", b"-1e308 1e308\n0 0.01\n0 0.01"), "plain", 0))  # overflow
@example((BASES[0].replace(b"1 1 0.00", b"1 1 1e308 0.00"), "plain", 0))  # RuntimeWarning in binning
@example((BASES[0].replace(b"0 0.01\n0 0.01\n0 0.01", b"0 1e308\n0 0.01\n0 0.01"), "plain", 0))  # h**2 overflow
@example((BASES[0].replace(b"1 1 0.00", b"1.5 1 0.00", 1), "plain", 0))  # a float id
@example((BASES[0].replace(b"1 1 0.00", b"1 -1 0.00", 1), "plain", 0))  # a negative type
@example((BASES[0].replace(b"TIMESTEP\n0", b"TIMESTEP\n9999999999999999999999"), "plain", 0))  # int64
@example((BASES[0].replace(b" 0.00025\n", b" 1e200\n", 1), "plain", 0))  # the volume d^3 overflows
def test_fuzz_text_reader(case):
    check_reader(*case)
