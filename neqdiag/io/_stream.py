"""Byte streams over plain or compressed files, with line skipping and forward seeks.

Text dumps are read as bytes: header lines one at a time, atom blocks as
one buffer handed to a single parse. A plain file is memory-mapped, so a
block is parsed where the page cache holds it (no copy; pages already read
are handed back to the OS as the stream moves on, so the resident memory
stays that of a frame); compressed files are decompressed chunk by chunk.
Offsets are byte
positions in the *decompressed* stream, so a frame index built once works
for ``.gz``, ``.bz2``, ``.xz`` and ``.zst`` files too (a forward seek in a
compressed stream decompresses and discards, it never parses).
"""

import bz2
import gzip
import lzma
import mmap
import os
import zlib

import numpy as np

from ..errors import NeqdiagError

try:
    from .._ext._fastparse import skip_lines as _skip_lines
except ImportError:  # no compiler at install time: bytes.count below
    _skip_lines = None

__all__ = ["open_binary", "compression_of", "ByteStream", "nul_tail"]

_CHUNK = 1 << 22
_MAX_READ = 1 << 30  # one read never asks for more (a wrong NUMBER OF ATOMS must not allocate it)
_RELEASE = 1 << 22  # mapped bytes left behind before their pages are handed back (MADV_DONTNEED): they
# count in the resident size, so a few MiB, not a frame of them
_MAGIC = ((b"\x1f\x8b", "gz"), (b"BZh", "bz2"), (b"\xfd7zXZ\x00", "xz"), (b"\x28\xb5\x2f\xfd", "zst"))


def compression_of(path):
    """'gz', 'bz2', 'xz', 'zst' or None, from the file's magic bytes."""
    with open(path, "rb") as fh:
        magic = fh.read(6)
    return next((name for m, name in _MAGIC if magic.startswith(m)), None)


class _GzipChunks(gzip._GzipReader if hasattr(gzip, "_GzipReader") else object):
    """gzip's own member reader (header, CRC and length checks, zero padding, several members,
    EOFError when cut short), fed 1 MiB of compressed input per inflate call instead of 8 KiB:
    a 9 MB atom block then takes a few calls, not hundreds, and no BufferedReader copies."""

    _IN = 1 << 20

    def read(self, size=-1):  # gzip._GzipReader.read (CPython 3.11) with a larger input chunk
        if size < 0:
            return self.readall()
        if not size:
            return b""
        while True:
            if self._decompressor.eof:
                self._read_eof()
                self._new_member = True
                self._decompressor = self._decomp_factory(**self._decomp_args)
            if self._new_member:
                self._init_read()
                if not self._read_gzip_header():
                    self._size = self._pos
                    return b""
                self._new_member = False
            buf = self._fp.read(self._IN)
            uncompress = self._decompressor.decompress(buf, size)
            if self._decompressor.unconsumed_tail != b"":
                self._fp.prepend(self._decompressor.unconsumed_tail)
            elif self._decompressor.unused_data != b"":
                self._fp.prepend(self._decompressor.unused_data)
            if uncompress != b"":
                break
            if buf == b"":
                raise EOFError("Compressed file ended before the end-of-stream marker was reached")
        self._add_read_data(uncompress)
        self._pos += len(uncompress)
        return uncompress

    read1 = read

    def close(self):
        super().close()
        self._fp.file.close()


def _gzip_chunks_work():
    """Whether gzip's private reader has the shape _GzipChunks relies on (else gzip.open is used).

    Its read() is CPython 3.11's, whose decompressor is a zlib.decompressobj (with
    ``unconsumed_tail``); from 3.12 gzip uses zlib._ZlibDecompressor, which keeps unread
    input itself: there gzip.open reads.
    """
    need = ("_read_eof", "_init_read", "_read_gzip_header", "_add_read_data")
    if not (hasattr(gzip, "_GzipReader") and all(hasattr(gzip._GzipReader, a) for a in need)):
        return False
    return getattr(zlib, "_ZlibDecompressor", None) is None and hasattr(zlib.decompressobj(), "unconsumed_tail")


def _open_stream(path):
    """open_binary, but gzip files through _GzipChunks where it can."""
    if compression_of(path) == "gz" and _gzip_chunks_work():
        reader = _GzipChunks(open(path, "rb"))
        if (all(hasattr(reader, a) for a in ("_fp", "_decompressor", "_new_member", "_decomp_factory"))
                and hasattr(reader._decompressor, "unconsumed_tail")):
            return reader
        reader._fp.file.close()
    return open_binary(path)


def is_decode_error(exc):
    """What a read of a damaged file (compressed or not) raises; zstandard's ZstdError by name, so that
    the package is imported only for .zst files."""
    return (isinstance(exc, (OSError, EOFError, zlib.error, lzma.LZMAError, ValueError))
            or type(exc).__name__ == "ZstdError")


def head_bytes(path, n):
    """The first ``n`` bytes of a possibly compressed file (fewer at its end), or None where its data do not
    decode (damaged compressed data: the reader its extension names then says where); for the readers'
    content checks (``guess_can_open``)."""
    from ..errors import NeqdiagError

    try:
        with open_binary(path) as fh:
            return fh.read(n)
    except Exception as exc:
        if isinstance(exc, NeqdiagError) or is_decode_error(exc):
            return None
        raise


def open_binary(path):
    """Open a possibly compressed file as a readable binary stream (by magic bytes)."""
    kind = compression_of(path)
    if kind == "gz":
        return gzip.open(path, "rb")
    if kind == "bz2":
        return bz2.open(path, "rb")
    if kind == "xz":
        return lzma.open(path, "rb")
    if kind == "zst":
        try:
            import zstandard
        except ImportError:
            raise NeqdiagError(f"{path}: zstd-compressed; install the 'zstandard' package to read it") from None
        return zstandard.ZstdDecompressor().stream_reader(open(path, "rb"), closefd=True)
    return open(path, "rb", buffering=0)


def _fileno(raw):
    """The descriptor of the file under a (possibly decompressing) stream, or None (zstandard's reader)."""
    for obj in (raw, getattr(getattr(raw, "_fp", None), "file", None)):  # _GzipChunks: its _PaddedFile's
        try:
            return obj.fileno()
        except (AttributeError, OSError, ValueError):
            continue
    return None


class ByteStream:
    """Forward-only buffered reader that knows its byte offset.

    Parameters
    ----------
    path : str
        File to read; compression is detected from the magic bytes.
    """

    def __init__(self, path):
        self.path = str(path)
        # the file's name from where it was opened: the checks of changed() and a reopening (a backward
        # seek) must not follow a later chdir to another file of the same relative name
        self._named = os.path.abspath(self.path)
        self.compressed = compression_of(self._named) is not None
        self._raw = _open_stream(self._named)
        self._buf = b""
        self._i = 0  # first unread byte of _buf
        self._pos = 0  # offset of _buf[_i] in the decompressed stream
        self.cut_short = False  # a compressed stream that ended before its end marker
        self.unterminated = False  # the last lines read or skipped ended at the end without a line end
        self._mapped = False  # _buf is an mmap of the whole plain file (then _i == _pos)
        self._released = 0  # mapped bytes before this were handed back to the OS
        self._fd = _fileno(self._raw)
        first = self._stat()
        self.identity = None if first is None else (first.st_dev, first.st_ino)  # of the file opened
        self._size = 0 if first is None else first.st_size  # the largest size seen of it
        if not self.compressed:
            self._remap()

    def _stat(self):
        """os.fstat of the open file (os.stat of the path where the stream has no descriptor), or None."""
        try:
            return os.fstat(self._fd) if self._fd is not None else os.stat(self._named)
        except OSError:
            return None

    def changed(self):
        """Why the file is no longer the one this stream opened, or None.

        A dump replaced under its name (``mv new.dump d.dump``, a restarted job writing it anew)
        or shrunk (truncated, rewritten in place) while it is read would otherwise end early, and
        its frames would be analysed as those of a truncated file (exit 0 with part of a run); a
        file that grows (a running simulation still appending) is not a change. The open file's
        ``os.fstat`` is compared with ``os.stat`` of its path (another inode: replaced) and with
        the largest size seen of it. A name that is gone (removed, moved away) is not a change:
        the open file still holds the same bytes.
        """
        if self.identity is None:
            return None
        now = self._stat()
        try:
            named = os.stat(self._named)
        except OSError:
            named = None
        if now is not None and (now.st_dev, now.st_ino) != self.identity:  # reopened (a backward seek)
            return "another file has replaced it (its inode differs from the one opened)"
        if named is not None and (named.st_dev, named.st_ino) != self.identity:
            return "another file has replaced it under its name (a new inode: mv over it, or a job that writes it anew)"
        if now is not None:
            if now.st_size < self._size:
                return f"it shrank from {self._size} to {now.st_size} bytes (truncated or rewritten)"
            self._size = now.st_size
        return None

    def size(self):
        """Bytes of the open file now (compressed: of the compressed file), or None where unknown."""
        st = self._stat()
        return None if st is None else st.st_size

    def _remap(self):
        """Map the plain file, or map it again if it grew; False when there is nothing new."""
        if self.compressed or (not self._mapped and self._pos):
            return False
        try:
            size = os.fstat(self._raw.fileno()).st_size
            self._size = max(self._size, size)
            if size <= len(self._buf):
                return False
            new = mmap.mmap(self._raw.fileno(), 0, access=mmap.ACCESS_READ)
        except (OSError, ValueError):  # not mappable (a pipe, an empty file): read it instead
            return False
        self._unmap()
        self._buf, self._mapped = new, True
        return True

    def _check_map(self):
        """Leave the map for plain reads if the file shrank since it was mapped.

        A mapped page past the new end of a file kills the process (SIGBUS) when touched (a
        dump truncated by a restarted run while it is read); read() meets the new end as a
        truncated file. Checked before the map is read, so only a shrink during one call is
        not caught.
        """
        if not self._mapped:
            return
        try:
            size = os.fstat(self._raw.fileno()).st_size
        except OSError:
            return
        if size >= len(self._buf):
            return
        self._unmap()
        self._raw.seek(self._pos)
        self._i = 0

    def _unmap(self):
        if self._mapped:
            try:
                self._buf.close()
            except BufferError:  # a view handed out is still alive: it keeps the map until it goes
                pass
        self._buf, self._mapped, self._released = b"", False, 0

    def _release(self):
        """Hand the pages of mapped bytes already consumed back to the OS (they stay in the page cache)."""
        done = self._i - self._i % mmap.PAGESIZE
        if done - self._released >= _RELEASE and hasattr(mmap, "MADV_DONTNEED"):
            try:
                self._buf.madvise(mmap.MADV_DONTNEED, self._released, done - self._released)
            except (OSError, ValueError):
                pass
            self._released = done

    @property
    def mapped(self):
        """Whether the unread bytes lie in a memory map of the file (a plain file)."""
        return self._mapped

    def release_ahead(self, stop, start=0):
        """Hand back the pages of unread bytes ``start:stop`` (already parsed in place) now.

        Only whole pages go (the page holding byte ``start`` too: the bytes before it are
        consumed or parsed). They stay readable (the map remains; a page touched again is
        found in the page cache), and the position does not move. The mark of
        :meth:`_release` stays: should these bytes be read again (another parse of the
        block), the release as the stream moves on covers them once more.
        """
        if not self._mapped or not hasattr(mmap, "MADV_DONTNEED"):
            return
        lo, hi = self._i + start, self._i + stop
        lo, hi = lo - lo % mmap.PAGESIZE, hi - hi % mmap.PAGESIZE
        if hi > lo:
            try:
                self._buf.madvise(mmap.MADV_DONTNEED, lo, hi - lo)
            except (OSError, ValueError):
                pass

    def _read(self, n):
        """Next bytes of the (decompressed) stream; b'' at its end."""
        return b"".join(self._read_parts(n))

    def _read_parts(self, n):
        """Next bytes of the (decompressed) stream, as a list of parts; [] at its end.

        A compressed file cut short (a job killed while writing ``dump custom/gz``) ends the
        stream where its data end, with ``cut_short`` set, so the frames before the cut
        are read like those of a truncated text file; corrupt compressed data is an error.
        """
        if self.cut_short:
            return []
        n, parts = min(n, _MAX_READ), []
        read1 = getattr(self._raw, "read1", None) if self.compressed else None
        try:
            if read1 is None:
                data = self._raw.read(n)
                return [data] if data else []
            # read1 in a loop: a plain read() that meets the cut would drop what it decoded first
            parts, got = [], 0
            while got < n:
                part = read1(n - got)
                if not part:
                    break
                parts.append(part)
                got += len(part)
            return parts
        except EOFError:
            self.cut_short = True
            return parts
        except Exception as exc:
            if not is_decode_error(exc):
                raise
            if not self.compressed:
                raise NeqdiagError(f"{self.path}: cannot read ({exc})") from None
            at = self._pos + (len(self._buf) - self._i) + sum(map(len, parts))
            raise NeqdiagError(f"{self.path}: corrupt compressed data near byte {at} of the decompressed "
                               f"stream ({exc})") from None

    def close(self):
        self._unmap()
        self._raw.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def max_lines(self, ncols):
        """Most lines of ``ncols`` numbers the rest of a plain file can hold (None if compressed).

        Each number takes at least one digit and one blank or newline, so a line at least
        2 ncols bytes: a NUMBER OF ATOMS beyond this is wrong, found without reading on.
        """
        if self.compressed:
            return None
        # the open file's size, not the path's: another file moved onto the name is not this one
        size = self.size()
        size = os.path.getsize(self._named) if size is None else size
        return max(size - self._pos, 0) // (2 * max(ncols, 1))

    def tell(self):
        """Byte offset of the next unread byte."""
        return self._pos

    def _fill(self):
        """Append the next chunk to the unread bytes; False at the end of the stream."""
        if self._mapped:
            return self._remap()
        data = self._read(_CHUNK)
        if not data:
            return False
        self._buf = self._buf[self._i:] + data if self._i < len(self._buf) else data
        self._i = 0
        return True

    def _take(self, cut, keep):
        """Consume unread bytes up to buffer index ``cut``."""
        out = self._buf[self._i:cut] if keep else None
        self._pos += cut - self._i
        self._i = cut
        if self._mapped:
            self._release()
        return out

    def readline(self, limit=None):
        """Next line including its newline; b'' at the end of the stream.

        With ``limit``, at most that many bytes: a longer line comes back cut, without its
        newline (the rest stays unread). A file without LF line ends (CR only) is then not
        read whole into one line, however large it is.
        """
        self._check_map()
        while True:
            stop = len(self._buf) if limit is None else min(len(self._buf), self._i + limit)
            k = self._buf.find(b"\n", self._i, stop)
            if k >= 0:
                return self._take(k + 1, True)
            if limit is not None and stop - self._i >= limit:
                return self._take(stop, True)
            if not self._fill():
                return self._take(len(self._buf), True)

    def _advance_lines(self, n, keep):
        """Consume n lines; return them joined if ``keep``, and how many were found.

        Whole chunks are counted with ``bytes.count`` and kept as they are (a line split
        between chunks is joined at the end, with the one copy the join makes); only the
        chunk holding the n-th newline is searched element-wise.
        """
        self._check_map()
        if self._mapped:
            return self._advance_mapped(n, keep)
        parts, found, partial = [], 0, False
        while found < n:
            if self._i >= len(self._buf):
                data = self._read(_CHUNK)
                if not data:
                    break
                self._buf, self._i = data, 0
            need = n - found
            have = self._buf.count(b"\n", self._i)
            if have >= need:
                if have == need:
                    cut = self._buf.rfind(b"\n") + 1
                else:
                    view = np.frombuffer(self._buf, dtype=np.uint8, offset=self._i)
                    cut = self._i + int(np.flatnonzero(view == 10)[need - 1]) + 1
                found, partial = n, False
            else:  # take it all; a partial last line continues in the next chunk
                cut, found = len(self._buf), found + have
                partial = self._buf[-1:] != b"\n"
            part = self._take(cut, keep)
            if keep:
                parts.append(part)
        self.unterminated = found < n and partial
        if self.unterminated:  # an unterminated last line still counts (said by the flag)
            found += 1
        return (b"".join(parts) if keep else None), found

    def _advance_mapped(self, n, keep):
        """:meth:`_advance_lines` on a mapped file: newlines counted chunk by chunk, in place."""
        start = i = self._i
        found = 0
        while found < n:
            if i >= len(self._buf) and not self._remap():
                break
            if _skip_lines is not None:  # the C counter reads the map in place, 16 bytes a step
                i, have = _skip_lines(self._buf, i, n - found)
                found += have
                continue
            chunk = self._buf[i: i + _CHUNK]  # a bounded copy: count never scans the whole map at once
            have = chunk.count(b"\n")
            if have >= n - found:
                view = np.frombuffer(chunk, dtype=np.uint8)
                i += int(np.flatnonzero(view == 10)[n - found - 1]) + 1
                found = n
            else:
                i += len(chunk)
                found += have
        self.unterminated = found < n and i > start and self._buf[i - 1: i] != b"\n"
        if self.unterminated:  # an unterminated last line still counts (said by the flag)
            found += 1
        return self._take(i, keep), found

    def peek_lines(self, nbytes):
        """At least ``nbytes`` unread bytes (fewer at the end), cut after a newline; not consumed.

        Returns (view, at_end): a memoryview of whole lines, and whether the stream has no
        more data (then the view also holds an unterminated last line).
        """
        self._check_map()
        at_end = False
        while len(self._buf) - self._i < nbytes:
            if self._mapped:
                if not self._remap():
                    at_end = True
                    break
                continue
            parts = self._read_parts(max(_CHUNK, nbytes - (len(self._buf) - self._i)))
            if not parts:
                at_end = True
                break
            if self._i < len(self._buf):  # one copy of the unread bytes and the new ones together
                parts.insert(0, memoryview(self._buf)[self._i:])
            self._buf = parts[0] if len(parts) == 1 else b"".join(parts)
            self._i = 0
        end = len(self._buf) if at_end else self._buf.rfind(b"\n") + 1
        return memoryview(self._buf)[self._i: max(end, self._i)], at_end

    def skip_bytes(self, nbytes):
        """Consume ``nbytes`` unread bytes (within what :meth:`peek_lines` returned)."""
        self._take(self._i + nbytes, False)

    def read_lines(self, n):
        """The next n lines as one bytes object, and the number of lines found (< n at EOF)."""
        return self._advance_lines(n, True)

    def ends_unterminated(self):
        """Whether the stream is read to its end and its last byte is not a line end (a file cut inside its
        last line, or written without a final newline). A compressed stream is read on to tell its end."""
        self._check_map()
        if self._i == 0 or self._i < len(self._buf):
            return False
        last = self._buf[self._i - 1: self._i]
        if self._mapped:
            if self._remap():
                return False
        else:
            data = self._read(_CHUNK)
            if data:  # more to come: kept unread (the position is the same)
                self._buf, self._i = self._buf[self._i - 1: self._i] + data, 1
                return False
        return last != b"\n"

    def skip_lines(self, n):
        """Skip n lines without keeping them; return how many were skipped."""
        return self._advance_lines(n, False)[1]

    def seek(self, offset):
        """Move to byte ``offset``: forward moves discard (plain files seek), backward ones reopen."""
        self._check_map()
        if self._mapped and (offset <= len(self._buf) or (self._remap() and offset <= len(self._buf))):
            self._i = self._pos = offset
            self._released = min(self._released, offset - offset % mmap.PAGESIZE)
            return
        if self._mapped:  # beyond the end of the file: read on without the map, as before
            self._unmap()
            self._raw.seek(offset)
            self._i, self._pos = 0, offset
            return
        if offset < self._pos:
            self._raw.close()
            self._raw = _open_stream(self._named)  # changed() tells if the name now holds another file
            self._fd = _fileno(self._raw)
            self._buf, self._i, self._pos, self.cut_short = b"", 0, 0, False
        ahead = offset - self._pos
        if ahead <= len(self._buf) - self._i:
            self._take(self._i + ahead, False)
            return
        if not self.compressed:
            self._raw.seek(offset)
            self._buf, self._i, self._pos = b"", 0, offset
            return
        self._take(len(self._buf), False)
        while self._pos < offset:
            data = self._read(min(_CHUNK, offset - self._pos))
            if not data:
                raise NeqdiagError(f"{self.path}: cannot seek to byte {offset}: the file is shorter")
            self._pos += len(data)
        self._buf, self._i = b"", 0


def nul_tail(stream, raw, i, limit=1 << 20):
    """Whether ``raw`` (the stream's last line read) from byte ``i`` and the rest of ``stream`` hold NUL bytes
    only: the blocks a crash of the file system left unwritten (the file's length recorded, not its last
    blocks), which text readers take for a cut. Reads the stream to its end (``limit`` bytes a line at most:
    a NUL run holds no line end)."""
    if raw[i:].strip(b"\0"):
        return False
    while True:
        more = stream.readline(limit)
        if not more:
            return True
        if more.strip(b"\0"):
            return False
