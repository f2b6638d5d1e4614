"""Header items and the frame index of LAMMPS / LIGGGHTS text dumps.

:class:`_Parser` reads the ``ITEM:`` header of a frame (counting lines for
messages); :func:`scan_index` walks a whole file, header by header, skipping
the atom lines by counting newlines, and returns the byte offset of every
frame (:class:`FrameInfo`) so that selections can seek to a frame without
parsing the ones before it. A file may end anywhere (a killed run): a header
line cut by the end of the file makes its frame incomplete (:class:`_Truncated`),
whatever byte the cut fell on; the same line with more of the file after it is
malformed, an error that names it.
"""

import math
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..snapshot import MAX_LENGTH
from ._stream import ByteStream, nul_tail
from .box import GeneralBoxError, restricted_from_general, triclinic_from_bounds

__all__ = ["FrameInfo", "scan_index", "iter_index", "check_unchanged"]

_BOUNDARY = {"p", "f", "s", "m"}
_BINARY = re.compile(rb"[\x00-\x08\x0e-\x1f\x7f-\xff]")  # bytes that never occur in a text dump
# the message for a text file whose lines end with CR only (old Mac files): its first "line" is the whole file
CR_ONLY = ("the lines of this file end with a carriage return (CR) only, not a line feed (LF or CR LF): convert "
           "its line ends first, e.g. tr '\\r' '\\n' < FILE > NEW")


def cr_only(raw):
    """Whether a line read up to LF holds a CR before its end: a file of CR-only lines (see CR_ONLY)."""
    return b"\r" in raw.rstrip(b"\r\n")


_BOM = b"\xef\xbb\xbf"  # a UTF-8 byte-order mark (editors on Windows put one at the start of a file)
# the columns of an old LAMMPS 'dump atom' (an ITEM: ATOMS line without names), by the number of values
_OLD_DUMP_ATOM = {5: ["id", "type", "xs", "ys", "zs"], 8: ["id", "type", "xs", "ys", "zs", "ix", "iy", "iz"]}
_LINE_MAX = 1 << 20  # bytes of a header line read at most: real ones are < 1 kB (an ATOMS line of 100
# columns); past this the file is not a dump, or its lines are not ended by LF (CR only)
_QUOTE = 80  # characters of an offending line quoted in a message at most


def _quote(s, n=_QUOTE):
    """``repr`` of at most ``n`` characters of ``s``, saying how long it was when cut."""
    return repr(s) if len(s) <= n else f"{s[:n]!r}... ({len(s)} characters)"


@dataclass
class FrameInfo:
    """Where a frame starts and what its header says (no atom line parsed)."""

    path: str
    index: int  # frame number within the file
    offset: int  # byte offset of its first header line (decompressed stream)
    line: int  # line number of that first header line (1-based)
    timestep: int
    natoms: int
    time: float = float("nan")  # in the file's time unit; NaN without ITEM: TIME
    header: dict = field(default_factory=dict, repr=False)
    # (st_dev, st_ino) of the file indexed (None: not known): a reader that finds another inode at the path
    # on the same device was handed an index of a file since replaced. Another device tells nothing: a
    # worker on another host of a cluster sees the same file (NFS), or its own staged copy, on another st_dev
    inode: tuple = field(default=None, repr=False, compare=False)
    # whether its last atom line had no line end when indexed (the file ended there): then the reading, not
    # the index, says whether it is complete
    unterminated: bool = field(default=False, repr=False, compare=False)


class _Truncated(Exception):
    """The file ends inside a frame."""


_CUT = " (the compressed stream ends early: file cut short)"


def _no_frame(why, stream):
    """The message for a file that ends (``why``) before its first frame is complete."""
    return f"{why}{_CUT if stream.cut_short else ''}: the file holds no complete frame"


class _Parser:
    """Reads headers and atom blocks from a ByteStream, counting lines."""

    def __init__(self, path, stream):
        self.path, self.s, self.line = path, stream, 0
        self.units = None  # ITEM: UNITS, written once at the start of a file
        self.units_line = None  # the line of its value, for a message about it
        self._pending = None

    def err(self, msg, frame, line=None):
        return InputError(msg, path=self.path, frame=frame, line=self.line if line is None else line)

    def readline(self):
        if self._pending is not None:
            ln, self._pending = self._pending, None
        else:
            at_start = self.s.tell() == 0
            ln = self.s.readline(_LINE_MAX)
            if at_start and ln.startswith(_BOM):
                if len(ln) == _LINE_MAX and not ln.endswith(b"\n"):  # the mark took part of the limit
                    ln += self.s.readline(len(_BOM))
                ln = ln[len(_BOM):]
        if ln:
            self.line += 1
        return ln

    def unread(self, ln):
        self._pending = ln
        self.line -= 1

    @staticmethod
    def at_end(raw):
        """Whether ``raw`` is the last line of the stream and has no line end: the file is cut inside it."""
        return not raw.endswith(b"\n") and len(raw) < _LINE_MAX

    def cut(self, frame, s):
        """The frame is cut off inside its header line ``s`` (the last line of the file)."""
        return _Truncated(f"file ends inside the header of frame {frame}, in line {self.line} ({_quote(s)})")

    def text(self, raw, frame):
        found = _BINARY.search(raw)
        if found:
            if raw[found.start()] == 0 and nul_tail(self.s, raw, found.start(), _LINE_MAX):
                raise _Truncated(f"the file ends in NUL bytes from line {self.line} on, in frame {frame} (blocks a "
                                 "crash of the file system left unwritten?)")
            hint = "; a LAMMPS or LIGGGHTS binary dump is read with --format lammps-binary" if self.line == 1 else ""
            raise self.err(f"not a text dump (binary or non-ASCII content{hint})", frame)
        if cr_only(raw):
            raise self.err(CR_ONLY, frame)
        if not self.at_end(raw) and not raw.endswith(b"\n"):
            raise self.err(f"expected a header line, found {len(raw)} bytes without a line end: not a text dump",
                           frame)
        return raw.decode("ascii").strip()

    def header(self, frame):
        """Header items up to ITEM: ATOMS: (dict, offset, first line); None at a clean end.

        The file may end anywhere in a frame (a killed run): a header line that is the last of
        the file and lacks its line end is such a cut (:class:`_Truncated`) where it does not
        parse, so that the result does not depend on where in the line the cut fell; the same
        line followed by more of the file is an error.
        """
        h, offset, first = {}, None, None
        while True:
            pos = self.s.tell() if self._pending is None else None
            raw = self.readline()
            if not raw:
                if h:
                    raise _Truncated(f"file ends inside the header of frame {frame}")
                return None
            s = self.text(raw, frame)
            if not s:
                continue
            if offset is None:
                offset, first = pos, self.line
            if not s.startswith("ITEM:"):
                if self.at_end(raw) and "ITEM:".startswith(s):  # the next item, cut inside its first word
                    raise self.cut(frame, s)
                raise self._not_item(s, h, frame, first)
            item = s[5:].strip()
            if item.startswith("ATOMS"):
                if self.at_end(raw):  # LAMMPS ends every line: the column names may be cut short
                    raise self.cut(frame, s)
                h["columns"] = item.split()[1:] or self._unnamed(h, frame)
                h["columns_line"] = self.line
                self.last_natoms = h.get("natoms")
                return h, offset, first
            if item.startswith("BOX BOUNDS"):
                self._box(h, item, frame, self.at_end(raw))
                continue
            if item.split()[:1] == ["ENTRIES"]:  # its value lines would be read as header values
                raise self.err(f"{_quote('ITEM: ' + item)}: this is a 'dump local' file (per-pair or per-bond "
                               "values, not particles); neqdiag reads particle dumps: 'dump custom ... id x y z "
                               "vx vy vz radius' (or 'dump atom')", frame)
            raw = self.readline()
            if not raw:
                raise _Truncated(f"file ends after {_quote('ITEM: ' + item)} in frame {frame}")
            v = self.text(raw, frame)
            if v.startswith("ITEM:"):  # an item without a value line: keep going
                self.unread(raw)
                h.setdefault("other", {})[item] = ""
                continue
            try:
                self._value(h, item, v, frame)
            except InputError:
                if self.at_end(raw):
                    raise self.cut(frame, v) from None
                raise

    def _unnamed(self, h, frame):
        """The columns of an ``ITEM: ATOMS`` line that names none: LAMMPS's ``dump atom`` before the line
        carried the names wrote ``id type xs ys zs`` (and ``ix iy iz`` with image flags), told by the number
        of values on the first atom line, with a warning; a frame without atoms, which has no line to tell them
        by, is given the first form (no values to read)."""
        if not h.get("natoms"):
            return list(_OLD_DUMP_ATOM[5])
        view, _ = self.s.peek_lines(4096)
        line = bytes(view[:4096]).split(b"\n", 1)[0]
        cols = _OLD_DUMP_ATOM.get(len(line.split()))
        if cols is None:
            raise self.err(f"'ITEM: ATOMS' names no columns and the first atom line holds {len(line.split())} "
                           "values: an old LAMMPS 'dump atom' (before the names were written) holds 5 (id type "
                           "xs ys zs) or 8 (and ix iy iz); write the column names on the ITEM: ATOMS lines", frame)
        warnings.warn(f"{self.path}: 'ITEM: ATOMS' names no columns (a LAMMPS dump from before the names were "
                      f"written): read as 'dump atom', {' '.join(cols)}", stacklevel=2)
        return cols

    def _value(self, h, item, v, frame):
        """Store the value line ``v`` of header item ``item``."""
        if item == "TIMESTEP":
            h["timestep"] = self._int(v, frame, "timestep")
        elif item in ("NUMBER OF ATOMS", "NUMBER OF ENTRIES"):
            h["natoms"] = self._int(v, frame, "number of atoms")
            if h["natoms"] < 0:
                raise self.err(f"expected a non-negative number of atoms, found {_quote(v)}", frame)
        elif item == "UNITS":
            self.units = h["units"] = v
            self.units_line = h["units_line"] = self.line
        elif item == "TIME":
            h["time"] = self._float(v, frame, "the time")
            if not math.isfinite(h["time"]):  # NaN stands for 'no time' inside: a written one is damage
                raise self.err(f"expected a finite number for the time, found {_quote(v)}", frame)
        else:
            h.setdefault("other", {})[item] = v

    def _not_item(self, s, h, frame, first):
        """The error for a line that should have been an ITEM: line, saying what probably went wrong."""
        numeric = s[:1].isdigit() or s[:1] in "+-."
        if h and numeric:
            return self.err(f"header lacks 'ITEM: ATOMS' (frame header from line {first}): found the "
                            f"number line {_quote(s)} where an 'ITEM:' line was expected", frame)
        prev = getattr(self, "last_natoms", None)
        if not h and frame > 0 and numeric and prev is not None:
            return self.err(f"more atom lines than NUMBER OF ATOMS ({prev}) announced: expected the "
                            f"'ITEM:' header of frame {frame}, found {_quote(s)}", frame - 1)
        return self.err(f"expected an 'ITEM:' line, found {_quote(s)}", frame)

    def _box(self, h, item, frame, cut):
        """BOX BOUNDS: orthogonal (``lo hi`` rows), restricted triclinic (bounding box and tilt,
        ``xy xz yz``) or general triclinic (``abc origin``: edge vector and origin component rows),
        all stored as the true box, its tilts, the flags and the periodic axes."""
        words = item.split()[2:]
        if not words and not cut:  # LAMMPS before its dumps named the boundary (about 2010): say what is assumed
            words = ["ff", "ff", "ff"]
            warnings.warn(f"{self.path}: 'ITEM: BOX BOUNDS' without boundary flags (an old LAMMPS dump): the box "
                          "is taken as non-periodic, 'ff ff ff'", stacklevel=2)
        general = words[:2] == ["abc", "origin"]
        flags = words[2:] if general else [w for w in words if w not in ("xy", "xz", "yz")]
        tilted = not general and {"xy", "xz", "yz"} <= set(words)
        if len(flags) != 3 or any(len(f) != 2 or not set(f) <= _BOUNDARY for f in flags):
            if cut:
                raise self.cut(frame, "ITEM: " + item)
            raise self.err(f"expected three boundary flags such as 'pp ff sm' after BOX BOUNDS, "
                           f"found {_quote(' '.join(words))}", frame)
        rows, lines = [], []
        for i, axis in enumerate("xyz"):
            raw = self.readline()
            if not raw:
                raise _Truncated(f"file ends inside BOX BOUNDS of frame {frame}")
            s = self.text(raw, frame)
            try:
                if general:
                    row = self._floats(s, 4, frame, f"edge vector {'abc'[i]} and the origin's {axis}")
                else:
                    row = self._floats(s, 3 if tilted else 2, frame, f"the {axis} bounds")
                    self._check_bounds(row[0], row[1], axis, frame)
            except InputError:
                if self.at_end(raw):  # cut inside the row: '0.0' of '0.0 0.02', '0 0.0' of '0 0.01'
                    raise self.cut(frame, s) from None
                raise
            rows.append(row)
            lines.append(self.line)
        rows = np.array(rows)
        tilt_lines = (lines[1], lines[2], lines[2]) if general else lines  # where b_x, c_x, c_y / xy, xz, yz are
        tilts = rows[[1, 2, 2], [0, 0, 1]] if general else rows[:, 2] if tilted else np.zeros(3)
        for t, name, line in zip(tilts, ("xy", "xz", "yz"), tilt_lines):
            if not abs(t) <= MAX_LENGTH:
                raise self.err(f"the tilt factor {name} = {t:g} is not finite or lies beyond {MAX_LENGTH:.0e} "
                               "(wrong units?)", frame, line)
        if general:
            try:
                h["box"], h["tilt"] = restricted_from_general(rows[:, :3], rows[:, 3])
            except GeneralBoxError as exc:
                raise self.err(str(exc), frame, lines[exc.row]) from None
            for (lo, hi), axis, line in zip(h["box"], "xyz", lines):
                self._check_bounds(lo, hi, axis, frame, line)
        elif tilted:
            h["box"], h["tilt"] = triclinic_from_bounds(rows)
        else:
            h["box"], h["tilt"] = rows, np.zeros(3)
        h["periodic"] = tuple(f == "pp" for f in flags)
        h["boundary"] = flags

    def _check_bounds(self, lo, hi, axis, frame, line=None):
        with np.errstate(over="ignore", invalid="ignore"):
            length = hi - lo
        if not np.isfinite(length) or not length > 0:
            raise self.err(f"the {axis} bounds {lo:g} {hi:g} do not give a finite, positive box length", frame, line)
        if max(abs(lo), abs(hi)) > MAX_LENGTH:
            raise self.err(f"the {axis} bounds {lo:g} {hi:g} lie beyond {MAX_LENGTH:.0e} (wrong units?)", frame, line)

    def _int(self, s, frame, what):
        parts = s.split()
        if len(parts) > 1:  # '1500 atoms': LAMMPS writes the number alone, and a second number is no count
            raise self.err(f"expected an integer {what} alone on its line, found {_quote(s)}", frame)
        try:
            v = int(parts[0])
        except (ValueError, IndexError):
            raise self.err(f"expected an integer {what}, found {_quote(s)}", frame) from None
        if not -2**63 <= v < 2**63:  # LAMMPS steps and counts are 64-bit (bigint)
            raise self.err(f"expected a 64-bit integer {what}, found {_quote(s)}", frame)
        return v

    def _float(self, s, frame, what):
        parts = s.split()
        if len(parts) > 1:
            raise self.err(f"expected a number for {what} alone on its line, found {_quote(s)}", frame)
        try:
            return float(parts[0])
        except (ValueError, IndexError):
            raise self.err(f"expected a number for {what}, found {_quote(s)}", frame) from None

    def _floats(self, s, n, frame, what):
        parts = s.split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) != n:
            raise self.err(f"expected {n} numbers for {what}, found {_quote(s)}", frame)
        return vals


def _check_header(p, h, frame, first):
    for key, item in (("timestep", "TIMESTEP"), ("natoms", "NUMBER OF ATOMS"), ("box", "BOX BOUNDS")):
        if key not in h:
            raise p.err(f"header lacks 'ITEM: {item}' (frame header from line {first})", frame)


def scan_index(path, *, limit=None):
    """Index the frames of a dump: byte offsets and headers, atom lines skipped unparsed.

    Returns
    -------
    frames : list of FrameInfo
    truncated : str or None
        Why the last frame is incomplete, if it is (it is left out).
    """
    status = {}
    frames = list(iter_index(path, limit=limit, status=status))
    return frames, status["truncated"]


def iter_index(path, *, limit=None, status=None):
    """Yield the :class:`FrameInfo` of each frame as the scan reaches it (see :func:`scan_index`).

    When the generator is exhausted ``status['truncated']`` holds why the
    last frame is incomplete, or None. A file without a complete frame
    raises :class:`InputError` (when ``limit`` is None).
    """
    status = {} if status is None else status
    status["truncated"] = None
    with ByteStream(path) as s:
        p = _Parser(str(path), s)
        k = 0
        while limit is None or k < limit:
            try:
                got = p.header(k)
            except _Truncated as exc:
                check_unchanged(s, k, str(exc))
                status["truncated"] = _incomplete(path, k, str(exc), limit, s)
                return
            if got is None:
                break
            h, offset, first = got
            _check_header(p, h, k, first)
            n = s.skip_lines(h["natoms"])
            p.line += n
            if n < h["natoms"]:
                why = short_block(k, n, h["natoms"])
                check_unchanged(s, k, why)
                status["truncated"] = _incomplete(path, k, why, limit, s)
                return
            h.setdefault("units", p.units)
            h.setdefault("units_line", p.units_line)
            yield FrameInfo(str(path), k, offset, first, h["timestep"], h["natoms"],
                            h.get("time", float("nan")), h, inode=s.identity,
                            unterminated=bool(h["natoms"]) and s.unterminated)
            k += 1
        if limit is not None and k >= limit:
            return
        cut = s.cut_short
        if cut:
            check_unchanged(s, k, "the compressed stream ends early")
    if cut and k:  # the stream ended between two frames
        status["truncated"] = f"the compressed stream ends early (file cut short) after frame {k - 1}"
    elif cut:  # before any text came out of it (a gzip header cut short, a bz2 stream cut in its first block)
        status["truncated"] = _incomplete(path, k, "file ends before its first frame", limit, s)
    elif not k and limit is None:
        raise InputError("empty file: no frame found", path=path)


def short_block(k, found, n):
    """Why frame ``k``'s atom block is incomplete, ``found`` of its ``n`` lines being there (a last one cut
    short counted): never 'n of n lines', which contradicts 'truncated'."""
    if found < n:
        return f"frame {k} is truncated ({found} of {n} atom lines)"
    return f"frame {k} is truncated (its last atom line is incomplete)"


def changed_error(path, frame, why):
    """The error for a file that changed while it was read (see :meth:`ByteStream.changed`)."""
    return InputError(f"changed while being read: {why}; the frames read so far may not be those of one file: "
                      "analyse it again once nothing rewrites it (or a copy of it)", path=path, frame=frame)


def check_unchanged(stream, frame, cut=None, info=None):
    """Raise :func:`changed_error` where the file read by ``stream`` changed since it was opened or indexed.

    ``info``: the :class:`FrameInfo` of the frame about to be read, where an index gave it; ``cut``: why the
    frame is incomplete where it is (the end of the file was met inside it). A frame that the index
    found complete and that is now cut short is a change however it came about (a file shrunk between
    the index and this reading, by a job that restarted and truncated it); without an index, a cut that
    the file's own state does not explain (see :meth:`ByteStream.changed`) is a truncated last frame:
    a killed run, or one still appending.
    """
    why = stream.changed()
    if why is None and info is not None and info.inode is not None and stream.identity is not None \
            and stream.identity[0] == info.inode[0] and stream.identity[1] != info.inode[1]:
        why = "another file has replaced it since it was indexed (a new inode)"
    if why is None and cut is not None and info is not None and not info.unterminated:
        why = f"frame {frame} was complete ({info.natoms} atom lines) when the file was indexed; now {cut}"
    if why is not None:
        raise changed_error(stream.path, frame, why)


def _incomplete(path, n_frames, why, limit, stream):
    """Why the file ends inside a frame, with the cut of a compressed stream; an error when no frame
    before it is complete."""
    if not n_frames and limit is None:
        raise InputError(_no_frame(why, stream), path=path)
    return why + (_CUT if stream.cut_short else "")
