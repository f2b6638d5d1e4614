"""LAMMPS / LIGGGHTS text dumps (``dump custom``, ``dump atom``), plain or compressed.

Frames stream one at a time. A frame is a run of ``ITEM:`` header items
(``UNITS`` and ``TIME`` before ``TIMESTEP`` as LAMMPS writes them,
``NUMBER OF ATOMS``, ``BOX BOUNDS`` with boundary flags and optional tilts,
any other one-line item) ending with ``ITEM: ATOMS`` and its column names,
then one line per atom. The atom block is read as one ``bytes`` object and
parsed by a single numpy call; only the columns neqdiag uses are converted,
so extra columns (even non-numeric ones) cost little. A frame index of byte
offsets (:func:`scan_index`) lets frame and time selections skip frames
without parsing their atom lines.

Conversions done here, so that the Snapshot is SI and orthogonal:
scaled positions to box units, unit style to SI (``ITEM: UNITS`` overrides
the caller's guess), triclinic bounding boxes to the true box and particles
into its orthogonal cell (:mod:`neqdiag.io.box`), and the printed precision
of the velocities to a per-particle quantum (:mod:`neqdiag.io.precision`).
"""

import io
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import Snapshot
from ..units import get_units
from . import register
from ._stream import ByteStream, open_binary
from ._parse import HAVE_FAST_PARSER, TableError, parse_table
from .box import orthogonal_cell, triclinic_from_bounds
from .columns import VELOCITY, apply_mapping, diameters_and_masses, needed_columns
from .precision import detect_digits, velocity_quantum

__all__ = ["LammpsDumpReader", "FrameInfo", "scan_index", "write_lammps_dump"]

_SAMPLE_LINES = 100  # atom lines sampled per frame to detect the printed precision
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
                raise self.err(f"expected an 'ITEM:' line, found {s[:60]!r}", frame)
            item = s[5:].strip()
            if item.startswith("ATOMS"):
                h["columns"] = item.split()[1:]
                h["columns_line"] = self.line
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
            rows.append(self._floats(self.text(raw, frame), 3 if tilted else 2, frame, f"the {axis} bounds"))
        rows = np.array(rows)
        if tilted:
            h["box"], h["tilt"] = triclinic_from_bounds(rows)
        else:
            h["box"], h["tilt"] = rows, np.zeros(3)
        h["periodic"] = tuple(f == "pp" for f in flags)
        h["boundary"] = flags

    def _int(self, s, frame, what):
        try:
            return int(s.split()[0])
        except (ValueError, IndexError):
            raise self.err(f"expected an integer {what}, found {s[:60]!r}", frame) from None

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
    frames = []
    with ByteStream(path) as s:
        p = _Parser(str(path), s)
        k = 0
        while limit is None or k < limit:
            try:
                got = p.header(k)
            except _Truncated as exc:
                return frames, str(exc)
            if got is None:
                break
            h, offset, first = got
            _check_header(p, h, k, first)
            n = s.skip_lines(h["natoms"])
            p.line += n
            if n < h["natoms"]:
                return frames, f"frame {k} is truncated ({n} of {h['natoms']} atom lines)"
            h.setdefault("units", p.units)
            frames.append(FrameInfo(str(path), k, offset, first, h["timestep"], h["natoms"],
                                    h.get("time", float("nan")), h))
            k += 1
    if not frames and limit is None:
        raise InputError("empty file: no frame found", path=path)
    return frames, None


@register
class LammpsDumpReader:
    """Stream frames of a LAMMPS/LIGGGHTS text dump as SI snapshots.

    Parameters
    ----------
    path : str
        Dump file, plain or compressed (.gz, .bz2, .xz, .zst).
    units : str, default 'si'
        LAMMPS unit style of the values; an ``ITEM: UNITS`` item overrides it.
    lj_scales : tuple, optional
        (length [m], mass [kg], time [s]) of one reduced unit, for ``lj``.
    diameter : float, optional
        Diameter of every particle (file length unit) when the dump has no
        ``radius``/``diameter`` column.
    type_diameter, type_density : dict, optional
        {type: value} in file units, for dumps without diameter / mass columns.
    columns : dict or str, optional
        Custom names: {canonical: file column}, e.g. ``{"vx": "c_vel[1]"}``.
    dt : float, optional
        Integration time step [s], for times of dumps without ``ITEM: TIME``.
    need_velocity : bool, default True
        Whether vx vy vz are required.
    """

    format = "lammps"
    extensions = (".dump", ".lammpstrj", ".liggghts", ".lammps")
    options = ("units", "lj_scales", "diameter", "type_diameter", "type_density", "columns", "dt",
               "need_velocity")

    def __init__(self, path, *, units="si", lj_scales=None, diameter=None, type_diameter=None,
                 type_density=None, columns=None, dt=None, need_velocity=True):
        self.path = str(path)
        self.units = units
        self.lj_scales = lj_scales
        self.diameter = diameter
        self.type_diameter = type_diameter
        self.type_density = type_density
        self.columns = columns or {}
        self.dt = dt
        self.need_velocity = need_velocity
        get_units(units, lj_scales=lj_scales)  # refuse a bad style before reading
        self._prev_tilt = None
        self._index = None

    @staticmethod
    def guess_can_open(path):
        try:
            with open_binary(path) as fh:
                head = fh.read(400)
        except (OSError, EOFError, NeqdiagError, ValueError):
            return False
        return head.lstrip().startswith(b"ITEM:")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def index(self):
        """Frame index (list of :class:`FrameInfo`); warns about a truncated last frame."""
        if self._index is None:
            frames, truncated = scan_index(self.path)
            if truncated:
                warnings.warn(f"{self.path}: {truncated}; ignoring the incomplete last frame", stacklevel=2)
            self._index = frames
        return self._index

    def first_timestep(self):
        """Timestep of the first frame (reads one header only)."""
        frames, _ = scan_index(self.path, limit=1)
        if not frames:
            raise InputError("empty file: no frame found", path=self.path)
        return frames[0].timestep

    @classmethod
    def count_frames(cls, path, **options):
        """Number of complete frames (for :mod:`neqdiag.parallel`), from the frame index."""
        return len(cls(path, **options).index())

    def iter_range(self, start, stop):
        """Frames start..stop-1 by seeking to them through the frame index."""
        return self.read(self.index()[start:stop])

    def time_of(self, info):
        """Time of an indexed frame [s]; NaN if the dump has no time and no ``dt`` was given."""
        u = get_units(info.header.get("units") or self.units, lj_scales=self.lj_scales)
        if np.isfinite(info.time):
            return info.time * u.time
        return info.timestep * self.dt if self.dt is not None else float("nan")

    def __iter__(self):
        return self.read()

    def read(self, frames=None):
        """Yield snapshots: every frame, or the indexed ``frames`` (FrameInfo, in file order)."""
        self._prev_tilt = None
        with ByteStream(self.path) as s:
            p = _Parser(self.path, s)
            if frames is not None:
                for info in frames:
                    s.seek(info.offset)
                    p.line = info.line - 1
                    p.units = info.header.get("units")
                    p._pending = None
                    snap = self._frame(p, info.index, info)
                    if snap is None:
                        return
                    yield snap
                return
            k = 0
            while True:
                snap = self._frame(p, k, None)
                if snap is None:
                    if k == 0:
                        raise InputError("empty file: no frame found", path=self.path)
                    return
                yield snap
                k += 1

    def _frame(self, p, k, info):
        try:
            got = p.header(k)
        except _Truncated as exc:
            warnings.warn(f"{self.path}: {exc}; ignoring the incomplete last frame", stacklevel=4)
            return None
        if got is None:
            return None
        h, offset, first = got
        _check_header(p, h, k, first)
        n = h["natoms"]
        start = p.line + 1
        h.setdefault("units", p.units)
        fast = _parse_in_place(p.s, n, len(h["columns"]))
        if fast is not None:
            table, sample = fast
            p.line += n
            return self._snapshot(p, h, sample, k, start, table=table)
        raw, found = p.s.read_lines(n)
        p.line += found
        if found < n:
            warnings.warn(f"{self.path}: frame {k} is truncated ({found} of {n} atom lines); "
                          "ignoring the incomplete last frame", stacklevel=4)
            return None
        h.setdefault("units", p.units)
        if n and not raw.endswith(b"\n"):  # the file ends inside the last atom line: truncated or not?
            try:
                return self._snapshot(p, h, raw, k, start)
            except InputError:
                warnings.warn(f"{self.path}: frame {k} is truncated (its last atom line is incomplete); "
                              "ignoring the incomplete last frame", stacklevel=4)
                return None
        return self._snapshot(p, h, raw, k, start)

    def _columns(self, p, h, k):
        cols = apply_mapping(h["columns"], self.columns, self.path, k, h["columns_line"])
        try:
            names, pos_set = needed_columns(cols, need_velocity=self.need_velocity)
        except ValueError as exc:
            raise p.err(str(exc), k, h["columns_line"]) from None
        return cols, names, pos_set

    def _snapshot(self, p, h, raw, k, start, table=None):
        """Snapshot from the atom lines ``raw`` (or, when ``table`` is parsed already, their first lines)."""
        cols, names, pos_set = self._columns(p, h, k)
        index = {c: i for i, c in enumerate(cols)}
        use = [index[c] for c in names]
        if table is None:
            data, where = _parse_block(p, raw, len(cols), use, k, start, h["natoms"])
        else:
            data, where = table, use
        col = {c: data[:, j] for j, c in zip(where, names)}
        if not np.isfinite(data).all():
            _check_finite(p, col, k, start)
        n = len(data)
        style = h.get("units") or self.units
        try:
            u = get_units(style, lj_scales=self.lj_scales)
        except NeqdiagError as exc:
            raise p.err(str(exc), k, start - 1) from None
        box, tilt, periodic = h["box"], h["tilt"], h["periodic"]
        pos = _columns3(data, [where[names.index(c)] for c in pos_set])
        if pos_set[0].startswith("xs"):
            lat = np.array([[box[0, 1] - box[0, 0], 0, 0], [tilt[0], box[1, 1] - box[1, 0], 0],
                            [tilt[1], tilt[2], box[2, 1] - box[2, 0]]])
            pos = box[:, 0] + pos @ lat
        vel = (_columns3(data, [where[names.index(c)] for c in VELOCITY]) if all(c in col for c in VELOCITY)
               else np.zeros((n, 3)))
        attrs = {"boundary": " ".join(h["boundary"]), "columns": " ".join(h["columns"])}
        if np.any(tilt):
            pos, vel = self._unshear(pos, vel, h, k, pos_set, attrs)
        ids = col["id"].astype(np.int64) if "id" in col else None
        if ids is not None:
            _check_unique(p, ids, k, start)
        try:
            diam, mass = diameters_and_masses(col, n, diameter=self.diameter, type_diameter=self.type_diameter,
                                              type_density=self.type_density)
        except ValueError as exc:
            raise p.err(f"{exc}; the file has: {' '.join(h['columns'])}", k, h["columns_line"]) from None
        pos = _check_inside(p, pos, box, periodic, k, start, diam)
        omegas = None
        if all(c in col for c in ("omegax", "omegay", "omegaz")):
            omegas = np.column_stack([col[c] for c in ("omegax", "omegay", "omegaz")]) / u.time
        if all(c in col for c in VELOCITY):
            rows = _sample_rows(raw)
            fmts = [detect_digits(_column_sample(rows, index[c])) for c in VELOCITY]
            if all(f is not None for f in fmts):
                q = np.column_stack([velocity_quantum(col[c], f) for c, f in zip(VELOCITY, fmts)])
                attrs["velocity_quantum"] = q * u.velocity
                attrs["printed_precision"] = {c: _fmt_name(f) for c, f in zip(VELOCITY, fmts)}
        if "type" in col:
            attrs["types"] = col["type"].astype(np.int64)
        time = h["time"] * u.time if "time" in h else (
            h["timestep"] * self.dt if self.dt is not None else float("nan"))
        try:
            return Snapshot(
                positions=pos * u.length, velocities=vel * u.velocity, diameters=diam * u.length,
                box=box * u.length, periodic=periodic, time=time, timestep=h["timestep"],
                masses=None if mass is None else mass * u.mass, ids=ids, omegas=omegas,
                units=u.name, source=f"{self.path}, frame {k}", attrs=attrs,
            )
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path,
                             frame=k) from None

    def _unshear(self, pos, vel, h, k, pos_set, attrs):
        """Map a sheared box into its orthogonal cell; correct shifted velocities by the tilt rate."""
        rate = self._tilt_rate(h, k)
        try:
            pos2, vel2, shifted = orthogonal_cell(pos, vel, h["box"], h["tilt"], h["periodic"],
                                                  None if pos_set[0].endswith("u") else rate)
        except NeqdiagError as exc:
            raise InputError(str(exc), path=self.path, frame=k) from None
        u = get_units(h.get("units") or self.units, lj_scales=self.lj_scales)
        attrs["tilt"] = h["tilt"] * u.length
        if rate is not None:
            attrs["tilt_rate"] = np.asarray(rate) * u.velocity
        attrs["remapped_particles"] = shifted
        if shifted and rate is None and not pos_set[0].endswith("u"):
            warnings.warn(f"{self.path}, frame {k}: {shifted} particle(s) lie outside the sheared cell and were "
                          "shifted by a lattice vector without the velocity change of 'remap v', because the "
                          "tilt rate is unknown (dump with 'dump_modify time yes' or give dt)", stacklevel=5)
        return pos2, vel2

    def _tilt_rate(self, h, k):
        """d(xy, xz, yz)/dt from this frame and its neighbour (file units), or None."""
        def t_of(hh):
            if "time" in hh:
                return hh["time"]
            return hh["timestep"] * self.dt / get_units(hh.get("units") or self.units,
                                                        lj_scales=self.lj_scales).time if self.dt else None

        cur = (t_of(h), h["tilt"], h["box"])
        other = self._prev_tilt
        self._prev_tilt = cur
        if other is None:  # first frame read: use the next frame of the file
            frames, _ = scan_index(self.path, limit=k + 2)
            nxt = [f for f in frames if f.index == k + 1]
            if not nxt:
                return None
            hh = nxt[0].header
            other = (t_of(hh), hh["tilt"], hh["box"])
        if cur[0] is None or other[0] is None or cur[0] == other[0]:
            return None
        lengths = (cur[2][:, 1] - cur[2][:, 0])
        d = np.asarray(cur[1]) - np.asarray(other[1])
        period = np.array([lengths[0], lengths[0], lengths[1]])  # LAMMPS flips xy, xz by lx, yz by ly
        d = d - period * np.round(d / period)
        return d / (cur[0] - other[0])


def _columns3(table, idx):
    """Three columns as an (N, 3) array: one strided copy when they are adjacent in the file."""
    i = idx[0]
    if idx == [i, i + 1, i + 2]:
        return np.ascontiguousarray(table[:, i:i + 3])
    return table[:, idx]


def _fmt_name(fmt):
    kind, digits = fmt
    return f"%.{digits}g" if kind == "relative" else f"%.{digits}f"


def _sample_rows(raw):
    """The first atom lines, split into fields (to detect the printed precision)."""
    end = 0
    for _ in range(_SAMPLE_LINES):
        k = raw.find(b"\n", end)
        if k < 0:
            end = len(raw)
            break
        end = k + 1
    return [ln.split() for ln in raw[:end].split(b"\n")]


def _column_sample(rows, j):
    return [r[j] for r in rows if len(r) > j]


def _parse_in_place(stream, n, ncols):
    """Parse n atom lines straight from the stream's buffer with the C parser; None to fall back.

    The parser finds the line ends itself, so the lines are neither counted nor copied out
    first. Only a complete, well-formed block is consumed; anything else (a truncated or
    malformed block, non-numeric columns, no C parser) leaves the stream untouched for the
    line-by-line path, which reports what is wrong.
    """
    if not HAVE_FAST_PARSER or n == 0:
        return None
    first, _ = stream.peek_lines(1)
    line = bytes(first[: 4096])
    width = line.find(b"\n") + 1 or len(line)
    nbytes = int(width * n * 1.1) + 4096
    while True:
        view, at_end = stream.peek_lines(nbytes)
        try:
            table, used = parse_table(view, n, ncols)
            break
        except TableError as exc:
            if exc.reason == "the data end early" and not at_end:
                nbytes = int(nbytes * 1.5)
                continue
            return None
    if used and view[used - 1] != 10 and not at_end:
        return None
    sample = bytes(view[: min(used, 200 * width)])
    stream.skip_bytes(used)
    return table, sample


def _parse_fast(raw, n, ncols, use):
    """Parse with the C block parser (:mod:`neqdiag.io._parse`); None if it is not built or declines.

    It converts every number exactly as Python's ``float`` does; on any malformed line it
    declines, and the numpy path then names the line. Non-numeric columns (element names)
    also make it decline, since it converts every column.
    """
    if not HAVE_FAST_PARSER:
        return None
    try:
        return parse_table(raw, n, ncols)[0]
    except TableError:
        return None


def _parse_block(p, raw, ncols, use, k, start, n=None):
    """Parse the atom lines in one call; on failure find the offending line.

    Returns the table and, for each of ``use``, its column in the table (no copy of the
    columns: the C path keeps every file column, the numpy path only those used).
    """
    if not raw or raw.isspace():  # a frame with no atoms (before insertion starts, after all left)
        return np.empty((0, len(use))), list(range(len(use)))
    nl = raw.find(b"\n")
    width = len(raw[:nl].split()) if nl >= 0 else len(raw.split())
    if width == ncols and n is not None:
        data = _parse_fast(raw, n, ncols, use)
        if data is not None:
            return data, use
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(io.BytesIO(raw), dtype=np.float64, comments=None, quotechar=None,
                              usecols=use, ndmin=2)
        if width == ncols:
            return data, list(range(len(use)))
    except ValueError:
        pass
    for j, ln in enumerate(raw.split(b"\n")):
        if not ln.strip() and j == raw.count(b"\n"):
            continue
        text = p.text(ln, k) if ln else ""
        parts = text.split()
        if len(parts) != ncols:
            raise p.err(f"expected {ncols} columns, found {len(parts)}", k, start + j)
        for i in use:
            try:
                float(parts[i])
            except ValueError:
                raise p.err(f"non-numeric value {parts[i][:30]!r} in column {i + 1}", k, start + j) from None
    raise p.err("atom lines do not parse", k, start)


def _check_finite(p, col, k, start):
    for name, v in col.items():
        bad = ~np.isfinite(v)
        if np.any(bad):
            j = int(np.argmax(bad))
            raise p.err(f"non-finite value {float(v[j])} in column {name}", k, start + j)


def _check_unique(p, ids, k, start):
    if len(ids) and 0 <= ids.min() and ids.max() < 8 * len(ids):  # O(N) when ids are compact
        if np.bincount(ids).max(initial=0) <= 1:
            return
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if len(dup):
        j = int(order[dup[0] + 1])
        first = int(order[dup[0]])
        raise p.err(f"duplicated particle id {int(ids[j])} (also on line {start + first})", k, start + j)


def _check_inside(p, pos, box, periodic, k, start, d):
    """Refuse particles outside a non-periodic box; clip those within one diameter (skin drift).

    Between neighbour-list rebuilds LAMMPS does not re-wrap or re-shrink, so
    a centre may lie up to about half the skin outside an 'ff'/'ss' box;
    anything beyond one particle diameter is a broken file.
    """
    for a in range(3):
        if periodic[a]:
            continue
        lo, hi = box[a]
        tol = max(1e-6 * max(hi - lo, abs(lo), abs(hi)), float(np.max(d, initial=0.0)))
        out = (pos[:, a] < lo - tol) | (pos[:, a] > hi + tol)
        if np.any(out):
            j = int(np.argmax(out))
            raise p.err(f"particle outside the non-periodic box: {'xyz'[a]} = {pos[j, a]:.6g} not in "
                        f"[{lo:.6g}, {hi:.6g}] ({int(out.sum())} such particle(s))", k, start + j)
        if np.any((pos[:, a] < lo) | (pos[:, a] > hi)):
            pos = pos.copy()
            pos[:, a] = np.clip(pos[:, a], lo, hi)
    return pos


def write_lammps_dump(path, snapshots, *, units="si", precision=9):
    """Write snapshots as a LAMMPS ``dump custom`` text file.

    Columns ``id type x y z vx vy vz radius``; values converted from SI to
    the unit style ``units`` and printed with ``precision`` significant
    digits (17 round-trips float64 exactly). ``snapshots`` may be any
    iterable (written as it streams). The file is written to a temporary
    name and renamed when complete, so a failed write leaves no partial
    dump. Returns the number of frames written.
    """
    from .._atomic import atomic_path

    u = get_units(units)
    if isinstance(snapshots, Snapshot):
        snapshots = [snapshots]
    fmt = f"%.{int(precision)}g"
    k = -1
    with atomic_path(path) as tmp, open(tmp, "w", encoding="ascii") as fh:
        for k, s in enumerate(snapshots):
            flags = " ".join("pp" if p else "ff" for p in s.periodic)
            ids = s.ids if s.ids is not None else np.arange(1, s.n_particles + 1)
            types = s.attrs.get("types", np.ones(s.n_particles, dtype=np.int64))
            if k == 0:
                fh.write(f"ITEM: UNITS\n{u.name}\n")
            if np.isfinite(s.time):
                fh.write(f"ITEM: TIME\n{float(s.time / u.time):.17g}\n")
            fh.write(f"ITEM: TIMESTEP\n{s.timestep if s.timestep >= 0 else k}\n")
            fh.write(f"ITEM: NUMBER OF ATOMS\n{s.n_particles}\nITEM: BOX BOUNDS {flags}\n")
            for lo, hi in s.box / u.length:
                fh.write(f"{float(lo):.17g} {float(hi):.17g}\n")
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            table = np.column_stack([
                ids, types, s.positions / u.length,
                s.velocities / u.velocity, 0.5 * s.diameters / u.length,
            ])
            np.savetxt(fh, table, fmt=["%d", "%d"] + [fmt] * 7)
    return len(snapshots) if isinstance(snapshots, list) else k + 1
