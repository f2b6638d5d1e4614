"""VTK XML PolyData particle files (``.vtp``) and their ``.pvd`` collections.

As written by MFiX-DEM (points named ``coordinates``; point data
``Diameter``, ``Velocity``, ``Particle_ID``; float32, big-endian, raw
appended data, the time in an XML comment), by LIGGGHTS ``dump custom/vtk``
(point data ``v``, ``radius``, ``id``, ``type``) and by the ``vtk`` package
itself. The XML is parsed with the standard library; data arrays may be
``ascii``, inline ``binary`` (base64) or ``appended`` (raw or base64), little- or
big-endian, with UInt32 or UInt64 headers, optionally compressed (zlib, LZMA; LZ4 with the lz4 package).
Only this small, documented subset of VTK is needed, so the 100+ MB ``vtk``
package is not a dependency (it is used in the tests, to write files).

VTK files carry no box and no units: the box comes from the ``box`` option
(SI metres), else from the ``<name>_boundingBox_<step>.vtr`` file LIGGGHTS
writes beside each ``<name>_<step>.vtp``, else, with a warning, from the
particles' bounding box; values are in the ``units`` style (default SI). Nor
do they carry a timestep: a LIGGGHTS ``<name>_<step>.vtp`` with its bounding-box
file beside it gets the step in its name; other files none (-1).

Legacy ``.vtk`` files (LIGGGHTS ``dump custom/vtk`` to ``*.vtk``) are read by
:mod:`neqdiag.io.vtk_legacy`, through :class:`VtpReader`'s snapshot assembly.
"""

import base64
import lzma
import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
import zlib
from xml.parsers import expat
from xml.parsers.expat import errors as expat_errors

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import NO_VELOCITIES, Snapshot
from ..units import get_units
from . import check_regular_file, register
from ._base import IndexedReader
from .box import periodic_flags
from .checks import checked_box, drifted_in, first_duplicate
from .columns import diameters_and_masses
from .lammps import FrameInfo
from .lammps_block import _NONZERO, DEFAULT_SKIN, spread_rows
from .precision import detect_digits, float_quantum, printed_quanta

__all__ = ["read_vtp", "VtpReader", "PvdReader"]


def _lz4_block(data, size):
    """One block of VTK's vtkLZ4DataCompressor (an LZ4 block of ``size`` bytes uncompressed); needs the
    lz4 package (the standard library has no LZ4)."""
    try:
        import lz4.block
    except ImportError:
        raise _NoCodec("LZ4 needs the lz4 package (pip install lz4)") from None
    if not 0 <= size <= 255 * len(data) + 64:  # LZ4 expands a byte 255-fold at most: a damaged size header
        raise ValueError(f"an LZ4 block of {len(data)} bytes cannot hold {size}")  # (lz4 would allocate it)
    try:
        return lz4.block.decompress(data, uncompressed_size=size)
    except lz4.block.LZ4BlockError as exc:  # as zlib.error and lzma.LZMAError: a damaged block
        raise ValueError(str(exc)) from None


class _NoCodec(Exception):
    """A compressor whose decoder is not installed."""


# the compressors of VTK's XML writers (vtkXMLWriter::SetCompressorType): decompress(block, its size)
_CODECS = {"vtkZLibDataCompressor": lambda b, n: zlib.decompress(b),
           "vtkLZMADataCompressor": lambda b, n: lzma.decompress(b),  # an .xz stream (lzma_easy_buffer_encode)
           "vtkLZ4DataCompressor": _lz4_block}

_TYPES = {"Float32": "f4", "Float64": "f8", "Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2",
          "Int32": "i4", "UInt32": "u4", "Int64": "i8", "UInt64": "u8"}
_NUMBER = rb"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][-+]?\d+)?)"
# the time in an XML comment: 'Time = 0.03' (MFiX) first, else the word 'time' and a number ('time 0.5', MercuryDPM)
_TIME_COMMENTS = (re.compile(rb"<!--[^>]*?[Tt]ime\s*=\s*" + _NUMBER), re.compile(rb"<!--[^>]*?\b[Tt]ime\s+" + _NUMBER))
# point-data names that mean the same thing, lower case (Yade's VTKRecorder writes 'radii' and 'linVelVec',
# LIGGGHTS's dump atom/vtk 'radii' and 'velocity_lin')
_ALIASES = {
    "velocity": ("velocity", "v", "vel", "velocities", "linvelvec", "velocity_lin"),  # LIGGGHTS dump atom/vtk
    "diameter": ("diameter", "diam", "d"),
    "radius": ("radius", "r", "radii"),
    "id": ("particle_id", "id", "ids", "particleid"),
    "type": ("type", "particle_type"),
    "mass": ("mass",),
    "density": ("density",),
}


class _VtkFile:
    """One parsed .vtp file: XML tree plus the raw appended block."""

    def __init__(self, path):
        self.path = path
        check_regular_file(path, "a VTK XML file")
        try:
            with open(path, "rb") as fh:
                data = fh.read()
        except OSError as exc:
            raise InputError(f"cannot be read ({exc.strerror or exc})", path=path) from None
        if not data.strip():
            raise InputError("empty file: no VTK data", path=path)
        if data.startswith(b"# vtk DataFile Version"):
            raise InputError("a legacy VTK file ('# vtk DataFile Version' on line 1), not VTK XML: read it as "
                             "format vtk (--format vtk)", path=path)
        cut = data.find(b"<AppendedData")
        self.appended, self.encoded = None, False
        xml = data
        if cut >= 0:
            start = data.find(b"_", data.find(b">", cut)) + 1
            end = data.rfind(b"</AppendedData>")
            if start <= 0 or end < start:
                raise InputError("AppendedData section is not terminated: truncated file?", path=path)
            self.appended = data[start:end]
            xml = data[:cut] + b"</VTKFile>"
            enc = re.search(rb'encoding="(\w+)"', data[cut:start])
            self.encoded = bool(enc) and enc.group(1) == b"base64"  # the vtk library's default
            if enc and enc.group(1) not in (b"raw", b"base64"):
                raise InputError(f"appended encoding {enc.group(1).decode()!r} is not supported (raw or base64)",
                                 path=path)
        head = data[:cut if cut >= 0 else 4096]
        m = _TIME_COMMENTS[0].search(head) or _TIME_COMMENTS[1].search(head)
        self.time = float(m.group(1).replace(b"D", b"e").replace(b"d", b"e")) if m else float("nan")
        try:
            self.root = ET.fromstring(xml)
        except ET.ParseError as exc:
            # the parser's 'no element found' or 'unclosed token' on the last line of a file that began as VTK XML:
            # the file stops inside it (a killed writer); a mismatched tag there is the file's own error
            if (exc.code in _XML_CUT and b"<VTKFile" in xml[:4096]
                    and exc.position[0] >= xml.rstrip().count(b"\n") + 1):
                raise InputError(f"the file ends inside its XML ({exc}): cut short?", path=path) from None
            raise InputError(f"not a VTK XML file ({exc})", path=path) from None
        if self.root.tag != "VTKFile":
            raise InputError(f"not a VTK XML file (root element {self.root.tag!r})", path=path)
        a = self.root.attrib
        order, head = a.get("byte_order", "LittleEndian"), a.get("header_type", "UInt32")
        if order not in ("LittleEndian", "BigEndian"):  # VTK's own parser refuses others too
            raise InputError(f"byte_order={order!r} is not LittleEndian or BigEndian", path=path)
        if head not in ("UInt32", "UInt64"):
            raise InputError(f"header_type={head!r} is not UInt32 or UInt64", path=path)
        self.order = "<" if order == "LittleEndian" else ">"
        self.header = np.dtype(self.order + ("u8" if head == "UInt64" else "u4"))
        comp = a.get("compressor")
        if comp is not None and comp not in _CODECS:
            raise InputError(f"compressor {comp!r} is not supported (only {', '.join(_CODECS)})", path=path)
        self.compressed = comp is not None
        self.codec = _CODECS.get(comp)
        if self.time != self.time:  # no time comment: the 'TimeValue' field data ParaView and VTK writers keep
            el = self.root.find(".//FieldData/DataArray[@Name='TimeValue']")
            if el is not None:
                v = self.array(el).reshape(-1)
                self.time = float(v[0]) if v.size else self.time

    def array(self, el):
        """Decode one DataArray element to a numpy array of shape (n,) or (n, components)."""
        name = el.get("Name", "?")
        t = el.get("type")
        if t not in _TYPES:
            raise InputError(f"DataArray {name!r}: unsupported type {t!r}", path=self.path)
        dtype = np.dtype(self.order + _TYPES[t])
        nc = _int_attribute(el, "NumberOfComponents", 1, self.path, least=1, most=_MAX_COMPONENTS)
        fmt = el.get("format", "ascii")
        if fmt == "ascii":
            arr = _ascii_values(el.text or "", dtype.newbyteorder("="), name, t, self.path)
        elif fmt == "binary":
            arr = np.frombuffer(self._whole_items(self._inline(el.text or "", name), dtype, name), dtype=dtype)
        elif fmt == "appended":
            if self.appended is None:
                raise InputError(f"DataArray {name!r} is appended but the file has no AppendedData", path=self.path)
            off = _int_attribute(el, "offset", 0, self.path)
            if off > len(self.appended):  # (an offset past 64 bits would overflow numpy's)
                unit = "characters" if self.encoded else "bytes"
                raise InputError(f"DataArray {name!r}: data block at offset {off} is truncated or corrupt (the "
                                 f"AppendedData holds {len(self.appended)} {unit})", path=self.path)
            block = self._encoded(off, name) if self.encoded else self._block(self.appended, off, name)
            arr = np.frombuffer(self._whole_items(block, dtype, name), dtype=dtype)
        else:
            raise InputError(f"DataArray {name!r}: unknown format {fmt!r}", path=self.path)
        if arr.size % nc:
            raise InputError(f"DataArray {name!r}: {arr.size} values are not a multiple of {nc} components",
                             path=self.path)
        return arr.reshape(-1, nc) if nc > 1 else arr

    def _block(self, buf, off, name):
        """Bytes of one (possibly compressed) data block starting at ``off`` in ``buf``."""
        hs = self.header.itemsize
        try:
            if not self.compressed:
                (n,) = np.frombuffer(buf, self.header, 1, off)
                out = buf[off + hs: off + hs + int(n)]
                if len(out) < n:
                    raise ValueError
                return out
            # the header: number of blocks, their uncompressed size, that of the last (0: a full one), then
            # each block's compressed size
            nblocks, full, last = (int(v) for v in np.frombuffer(buf, self.header, 3, off))
            if nblocks > (len(buf) - off) // hs:  # more block sizes than bytes: a damaged header
                raise ValueError
            sizes = np.frombuffer(buf, self.header, nblocks, off + 3 * hs).astype(np.int64)
            pos, parts = off + (3 + nblocks) * hs, []
            for k, s in enumerate(sizes):
                parts.append(self.codec(buf[pos: pos + s], last if k == nblocks - 1 and last else full))
                pos += s
            return b"".join(parts)
        except _NoCodec as exc:
            raise InputError(f"DataArray {name!r}: {exc}", path=self.path) from None
        except (ValueError, OverflowError, zlib.error, lzma.LZMAError):  # a short header, a damaged block
            raise InputError(f"DataArray {name!r}: data block at offset {off} is truncated or corrupt",
                             path=self.path) from None

    def _whole_items(self, block, dtype, name):
        if len(block) % dtype.itemsize:
            raise InputError(f"DataArray {name!r}: {len(block)} bytes are not a whole number of {dtype.name} values "
                             "(a damaged size header?)", path=self.path)
        return block

    def _encoded(self, off, name):
        """Bytes of one base64-encoded appended block at character ``off``: encoded as an inline one is (the
        size header with the data, or, compressed, the block header on its own and then the blocks), the
        blocks of all arrays one after the other."""
        text, hs = self.appended, self.header.itemsize

        def chars(nbytes):  # base64 characters of nbytes
            return 4 * -(-nbytes // 3)

        try:
            if not self.compressed:
                n = int(np.frombuffer(base64.b64decode(text[off: off + chars(hs) + 4])[:hs], self.header, 1)[0])
                return base64.b64decode(text[off: off + chars(hs + n)])[hs: hs + n]
            nblocks = int(np.frombuffer(base64.b64decode(text[off: off + chars(3 * hs)]), self.header, 1)[0])
            hlen = chars((3 + nblocks) * hs)
            head = base64.b64decode(text[off: off + hlen])
            size = int(np.frombuffer(head, self.header, nblocks, 3 * hs).astype(np.int64).sum())
            return self._block(head + base64.b64decode(text[off + hlen: off + hlen + chars(size)]), 0, name)
        except (ValueError, TypeError, OverflowError, base64.binascii.Error):
            raise InputError(f"DataArray {name!r}: bad base64 data at offset {off}", path=self.path) from None

    def _inline(self, text, name):
        text = "".join(text.split())
        hs = self.header.itemsize
        try:
            if not self.compressed:
                raw = base64.b64decode(text)
                return raw[hs: hs + int(np.frombuffer(raw, self.header, 1)[0])]
            # compressed: the header is base64-encoded on its own, then the blocks
            first = base64.b64decode(text[: 4 * -(-3 * hs // 3)])
            nblocks = int(np.frombuffer(first, self.header, 1)[0])
            hlen = 4 * -(-(3 + nblocks) * hs // 3)
            head = base64.b64decode(text[:hlen])
            body = base64.b64decode(text[hlen:])
            return self._block(head + body, 0, name)
        except (ValueError, TypeError, OverflowError, base64.binascii.Error):
            raise InputError(f"DataArray {name!r}: bad base64 data", path=self.path) from None


# VTK keeps NumberOfComponents in an int
_MAX_COMPONENTS = 2**31 - 1
_DIGITS = re.compile(r"\+?[0-9]+")


def _int_attribute(el, attr, default, path, *, least=0, most=None):
    """The integer attribute ``attr`` of ``el`` (a count or an offset), ``default`` where absent; anything but
    an integer in [least, most] is refused with one line naming the element and the attribute."""
    raw = el.get(attr)
    if raw is None:
        return default
    if _DIGITS.fullmatch(raw.strip()):
        v = int(raw)
        if v >= least and (most is None or v <= most):
            return v
    what = el.tag + (f" {el.get('Name')!r}" if el.get("Name") is not None else "")
    want = f"an integer >= {least}" if most is None else f"an integer from {least} to {most}"
    shown = ascii(raw if len(raw) <= 40 else raw[:40] + "...")
    raise InputError(f"{what}: {attr}={shown}, expected {want}", path=path)


_XML_CUT = {expat_errors.codes[m] for m in (expat_errors.XML_ERROR_NO_ELEMENTS, expat_errors.XML_ERROR_UNCLOSED_TOKEN,
                                           expat_errors.XML_ERROR_PARTIAL_CHAR, expat_errors.XML_ERROR_UNCLOSED_CDATA_SECTION)}


def _first_failing(n, converts):
    """Index of the first of ``n`` values that does not convert, where ``converts(lo, hi)`` says whether values
    ``lo`` to ``hi - 1`` do and not all ``n`` do: bisection, a few vectorised conversions (only on an error)."""
    lo, hi = 0, n  # values before lo convert; one in lo..hi-1 does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if converts(lo, mid):
            lo = mid
        else:
            hi = mid
    return lo


def _converts(tokens, dtype):
    try:
        np.array(tokens, dtype=dtype)
        return True
    except (ValueError, OverflowError):
        return False


_BASE64 = re.compile(r"[A-Za-z0-9+/]{8,}={0,2}")


def _ascii_values(text, dtype, name, type_name, path):
    """The values of an ASCII DataArray; a token that is not one of ``type_name`` (a number for a float type,
    an integer in the type's range for an integer type) is refused with one line naming it."""
    tokens = text.split()
    try:
        return np.array(tokens, dtype=dtype)
    except (ValueError, OverflowError):
        pass
    k = _first_failing(len(tokens), lambda lo, hi: _converts(tokens[lo:hi], dtype))
    tok = tokens[k]
    shown = ascii(tok if len(tok) <= 40 else tok[:40] + "...")
    if dtype.kind == "f":
        want = "a number"
    else:
        try:
            int(tok)
            info = np.iinfo(dtype)
            want = f"an integer from {info.min} to {info.max} (the range of {type_name})"
        except ValueError:
            want = "an integer"
    hint = ""
    if _BASE64.fullmatch(tok) and not tok.isdigit():
        hint = ' (base64 data? the DataArray says format="ascii")'
    raise InputError(f"DataArray {name!r} ({type_name}, format=\"ascii\"): value {k + 1} of {len(tokens)} is "
                     f"{shown}, expected {want}{hint}", path=path)


def _printed_formats(raw, ncomp):
    """The printed format of each component (:func:`detect_digits`, from its first 100 nonzero values and
    values spread evenly over the rest, as :func:`~neqdiag.io.lammps_block._column_sample` takes them).

    A component printed as zeros only (vx = vy = 0 of particles inserted falling straight down) has the
    format of its zeros: each is exact (quantum 0), as the text readers have it; no format for it lost the
    frame's velocity precision as a whole (theta_floor NaN in every cell)."""
    cols = raw.reshape(-1, ncomp)
    spread = spread_rows(len(cols))
    out = []
    for j in range(ncomp):
        sample = []
        for tok in cols[:, j]:
            if _NONZERO.match(tok):
                sample.append(tok)
                if len(sample) == 100:
                    break
        sample += [tok for tok in cols[spread, j] if _NONZERO.match(tok)]
        out.append(detect_digits(sample if sample else list(cols[spread, j])))
    return out


# printed values per component kept to read an ASCII array's format from (its first nonzero ones are used)
_SAMPLE_TOKENS = 2000


def _token_sample(text, arr):
    """The first printed values of an ASCII array, split as its numbers were (a no-break space separates
    them too), whole rows only: enough to read the printed format without holding the array's text."""
    ncomp = arr.shape[1] if arr.ndim == 2 else 1
    toks = text.split(None, _SAMPLE_TOKENS * ncomp)[:_SAMPLE_TOKENS * ncomp]
    toks = toks[:len(toks) - len(toks) % ncomp]
    return np.array([t.encode("ascii", "replace") for t in toks]) if toks else np.array([], dtype=bytes)


def read_vtp(path, tokens=None):
    """Read a VTK XML PolyData (or UnstructuredGrid) file.

    Returns
    -------
    points : ndarray, shape (N, 3)
    point_data : dict of str -> ndarray
        Every PointData array, by name.
    time : float
        Time from an XML comment ``Time = ...`` (MFiX), NaN if absent.
    raw_dtypes : dict
        The stored dtype of each array (float32 limits the resolved theta).

    ``tokens`` (a dict) receives the printed tokens of each ASCII point-data array of the first piece.
    """
    f = _VtkFile(str(path))
    grid = f.root.find("PolyData")
    if grid is None:
        grid = f.root.find("UnstructuredGrid")
    if grid is None:
        raise InputError(f"VTK file type {f.root.get('type')!r} is not particle data (PolyData expected)",
                         path=path)
    points, data, dtypes = [], {}, {}
    for j, piece in enumerate(grid.findall("Piece")):
        n = _int_attribute(piece, "NumberOfPoints", 0, path)
        pts = piece.find("Points/DataArray")
        if pts is None and n:
            raise InputError("Piece has no Points", path=path)
        # a piece without points (NumberOfPoints="0", before the first insertion) is checked too: arrays
        # that hold values there are a damaged count, not an empty frame
        p = None if pts is None else f.array(pts)
        if p is not None and p.shape != (n, 3) and (n or p.size):
            raise InputError(f"Points have shape {p.shape}, expected ({n}, 3) (NumberOfPoints=\"{n}\")", path=path)
        arrays, names = [], set()
        for el in piece.findall("PointData/DataArray"):
            if el.get("Name") in names:  # which one would be the velocity? (they were joined end to end)
                raise InputError(f"point data {el.get('Name')!r} appears twice in Piece {j}", path=path)
            names.add(el.get("Name"))
            arr = f.array(el)
            if len(arr) != n:
                raise InputError(f"point data {el.get('Name')!r} has {len(arr)} values for {n} points "
                                 f"(NumberOfPoints=\"{n}\")", path=path)
            arrays.append((el, arr))
        if n == 0:
            continue
        points.append(p)
        for el, arr in arrays:
            if tokens is not None and el.get("format", "ascii") == "ascii" and el.get("Name") not in tokens:
                tokens[el.get("Name")] = _token_sample(el.text or "", arr)
            data.setdefault(el.get("Name"), []).append(arr)
            dtypes[el.get("Name")] = arr.dtype
    if not points:  # a snapshot before the first insertion
        return np.empty((0, 3)), {}, f.time, {}
    for name, parts in data.items():  # the pieces of one snapshot hold the same arrays, of one shape
        if len(parts) != len(points):
            raise InputError(f"point data {name!r} is in {len(parts)} of the {len(points)} Pieces with points",
                             path=path)
        if len({a.shape[1:] for a in parts}) > 1:
            raise InputError(f"point data {name!r} has {' and '.join(sorted({str(_width(a)) for a in parts}))} "
                             "components in different Pieces", path=path)
    return np.concatenate(points), {k: np.concatenate(v) for k, v in data.items()}, f.time, dtypes


def _width(arr):
    """Components of a point-data array (1 for a column)."""
    return 1 if arr.ndim == 1 else arr.shape[1]


# LIGGGHTS's dump custom/vtk writes its box beside each particle file, named as it with 'boundingBox_' before
# the step (where the dump's '*' was) and the extension of a rectilinear grid
BOX_WORD = "boundingBox_"
_BOX_EXTENSION = {".vtp": ".vtr", ".vtu": ".vtr", ".pvtp": ".pvtr", ".pvtu": ".pvtr", ".vtk": None}  # None: its own


def liggghts_box_file(path):
    """(the bounding-box file LIGGGHTS writes beside the particle file ``path``, the step in their names), or
    None when there is no such file.

    LIGGGHTS puts the step where the dump's ``*`` was and writes the box to the same name with
    ``boundingBox_`` before the step: ``dump*.vtk`` gives ``dump1000.vtk`` and ``dumpboundingBox_1000.vtk``,
    ``run_*.vtp`` gives ``run_1000.vtp`` and ``run_boundingBox_1000.vtr``, ``dump*.myforce.vtk``
    ``dump1000.myforce.vtk`` and ``dumpboundingBox_1000.myforce.vtk``, ``tmp.dump*.vtp``
    ``tmp.dump1000.vtp`` and ``tmp.dumpboundingBox_1000.vtr`` (LIGGGHTS 3.8.0's files), on several ranks
    ``.pvtp`` and ``.pvtr``. The name's runs of digits are tried from the last; only an existing box file marks one as
    the step (not a file counter such as MFiX's ``PART_00001.vtp``). The step may follow digits of the name
    (``run2*.vtk`` gives ``run24000.vtk`` and ``run2boundingBox_4000.vtk``): every place in a run of digits
    is tried, the longest step first.
    """
    folder, base = os.path.split(str(path))
    ext = next((e for e in sorted(_BOX_EXTENSION, key=len, reverse=True) if base.lower().endswith(e)), None)
    if ext is None:
        return None
    stem, box_ext = base[:-len(ext)], _BOX_EXTENSION[ext] or base[-len(ext):]
    for m in reversed(list(re.finditer(r"\d+", stem))):
        for at in range(m.start(), m.end()):
            box = os.path.join(folder, f"{stem[:at]}{BOX_WORD}{stem[at:m.end()]}{stem[m.end():]}{box_ext}")
            if os.path.exists(box):
                return box, int(stem[at:m.end()])
    return None


def liggghts_particle_file(path):
    """For a LIGGGHTS bounding-box file name (see :func:`liggghts_box_file`): (the name of its particle file
    with the same extension, the step, the series' box files as a glob pattern, its particle files' as a
    pattern with ``<step>``), or None for another name."""
    folder, base = os.path.split(str(path))
    m = re.match(r"^(.*)" + BOX_WORD + r"(\d+)(.*)$", base)
    if m is None:
        return None
    head, step, tail = m.groups()
    return (os.path.join(folder, f"{head}{step}{tail}"), int(step), os.path.join(folder, f"{head}{BOX_WORD}*{tail}"),
            f"{head}<step>{tail}")


def _liggghts_vtr(path):
    """(the ``.vtr`` or ``.pvtr`` box file LIGGGHTS writes beside a ``.vtp``, ``.vtu``, ``.pvtp`` or ``.pvtu``
    particle file, step), or None when there is no such file (:func:`liggghts_box_file`)."""
    if str(path).lower().endswith(".vtk"):
        return None
    return liggghts_box_file(path)


def liggghts_step(path):
    """The timestep in a LIGGGHTS ``<name>_<step>.vtp`` name, or None.

    Only where its bounding-box file lies beside it: that marks the number
    as LIGGGHTS's step (``dump custom/vtk`` puts the step in the name), not
    a file counter such as MFiX's ``PART_00001.vtp``.
    """
    found = _liggghts_vtr(path)
    return None if found is None else found[1]


def _step_or_unknown(path):
    """The LIGGGHTS timestep in the file name (:func:`liggghts_step`), else -1 (not known)."""
    step = liggghts_step(path)
    return -1 if step is None else step


def liggghts_box(path):
    """Box (3, 2) from the ``<name>_boundingBox_<step>.vtr`` LIGGGHTS writes beside ``<name>_<step>.vtp``.

    None when there is no such file.
    """
    found = _liggghts_vtr(path)
    if found is None:
        return None
    vtr = found[0]
    f = _VtkFile(vtr)
    arrays = f.root.findall("RectilinearGrid/Piece/Coordinates/DataArray")
    if len(arrays) != 3:
        raise InputError("expected three Coordinates arrays (x, y, z) in the LIGGGHTS bounding box", path=vtr)
    coords = [f.array(a) for a in arrays]
    empty = next((k for k, c in enumerate(coords) if not c.size), None)
    if empty is not None:
        raise InputError(f"the {'xyz'[empty]} Coordinates array of the LIGGGHTS bounding box is empty", path=vtr)
    return checked_box([[float(np.min(c)), float(np.max(c))] for c in coords], vtr, "LIGGGHTS bounding box")


# velocity as three scalar arrays (pyevtk's pointsToVTK(data={"vx": ..., ...}), some in-house writers)
_COMPONENTS = {"vx": ("vx", "v_x", "velocity_x", "velx"), "vy": ("vy", "v_y", "velocity_y", "vely"),
               "vz": ("vz", "v_z", "velocity_z", "velz")}


def _components(point_data, mapping):
    """Names of the vx, vy, vz point arrays (mapped or by their usual names), or None unless all three."""
    lower = {k.lower(): k for k in point_data}
    found = []
    for c, aliases in _COMPONENTS.items():
        if c in mapping:
            if mapping[c] not in point_data:
                raise ValueError(f"--columns {c}={mapping[c]}: no point data named {mapping[c]!r}")
            found.append(mapping[c])
        else:
            found.append(next((lower[a] for a in aliases if a in lower), None))
    return found if all(found) else None


def _find(point_data, key, mapping):
    if key in mapping:
        if mapping[key] not in point_data:
            raise ValueError(f"--columns {key}={mapping[key]}: no point data named {mapping[key]!r}")
        return mapping[key]
    lower = {k.lower(): k for k in point_data}
    return next((lower[a] for a in _ALIASES[key] if a in lower), None)


@register
class VtpReader(IndexedReader):
    """One particle snapshot per ``.vtp`` file.

    Parameters
    ----------
    box : array_like (3, 2), optional
        Box bounds [m]; default the particles' bounding box (with a warning).
    periodic : tuple of 3 bool, default no periodic axis
    units : str, default 'si'
        Unit style of the values.
    columns : dict, optional
        Point-data names for ``velocity``, ``diameter``, ``radius``, ``id``, ``type``, ``mass``.
    dt : float, optional
        Time step [s]: time = step x dt for a file without a time whose name gives its step
        (LIGGGHTS's ``<name>_<step>.vtp``).
    time : float, optional
        Time of the snapshot [s] (from a ``.pvd``); else the XML comment, else step x ``dt``.
    """

    format = "vtp"
    extensions = (".vtp", ".vtu")
    options = ("box", "periodic", "units", "lj_scales", "diameter", "type_diameter", "type_density", "columns",
               "dt", "time", "need_velocity")

    def __init__(self, path, *, box=None, periodic=None, units="si", lj_scales=None, diameter=None,
                 type_diameter=None, type_density=None, columns=None, dt=None, time=None, need_velocity=True):
        self.path = str(path)
        self.box = None if box is None else np.asarray(box, float).reshape(3, 2)
        self.periodic = periodic_flags(periodic) or (False, False, False)
        self.units = get_units(units, lj_scales=lj_scales)
        self.diameter, self.type_diameter, self.type_density = diameter, type_diameter, type_density
        self.columns = dict(columns or {})
        if dt is not None and not (dt > 0 and np.isfinite(dt)):
            raise NeqdiagError(f"dt must be a time step > 0 [s], got {dt}")
        self.time, self.dt = time, dt
        self.need_velocity = need_velocity
        self._where = self.path  # what messages about the frame's particles name
        self._raw = {}  # printed tokens of ASCII point data, by name (filled by _load)

    @staticmethod
    def guess_can_open(path):
        name = str(path).lower()
        if not name.endswith((".vtp", ".vtu", ".vtk")) or name.endswith((".pvtp", ".pvtu")):
            return False
        with open(path, "rb") as fh:
            head = fh.read(1024)
        # LIGGGHTS's dump atom/vtk writes XML (an UnstructuredGrid) to files named .vtk
        return b"<VTKFile" in head and (not name.endswith(".vtk") or re.search(rb'type="(PolyData|UnstructuredGrid)"',
                                                                               head) is not None)

    # what the legacy reader (neqdiag.io.vtk_legacy) does its own way: the file's step, box, contents
    _no_points = "every Piece has NumberOfPoints = 0"

    def _step(self):
        """The timestep in a LIGGGHTS name (:func:`liggghts_step`), else -1 (not known)."""
        return _step_or_unknown(self.path)

    def _file_box(self):
        """The box (3, 2) [file units] from a LIGGGHTS bounding-box file beside this one, or None."""
        return liggghts_box(self.path)

    def _file_time(self):
        return _VtkFile(self.path).time

    def _load(self):
        """(points, point data by name, time in the file or NaN, stored dtypes): :func:`read_vtp`; the printed
        tokens of ASCII point data go to ``self._raw``."""
        self._raw = {}
        return read_vtp(self.path, self._raw)

    def _velocity_quantum(self, name, raw):
        """(quantum of each stored velocity value [file units] or None, printed precision or None): that of
        the stored type (a float32 ulp), or that of the printed digits of an ASCII array where larger
        (``%g`` as MercuryDPM prints its Float32 velocities: a unit of the 6th digit, not the ulp)."""
        q = float_quantum(raw) if raw.dtype.itemsize < 8 else None
        tokens = self._raw.get(name)
        if tokens is None or raw.ndim != 2:
            return q, None
        fmts = _printed_formats(tokens, raw.shape[1])
        if any(f is None for f in fmts):
            return q, None
        qp, names = printed_quanta(raw, fmts)
        return (qp if q is None else np.maximum(q, qp)), names

    def index(self):
        return [FrameInfo(self.path, 0, 0, 1, self._step(), -1, float("nan"))]

    def first_timestep(self):
        step = self._step()
        return None if step < 0 else step

    def time_of(self, info):
        return self._time(self._file_time() if self.time is None else None)

    def _time(self, t_file):
        """The snapshot's time [s]: the collection's, else the file's (``t_file``, file units), else step x dt."""
        if self.time is not None:
            return self.time
        t = t_file * self.units.time
        if not np.isfinite(t) and self.dt is not None and self._step() >= 0:
            return self._step() * self.dt  # a LIGGGHTS file: its step from its name, no time in it
        return t

    def read(self, frames=None):
        yield self.snapshot()

    def snapshot(self, frame=0):
        pts, pdata, t_comment, dtypes = self._load()
        u = self.units
        if len(pts) == 0:
            return self._empty(t_comment, frame)
        unknown = sorted(set(self.columns) - set(_ALIASES) - set(_COMPONENTS))
        if unknown:  # a name no VTK array is looked up by: it was ignored without a word
            raise InputError(f"--columns {', '.join(unknown)}: VTK point data are mapped to "
                             f"{', '.join(list(_ALIASES) + list(_COMPONENTS))}", path=self.path)
        try:
            names = {k: _find(pdata, k, self.columns) for k in _ALIASES}
            comps = _components(pdata, self.columns) if names["velocity"] is None else None
        except ValueError as exc:
            raise InputError(f"{exc}; the file has: {' '.join(pdata)}", path=self.path) from None
        n = len(pts)
        have = " ".join(pdata) or "no point data"
        if comps is not None:
            for c in comps:
                if pdata[c].shape != (n,):
                    raise InputError(f"velocity component {c!r} has shape {pdata[c].shape}, expected ({n},)",
                                     path=self.path)
        if names["velocity"] is None and comps is None:
            if self.need_velocity:
                raise InputError(f"no velocity point data (Velocity or v, or vx vy vz); the file has: {have} (name "
                                 "the velocity array with --columns velocity=NAME; or --criteria Kn_frac, which "
                                 "needs none)", path=self.path)
            vel, q, printed = np.zeros((n, 3)), None, None
        else:
            raw_v = pdata[names["velocity"]] if comps is None else np.column_stack([pdata[c] for c in comps])
            if raw_v.shape != (n, 3):
                raise InputError(f"velocity {names['velocity']!r} has shape {raw_v.shape}, expected ({n}, 3)",
                                 path=self.path)
            vel = raw_v.astype(np.float64) * u.velocity
            q, printed = self._velocity_quantum(names["velocity"], raw_v)
            q = None if q is None else q * u.velocity
        for k, v in names.items():
            if v is not None and k != "velocity" and pdata[v].shape != (n,):
                raise InputError(f"{k} {v!r} has shape {pdata[v].shape}, expected ({n},)", path=self.path)
        col = {k: pdata[v].astype(np.float64) for k, v in names.items() if v is not None and k != "velocity"}
        try:
            d, m = diameters_and_masses(col, n, diameter=self.diameter, type_diameter=self.type_diameter,
                                        type_density=self.type_density)
        except ValueError as exc:
            raise InputError(f"{exc}; the file has: {have}", path=self.path) from None
        pos = pts.astype(np.float64) * u.length
        d = d * u.length
        box = self.box
        if box is None and (box := self._file_box()) is not None:
            box = box * u.length
            attrs_box = "LIGGGHTS boundingBox file"
        else:
            attrs_box = "--box" if box is not None else "particles' bounding box"
        if box is None:
            r = 0.5 * float(d.max())
            box = np.column_stack([pos.min(axis=0) - r, pos.max(axis=0) + r])
            warnings.warn(f"{self.path}: VTK files carry no box; taking the particles' bounding box "
                          f"{np.round(box, 6).tolist()} m (give --box XLO XHI YLO YHI ZLO ZHI)", stacklevel=3)
        else:  # LIGGGHTS's box moves no centre back between rebuilds either (its default skin, as in a text dump)
            skin = DEFAULT_SKIN.get(self.units.name, 0.0) * u.length if attrs_box.startswith("LIGGGHTS") else 0.0
            pos = drifted_in(pos, box, self.periodic, d, self.path, "VTK files", skin=skin)
        attrs = {"point_data": " ".join(pdata), "box_from": attrs_box}
        if names["velocity"] is None and comps is None:
            attrs[NO_VELOCITIES] = True
        if q is not None:
            attrs["velocity_quantum"] = q
        if names["velocity"] is not None and printed:
            attrs["printed_precision"] = printed
        if "type" in col:
            attrs["types"] = col["type"].astype(np.int64)
        time = self._time(t_comment)
        ids = None if names["id"] is None else self._ids(pdata[names["id"]], names["id"])
        try:
            return Snapshot(positions=pos, velocities=vel, diameters=d, box=box, periodic=self.periodic,
                            time=time, timestep=self._step(), masses=None if m is None else m * u.mass,
                            ids=ids, units=u.name, source=f"{self.path}, frame {frame}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {frame}", ""), path=self.path,
                             frame=frame) from None


    def _ids(self, raw, name):
        """The particle ids (int64) of the point data ``name``: integers (an integer array read as is, not
        through float64, which rounds those above 2**53), each once (as in the other readers)."""
        if raw.dtype.kind in "iu":
            if raw.dtype == np.uint64 and raw.size and raw.max() > np.iinfo(np.int64).max:
                j = int(np.argmax(raw > np.iinfo(np.int64).max))
                raise InputError(f"particle id {int(raw[j])} ({self._point(j)} of point data {name!r}) does not fit "
                                 "a 64-bit signed integer", path=self._where)
            ids = raw.astype(np.int64)
        else:  # ids stored as floats (some writers store every array so)
            v = raw.astype(np.float64)
            ok = np.isfinite(v) & (np.abs(v) < 2.0**63)
            ok[ok] = v[ok] == np.round(v[ok])
            if not ok.all():
                j = int(np.argmax(~ok))
                raise InputError(f"particle id {float(v[j])!r} ({self._point(j)} of point data {name!r}) is not an "
                                 "integer", path=self._where)
            ids = v.astype(np.int64)
        if len(ids) > 1 and (dup := first_duplicate(ids)) is not None:
            j, first = dup
            raise InputError(f"duplicated particle id {int(ids[j])} ({self._point(first)} and {self._point(j)} of "
                             f"point data {name!r})", path=self._where)
        return ids

    def _point(self, j):
        """Where point ``j`` of the frame is, for a message."""
        return f"point {j}"

    def _empty(self, t_comment, frame):
        """A frame without particles: fine with a known box (insertion not started yet)."""
        box = self.box if self.box is not None else self._file_box()
        if box is None:
            raise InputError(f"no particles ({self._no_points}) and no box (give --box)",
                             path=self.path)
        if self.box is None:
            box = box * self.units.length
        time = self._time(t_comment)
        return Snapshot(positions=np.empty((0, 3)), velocities=np.empty((0, 3)), diameters=np.empty(0), box=box,
                        periodic=self.periodic, time=time, timestep=self._step(), units=self.units.name,
                        source=f"{self.path}, frame {frame}")


def _pvd_elements(path):
    """(tag, attributes, line, enclosing tags) of each element of a ``.pvd`` file, in order."""
    parser = expat.ParserCreate()
    found, stack = [], []

    def start(tag, attrs):
        found.append((tag, attrs, parser.CurrentLineNumber, tuple(stack)))
        stack.append(tag)

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    try:
        with open(path, "rb") as fh:
            parser.ParseFile(fh)
    except expat.ExpatError as exc:  # the message ElementTree gives ('mismatched tag: line 5, column 2')
        raise InputError(f"not a .pvd collection ({exc})", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", path=path) from None
    return found


class _Entry:
    """One DataSet entry of a .pvd: its file (as written, and joined to the collection's folder), time [s],
    part (the ``group`` and ``part`` attributes) and line."""

    def __init__(self, k, file, full, time, part, line):
        self.k, self.file, self.full, self.time, self.part, self.line = k, file, full, time, part, line
        self.real = os.path.normpath(os.path.abspath(full))  # one file however written ('./a.vtp')

    def part_name(self):
        group, part = self.part
        return " ".join(x for x in (f"group {group!r}" if group else "", f"part {part}" if part else "") if x) \
            or "no part attribute"


class _Parts(VtpReader):
    """The parts of one time step of a ``.pvd`` (DataSet entries with one ``timestep`` and different ``part``
    attributes) read as one frame: their particles together, as ParaView shows them (a block each)."""

    def __init__(self, paths, where, **options):
        super().__init__(paths[0], **options)
        self.paths = [str(p) for p in paths]
        self._where = where  # the collection, its frame and the entries
        self._sizes = []

    def _step(self):
        steps = {_step_or_unknown(p) for p in self.paths}
        return steps.pop() if len(steps) == 1 else -1

    def _file_box(self):
        boxes = [b for b in (liggghts_box(p) for p in self.paths) if b is not None]
        if not boxes:
            return None
        b = np.array(boxes)
        return np.column_stack([b[:, :, 0].min(axis=0), b[:, :, 1].max(axis=0)])

    def _file_time(self):
        return _VtkFile(self.paths[0]).time

    def _load(self):
        self._raw, parts = {}, []
        for p in self.paths:
            tokens = {}
            parts.append((p, read_vtp(p, tokens), tokens))
        self._sizes = [(p, len(r[0])) for p, r, _ in parts]
        time = parts[0][1][2]
        full = [(p, r, tok) for p, r, tok in parts if len(r[0])]
        if not full:
            return np.empty((0, 3)), {}, time, {}
        p0, (_, d0, _, _), _ = full[0]
        for p, (_, d, _, _), _ in full[1:]:
            if set(d) != set(d0):
                raise InputError(f"the parts of one timestep hold different point data: {p0} has {' '.join(d0)}, "
                                 f"{p} has {' '.join(d) or 'none'}", path=self._where)
            for k in d0:
                if d[k].shape[1:] != d0[k].shape[1:]:
                    raise InputError(f"the parts of one timestep hold point data {k!r} of different shapes: "
                                     f"{d0[k].shape} in {p0}, {d[k].shape} in {p}", path=self._where)
        pts = np.concatenate([r[0] for _, r, _ in full])
        pdata = {k: np.concatenate([r[1][k] for _, r, _ in full]) for k in d0}
        for _, _, tok in full:
            for k, v in tok.items():
                self._raw[k] = v if k not in self._raw else np.concatenate([self._raw[k], v])
        return pts, pdata, time, {k: v.dtype for k, v in pdata.items()}

    def _point(self, j):
        for p, n in self._sizes:
            if j < n:
                return f"point {j} of {os.path.basename(p)}"
            j -= n
        return f"point {j}"


@register
class PvtpReader(_Parts):
    """A parallel VTK XML file (``.pvtp``, ``.pvtu``): the pieces it lists, one per MPI rank, as one frame.

    LIGGGHTS's ``dump custom/vtk`` to a ``*.pvtp`` name on several ranks writes one (with the pieces
    ``<name>_<step>_<rank>.vtp`` of the ranks that hold particles and the box in
    ``<name>_boundingBox_<step>.pvtr``), as does ParaView's parallel writer; a frame without particles
    lists no piece.
    """

    format = "pvtp"
    extensions = (".pvtp", ".pvtu")
    options = VtpReader.options

    def __init__(self, path, **options):
        VtpReader.__init__(self, path, **options)
        self.paths = _parallel_pieces(self.path)
        self._sizes = []

    @staticmethod
    def guess_can_open(path):
        if not str(path).lower().endswith((".pvtp", ".pvtu")):
            return False
        with open(path, "rb") as fh:
            head = fh.read(1024)
        return b"PPolyData" in head or b"PUnstructuredGrid" in head

    def _step(self):
        return _step_or_unknown(self.path)

    def _file_box(self):
        return liggghts_box(self.path)

    def _file_time(self):
        return _VtkFile(self.path).time if not self.paths else _VtkFile(self.paths[0]).time

    def _load(self):
        if not self.paths:  # no rank held a particle
            self._raw = {}
            return np.empty((0, 3)), {}, _VtkFile(self.path).time, {}
        return super()._load()


def _parallel_pieces(path):
    """The piece files a .pvtp / .pvtu lists (``<Piece Source=...>``, relative to it), checked."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"not a parallel VTK XML file ({exc})", path=path) from None
    kind = root.get("type", "")
    if root.tag != "VTKFile" or kind not in ("PPolyData", "PUnstructuredGrid"):
        raise InputError(f"expected a VTKFile of type PPolyData or PUnstructuredGrid, found {root.tag} "
                         f"type={kind!r}", path=path)
    pieces = []
    for k, piece in enumerate(root.iter("Piece")):
        src = piece.get("Source")
        if not src:
            raise InputError(f"Piece {k} has no Source attribute", path=path)
        full = os.path.join(os.path.dirname(path), src)
        if not os.path.exists(full):
            raise InputError(f"Piece {k}: file {src} not found", path=path)
        check_regular_file(full, "a VTK XML piece")
        pieces.append(full)
    return pieces


@register
class PvdReader(IndexedReader):
    """A ``.pvd`` collection: its DataSet entries give the ``.vtp`` files and their times.

    Entries with one ``timestep`` and different ``part`` (or ``group``) attributes are the parts of one
    time step, as ParaView reads them: one frame, their particles together. An entry that repeats an
    earlier one (the same file, or the same timestep and part) is a frame of its own, with a warning.
    """

    format = "pvd"
    extensions = (".pvd",)
    options = VtpReader.options[:-3] + ("need_velocity",)  # times from the collection: no dt, no time

    def __init__(self, path, **options):
        self.path = str(path)
        self.options = options
        entries = self._entries(get_units(options.get("units", "si"), lj_scales=options.get("lj_scales")))
        self.frames = self._grouped(entries)
        self._warn_repeats(entries)

    def _entries(self, u):
        base = os.path.dirname(self.path)
        entries = []
        for tag, attrs, line, parents in _pvd_elements(self.path):
            if not parents or (tag == "Collection" and len(parents) == 1):
                continue  # the root (VTKFile), the Collection
            if tag != "DataSet" or len(parents) != 2 or parents[1] != "Collection":
                f = attrs.get("file")
                if tag == "DataSet":
                    raise InputError(f"a DataSet{'' if f is None else f' (file {f!r})'} outside the <Collection> "
                                     f"(in <{'><'.join(parents)}>): ParaView reads only the Collection's DataSet "
                                     "entries; move it into the Collection", path=self.path, line=line)
                if f is not None:
                    raise InputError(f"element <{tag}> (file {f!r}) is not a DataSet entry (expected <DataSet "
                                     "timestep=... file=...> in the <Collection>): a misspelled <DataSet>? Its file "
                                     "would be left out", path=self.path, line=line)
                warnings.warn(f"{self.path}, line {line}: element <{tag}> is not part of a .pvd collection "
                              "(VTKFile, Collection, DataSet): skipped", stacklevel=4)
                continue
            k = len(entries)
            f = attrs.get("file")
            if not f:
                raise InputError(f"DataSet {k} has no file attribute", path=self.path)
            try:
                t = float(attrs.get("timestep", "nan")) * u.time
            except ValueError:
                raise InputError(f"DataSet {k}: timestep {attrs.get('timestep')!r} is not a number",
                                 path=self.path) from None
            if "timestep" in attrs and not math.isfinite(t):  # written, but no time (a missing one is none)
                raise InputError(f"DataSet {k}: timestep {attrs['timestep']!r} is not a finite time",
                                 path=self.path)
            full = os.path.join(base, f)
            if not os.path.exists(full):
                raise InputError(f"DataSet {k}: file {f} not found", path=self.path)
            if f.lower().endswith(".vtk"):  # ParaView's .pvd reader, too, opens only the XML formats
                raise InputError(f"DataSet {k}: file {f} is legacy VTK, which a .pvd collection does not index "
                                 "(expected .vtp or .vtu files): give the .vtk files themselves", path=self.path)
            try:
                check_regular_file(full, "a .vtp or .vtu file")
            except NeqdiagError as exc:
                raise InputError(f"DataSet {k} (line {line}): file {exc}", path=self.path) from None
            entries.append(_Entry(k, f, full, t, (attrs.get("group", ""), attrs.get("part", "")), line))
        if not entries:
            raise InputError("no DataSet entries in the Collection", path=self.path)
        return entries

    def _grouped(self, entries):
        """The frames: lists of entries, the parts of one time step together (a repeated part starts a frame
        of its own); in the order of their first entries."""
        frames, latest = [], {}
        for e in entries:
            group = latest.get(e.time) if e.time == e.time else None  # no timestep: a frame of its own
            if group is not None and all(o.part != e.part for o in group):
                same = next((o for o in group if o.real == e.real), None)
                if same is not None:
                    raise InputError(f"file {e.file} is listed twice for timestep {e.time:g} (DataSet lines "
                                     f"{same.line} and {e.line}, {same.part_name()} and {e.part_name()}): as parts "
                                     "of one time step its particles would count twice", path=self.path)
                group.append(e)
                continue
            frames.append([e])
            if e.time == e.time:
                latest[e.time] = frames[-1]
        return frames

    def _warn_repeats(self, entries):
        """One warning for the entries that repeat an earlier one (the same file, or the same timestep and
        part): each is analysed as a frame of its own. Not where both frames have one LIGGGHTS step: the
        repeated timestep is told for the whole input then (:class:`~neqdiag.io.series.Repeats`)."""
        frame_of, steps = None, {}
        by_file, by_key, said = {}, {}, []
        for e in entries:
            first = by_file.get(e.real)
            if first is None and e.time == e.time:
                first = by_key.get((e.time, e.part))
            by_file.setdefault(e.real, e)
            if e.time == e.time:
                by_key.setdefault((e.time, e.part), e)
            if first is None:
                continue
            if frame_of is None:
                frame_of = {id(o): k for k, parts in enumerate(self.frames) for o in parts}
            for o in (first, e):
                k = frame_of[id(o)]
                if k not in steps:
                    steps[k] = self._frame_step(self.frames[k])
            a, b = steps[frame_of[id(first)]], steps[frame_of[id(e)]]
            if a == b >= 0:
                continue
            what = f"file {e.file}" if first.real == e.real else f"timestep {e.time:g} s, {e.part_name()}"
            said.append(f"line {e.line} repeats line {first.line} ({what})")
        if said:
            more = f"; and {len(said) - 3} more" if len(said) > 3 else ""
            warnings.warn(f"{self.path}: DataSet entries repeat earlier ones ({'; '.join(said[:3])}{more}): each "
                          "copy is analysed as a frame of its own; leave the copies out of the collection if they "
                          "should not count twice (entries of one timestep with different 'part' attributes are "
                          "read as the parts of one frame, as ParaView reads them)", stacklevel=3)

    @staticmethod
    def _frame_step(parts):
        steps = {_step_or_unknown(e.full) for e in parts}
        return steps.pop() if len(steps) == 1 else -1

    @staticmethod
    def guess_can_open(path):
        if not str(path).lower().endswith(".pvd"):
            return False
        with open(path, "rb") as fh:
            return b"Collection" in fh.read(2048)

    def index(self):
        return [FrameInfo(parts[0].full, k, 0, 1, self._frame_step(parts), -1, parts[0].time)
                for k, parts in enumerate(self.frames)]

    def first_timestep(self):
        step = self._frame_step(self.frames[0])
        return None if step < 0 else step

    def read(self, frames=None):
        for info in self.index() if frames is None else frames:
            parts = self.frames[info.index]
            if len(parts) == 1:
                yield VtpReader(info.path, time=info.time, **self.options).snapshot(info.index)
            else:
                where = (f"{self.path}, frame {info.index} (the parts of timestep {parts[0].time:g} s, DataSet lines "
                         f"{', '.join(str(e.line) for e in parts)})")
                yield _Parts([e.full for e in parts], where, time=info.time, **self.options).snapshot(info.index)


from . import vtk_legacy  # noqa: E402,F401  (registers the legacy .vtk reader, which builds on VtpReader)
