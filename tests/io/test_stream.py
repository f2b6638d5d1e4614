"""ByteStream: lines, line skipping and seeks across chunk boundaries, plain and compressed."""

import gzip

import pytest

import neqdiag.io._stream as stream
from neqdiag.io._stream import ByteStream

TEXT = b"a\nbb\nccc\ndddd\ne"  # the last line has no newline


@pytest.mark.parametrize("chunk", [1, 2, 3, 7, 1 << 20])
@pytest.mark.parametrize("gz", [False, True])
def test_lines_skips_and_seeks(tmp_path, monkeypatch, chunk, gz):
    monkeypatch.setattr(stream, "_CHUNK", chunk)
    p = tmp_path / ("t.gz" if gz else "t.txt")
    p.write_bytes(gzip.compress(TEXT) if gz else TEXT)
    s = ByteStream(p)
    assert s.readline() == b"a\n" and s.tell() == 2
    assert s.read_lines(2) == (b"bb\nccc\n", 2) and s.tell() == 9
    assert s.skip_lines(5) == 2 and s.tell() == len(TEXT)  # 'dddd' and the unterminated 'e'
    s.seek(2)
    assert s.readline() == b"bb\n"
    s.seek(9)
    assert s.read_lines(1) == (b"dddd\n", 1)
    s.seek(0)  # backwards: reopens
    assert s.readline() == b"a\n"
    assert s.read_lines(10) == (b"bb\nccc\ndddd\ne", 4)
    assert s.readline() == b""
    s.close()


@pytest.mark.parametrize("chunk", [1, 2, 3, 7, 1 << 20])
@pytest.mark.parametrize("gz", [False, True])
def test_readline_limit(tmp_path, monkeypatch, chunk, gz):
    """readline(limit) stops after ``limit`` bytes of a longer line (the rest stays unread), and is a
    plain readline for shorter ones, across chunk boundaries, plain (mapped) and compressed."""
    monkeypatch.setattr(stream, "_CHUNK", chunk)
    p = tmp_path / ("t.gz" if gz else "t.txt")
    p.write_bytes(gzip.compress(TEXT) if gz else TEXT)
    s = ByteStream(p)
    assert s.readline(2) == b"a\n"  # exactly the limit, with its newline
    assert s.readline(2) == b"bb" and s.tell() == 4  # cut at the limit: no newline, the rest unread
    assert s.readline(5) == b"\n"
    assert s.readline(3) == b"ccc" and s.readline(10) == b"\n"
    assert s.readline(10) == b"dddd\n" and s.readline(10) == b"e" and s.readline(10) == b""
    s.close()
