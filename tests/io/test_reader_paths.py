"""The text dump reader's fast paths give what its plain paths give.

In-place C parse of a memory-mapped file vs the numpy path (no C parser); the mapped
stream vs a read() stream; gzip through gzip's member reader with large inflate calls vs
gzip.open. The references are the slower paths that existed before (and still run
without a compiler).
"""

import glob
import gzip
import os
import warnings
import zlib

import numpy as np
import pytest

from neqdiag.errors import NeqdiagError
from neqdiag.io import _stream, iter_frames, lammps_block
from neqdiag.io._stream import ByteStream, _GzipChunks

DATA = os.path.join(os.path.dirname(__file__), "..", "data")
REAL = sorted(p for p in glob.glob(os.path.join(DATA, "lammps", "dump.*.lammps")) +
              glob.glob(os.path.join(DATA, "liggghts", "dump*.liggghts")) if ".atom." not in p)  # 'dump atom': no v


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return list(iter_frames(path))


def _dump(path, n=300, fmt="%.9g", seed=0, frames=2, box="pp pp ff"):
    rng = np.random.default_rng(seed)
    with open(path, "w") as fh:
        for k in range(frames):
            fh.write(f"ITEM: TIMESTEP\n{k}\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS {box}\n0 1\n0 1\n0 1\n")
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            v = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-6, 2, (n, 1))
            v[:3] = [[0.0, 1e-3, -100.0], [0.001, 0.5, 9.99999999e-4], [-0.0, 1e7, 2.5e-7]]
            x = rng.random((n, 3))
            for i in range(n):
                vals = " ".join(fmt % c for c in (*x[i], *v[i]))
                fh.write(f"{i + 1} {1 + i % 3} {vals} 0.001\n")


@pytest.mark.parametrize("fmt", ["%.9g", "%g", "%.17g", "%.6f", "%.4e"])
def test_in_place_parse_equals_the_numpy_path(tmp_path, monkeypatch, fmt, same_snapshots):
    """Snapshots, quanta and printed precision are the same with and without the C parser."""
    p = tmp_path / "a.dump"
    _dump(p, fmt=fmt)
    fast = _read(p)
    assert "velocity_quantum" in fast[0].attrs
    monkeypatch.setattr(lammps_block, "HAVE_FAST_PARSER", False)
    same_snapshots(fast, _read(p))


@pytest.mark.parametrize("path", REAL, ids=os.path.basename)
def test_real_dumps_same_without_the_c_parser(monkeypatch, path, same_snapshots):
    fast = _read(path)
    monkeypatch.setattr(lammps_block, "HAVE_FAST_PARSER", False)
    same_snapshots(fast, _read(path))


def test_mapped_stream_equals_read_stream(tmp_path, monkeypatch, same_snapshots):
    """A plain file is mapped; pages handed back as it goes (tiny threshold here) change nothing."""
    p = tmp_path / "a.dump"
    _dump(p, n=2000, frames=4)
    with ByteStream(p) as s:
        assert s._mapped
    mapped = _read(p)
    monkeypatch.setattr(_stream, "_RELEASE", 1)
    same_snapshots(mapped, _read(p))
    with ByteStream(p) as s:  # lines skipped by the C counter and by bytes.count land alike
        fast = [s.skip_lines(k) for k in (3, 2500, 1, 7000)] + [s.tell()]
    monkeypatch.setattr(_stream, "_skip_lines", None)
    with ByteStream(p) as s:
        assert [s.skip_lines(k) for k in (3, 2500, 1, 7000)] + [s.tell()] == fast
    same_snapshots(mapped, _read(p))  # the frame index and any skipped lines without the C counter
    monkeypatch.setattr(ByteStream, "_remap", lambda self: False)  # the read() stream of before
    same_snapshots(mapped, _read(p))


def test_mapped_stream_reads_what_is_appended(tmp_path):
    """A dump still being written: lines appended after opening are read, as with read()."""
    p = tmp_path / "t.txt"
    p.write_bytes(b"a\nb\n")
    s = ByteStream(p)
    assert s.readline() == b"a\n" and s.readline() == b"b\n" and s.readline() == b""
    with open(p, "ab") as fh:
        fh.write(b"c\nd\n")
    assert s.readline() == b"c\n" and s.read_lines(5) == (b"d\n", 1)
    s.seek(10**6)  # beyond the end (a stale index): reads nothing, as before
    assert s.readline() == b"" and s.tell() == 10**6
    s.seek(0)
    assert s.readline() == b"a\n"
    s.close()


def test_empty_plain_file_is_not_mapped(tmp_path):
    p = tmp_path / "e.txt"
    p.write_bytes(b"")
    with ByteStream(p) as s:
        assert not s._mapped and s.readline() == b""


def _drain(read, size):
    """Every byte ``read(size)`` gives until b'', and the error that stopped it (None at a clean end)."""
    parts = []
    try:
        while True:
            b = read(size)
            if not b:
                return b"".join(parts), None
            parts.append(b)
    except (EOFError, OSError) as exc:
        return b"".join(parts), f"{type(exc).__name__}: {exc}"


def _gz_reader_data(path, size):
    """What the dump reader's gzip stream gives: _GzipChunks where gzip's private reader has the shape it
    relies on (CPython 3.11), gzip.open's reader elsewhere (3.12 on)."""
    r = _stream._open_stream(path)
    try:
        return _drain(getattr(r, "read1", r.read), size)
    finally:
        r.close()


def _gzip_data(path, size):
    with gzip.open(path, "rb") as g:
        return _drain(g.read1, size)


@pytest.mark.parametrize("case", ["one", "members", "padded", "cut", "bad_crc", "bad_length", "garbage_after"])
def test_gzip_chunks_as_gzip_module(tmp_path, case):
    """Same bytes and the same error (EOFError when cut, CRC / length checks) as gzip.open."""
    rng = np.random.default_rng(1)
    text = b"".join(b"%d %.9g\n" % (i, v) for i, v in enumerate(rng.normal(size=60000)))
    one = gzip.compress(text, mtime=0)
    data = {"one": one, "members": one + gzip.compress(b"tail\n", mtime=0), "padded": one + b"\0" * 100,
            "cut": one[: len(one) // 2], "bad_crc": one[:-8] + bytes([one[-8] ^ 1]) + one[-7:],
            "bad_length": one[:-4] + bytes([one[-4] ^ 1]) + one[-3:], "garbage_after": one + b"xy"}[case]
    p = tmp_path / "t.gz"
    p.write_bytes(data)
    got = _gz_reader_data(p, 1 << 16)
    want = _gzip_data(p, 1 << 16)
    assert got == want
    assert (got[1] is None) == (case in ("one", "members", "padded"))
    with ByteStream(p) as s:  # the reader's own choice, which _gz_reader_data followed
        assert isinstance(s._raw, _GzipChunks) == _stream._gzip_chunks_work()
    assert _stream._gzip_chunks_work() == (getattr(zlib, "_ZlibDecompressor", None) is None)  # 3.11 / 3.12+


def test_gzip_stream_errors_name_the_byte(tmp_path):
    """A corrupt member: the same message through the stream (byte of the decompressed stream)."""
    one = gzip.compress(b"x" * 5000, mtime=0)
    p = tmp_path / "t.gz"
    p.write_bytes(one[:-8] + bytes([one[-8] ^ 1]) + one[-7:])
    with ByteStream(p) as s, pytest.raises(NeqdiagError, match="near byte 5000 .*CRC check failed"):
        s.skip_lines(10)
    assert zlib  # the corrupt-data path also catches zlib.error (see ByteStream._read_parts)


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("rest", [0, 99, 100, 150, 300])
def test_particles_at_rest_first_do_not_set_the_printed_precision(tmp_path, monkeypatch, fast, rest):
    """Frozen or settled particles listed first print their velocity as 0: a 0 says nothing of the
    format (%g prints 0 for any number of digits), so the precision comes from the values that are not
    exact zeros.

    Expected by hand: the moving particles are printed %.9g, so each nonzero value v has the
    quantum 10^(floor(log10|v|) - 8) and every 0 has quantum 0; with every particle at rest the
    column holds exact zeros only (quantum 0 everywhere).
    """
    rng = np.random.default_rng(3)
    n = 300
    v = rng.uniform(0.1, 0.9, (n, 3)) * rng.choice([-1, 1], (n, 3))
    v[:rest] = 0.0
    p = tmp_path / "rest.dump"
    with open(p, "w") as fh:
        fh.write(f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n"
                 "ITEM: ATOMS id x y z vx vy vz radius\n")
        for i in range(n):
            fh.write(f"{i + 1} 0.5 0.5 0.5 " + " ".join("%.9g" % c for c in v[i]) + " 0.001\n")
    monkeypatch.setattr(lammps_block, "HAVE_FAST_PARSER", fast)
    s = _read(str(p))[0]
    q = s.attrs["velocity_quantum"]
    expected = np.where(v != 0, 10.0 ** (np.floor(np.log10(np.abs(np.where(v != 0, v, 1.0)))) - 8), 0.0)
    np.testing.assert_allclose(q, expected, rtol=1e-12)  # powers of ten: equal up to the rounding of 10.0**k
    if rest < n:
        assert s.attrs["printed_precision"] == {"vx": "%.9g", "vy": "%.9g", "vz": "%.9g"}


def test_dump_truncated_while_read_is_an_error_not_a_crash(tmp_path):
    """A run restarted under the same dump name truncates the file while neqdiag reads it: the reader
    stops with an error naming the frame (it was read as a truncated file, exit 0 with part of the
    run), and the mapped stream leaves the map (touching a page past the new end would kill the process
    with SIGBUS), meeting the new end as the plain reader does. In a child process, so a crash fails
    this test instead of the whole run."""
    import subprocess
    import sys

    p = tmp_path / "shrink.dump"
    _dump(p, n=20000, frames=3)
    code = (
        "import os, sys\n"
        "from neqdiag.errors import InputError\n"
        "from neqdiag.io import iter_frames\n"
        "from neqdiag.io._stream import ByteStream\n"
        "p = sys.argv[1]\n"
        "it = iter_frames(p)\n"
        "next(it)\n"
        "os.truncate(p, os.path.getsize(p) // 2)\n"
        "try:\n"
        "    list(it)\n"
        "except InputError as exc:\n"
        "    print(exc)\n"
        "with ByteStream(p) as s:\n"
        "    s.readline()\n"
        "    os.truncate(p, os.path.getsize(p) // 2)\n"
        "    print(s.skip_lines(10**9) < 10**5, s.changed())\n")
    out = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    error, stream = out.stdout.strip().split("\n")
    assert error.startswith(f"{p}, frame 1: changed while being read: it shrank from "), error
    assert stream.startswith("True it shrank from "), stream


def test_gzip_reader_of_newer_pythons_falls_back_to_gzip_open(tmp_path, monkeypatch, same_snapshots):
    """_GzipChunks copies CPython 3.11's member reader (a zlib.decompressobj with unconsumed_tail);
    where gzip decompresses with zlib._ZlibDecompressor (3.12 on) the stream is gzip.open's, same frames."""
    p = tmp_path / "a.dump"
    _dump(p, n=500, frames=3)
    with open(p, "rb") as src, gzip.open(str(p) + ".gz", "wb") as dst:
        dst.write(src.read())
    ref = _read(str(p) + ".gz")
    if getattr(zlib, "_ZlibDecompressor", None) is None:  # 3.11: made to look like 3.12 (whose gzip needs
        monkeypatch.setattr(zlib, "_ZlibDecompressor", object, raising=False)  # the real one: left as is)
    assert not _stream._gzip_chunks_work()
    with ByteStream(str(p) + ".gz") as s:
        assert not isinstance(s._raw, _GzipChunks)
    same_snapshots(ref, _read(str(p) + ".gz"))


def test_a_refused_resume_says_where_the_frames_part():
    """A selection that is a prefix of the frames written showed two equal lists ('timesteps 0, 1, 2, 3, ...'
    twice); the message now says where they differ, or how many are selected against how many written."""
    from types import SimpleNamespace

    from neqdiag.io import check_resumed

    def flat(steps):
        return [(None, SimpleNamespace(timestep=t)) for t in steps]

    with pytest.raises(NeqdiagError, match=r"timesteps 0, 1, 2, 3, \.\.\.; 5 frame\(s\) are selected now, 10 were "
                                           r"written\)"):
        check_resumed(flat(range(5)), list(range(10)), "o.nc.part")
    with pytest.raises(NeqdiagError, match=r"frame 6 is timestep 60 now, 6 there\)"):
        check_resumed(flat([0, 1, 2, 3, 4, 5, 60, 7]), list(range(8)), "o.nc.part")
    check_resumed(flat(range(12)), list(range(10)), "o.nc.part")  # more selected now: the rest is analysed
