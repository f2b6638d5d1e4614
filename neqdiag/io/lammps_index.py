"""Header items and the frame index of LAMMPS / LIGGGHTS text dumps.

:class:`_Parser` reads the ``ITEM:`` header of a frame (counting lines for
messages); :func:`scan_index` walks a whole file, header by header, skipping
the atom lines by counting newlines, and returns the byte offset of every
frame (:class:`FrameInfo`) so that selections can seek to a frame without
parsing the ones before it.
"""

import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..snapshot import MAX_LENGTH
from ._stream import ByteStream
from .box import triclinic_from_bounds

__all__ = ["FrameInfo", "scan_index", "iter_index"]

_BOUNDARY = {"p", "f", "s", "m"}
_BINARY = re.compile(rb"[\x00-\x08\x0e-\x1f\x7f-\xff]")  # bytes that never occur in a text dump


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


class _Truncated(Exception):
    """The file ends inside a frame."""


class _Parser:
    """Reads headers and atom blocks from a ByteStream, counting lines."""

    def __init__(self, path, stream):
        self.path, self.s, self.line = path, stream, 0
        self.units = None  # ITEM: UNITS, written once at the start of a file
        self._pending = None

    def err(self, msg, frame, line=None):
        return InputError(msg, path=self.path, frame=frame, line=self.line if line is None else line)

    def readline(self):
        if self._pending is not None:
            ln, self._pending = self._pending, None
        else:
            ln = self.s.readline()
        if ln:
            self.line += 1
        return ln

    def unread(self, ln):
        self._pending = ln
        self.line -= 1

    def text(self, raw, frame):
        if _BINARY.search(raw):
            raise self.err("not a text dump (binary or non-ASCII content)", frame)
        return raw.decode("ascii").strip()

    def header(self, frame):
        """Header items up to ITEM: ATOMS: (dict, offset, first line); None at a clean end."""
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
                raise self._not_item(s, h, frame, first)
            item = s[5:].strip()
            if item.startswith("ATOMS"):
                h["columns"] = item.split()[1:]
                h["columns_line"] = self.line
                self.last_natoms = h.get("natoms")
                return h, offset, first
            if item.startswith("BOX BOUNDS"):
                self._box(h, item, frame)
                continue
            raw = self.readline()
            if not raw:
                raise _Truncated(f"file ends after 'ITEM: {item}' in frame {frame}")
            v = self.text(raw, frame)
            if v.startswith("ITEM:"):  # an item without a value line: keep going
                self.unread(raw)
                h.setdefault("other", {})[item] = ""
                continue
            if item == "TIMESTEP":
                h["timestep"] = self._int(v, frame, "timestep")
            elif item in ("NUMBER OF ATOMS", "NUMBER OF ENTRIES"):
                h["natoms"] = self._int(v, frame, "number of atoms")
                if h["natoms"] < 0:
                    raise self.err(f"expected a non-negative number of atoms, found {v!r}", frame)
            elif item == "UNITS":
                self.units = h["units"] = v
            elif item == "TIME":
                h["time"] = self._float(v, frame, "the time")
            else:
                h.setdefault("other", {})[item] = v

    def _not_item(self, s, h, frame, first):
        """The error for a line that should have been an ITEM: line, saying what probably went wrong."""
        numeric = s[:1].isdigit() or s[:1] in "+-."
        if h and numeric:
            return self.err(f"header lacks 'ITEM: ATOMS' (frame header from line {first}): found the "
                            f"number line {s[:60]!r} where an 'ITEM:' line was expected", frame)
        prev = getattr(self, "last_natoms", None)
        if not h and frame > 0 and numeric and prev is not None:
            return self.err(f"more atom lines than NUMBER OF ATOMS ({prev}) announced: expected the "
                            f"'ITEM:' header of frame {frame}, found {s[:60]!r}", frame - 1)
        return self.err(f"expected an 'ITEM:' line, found {s[:60]!r}", frame)

    def _box(self, h, item, frame):
        words = item.split()[2:]
        if "abc" in words or "origin" in words:
            raise self.err("general triclinic boxes ('BOX BOUNDS abc origin') are not supported; "
                           "write the dump with a restricted triclinic box (the LAMMPS default)", frame)
        tilted = {"xy", "xz", "yz"} <= set(words)
        flags = [w for w in words if w not in ("xy", "xz", "yz")]
        if len(flags) != 3 or any(len(f) != 2 or not set(f) <= _BOUNDARY for f in flags):
            raise self.err(f"expected three boundary flags such as 'pp ff sm' after BOX BOUNDS, "
                           f"found {' '.join(words)!r}", frame)
        rows = []
        for axis in "xyz":
            raw = self.readline()
            if not raw:
                raise _Truncated(f"file ends inside BOX BOUNDS of frame {frame}")
            row = self._floats(self.text(raw, frame), 3 if tilted else 2, frame, f"the {axis} bounds")
            with np.errstate(over="ignore"):
                length = row[1] - row[0]
            if not np.isfinite(length) or not length > 0:
                raise self.err(f"the {axis} bounds {row[0]:g} {row[1]:g} do not give a finite, positive box "
                               "length", frame)
            if max(abs(row[0]), abs(row[1])) > MAX_LENGTH:
                raise self.err(f"the {axis} bounds {row[0]:g} {row[1]:g} lie beyond {MAX_LENGTH:.0e} "
                               "(wrong units?)", frame)
            rows.append(row)
        rows = np.array(rows)
        if tilted:
            h["box"], h["tilt"] = triclinic_from_bounds(rows)
        else:
            h["box"], h["tilt"] = rows, np.zeros(3)
        h["periodic"] = tuple(f == "pp" for f in flags)
        h["boundary"] = flags

    def _int(self, s, frame, what):
        try:
            v = int(s.split()[0])
        except (ValueError, IndexError):
            raise self.err(f"expected an integer {what}, found {s[:60]!r}", frame) from None
        if not -2**63 <= v < 2**63:  # LAMMPS steps and counts are 64-bit (bigint)
            raise self.err(f"expected a 64-bit integer {what}, found {s[:60]!r}", frame)
        return v

    def _float(self, s, frame, what):
        try:
            return float(s.split()[0])
        except (ValueError, IndexError):
            raise self.err(f"expected a number for {what}, found {s[:60]!r}", frame) from None

    def _floats(self, s, n, frame, what):
        parts = s.split()
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) != n:
            raise self.err(f"expected {n} numbers for {what}, found {s[:60]!r}", frame)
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
                status["truncated"] = _incomplete(path, k, str(exc), limit, s)
                return
            if got is None:
                break
            h, offset, first = got
            _check_header(p, h, k, first)
            n = s.skip_lines(h["natoms"])
            p.line += n
            if n < h["natoms"]:
                status["truncated"] = _incomplete(
                    path, k, f"frame {k} is truncated ({n} of {h['natoms']} atom lines)", limit, s)
                return
            h.setdefault("units", p.units)
            yield FrameInfo(str(path), k, offset, first, h["timestep"], h["natoms"],
                            h.get("time", float("nan")), h)
            k += 1
        cut = s.cut_short
    if not k and limit is None:
        raise InputError("empty file: no frame found", path=path)
    if cut:
        status["truncated"] = f"the compressed stream ends early (file cut short) after frame {k - 1}"


def _incomplete(path, n_frames, why, limit, stream):
    """Why the file ends inside a frame; an error when no frame before it is complete."""
    if not n_frames and limit is None:
        cut = " (the compressed stream ends early)" if stream.cut_short else ""
        raise InputError(f"{why}{cut}: the file holds no complete frame", path=path)
    return why
