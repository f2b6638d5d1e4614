"""LAMMPS / LIGGGHTS text dumps (``dump custom`` and ``dump atom``).

Frames are read one at a time. Columns are found by name from the
``ITEM: ATOMS`` line, in any order, extra columns ignored. Positions may be
unscaled (``x``), scaled (``xs``), unwrapped (``xu``) or scaled unwrapped
(``xsu``); unwrapped positions are wrapped back into periodic boxes by the
binning. The particle count may change between frames. Values are converted
to SI with the unit style given by the caller or by an ``ITEM: UNITS`` item.
"""

import bz2
import gzip
import io
import itertools
import lzma
import warnings

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import Snapshot
from ..units import get_units
from . import register

__all__ = ["LammpsDumpReader", "open_text"]

_POSITION_SETS = (("x", "y", "z"), ("xs", "ys", "zs"), ("xu", "yu", "zu"), ("xsu", "ysu", "zsu"))


def open_text(path):
    """Open a possibly compressed text file for reading, by its magic bytes."""
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic[:2] == b"\x1f\x8b":
        raw = gzip.open(path, "rb")
    elif magic[:3] == b"BZh":
        raw = bz2.open(path, "rb")
    elif magic[:6] == b"\xfd7zXZ\x00":
        raw = lzma.open(path, "rb")
    elif magic[:4] == b"\x28\xb5\x2f\xfd":
        try:
            import zstandard
        except ImportError:
            raise NeqdiagError(f"{path}: zstd-compressed; install the 'zstandard' package to read it") from None
        raw = zstandard.ZstdDecompressor().stream_reader(open(path, "rb"), closefd=True)
    else:
        raw = open(path, "rb")
    return io.TextIOWrapper(io.BufferedReader(raw) if not hasattr(raw, "peek") else raw,
                            encoding="ascii", errors="strict", newline=None)


@register
class LammpsDumpReader:
    """Stream frames of a LAMMPS/LIGGGHTS text dump as SI snapshots.

    Parameters
    ----------
    path : str
        Dump file, plain or compressed (.gz, .bz2, .xz, .zst).
    units : str, default 'si'
        LAMMPS unit style of the values; an ``ITEM: UNITS`` item in the file
        overrides it.
    diameter : float, optional
        Diameter for every particle [in the dump's length unit], for dumps
        without a ``radius`` or ``diameter`` column.
    lj_scales : tuple, optional
        (length, mass, time) in SI for ``lj`` units.
    """

    format = "lammps"
    extensions = (".dump", ".lammpstrj", ".liggghts", ".lammps")

    def __init__(self, path, *, units="si", diameter=None, lj_scales=None):
        self.path = str(path)
        self.units = units
        self.diameter = diameter
        self.lj_scales = lj_scales
        self._fh = None
        self._line = 0

    @staticmethod
    def guess_can_open(path):
        try:
            with open_text(path) as fh:
                head = fh.read(200)
        except (OSError, UnicodeDecodeError, EOFError, NeqdiagError, ValueError):
            return False
        return head.lstrip().startswith("ITEM: TIMESTEP")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _err(self, message, frame=None, line=None):
        return InputError(message, path=self.path, frame=frame, line=line if line is not None else self._line)

    def _readline(self):
        line = self._fh.readline()
        if line:
            self._line += 1
        return line

    def __iter__(self):
        try:
            self._fh = open_text(self.path)
            frame = 0
            while True:
                try:
                    snap = self._read_frame(frame)
                except UnicodeDecodeError:
                    raise self._err("not a text dump (binary or non-ASCII content)", frame) from None
                if snap is None:
                    return
                yield snap
                frame += 1
        finally:
            self.close()

    def _read_header(self, frame):
        """Header items up to ITEM: ATOMS; None at a clean end of file."""
        header = {}
        while True:
            line = self._readline()
            if not line:
                if header:
                    raise _Truncated(f"file ends inside the header of frame {frame}")
                return None
            s = line.strip()
            if not s:
                continue
            if not s.startswith("ITEM:"):
                raise self._err(f"expected an 'ITEM:' line, found {s[:60]!r}", frame)
            item = s[5:].strip()
            if item.startswith("ATOMS"):
                header["columns"] = item.split()[1:]
                return header
            if item.startswith("BOX BOUNDS"):
                words = item.split()[2:]
                if "abc" in words or "origin" in words:
                    raise self._err("general triclinic 'abc origin' boxes are not supported", frame)
                if {"xy", "xz", "yz"} & set(words):
                    raise self._err("triclinic boxes (BOX BOUNDS xy xz yz) are not supported yet", frame)
                rows = []
                for _ in range(3):
                    ln = self._readline()
                    if not ln:
                        raise _Truncated(f"file ends inside BOX BOUNDS of frame {frame}")
                    rows.append(self._floats(ln, 2, frame, "box bounds"))
                flags = [w for w in words if w not in ("xy", "xz", "yz")]
                header["box"] = np.array(rows)
                header["periodic"] = tuple(f.startswith("pp") for f in flags) if len(flags) == 3 else (True,) * 3
                continue
            value = self._readline()
            if not value:
                raise _Truncated(f"file ends after 'ITEM: {item}' in frame {frame}")
            v = value.strip()
            if item == "TIMESTEP":
                header["timestep"] = self._int(v, frame, "timestep")
            elif item == "NUMBER OF ATOMS":
                header["natoms"] = self._int(v, frame, "number of atoms")
                if header["natoms"] < 0:
                    raise self._err(f"negative NUMBER OF ATOMS {v}", frame)
            elif item == "UNITS":
                header["units"] = v
            elif item == "TIME":
                header["time"] = self._float(v, frame, "time")
            else:
                header.setdefault("other", {})[item] = v

    def _int(self, s, frame, what):
        try:
            return int(s.split()[0])
        except (ValueError, IndexError):
            raise self._err(f"expected an integer {what}, found {s[:60]!r}", frame) from None

    def _float(self, s, frame, what):
        try:
            return float(s.split()[0])
        except (ValueError, IndexError):
            raise self._err(f"expected a number for {what}, found {s[:60]!r}", frame) from None

    def _floats(self, line, n, frame, what):
        parts = line.split()
        try:
            vals = [float(p) for p in parts[:n]]
        except ValueError:
            vals = []
        if len(vals) != n:
            raise self._err(f"expected {n} numbers for {what}, found {line.strip()[:60]!r}", frame)
        return vals

    def _read_frame(self, frame):
        start_line = self._line + 1
        try:
            header = self._read_header(frame)
        except _Truncated as exc:
            warnings.warn(f"{self.path}: {exc}; ignoring the incomplete last frame", stacklevel=3)
            return None
        if header is None:
            return None
        for key, item in (("timestep", "TIMESTEP"), ("natoms", "NUMBER OF ATOMS"), ("box", "BOX BOUNDS")):
            if key not in header:
                raise self._err(f"header lacks 'ITEM: {item}' (frame header from line {start_line})", frame)
        cols = header["columns"]
        natoms = header["natoms"]
        first = self._line + 1
        lines = list(itertools.islice(self._fh, natoms))
        self._line += len(lines)
        if len(lines) < natoms:
            warnings.warn(
                f"{self.path}: frame {frame} is truncated ({len(lines)} of {natoms} atom lines); "
                "ignoring the incomplete last frame",
                stacklevel=3,
            )
            return None
        if not lines:
            raise self._err("frame has zero atoms", frame)
        data = self._parse_atoms(lines, len(cols), frame, first)
        return self._snapshot(header, cols, data, frame)

    def _parse_atoms(self, lines, ncols, frame, first):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data = np.loadtxt(lines, dtype=np.float64, ndmin=2)
        except ValueError:
            data = None
        if data is None or data.shape[1] != ncols:
            for k, ln in enumerate(lines):
                parts = ln.split()
                if len(parts) != ncols:
                    raise self._err(f"expected {ncols} columns, found {len(parts)}", frame, first + k)
                try:
                    [float(p) for p in parts]
                except ValueError:
                    raise self._err(f"non-numeric value in {ln.strip()[:60]!r}", frame, first + k) from None
            raise self._err("atom lines do not parse", frame, first)
        return data

    def _snapshot(self, header, cols, data, frame):
        index = {c: i for i, c in enumerate(cols)}
        where = f"{self.path}, frame {frame}"
        pos_set = next((s for s in _POSITION_SETS if all(c in index for c in s)), None)
        if pos_set is None:
            raise self._err(f"no position columns (x y z, xs ys zs, xu yu zu or xsu ysu zsu); "
                            f"the file has: {' '.join(cols)}", frame)
        missing = [c for c in ("vx", "vy", "vz") if c not in index]
        if missing:
            raise self._err(f"missing velocity column(s) {' '.join(missing)}; the file has: {' '.join(cols)}", frame)
        style = header.get("units", self.units)
        u = get_units(style, lj_scales=self.lj_scales)
        box = header["box"]
        pos = data[:, [index[c] for c in pos_set]]
        if pos_set[0].startswith("xs"):
            pos = box[:, 0] + pos * (box[:, 1] - box[:, 0])
        if "radius" in index:
            diam = 2.0 * data[:, index["radius"]]
        elif "diameter" in index:
            diam = data[:, index["diameter"]]
        elif self.diameter is not None:
            diam = np.full(len(data), float(self.diameter))
        else:
            raise self._err(f"no 'radius' or 'diameter' column and no diameter given; "
                            f"the file has: {' '.join(cols)}", frame)
        mass = data[:, index["mass"]] * u.mass if "mass" in index else None
        ids = data[:, index["id"]].astype(np.int64) if "id" in index else None
        omegas = None
        if all(c in index for c in ("omegax", "omegay", "omegaz")):
            omegas = data[:, [index[c] for c in ("omegax", "omegay", "omegaz")]] / u.time
        time = header.get("time", float("nan")) * u.time
        try:
            return Snapshot(
                positions=pos * u.length,
                velocities=data[:, [index[c] for c in ("vx", "vy", "vz")]] * u.velocity,
                diameters=diam * u.length,
                box=box * u.length,
                periodic=header["periodic"],
                time=time,
                timestep=header["timestep"],
                masses=mass,
                ids=ids,
                omegas=omegas,
                units=u.name,
                source=where,
            )
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {where}", ""), path=self.path, frame=frame) from None


class _Truncated(Exception):
    """The file ends inside a frame."""


def write_lammps_dump(path, snapshots, *, units="si", precision=9):
    """Write snapshots as a LAMMPS ``dump custom`` text file.

    Columns ``id type x y z vx vy vz radius``; values converted from SI to
    the unit style ``units`` and printed with ``precision`` significant
    digits. The file is written to a temporary name and renamed when
    complete, so a failed write leaves no partial dump.
    """
    from .._atomic import atomic_path

    u = get_units(units)
    if isinstance(snapshots, Snapshot):
        snapshots = [snapshots]
    fmt = f"%.{int(precision)}g"
    with atomic_path(path) as tmp, open(tmp, "w", encoding="ascii") as fh:
        for k, s in enumerate(snapshots):
            flags = " ".join("pp" if p else "ff" for p in s.periodic)
            ids = s.ids if s.ids is not None else np.arange(1, s.n_particles + 1)
            fh.write(f"ITEM: TIMESTEP\n{s.timestep if s.timestep >= 0 else k}\n")
            if np.isfinite(s.time):
                fh.write(f"ITEM: TIME\n{float(s.time / u.time):.17g}\n")
            fh.write(f"ITEM: NUMBER OF ATOMS\n{s.n_particles}\nITEM: BOX BOUNDS {flags}\n")
            for lo, hi in s.box / u.length:
                fh.write(f"{float(lo):.17g} {float(hi):.17g}\n")
            fh.write("ITEM: ATOMS id type x y z vx vy vz radius\n")
            table = np.column_stack([
                ids, np.ones(s.n_particles), s.positions / u.length,
                s.velocities / u.velocity, 0.5 * s.diameters / u.length,
            ])
            np.savetxt(fh, table, fmt=["%d", "%d"] + [fmt] * 7)
