"""LAMMPS / LIGGGHTS binary dumps: ``dump custom`` or ``dump atom`` to a file named ``*.bin`` or ``*.lammpsbin``.

LAMMPS writes a frame as a header of native binary numbers, then the atoms of each
MPI rank (or cluster of ranks) as one chunk: an int count n, then n doubles, size_one
per atom, in the dump's column order (ids and types as doubles too). The header since
LAMMPS 2019 (src/dump_custom.cpp, ``header_binary*``; tools/binary2txt.cpp reads it)::

    int64  -len(magic)        a negative "timestep" marks this format
    char   magic[len]         DUMPCUSTOM or DUMPATOM
    int32  endian (1), revision (2: with units, time and column names)
    int64  timestep, natoms
    int32  triclinic          0; 1 (tilted: xy xz yz follow the bounds); 2 (general: a b c, origin)
    int32  boundary[3][2]     0 p, 1 f, 2 s, 3 m
    double bounds[6] (+ tilts[3]) or a b c origin[12]
    int32  size_one
    int32  len, char units[len]    (revision 2; written in the first frame only)
    char   has_time (+ double time)
    int32  len, char columns[len]
    int32  nchunk; then nchunk x (int32 n, double values[n])

Older files (LIGGGHTS 3.x, LAMMPS before 2019, and revision 1) start with the timestep
itself and hold no column names, no units and no time: their columns are named ``1`` to
``size_one``, to be mapped with ``columns`` (``--columns id=1,type=2,x=3,...`` in the
order of the dump command). Values are exact doubles, so the precision floor of the
velocities is that of float64 (none is recorded), as for an H5MD file of doubles.

A frame is read with one read per chunk into one array; the frame index walks the headers
and chunk counts only. The Snapshot is made by the text reader's own code from the same
header items and columns (scaled or unwrapped positions, tilted and general boxes, unit
styles, sizes, masses and their checks), so a binary dump and its ``binary2txt`` text
give the same snapshots except for the precision of the printed digits.
"""

import os
import warnings

import numpy as np

from ..errors import InputError, NeqdiagError
from . import register
from ._base import IndexedReader
from ._stream import compression_of
from .box import GeneralBoxError, restricted_from_general, triclinic_from_bounds
from .lammps import LammpsDumpReader, neighbour_paths_of
from .lammps_block import _first_non_integer
from .lammps_index import FrameInfo

__all__ = ["LammpsBinaryReader"]

_MAGICS = (b"DUMPCUSTOM", b"DUMPATOM")
_MAX_MAGIC = 64  # a longer "magic string" is no LAMMPS binary dump
_BOUNDARY = "pfsm"  # LAMMPS's boundary codes 0..3
_MAX_UNITS = 64  # a LAMMPS unit style name ('si', 'metal', 'electron', ...) is far shorter
# a box number beyond it in a binary header is no box but garbage (a damaged header, the wrong byte order);
# text dumps, whose numbers are read as printed, allow up to snapshot.MAX_LENGTH (1e100)
MAX_LENGTH = 1e30


class UnnamedColumns(InputError):
    """A binary dump without column names, read without ``columns`` naming them."""


class _End(Exception):
    """The file ends inside a frame (cut short)."""


class _Cursor:
    """Reads the numbers of a header from an open file, in the file's byte order."""

    def __init__(self, fh, order):
        self.fh, self.order = fh, order

    def take(self, dtype, count=1):
        dt = np.dtype(dtype).newbyteorder(self.order)
        raw = self.fh.read(dt.itemsize * count)
        if len(raw) < dt.itemsize * count:
            raise _End
        return np.frombuffer(raw, dt, count)

    def one(self, dtype):
        return self.take(dtype)[0].item()

    def text(self, n):
        raw = self.fh.read(n)
        if len(raw) < n:
            raise _End
        return raw


def _byte_order(first8):
    """'<' or '>' from a frame's first int64: the new format's negative marker tells the order; an old
    file (a timestep >= 0 there) is taken in the order of this machine (LAMMPS writes its native one)."""
    for order in ("<", ">"):
        v = int(np.frombuffer(first8, np.dtype(np.int64).newbyteorder(order))[0])
        if -_MAX_MAGIC <= v < 0:
            return order, -v
    return "=", None


@register
class LammpsBinaryReader(IndexedReader):
    """Stream the frames of a LAMMPS / LIGGGHTS binary dump (``*.bin``) as SI snapshots.

    Parameters as for :class:`neqdiag.io.lammps.LammpsDumpReader`; ``columns`` also names the
    columns of an old file that holds no names (``{"x": "3", ...}``: column numbers from 1).
    """

    format = "lammps-binary"
    extensions = (".bin", ".lammpsbin")
    options = LammpsDumpReader.options

    def __init__(self, path, *, units="si", lj_scales=None, diameter=None, type_diameter=None,
                 type_density=None, columns=None, dt=None, need_velocity=True):
        self.path = str(path)
        if compression_of(self.path) is not None:
            raise InputError("a compressed binary dump: decompress it first (LAMMPS writes binary dumps "
                             "uncompressed, and frames are reached by seeking)", path=self.path)
        # the text reader's own frame-to-Snapshot code, with its options (units, columns, sizes, dt)
        self._text = LammpsDumpReader(path, units=units, lj_scales=lj_scales, diameter=diameter,
                                      type_diameter=type_diameter, type_density=type_density, columns=columns,
                                      dt=dt, need_velocity=need_velocity)
        self._text._header_of = self._header_of  # its tilt rate takes the neighbour frame from our index
        self._text._edge_header = _edge_header  # and a neighbouring file's from that file's binary index
        self._index = None

    neighbour_paths = neighbour_paths_of("_text")
    header_box = LammpsDumpReader.header_box  # from the header items of the index, as for text dumps

    @staticmethod
    def guess_can_open(path):
        """A file that starts with the marker and magic string of LAMMPS's binary format (old files, which
        have no signature, are told by their name)."""
        try:
            with open(path, "rb") as fh:
                head = fh.read(8 + _MAX_MAGIC)
        except OSError:
            return False
        if len(head) < 8:
            return False
        order, n = _byte_order(head[:8])
        return n is not None and head[8:8 + n] in _MAGICS

    # -- the frame index ---------------------------------------------------------------------------

    def index(self):
        """Frame index (headers and chunk counts only); warns about a truncated last frame."""
        if self._index is None:
            self._index = self._scan()
        return self._index

    def _scan(self):
        frames, units, size = [], None, os.path.getsize(self.path)
        with open(self.path, "rb") as fh:
            offset, nul = 0, _nul_run(fh, size)
            while offset < size:
                k, h = len(frames), None
                try:
                    try:
                        h = self._header(fh, offset, k)
                    except InputError:
                        if nul - offset > _HEADER_MAX or size - nul < _NUL_MIN:
                            raise  # the zeros start after the header: its own damage
                        raise _NulTail from None  # a header the zeros reach: what it holds is theirs
                    end = self._chunks_end(fh, h, k, size, nul)
                except _NulTail:
                    # zeros from inside this frame to the end of the file: the blocks a crash left unwritten
                    why = (f"the file ends in NUL bytes from byte {nul} on, in frame {k} (blocks a crash of the file "
                           "system left unwritten?)")
                    if not frames:
                        raise InputError(f"{why}: the file holds no complete frame", path=self.path) from None
                    warnings.warn(f"{self.path}: {why}; ignoring the incomplete last frame", stacklevel=4)
                    break
                except _End:
                    if not frames:
                        raise InputError(f"the file ends inside its first frame (byte {offset} of {size}): cut "
                                         "short, or not a LAMMPS binary dump", path=self.path) from None
                    if h is not None and offset + _frame_bytes(h) <= size:
                        # the whole frame would fit in what is left: its chunk sizes, not the file's end, are wrong
                        raise self._err(f"its chunks run past the end of the file, though the {size - offset} bytes "
                                        f"left hold a frame of {h['natoms']} atoms: the file is damaged here "
                                        f"({k} frame(s) before it read)", k, offset) from None
                    warnings.warn(f"{self.path}: frame {k} is truncated (the file ends at byte {size}, inside "
                                  "it); ignoring the incomplete last frame", stacklevel=4)
                    break
                units = h.get("units") or units  # LAMMPS writes the unit style in the first frame only
                h["units"] = units
                frames.append(FrameInfo(self.path, k, offset, -1, h["timestep"], h["natoms"],
                                        h.get("time", float("nan")), h))
                offset = end
        if not frames:
            raise InputError("empty file: no frame found", path=self.path)
        return frames

    def _header(self, fh, offset, k):
        """The header items of the frame at ``offset``, as the text reader names them."""
        fh.seek(offset)
        first = fh.read(8)
        if len(first) < 8:
            raise _End
        order, n_magic = _byte_order(first)
        c = _Cursor(fh, order)
        h, revision, magic = {}, 0, None
        if n_magic is not None:
            magic = c.text(n_magic)
            if magic not in _MAGICS:
                raise self._err(f"header names the format {magic[:_MAX_MAGIC]!r}; expected one of "
                                f"{', '.join(m.decode() for m in _MAGICS)} (a binary dump of atoms)", k, offset)
            endian, revision = c.one(np.int32), c.one(np.int32)
            if endian != 1:
                raise self._err(f"byte-order mark {endian:#x}, expected 1", k, offset)
            h["timestep"] = c.one(np.int64)
        else:
            h["timestep"] = int(np.frombuffer(first, np.int64)[0])
        h["natoms"] = c.one(np.int64)
        if h["timestep"] < 0 or not 0 <= h["natoms"] < 1 << 48:
            raise self._err(f"timestep {h['timestep']} and atom count {h['natoms']} are not those of a LAMMPS "
                            "binary dump (a file of another kind, or a frame start out of place)", k, offset)
        triclinic = c.one(np.int32)
        codes = c.take(np.int32, 6)
        if triclinic not in (0, 1, 2) or np.any((codes < 0) | (codes > 3)):
            other = "" if magic is not None else (": not a LAMMPS binary dump, or an old one (no format marker) "
                                                  "written on a machine of the other byte order")
            raise self._err(f"box flags triclinic = {triclinic}, boundary codes {codes.tolist()}; expected 0, 1 or "
                            f"2 and codes 0-3 (p f s m){other}", k, offset)
        flags = ["".join(_BOUNDARY[codes[2 * a + s]] for s in (0, 1)) for a in range(3)]
        self._box(h, c.take(np.float64, 12 if triclinic == 2 else 9 if triclinic == 1 else 6), triclinic, k,
                  offset)
        h["periodic"] = tuple(f == "pp" for f in flags)
        h["boundary"] = flags
        size_one = c.one(np.int32)
        if not 1 <= size_one <= 1 << 16:
            raise self._err(f"{size_one} values per atom; expected 1 to 65536", k, offset)
        names = None
        if magic is not None and revision > 1:
            units = self._string(c, k, offset, "unit style", _MAX_UNITS)
            if units:
                h["units"] = units.decode("ascii")
            flag = c.one(np.int8)
            if flag not in (0, 1):
                raise self._err(f"time flag {flag}; expected 0 or 1 (a damaged header)", k, offset)
            if flag:
                h["time"] = c.one(np.float64)
                if not np.isfinite(h["time"]):  # written as NaN or inf: a damaged time, as ITEM: TIME nan is
                    raise self._err(f"time {h['time']} is not a finite number", k, offset)
            names = self._string(c, k, offset, "column names", 64 * size_one + 64).decode("ascii").split()
            if len(names) != size_one:
                raise self._err(f"{len(names)} column names ({' '.join(names)[:200]}) for {size_one} values per "
                                "atom", k, offset)
        h["columns"] = names if names is not None else [str(j + 1) for j in range(size_one)]
        h["named"] = names is not None
        h["columns_line"] = h["units_line"] = None
        h["size_one"], h["order"] = size_one, order
        h["nchunk"] = c.one(np.int32)
        if h["nchunk"] < 0:
            raise self._err(f"{h['nchunk']} chunks of atoms; expected a count >= 0", k, offset)
        h["data"], h["offset"] = fh.tell(), offset
        return h

    def _box(self, h, v, triclinic, k, offset):
        if not np.all(np.isfinite(v)) or np.any(np.abs(v) > MAX_LENGTH):
            raise self._err(f"box numbers {v.tolist()} are not finite or lie beyond {MAX_LENGTH:.0e} (wrong units?)",
                            k, offset)
        if triclinic == 2:  # a, b, c as rows, then the origin
            try:
                h["box"], h["tilt"] = restricted_from_general(v[:9].reshape(3, 3), v[9:12])
            except GeneralBoxError as exc:
                raise self._err(str(exc), k, offset) from None
        elif triclinic == 1:  # bounding box and xy xz yz, as the text header's three rows
            h["box"], h["tilt"] = triclinic_from_bounds(np.column_stack([v[:6].reshape(3, 2), v[6:9]]))
        else:
            h["box"], h["tilt"] = v[:6].reshape(3, 2).copy(), np.zeros(3)
        lengths = h["box"][:, 1] - h["box"][:, 0]
        if not np.all(lengths > 0):
            a = int(np.argmax(~(lengths > 0)))
            raise self._err(f"the {'xyz'[a]} bounds {h['box'][a, 0]:g} {h['box'][a, 1]:g} do not give a positive box "
                            "length", k, offset)

    def _string(self, c, k, offset, what, most):
        """A length-prefixed text of the header; a length beyond ``most`` or bytes that are not printable
        ASCII are a damaged header (a cut file ends inside the text instead: :class:`_End`)."""
        n = c.one(np.int32)
        if not 0 <= n <= most:
            raise self._err(f"the length of the {what} is {n} bytes; expected 0 to {most} (a damaged header)", k,
                            offset)
        raw = c.text(n)
        if any(b < 32 or b > 126 for b in raw):
            raise self._err(f"the {what} hold bytes that are not text (a damaged header)", k, offset)
        return raw

    def _chunks_end(self, fh, h, k, size, nul=None):
        """Byte offset after the frame's chunks, their counts checked against the header's.

        ``nul``: where the zeros that end the file begin. They cut the frame (:class:`_NulTail`) where they cover
        an atom row's values or more (no real row is all zero: its radius, mass or id is not), or where counts
        read from them leave atoms missing while zeros go on past the frame's end; not where they are the last
        rows' zero values (vz, omega) or the counts of empty chunks after the last atom (one per MPI rank
        without atoms: LAMMPS writes them, and a DEM run's top ranks are often empty)."""
        at, total, want = h["data"], 0, h["natoms"] * h["size_one"]
        values_end = at  # the end of the last chunk that holds values
        dt = np.dtype(np.int32).newbyteorder(h["order"])
        nul = size if nul is None else nul
        for _ in range(h["nchunk"]):
            fh.seek(at)
            raw = fh.read(4)
            if len(raw) < 4:
                raise _End
            n = int(np.frombuffer(raw, dt)[0])
            if n < 0 or n % h["size_one"] or total + n > want:
                if at + 4 > nul and size - nul >= _NUL_MIN:
                    raise _NulTail  # a count the zeros begin inside
                raise self._err(f"a chunk of {n} values where {want - total} of this frame's {want} "
                                f"({h['natoms']} atoms x {h['size_one']}) remain", k, at)
            total += n
            at += 4 + 8 * n
            values_end = at if n else values_end
            if at > size:
                raise _End
        if size - nul >= _NUL_MIN and nul < values_end and (values_end - nul >= 8 * h["size_one"] or at < size):
            raise _NulTail  # a whole row of atom values or more zeroed, or some and the zeros go on past the frame
        if total != want and size - nul >= _NUL_MIN and nul < at < size:
            # counts read as 0 from zeroed data, and zeros go on past the frame's end: where its atoms were
            # (empty ranks' counts end the frame where the file ends; a header's wrong count is its own error)
            raise _NulTail
        if total != want:
            raise self._err(f"its chunks hold {total // h['size_one']} atoms; the header says {h['natoms']}", k,
                            h["data"])
        return at

    def _err(self, msg, k, offset):
        return InputError(f"{msg} (byte {offset})", path=self.path, frame=k)

    # -- frames ------------------------------------------------------------------------------------

    @property
    def units(self):
        return self._text.units  # the unit style for files that name none

    @property
    def lj_scales(self):
        return self._text.lj_scales

    def first_header(self):
        """The header items of the first frame (read alone)."""
        with open(self.path, "rb") as fh:
            try:
                return self._header(fh, 0, 0)
            except _End:
                raise InputError("the file ends inside its first frame: cut short, or not a LAMMPS binary dump",
                                 path=self.path) from None

    def first_timestep(self):
        return self.first_header()["timestep"]

    def time_of(self, info):
        return self._text.time_of(info)

    def read(self, frames=None):
        self._text._prev_tilt = None  # the tilt of the frame read before (for the tilt rate): none yet
        with open(self.path, "rb") as fh:
            for info in self.index() if frames is None else frames:
                held = [self._frame_from(fh, info)]
                yield held.pop()  # not held here while the caller works on it

    def _frame(self, info):
        with open(self.path, "rb") as fh:
            return self._frame_from(fh, info)

    def _frame_from(self, fh, info):
        h, k = dict(info.header), info.index
        table = np.empty((h["natoms"], h["size_one"]), np.dtype(np.float64).newbyteorder(h["order"]))
        flat = table.reshape(-1).view(np.uint8)
        at, done = h["data"], 0
        fh.seek(at)
        for _ in range(h["nchunk"]):
            raw = fh.read(4)
            if len(raw) < 4:
                raise self._cut(k)
            n = 8 * int(np.frombuffer(raw, np.dtype(np.int32).newbyteorder(h["order"]))[0])
            if n < 0 or done + n > flat.size:
                raise self._err("the frame changed since it was indexed (the file rewritten while read)", k, at)
            if fh.readinto(memoryview(flat[done:done + n])) != n:
                raise self._cut(k)
            done += n
        if done != flat.size:  # fewer values than indexed: never hand out the uninitialised rest
            raise self._err("the frame changed since it was indexed (the file rewritten while read)", k, at)
        if h["order"] not in ("=", "<" if np.little_endian else ">"):
            table = table.astype(np.float64)  # to this machine's order
        if not h["named"] and not self._text.columns:
            raise UnnamedColumns(f"a binary dump without column names (LIGGGHTS, or LAMMPS before 2019): name its "
                                 f"{h['size_one']} columns in the order of the dump command with --columns, e.g. "
                                 f"--columns {_example(h['size_one'])}", path=self.path, frame=k)
        return self._snapshot(h, table, k)

    def _cut(self, k):
        return InputError("the file ends inside this frame (cut short while read)", path=self.path, frame=k)

    def _snapshot(self, h, table, k):
        text, p = self._text, _Where(self.path)
        cols, names, pos_set = text._columns(p, h, k)
        block = _Block(table, cols, names, pos_set)
        try:
            snap = text._snapshot(p, h, None, k, 1, block=block)
        except NeqdiagError as exc:
            if isinstance(exc, InputError):
                raise
            raise InputError(str(exc), path=self.path, frame=k) from None
        if not h["named"]:
            snap.attrs["columns"] = f"{' '.join(cols)} (as --columns names them: the file holds no names)"
        return snap

    def _header_of(self, j):
        """The header items of frame j from the index, for the text reader's tilt rate; None if none."""
        frames = self.index()
        return frames[j].header if 0 <= j < len(frames) else None


def _edge_header(path, side):
    """The last (side 0) or first (side 1) frame header of another binary dump, or None."""
    frames = LammpsBinaryReader(path).index()
    return frames[-1 if side == 0 else 0].header if frames else None


class _NulTail(Exception):
    """The frame runs into the NUL bytes that end the file."""


_NUL_MIN = 64  # bytes: a shorter run of zeros at the end is a last row's zero values (vz = 0, omega = 0)
_HEADER_MAX = 4096  # bytes: a frame header is shorter (its column names included), so zeros from nearer its start reach it


def _nul_run(fh, size, block=1 << 16):
    """Where the run of NUL bytes that ends the file begins (``size`` if it ends in another byte)."""
    at = size
    while at > 0:
        start = max(0, at - block)
        fh.seek(start)
        chunk = fh.read(at - start).rstrip(b"\0")
        if chunk:
            return start + len(chunk)
        at = start
    return 0


def _frame_bytes(h):
    """Bytes of a whole frame with this header: the header itself, a count per chunk and the doubles."""
    return (h["data"] - h["offset"]) + 4 * h["nchunk"] + 8 * h["natoms"] * h["size_one"]


def _example(n):
    names = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "mass"]
    return ",".join(f"{name}={j + 1}" for j, name in enumerate(names[:n]))


class _Where:
    """Where the text reader's checks point: an atom of the frame (its number from 1), not a line."""

    def __init__(self, path):
        self.path = path

    def err(self, msg, frame, line=None):
        msg = msg.replace("also on line", "also atom")
        where = line is not None and line >= 1  # not for items of the header (the unit style: line 0)
        return InputError(f"{msg} (atom {line})" if where else msg, path=self.path, frame=frame)


class _Block:
    """The columns of a binary frame in the shape the text reader's ``_snapshot`` takes from its parser.

    Each array is gathered once out of the frame's (atoms x values) table (a strided column costs
    several times a contiguous one in every later pass)."""

    def __init__(self, table, cols, names, pos_set):
        from .columns import VELOCITY

        index = {c: i for i, c in enumerate(cols)}
        self.n = len(table)
        # every value of the frame at once (contiguous); a non-finite value in a column not used makes the
        # text reader look at the used ones, which then pass
        self.nonfinite = bool(table.size) and not np.isfinite(table).all()
        self.pos = _gather(table, [index[c] for c in pos_set])
        has_vel = all(c in names for c in VELOCITY)
        self.vel = _gather(table, [index[c] for c in VELOCITY]) if has_vel else None
        self.col = {}
        for c in names:
            if c in pos_set:
                self.col[c] = self.pos[:, pos_set.index(c)]
            elif has_vel and c in VELOCITY:
                self.col[c] = self.vel[:, VELOCITY.index(c)]
            else:
                self.col[c] = np.ascontiguousarray(table[:, index[c]])
        self.bad, self.ints = {}, {}
        for c in ("id", "type"):
            if c in self.col:
                self.ints[c], self.bad[c] = _integers(self.col[c], c == "type")
        self.extremes = None
        self.fmts = self.quanta = None  # exact doubles: no printed precision


def _gather(table, idx):
    """Columns ``idx`` of ``table`` as a contiguous (n, len(idx)) array (a slice where they are adjacent)."""
    if idx == list(range(idx[0], idx[0] + len(idx))):
        return table[:, idx[0]:idx[0] + len(idx)].copy()
    return table[:, idx]


def _integers(v, nonnegative):
    """(v as int64, first row that is not an integer fitting int64 (or is negative) or -1), as the text
    reader's check decides it."""
    if len(v):
        lo, hi = v.min(), v.max()
        if -2.0**63 <= lo and hi < 2.0**63 and (lo >= 0 or not nonnegative):
            ints = v.astype(np.int64)
            if np.array_equal(ints, v):  # exact: an integral double converts to int64 and back unchanged
                return ints, -1
    bad = _first_non_integer(v, nonnegative)
    return (np.zeros(len(v), np.int64) if bad >= 0 else v.astype(np.int64)), bad
