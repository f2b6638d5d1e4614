"""Legacy VTK particle files (``.vtk``), as LIGGGHTS ``dump custom/vtk`` writes them.

LIGGGHTS picks the legacy format when the dump's file name ends in ``.vtk``
(``dump d all custom/vtk N post/name_*.vtk id type x y z vx vy vz radius mass``):
one file per snapshot, ``# vtk DataFile Version 5.1`` (VTK 9; older VTK writes
2.0 to 4.2), ``DATASET POLYDATA`` with the positions as ``POINTS`` (float), one
vertex per particle (``VERTICES``), and ``POINT_DATA`` holding a ``FIELD`` with
one array per dumped quantity (``id``, ``type``, ``mass``, ``v``, ``radius``,
...); ASCII by default, big-endian binary with ``dump_modify binary yes``. Beside
each particle file it writes one named as it with ``boundingBox_`` before the step (``run_*.vtk``:
``run_1000.vtk`` and ``run_boundingBox_1000.vtk``; ``dump*.vtk``: ``dumpboundingBox_1000.vtk``), the box as a
``DATASET RECTILINEAR_GRID`` (a hexahedron, ``UNSTRUCTURED_GRID``, for a
triclinic box).

What is read: ASCII and BINARY files; ``POLYDATA`` and ``UNSTRUCTURED_GRID``
datasets; cell lists in both layouts (``VERTICES n size`` with the sizes inline,
VTK 9's ``OFFSETS``/``CONNECTIVITY``), checked for their counts and otherwise
skipped; dataset ``FIELD`` data (skipped); the ``POINT_DATA`` attributes
``SCALARS`` (with its ``LOOKUP_TABLE``), ``VECTORS``, ``NORMALS``, ``TENSORS``,
``TEXTURE_COORDINATES``, ``GLOBAL_IDS``, ``PEDIGREE_IDS`` and ``FIELD`` arrays,
each by its name; ``CELL_DATA``, colour scalars, lookup tables, string arrays
(LIGGGHTS's ``element``) and ``METADATA`` blocks are skipped. Every count is
checked against the data that follows it: a file that ends early, holds more or
fewer values than a header says, or whose ``POINT_DATA`` count is not its
``POINTS`` count is refused with one line naming the file, where (line, or byte
of a binary file), what was expected and what was found.

Otherwise a ``.vtk`` file is read as a ``.vtp`` one (:class:`neqdiag.io.vtk.VtpReader`,
the same options): the box from ``--box``, else from the LIGGGHTS bounding-box
file beside it, else the particles' bounding box with a warning; the step in a
``name_<step>.vtk`` name is the frame's timestep where that bounding-box file is
there; float32 values get a velocity quantum of one ulp, and ASCII values that of
their printed digits (VTK prints ``float`` with ``%g``, ``double`` with
``%.11g``), whichever is larger. LIGGGHTS's bounding-box files given among the
inputs (``name_*.vtk`` matches them) are left out with a warning.
"""

import os
import re
import warnings

import numpy as np

from .checks import checked_box
from .lammps_index import CR_ONLY, cr_only
from ..errors import InputError
from . import register
from .vtk import VtpReader, _first_failing, liggghts_box_file, liggghts_particle_file

__all__ = ["read_legacy_vtk", "LegacyVtkReader"]

SIGNATURE = b"# vtk DataFile Version"

# legacy type names (lower case) -> numpy type; VTK writes long as 8 bytes on LP64 systems and vtkIdType
# as int (vtkDataWriter::WriteArray)
_TYPES = {"unsigned_char": "u1", "char": "i1", "signed_char": "i1", "unsigned_short": "u2", "short": "i2",
          "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8", "vtktypeint64": "i8",
          "vtktypeuint64": "u8", "float": "f4", "double": "f8", "vtkidtype": "i4"}
_SKIPPED_TYPES = ("bit", "string", "utf8_string")
_WS = np.zeros(256, dtype=bool)
_WS[[9, 10, 11, 12, 13, 32]] = True
_CELL_LISTS = (b"VERTICES", b"LINES", b"POLYGONS", b"TRIANGLE_STRIPS", b"CELLS")
_ATTRIBUTES = {b"SCALARS", b"VECTORS", b"NORMALS", b"TENSORS", b"TENSORS6", b"TEXTURE_COORDINATES",
               b"GLOBAL_IDS", b"PEDIGREE_IDS", b"EDGE_FLAGS", b"COLOR_SCALARS", b"LOOKUP_TABLE", b"FIELD"}
_PARTICLE_DATASETS = ("POLYDATA", "UNSTRUCTURED_GRID")
_KEYWORDS = "POINTS, VERTICES, CELLS, POINT_DATA, CELL_DATA, FIELD, SCALARS, VECTORS"


def _show(raw, limit=60):
    """A bytes excerpt for a one-line message (quoted, non-printable bytes escaped)."""
    text = raw[:limit].decode("latin-1")
    return ascii(text + ("..." if len(raw) > limit else ""))


def _name(raw):
    """A legacy VTK array name: the writer encodes spaces and other special characters as %XX."""
    return re.sub(r"%([0-9A-Fa-f]{2})", lambda m: chr(int(m.group(1), 16)), raw.decode("latin-1"))


class _LegacyFile:
    """A legacy VTK file, parsed from its bytes by a cursor (header lines, then ASCII or binary data)."""

    def __init__(self, path, data=None):
        self.path = str(path)
        if data is None:
            with open(self.path, "rb") as fh:
                data = fh.read()
        self.data, self.pos, self.last, self.first_data, self.last_ncomp = data, 0, "the header", None, 1
        if not data.strip():
            raise InputError("empty file: no VTK data", path=self.path)
        first = self._raw_line()
        if cr_only(first):  # lines ended by CR alone: the whole file is its first line
            raise self.err(CR_ONLY, 0)
        if not first.startswith(SIGNATURE):
            what = "a VTK XML file" if first.lstrip().startswith(b"<") else "not a legacy VTK file"
            raise self.err(f"{what}: expected '# vtk DataFile Version x.x' on line 1, found {_show(first)}", 0)
        self.version = first[len(SIGNATURE):].strip().decode("latin-1")
        if self._raw_line() is None:  # the title
            raise self.err("the file ends after line 1: expected a title, ASCII or BINARY and DATASET: truncated "
                           "file?", len(data))
        head = self._line()
        if head is None or head[0][0].upper() not in (b"ASCII", b"BINARY") or len(head[0]) != 1:
            raise self.err(f"expected ASCII or BINARY on line 3, found "
                           f"{'the end of the file' if head is None else _show(head[2])}", self.line_at)
        self.binary = head[0][0].upper() == b"BINARY"
        head = self._line()
        if head is None or head[0][0].upper() != b"DATASET" or len(head[0]) != 2:
            raise self.err(f"expected 'DATASET POLYDATA' after ASCII/BINARY, found "
                           f"{'the end of the file' if head is None else _show(head[2])}", self.line_at)
        self.dataset = head[0][1].upper().decode("latin-1")
        self.last = f"DATASET {self.dataset}"

    # -- where, and errors ----------------------------------------------------------------------------

    def err(self, message, at):
        """An InputError at byte ``at``: its line in an ASCII file (and in a binary file's first lines)."""
        if self.first_data is not None and at > self.first_data:  # lines mean nothing past binary data
            return InputError(f"{message} (byte {at})", path=self.path)
        return InputError(message, path=self.path, line=self._lineno(at))

    def _raw_line(self):
        """The next line without its end, or None at the end of the file."""
        if self.pos >= len(self.data):
            return None
        end = self.data.find(b"\n", self.pos)
        end = len(self.data) if end < 0 else end
        self.line_at = self.pos
        line = self.data[self.pos:end]
        self.pos = min(end + 1, len(self.data))  # a last line without its newline: the cursor at the end, not past it
        return line.rstrip(b"\r")

    def _line(self):
        """(tokens, start byte, text) of the next line that is not blank, or None at the end of the file."""
        while True:
            line = self._raw_line()
            if line is None:
                return None
            if line.strip():
                return line.split(), self.line_at, line

    def _count(self, token, what, at):
        try:
            n = int(token)
        except ValueError:
            n = -1
        if n < 0:
            raise self.err(f"{what}: expected a count (an integer >= 0), found {_show(token)}", at)
        return n

    def _header(self, head, n, form):
        """The tokens of a header line of ``n`` tokens (``form`` shows them), else an error."""
        toks, at, text = head
        if len(toks) < n:
            raise self.err(f"expected '{form}', found {_show(text)}", at)
        return toks

    # -- data ---------------------------------------------------------------------------------------------

    def _tokens(self, count, what):
        """The next ``count`` whitespace-separated ASCII values (bytes) and the offsets of the first
        ``count`` + 1 token starts (the window they were found in), leaving the cursor after them."""
        data, start, size = self.data, self.pos, len(self.data)
        if count == 0:
            return [], np.zeros(1, dtype=np.int64)
        window = max(4096, 20 * count)
        while True:  # a window that holds count + 1 token starts, or the rest of the file
            end = min(size, start + window)
            ws = _WS[np.frombuffer(data, np.uint8, end - start, start)]
            starts = np.flatnonzero(~ws & np.concatenate(([True], ws[:-1])))
            if len(starts) > count or end == size:
                break
            window *= 2
        stop = start + int(starts[count]) if len(starts) > count else size
        tokens = data[start:stop].split()
        if len(tokens) < count:
            raise self.err(f"the file ends after {len(tokens)} of the {count} values of {what}: truncated file?",
                           size)
        if stop == size and not _WS[data[-1]]:  # VTK ends every array with a newline: the last value may be cut
            raise self.err(f"the file ends inside the last of the {count} values of {what} ({_show(tokens[-1])}, "
                           "no newline after it): truncated file?", size)
        self.pos = stop
        return tokens, starts + start

    def _values(self, count, type_token, what, at):
        """``count`` values of the legacy type ``type_token``: (array or None for skipped types, the ASCII
        tokens or None)."""
        t = type_token.decode("latin-1").lower()
        if t not in _TYPES and t not in _SKIPPED_TYPES:
            raise self.err(f"{what}: unknown data type {_show(type_token)} (expected one of "
                           f"{', '.join(sorted(_TYPES))}, bit, string)", at)
        if t in ("string", "utf8_string"):
            self._strings(count, what)
            return None, None
        if self.binary:
            dt = np.dtype(">" + _TYPES[t]) if t != "bit" else None
            nbytes = (count + 7) // 8 if dt is None else count * dt.itemsize
            start = self.pos
            if self.first_data is None:
                self.first_data = start
            if start + nbytes > len(self.data):
                raise self.err(f"the file ends inside the binary data of {what}: expected {nbytes} bytes, found "
                               f"{len(self.data) - start}: truncated file?", len(self.data))
            self.pos = start + nbytes
            if dt is None:
                return None, None
            return np.frombuffer(self.data, dt, count, start).astype(dt.newbyteorder("=")), None
        tokens, starts = self._tokens(count, what)
        if t == "bit":
            return None, None
        floating = _TYPES[t][0] == "f"
        target = np.float64 if floating else np.uint64 if _TYPES[t] == "u8" else np.int64
        raw = np.array(tokens, dtype=bytes) if count else np.zeros(0, dtype="S1")
        try:
            values = raw.astype(target)
        except (ValueError, OverflowError):
            k = _first_failing(count, lambda lo, hi: _converts(raw[lo:hi], target))
            if not floating and _parses(tokens[k], False):  # an integer, beyond 64 bits
                info = np.iinfo(target)
                kind = t if np.dtype(_TYPES[t]).itemsize == 8 else "a 64-bit integer"
                raise self.err(f"{what}: {_show(tokens[k])} (value {k + 1} of {count}) is out of the range of "
                               f"{kind} ({info.min} to {info.max})", int(starts[k])) from None
            raise self.err(f"{what}: expected {count} {'numbers' if floating else 'integers'}, found "
                           f"{_show(tokens[k])} after {k} of them", int(starts[k])) from None
        if _TYPES[t] == "f4":
            values = values.astype(np.float32)
        return values, raw

    def _strings(self, count, what):
        """Skip ``count`` strings: one a line in ASCII, length-prefixed in binary (vtkDataWriter)."""
        if not self.binary:
            for k in range(count):
                if self._raw_line() is None:
                    raise self.err(f"the file ends after {k} of the {count} strings of {what}: truncated file?",
                                   len(self.data))
            return
        data, pos = self.data, self.pos
        if self.first_data is None:
            self.first_data = pos
        for k in range(count):
            # the length first: 6 bits in one byte (top bits 11), 14 in two (10), 30 in four (01), 64 in eight (00)
            kind = data[pos] >> 6 if pos < len(data) else 3
            width = {3: 1, 2: 2, 1: 4, 0: 8}[kind]
            length = int.from_bytes(data[pos:pos + width], "big") & ((1 << (8 * width - (2 if kind else 0))) - 1)
            pos += width + length
            if pos > len(data):
                raise self.err(f"the file ends inside string {k + 1} of the {count} strings of {what}: truncated "
                               "file?", len(data))
        self.pos = pos

    def _array(self, count, ncomp, type_token, what, at):
        values, raw = self._values(count * ncomp, type_token, what, at)
        self.last, self.last_ncomp = f"the {count * ncomp} values of {what}", ncomp
        if values is None:
            return None, None
        return (values.reshape(count, ncomp) if ncomp > 1 else values), raw

    def _skip_metadata(self):
        """A METADATA block after an array: COMPONENT_NAMES (one line each, maybe blank), INFORMATION keys, a
        blank line."""
        while True:
            line = self._raw_line()
            if line is None or not line.strip():
                return
            if line.strip().upper() == b"COMPONENT_NAMES":
                for _ in range(self.last_ncomp):
                    self._raw_line()

    def _peek(self):
        pos, line_at = self.pos, getattr(self, "line_at", 0)
        head = self._line()
        self.pos, self.line_at = pos, line_at
        return head

    # -- sections -----------------------------------------------------------------------------------------

    def _cells(self, toks, at):
        """A cell list: ``KW n size`` + size ints (VTK < 9), or ``KW n_offsets n_connectivity`` + OFFSETS and
        CONNECTIVITY arrays (file version 5)."""
        kw = toks[0].upper().decode()
        if len(toks) < 3:
            raise self.err(f"expected '{kw} n size', found {_show(b' '.join(toks))}", at)
        a, b = self._count(toks[1], kw, at), self._count(toks[2], kw, at)
        head = self._peek()
        if head is not None and head[0][0].upper() == b"OFFSETS":
            for name, n in ((b"OFFSETS", a), (b"CONNECTIVITY", b)):
                head = self._line()
                if head is None or head[0][0].upper() != name or len(head[0]) < 2:
                    raise self.err(f"expected '{name.decode()} type' in {kw}, found "
                                   f"{'the end of the file' if head is None else _show(head[2])}",
                                   len(self.data) if head is None else head[1])
                self._array(n, 1, head[0][1], f"{kw} {name.decode()} (line {self._lineno(head[1])})", head[1])
        else:
            self._array(b, 1, b"int", f"{kw} (line {self._lineno(at)})", at)

    def _lineno(self, at):
        return self.data.count(b"\n", 0, at) + 1

    def _attribute(self, toks, at, count, where):
        """One attribute of POINT_DATA or CELL_DATA (``count`` tuples): a list of (name, values, raw tokens)."""
        kw = toks[0].upper()
        k = kw.decode()
        here = f"line {self._lineno(at)}"
        if kw == b"FIELD":
            return self._field(toks, at, count, where)
        if kw == b"LOOKUP_TABLE":  # a colour table of its own: size RGBA values
            toks = self._header((toks, at, b" ".join(toks)), 3, "LOOKUP_TABLE name size")
            n = self._count(toks[2], k, at)
            self._array(n, 4, b"unsigned_char" if self.binary else b"float", f"LOOKUP_TABLE ({here})", at)
            return []
        if kw == b"COLOR_SCALARS":
            toks = self._header((toks, at, b" ".join(toks)), 3, "COLOR_SCALARS name nValues")
            ncomp = self._count(toks[2], k, at)
            self._array(count, ncomp, b"unsigned_char" if self.binary else b"float", f"COLOR_SCALARS ({here})", at)
            return []
        if kw == b"SCALARS":
            toks = self._header((toks, at, b" ".join(toks)), 3, "SCALARS name type [numComp]")
            ncomp = self._count(toks[3], k, at) if len(toks) > 3 else 1
            head = self._peek()
            if head is not None and head[0][0].upper() == b"LOOKUP_TABLE":
                self._line()
        elif kw == b"TEXTURE_COORDINATES":
            toks = self._header((toks, at, b" ".join(toks)), 4, "TEXTURE_COORDINATES name dim type")
            ncomp = self._count(toks[2], k, at)
            toks = toks[:2] + toks[3:]
        else:
            toks = self._header((toks, at, b" ".join(toks)), 3, f"{k} name type")
            ncomp = {b"VECTORS": 3, b"NORMALS": 3, b"TENSORS": 9, b"TENSORS6": 6}.get(kw, 1)
        name = _name(toks[1])
        values, raw = self._array(count, ncomp, toks[2], f"{k} {name!r} ({where} {here})", at)
        return [(name, values, raw)]

    def _field(self, toks, at, count, where):
        """A FIELD of arrays ``name numComp numTuples type``; in POINT_DATA each has ``count`` tuples."""
        toks = self._header((toks, at, b" ".join(toks)), 3, "FIELD name numArrays")
        narrays = self._count(toks[2], "FIELD", at)
        out = []
        for j in range(narrays):
            head = self._line()
            while head is not None and head[0][0].upper() == b"METADATA":
                self._skip_metadata()
                head = self._line()
            if head is None:
                raise self.err(f"the file ends after {j} of the {narrays} arrays of FIELD {_name(toks[1])!r} "
                               f"(line {self._lineno(at)}): truncated file?", len(self.data))
            if head[0][0].upper() == b"NULL_ARRAY":
                continue
            a = self._header(head, 4, "arrayName numComponents numTuples dataType")
            name = _name(a[0])
            what = f"FIELD array {name!r} (line {self._lineno(head[1])})"
            ncomp, ntuples = self._count(a[1], what, head[1]), self._count(a[2], what, head[1])
            numeric = a[3].lower() not in (b"string", b"utf8_string")
            if count is not None and numeric and ntuples != count:
                raise self.err(f"{what} has {ntuples} tuples, expected {count} ({where} {count})", head[1])
            values, raw = self._array(ntuples, ncomp, a[3], what, head[1])
            if values is not None:
                out.append((name, values, raw))
        return out

    def parse(self):
        """Read the dataset: (points (n, 3) or None, point arrays by name, raw ASCII tokens by name,
        rectilinear coordinates by axis)."""
        points, point_data, raw_tokens, coords = None, {}, {}, {}
        section = None  # (keyword, count)
        while True:
            head = self._line()
            if head is None:
                break
            toks, at, text = head
            kw = toks[0].upper()
            if kw == b"POINTS":
                toks = self._header(head, 3, "POINTS n type")
                if points is not None:
                    raise self.err("a second POINTS section", at)
                n = self._count(toks[1], "POINTS", at)
                points, _ = self._array(n, 3, toks[2], f"POINTS (line {self._lineno(at)})", at)
            elif kw in _CELL_LISTS:
                self._cells(toks, at)
            elif kw == b"CELL_TYPES":
                toks = self._header(head, 2, "CELL_TYPES n")
                self._array(self._count(toks[1], "CELL_TYPES", at), 1, b"int",
                            f"CELL_TYPES (line {self._lineno(at)})", at)
            elif kw in (b"X_COORDINATES", b"Y_COORDINATES", b"Z_COORDINATES"):
                toks = self._header(head, 3, f"{kw.decode()} n type")
                n = self._count(toks[1], kw.decode(), at)
                coords["xyz".index(kw[:1].decode().lower())], _ = self._array(
                    n, 1, toks[2], f"{kw.decode()} (line {self._lineno(at)})", at)
            elif kw in (b"DIMENSIONS", b"ORIGIN", b"SPACING", b"ASPECT_RATIO"):
                self.last = f"{kw.decode()} (line {self._lineno(at)})"
            elif kw in (b"POINT_DATA", b"CELL_DATA"):
                toks = self._header(head, 2, f"{kw.decode()} n")
                n = self._count(toks[1], kw.decode(), at)
                if kw == b"POINT_DATA" and self.dataset in _PARTICLE_DATASETS:
                    if points is None:
                        raise self.err("POINT_DATA before POINTS: expected POINTS n type first", at)
                    if n != len(points):
                        raise self.err(f"POINT_DATA {n} does not match POINTS {len(points)}: expected POINT_DATA "
                                       f"{len(points)}, one value per point", at)
                section = (kw.decode(), n)
                self.last = f"{kw.decode()} {n} (line {self._lineno(at)})"
            elif kw == b"METADATA":
                self._skip_metadata()
            elif kw == b"FIELD" and section is None:  # field data of the dataset: tuples of any count
                self._field(toks, at, None, "dataset")
            elif kw in _ATTRIBUTES:
                if section is None:
                    raise self.err(f"{kw.decode()} before POINT_DATA or CELL_DATA", at)
                for name, values, raw in self._attribute(toks, at, section[1], section[0]):
                    if section[0] == "POINT_DATA":
                        point_data[name] = values
                        if raw is not None and values.dtype.kind == "f" and values.shape[1:] == (3,):
                            raw_tokens[name] = raw  # a velocity, maybe: its printed precision
            else:
                raise self.err(f"expected a keyword ({_KEYWORDS}, ...) after {self.last}, found {_show(text)}", at)
        return points, point_data, raw_tokens, coords


def _converts(raw, target):
    try:
        raw.astype(target)
        return True
    except (ValueError, OverflowError):
        return False


def _parses(token, floating):
    try:
        float(token) if floating else int(token)
        return True
    except ValueError:
        return False


def read_legacy_vtk(path):
    """Read a legacy VTK POLYDATA (or UNSTRUCTURED_GRID) file.

    Returns
    -------
    points : ndarray, shape (N, 3)
        As stored (float32 for ``POINTS n float``).
    point_data : dict of str -> ndarray
        Every numeric POINT_DATA array, by name, shape (N,) or (N, components).
    raw_tokens : dict of str -> ndarray of bytes
        The printed values of each floating-point 3-vector of an ASCII file (for their precision).
    """
    f = _LegacyFile(path)
    if f.dataset not in _PARTICLE_DATASETS:
        raise f.err(f"DATASET {f.dataset} is not particle data: expected DATASET POLYDATA (or UNSTRUCTURED_GRID)",
                    f.line_at)
    points, point_data, raw_tokens, _ = f.parse()
    if points is None:
        raise f.err(f"no POINTS section: expected 'POINTS n type' after {f.last}, found the end of the file "
                    "(truncated file?)", len(f.data))
    return points, point_data, raw_tokens


def _dataset(path):
    """The DATASET type in a legacy file's header, or None where the header does not parse."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1024)
        return _LegacyFile(path, head).dataset  # the header only
    except (InputError, OSError, ValueError):
        return None


def liggghts_bbox(path):
    """(the LIGGGHTS bounding-box file beside the particle file ``path``, step), else None
    (:func:`neqdiag.io.vtk.liggghts_box_file`)."""
    return liggghts_box_file(path) if str(path).lower().endswith(".vtk") else None


def _particle_file_of(path):
    """For a LIGGGHTS bounding-box file (``run_boundingBox_<step>.vtk``, a dataset other than POLYDATA):
    (its particle file ``run_<step>.vtk``, step, dataset, the box files' glob pattern, the particle files'
    name with ``<step>``); else None."""
    found = liggghts_particle_file(path) if str(path).lower().endswith(".vtk") else None
    if found is None:
        return None
    dataset = _dataset(path)
    if dataset is None or dataset in ("POLYDATA",):
        return None
    particles, step, pattern, named = found
    return particles, step, dataset, pattern, named


def read_liggghts_box(path):
    """Box (3, 2) [file units] from a LIGGGHTS ``<name>_boundingBox_<step>.vtk`` (a RECTILINEAR_GRID)."""
    f = _LegacyFile(path)
    if f.dataset != "RECTILINEAR_GRID":
        raise f.err(f"DATASET {f.dataset} in a LIGGGHTS bounding box: expected RECTILINEAR_GRID (an orthogonal "
                    "box; LIGGGHTS writes a triclinic one as a hexahedron, which is not read: give --box)", f.line_at)
    _, _, _, coords = f.parse()
    missing = [a for k, a in enumerate("XYZ") if k not in coords or coords[k] is None or not len(coords[k])]
    if missing:
        raise f.err(f"expected X_, Y_ and Z_COORDINATES in a LIGGGHTS bounding box, found no "
                    f"{', '.join(a + '_COORDINATES' for a in missing)}", len(f.data))
    return checked_box([[float(np.min(coords[k])), float(np.max(coords[k]))] for k in range(3)], path,
                       "LIGGGHTS bounding box")


@register
class LegacyVtkReader(VtpReader):
    """One particle snapshot per legacy ``.vtk`` file (LIGGGHTS ``dump custom/vtk`` to ``*.vtk``).

    The options and the result are those of :class:`neqdiag.io.vtk.VtpReader`. A LIGGGHTS bounding-box file
    (``<name>_boundingBox_<step>.vtk`` beside ``<name>_<step>.vtk``) holds no particles: it gives no frame,
    with a warning (a glob ``name_*.vtk`` matches both).
    """

    format = "vtk"
    extensions = (".vtk",)
    options = VtpReader.options
    _no_points = "POINTS 0"

    def __init__(self, path, **options):
        super().__init__(path, **options)
        self._raw = {}
        self._box_of = _particle_file_of(self.path)
        if self._box_of is not None:
            particles, _, dataset, pattern, named = self._box_of
            if not os.path.exists(particles):
                raise InputError(f"a LIGGGHTS bounding-box file (DATASET {dataset}), not particle data, and the "
                                 f"particle file {os.path.basename(particles)} is not beside it", path=self.path)
            # one message for the whole series (the same text, from this line: shown once)
            warnings.warn(f"{pattern}: LIGGGHTS bounding-box files hold no particles: left out of the inputs (each "
                          f"one gives the box of its {named})", stacklevel=1)

    @staticmethod
    def guess_can_open(path):
        with open(path, "rb") as fh:
            return fh.read(len(SIGNATURE)) == SIGNATURE

    def _step(self):
        if self._box_of is not None:
            return self._box_of[1]
        found = liggghts_bbox(self.path)
        return -1 if found is None else found[1]

    def _file_box(self):
        found = liggghts_bbox(self.path)
        return None if found is None else read_liggghts_box(found[0])

    def _file_time(self):
        return float("nan")  # legacy files carry no time

    def _load(self):
        pts, pdata, self._raw = read_legacy_vtk(self.path)
        return pts, pdata, float("nan"), {k: v.dtype for k, v in pdata.items()}

    def index(self):
        return [] if self._box_of is not None else super().index()

    def first_timestep(self):
        return self._box_of[1] if self._box_of is not None else super().first_timestep()

    def read(self, frames=None):
        if self._box_of is None:
            yield from super().read(frames)
        elif frames is not None and not frames:  # asked for its first frame (neqdiag info): it has none
            raise InputError(f"a LIGGGHTS bounding-box file (DATASET {self._box_of[2]}): no particles; its box is "
                             f"read with {os.path.basename(self._box_of[0])}", path=self.path)

