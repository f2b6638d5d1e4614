"""MercuryDPM ``.data`` files: the particle output of MercuryDPM's DPMBase.

Each time step is a header line ``N time xmin ymin zmin xmax ymax zmax`` (the domain), then one line
per particle ``x y z vx vy vz radius q1 q2 q3 omega_x omega_y omega_z info`` (orientation, angular
velocity, and one or more values more in some versions: the species index), values separated by
blanks. A two-dimensional run writes ``N time xmin ymin xmax ymax`` and ``x y vx vy radius ...``:
neqdiag's criteria are three-dimensional, so such a file is refused. MercuryDPM writes in SI or in
its dimensionless units; ``--units`` says which (SI by default). The domain carries no periodicity:
``--periodic`` gives it. Velocities are printed (``std::ostream``, 6 significant digits by default):
their precision floor comes from the printed digits, as for a text dump.

Frames stream: the index holds the byte offset of each frame's particle lines (counted, not parsed),
through the readers' own :class:`~neqdiag.io._stream.ByteStream` (a mapped plain file, or a compressed
one read on).
"""

import warnings

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import Snapshot
from ..units import get_units
from . import register
from ._base import IndexedReader
from ._parse import TableError, parse_table
from ._stream import ByteStream
from .box import periodic_flags
from .lammps import FrameInfo
from .lammps_index import _LINE_MAX, CR_ONLY, cr_only
from .lammps_block import _column_sample
from .precision import detect_digits, printed_quanta

__all__ = ["MercuryDataReader"]


@register
class MercuryDataReader(IndexedReader):
    """Stream the frames of a MercuryDPM ``.data`` file as SI snapshots."""

    format = "mercury"
    extensions = (".data",)
    options = ("units", "lj_scales", "periodic", "need_velocity")

    def __init__(self, path, *, units="si", lj_scales=None, periodic=None, need_velocity=True):
        self.path = str(path)
        self.units = get_units(units, lj_scales=lj_scales)
        self.periodic = periodic_flags(periodic) or (False, False, False)
        self._index = None

    @staticmethod
    def guess_can_open(path):
        return False  # by its name: a .data file has no signature

    def index(self):
        """Frame index: each header line, its particles counted (not parsed); warns about a cut last frame,
        also one cut inside its last line (the file ends there without a line end: that line is read)."""
        if self._index is not None:
            return self._index
        frames, line, ref = [], 1, None  # ref: the last particle line before (the previous frame's)
        with ByteStream(self.path) as s:
            while True:
                raw = s.readline()
                if not raw:
                    break
                if cr_only(raw):
                    raise InputError(CR_ONLY, path=self.path, line=line)
                head = raw.split()
                if not head:  # a blank line between frames (or at the end)
                    line += 1
                    continue
                k = len(frames)
                try:
                    n, t, box = self._header(head, k, line)
                except InputError:
                    if not frames or raw.endswith(b"\n"):
                        raise
                    # the file ends inside a later frame's header (a run killed while writing it)
                    self._cut(k, f"the file ends inside its header line, line {line}", stacklevel=4)
                    break
                start = s.tell()
                found, tail = self._block(s, n)  # an unterminated last line counts: the file may end without one
                if found < n:
                    self._cut(k, f"{found} of {n} particle lines", stacklevel=4)
                    break
                before, last = (tail[0], tail[1]) if len(tail) == 2 else (ref, tail[0] if tail else None)
                ref = last if n else ref
                info = FrameInfo(self.path, k, start, line + 1, -1, n, t, {"box": box})
                if n and last is not None and not last.endswith(b"\n"):  # the file ends inside the last line
                    if self._cut_line(last, before):
                        if self._cut_frame(s, info):
                            self._cut(k, f"its last particle line, line {line + n}, is incomplete", stacklevel=4)
                            break
                    else:
                        warnings.warn(f"{self.path}: frame {k}'s last particle line (line {line + n}) has no line "
                                      "end: the file may be cut inside its last value (a run killed while "
                                      "writing); read as it is", stacklevel=3)
                frames.append(info)
                line += 1 + n
        if not frames:
            raise InputError("empty file: no frame found", path=self.path)
        self._index = frames
        return frames

    def _cut(self, k, why, stacklevel=3):
        """Frame k, the file's last, is cut short (``why``): an error where it is the first, else a warning."""
        if k == 0:
            raise InputError(f"frame 0 is cut short ({why}): the file holds no complete frame", path=self.path)
        warnings.warn(f"{self.path}: frame {k} is truncated ({why}); ignoring the incomplete last frame",
                      stacklevel=stacklevel)

    @staticmethod
    def _block(s, n):
        """Skip a frame's n particle lines: how many are there (an unterminated last one counted), and the
        last two of them as read (one where n is 1; None for a line too long to keep), the rest not kept."""
        found = s.skip_lines(n - 2) if n > 2 else 0
        if found < n - 2:
            return found, []
        tail = []
        for _ in range(min(n, 2)):
            raw = s.readline(_LINE_MAX)  # bounded: a file that is no .data may have no line ends
            if not raw:
                break
            if len(raw) == _LINE_MAX and not raw.endswith(b"\n"):  # not a particle line: its frame says so
                s.skip_lines(1)
                raw = None
            tail.append(raw)
            found += 1
        return found, tail

    @staticmethod
    def _cut_line(last, before):
        """Whether a last particle line without line end (the file ends there) is cut short: MercuryDPM ends
        every line, so a run killed while writing stopped inside it. Cut where it does not read as a whole
        line of the frame: fewer values than the line before (cut between two values), a value that is not
        a number ('-', '1.5e'), or one that the frame's read refuses on that line (a radius '0.00' of
        '0.0002'). A line that reads is kept (its last value may still be cut: 1.23 of 1.2345; said)."""
        ncols = len(before.split()) if before is not None else len(last.split())
        if ncols < 7:
            return False  # the line before is wrong itself: the frame's read tells (the file's own error)
        try:
            row, _ = parse_table(last, 1, ncols)
        except TableError:
            return True
        return not (np.all(np.isfinite(row[0, :7])) and row[0, 6] > 0)

    def _cut_frame(self, s, info):
        """Whether a last frame whose last line looks cut is the truncated one: not where its read fails on
        another line first (a radius -0.5 on its first line: the file's own error, which its read raises,
        as for a frame that ends with its line end). The stream is left at the end of the frame."""
        s.seek(info.offset)
        raw, _ = s.read_lines(info.natoms)
        try:
            self._parsed(raw, info)
        except InputError as exc:
            return exc.line in (None, info.line + info.natoms - 1)
        return True  # it reads, with fewer values than the line before (the previous frame's: one line)

    def _header(self, head, k, line):
        if len(head) == 6:
            raise InputError("a two-dimensional MercuryDPM run (header 'N time xmin ymin xmax ymax'): neqdiag's "
                             "criteria are three-dimensional", path=self.path, frame=k, line=line)
        try:
            if len(head) != 8:
                raise ValueError
            n, t, box = int(head[0]), float(head[1]), np.array([float(v) for v in head[2:]]).reshape(2, 3).T
        except ValueError:
            raise InputError("expected a MercuryDPM time-step header 'N time xmin ymin zmin xmax ymax zmax', found "
                             f"{b' '.join(head)[:80].decode('ascii', 'replace')!r}", path=self.path, frame=k,
                             line=line) from None
        if not np.isfinite(t):
            raise InputError(f"header time {head[1].decode('ascii', 'replace')!r} is not a finite number",
                             path=self.path, frame=k, line=line)
        if n < 0 or n > 2**53 or not np.all(np.isfinite(box)) or not np.all(box[:, 1] > box[:, 0]):
            raise InputError(f"header with {n} particles and domain {box.tolist()}: not a count and a box",
                             path=self.path, frame=k, line=line)
        return n, t, box

    def time_of(self, info):
        return info.time * self.units.time

    def read(self, frames=None):
        with ByteStream(self.path) as s:
            for info in self.index() if frames is None else frames:
                held = [self._frame_in(s, info)]
                if held[0] is None:  # the last frame, cut inside its last line (a warning)
                    return
                yield held.pop()

    def _frame(self, info):
        with ByteStream(self.path) as s:
            return self._frame_in(s, info)

    def _frame_in(self, s, info):
        """The frame's Snapshot; None where the file ends inside its last line and the read refuses that
        line (or the snapshot: a radius '2.5' of '2.5e-4'), which the index's look at the line let pass."""
        s.seek(info.offset)
        raw, _ = s.read_lines(info.natoms)
        try:
            return self._parsed(raw, info)
        except InputError as exc:
            last = info.line + info.natoms - 1
            if not info.natoms or raw.endswith(b"\n") or exc.line not in (None, last):
                raise  # not the cut line's: the file's own error
        self._cut(info.index, f"its last particle line, line {last}, is incomplete")
        return None

    def _parsed(self, raw, info):
        n, k = info.natoms, info.index
        nl = raw.find(b"\n")
        ncols = len(raw[:nl if nl >= 0 else len(raw)].split()) if n else 7  # the first line may be the last
        if n and ncols < 7:
            raise InputError(f"particle lines of {ncols} values; expected x y z vx vy vz radius and more",
                             path=self.path, frame=k, line=info.line)
        try:
            table, _ = parse_table(raw, n, ncols) if n else (np.zeros((0, 7)), 0)
        except TableError as exc:
            row, reason = exc.row, f"{exc.reason}; {ncols} values per line, as the first"
            lines = raw.split(b"\n", 3)[:3]
            if row > 0 and len(lines) == 3 and len(lines[1].split()) == len(lines[2].split()) != ncols:
                # the first line is the odd one (a value lost there): the others are not at fault
                row, reason = 0, f"{ncols} values, where the next lines hold {len(lines[1].split())}"
            raise InputError(f"particle line does not parse ({reason})", path=self.path, frame=k,
                             line=info.line + row) from None
        u = self.units
        if not np.all(np.isfinite(table[:, :7])):
            r = int(np.argmax(~np.all(np.isfinite(table[:, :7]), axis=1)))
            raise InputError("non-finite value", path=self.path, frame=k, line=info.line + r)
        rad = table[:, 6]
        if not np.all(rad > 0):
            r = int(np.argmax(~(rad > 0)))
            raise InputError(f"radius must be positive, found {float(rad[r])!r}", path=self.path, frame=k,
                             line=info.line + r)
        attrs = {"columns": f"x y z vx vy vz radius and {ncols - 7} more (MercuryDPM .data)"}
        if n:
            fmts = [detect_digits(_column_sample(raw, j)) for j in (3, 4, 5)]  # ~700 lines, not the frame
            if all(f is not None for f in fmts):
                q, attrs["printed_precision"] = printed_quanta(table[:, 3:6], fmts)
                attrs["velocity_quantum"] = q * u.velocity
        try:
            return Snapshot(positions=table[:, 0:3] * u.length, velocities=table[:, 3:6] * u.velocity,
                            diameters=2 * rad * u.length, box=info.header["box"] * u.length, periodic=self.periodic,
                            time=info.time * u.time, timestep=-1, units=u.name,
                            source=f"{self.path}, frame {k}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path, frame=k) from None
