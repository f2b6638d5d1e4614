"""LAMMPS / LIGGGHTS text dumps (``dump custom``, ``dump atom``), plain or compressed.

Frames stream one at a time. A frame is a run of ``ITEM:`` header items
(``UNITS`` and ``TIME`` before ``TIMESTEP`` as LAMMPS writes them,
``NUMBER OF ATOMS``, ``BOX BOUNDS`` with boundary flags and optional tilts,
any other one-line item) ending with ``ITEM: ATOMS`` and its column names,
then one line per atom. The atom block is parsed in place by the C parser
(in the memory map of a plain file, in the decompressed buffer of a
compressed one), which writes only the columns neqdiag uses, straight into
the arrays of the Snapshot, and checks integers, finiteness and the printed
velocity precision as it goes; extra columns (even non-numeric ones) are
skipped. Without the C parser, or for a block it declines, numpy parses the
block and a line-by-line pass names the offending line. A frame index of byte
offsets (:func:`scan_index`) lets frame and time selections skip frames
without parsing their atom lines.

Conversions done here, so that the Snapshot is SI and orthogonal:
scaled positions to box units, unit style to SI (``ITEM: UNITS`` overrides
the caller's guess), triclinic bounding boxes and general ``abc origin`` boxes
in LAMMPS's restricted orientation to the true box and particles into its
orthogonal cell (:mod:`neqdiag.io.box`), and the printed precision
of the velocities to a per-particle quantum (:mod:`neqdiag.io.precision`).
"""

import re
import warnings

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import NO_VELOCITIES, Snapshot
from ..units import get_units
from . import register
from ._stream import ByteStream, head_bytes, open_binary
from .box import boundary_flags, orthogonal_cell
from .columns import (VELOCITY, apply_mapping, diameters_and_masses, global_species, listing, needed_columns,
                      per_species, species_codes)
from .lammps_block import (DEFAULT_SKIN, _check_finite, _check_inside, _check_integers, _check_positive, _check_unique,
                           _columns3, _parse_block, _parse_in_place, column_tokens)
from .lammps_index import (_BOM, _CUT, FrameInfo, _check_header, _no_frame, _Parser, _quote, _Truncated,
                            check_unchanged, iter_index, scan_index, short_block)
from .precision import detect_digits, fixed_quantum, format_name, velocity_quantum

__all__ = ["LammpsDumpReader", "FrameInfo", "scan_index", "write_lammps_dump", "open_text"]


def open_text(path):
    """Open a possibly compressed text file for reading as ASCII text (by its magic bytes)."""
    import io

    raw = open_binary(path)
    return io.TextIOWrapper(raw if hasattr(raw, "peek") else io.BufferedReader(raw), encoding="ascii",
                            errors="strict", newline=None)


def neighbour_paths_of(inner):
    """A ``neighbour_paths`` property that hands the files to a reader's inner :class:`LammpsDumpReader`
    (attribute ``inner``), whose frame-to-Snapshot code the binary and yaml readers use."""
    return property(lambda self: getattr(self, inner).neighbour_paths,
                    lambda self, paths: setattr(getattr(self, inner), "neighbour_paths", paths),
                    doc="The run's files before and after this one (see LammpsDumpReader.neighbour_paths).")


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
        if dt is not None and not (dt > 0 and np.isfinite(dt)):
            raise NeqdiagError(f"dt must be a time step > 0 [s], got {dt}")
        self.dt = dt
        self.need_velocity = need_velocity
        get_units(units, lj_scales=lj_scales)  # refuse a bad style before reading
        self._prev_tilt = None
        self._species = {}  # type name (a typelabel or element column) -> code, in order of first appearance
        self._index = None
        # the files before and after this one in a run dumped one file per step (set by iter_frames and the
        # parallel tasks): a sheared frame's tilt rate takes its neighbour frame from them
        self.neighbour_paths = (None, None)
        self._neighbours = {}

    @staticmethod
    def guess_can_open(path):
        head = head_bytes(path, 400)
        if head is None:
            return False
        if head.startswith(_BOM):  # a UTF-8 byte-order mark, as some Windows editors write
            head = head[len(_BOM):]
        return head.lstrip().startswith(b"ITEM:")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def index(self):
        """Frame index (list of :class:`FrameInfo`); warns about a truncated last frame."""
        if self._index is None:
            self._index = list(self.iter_index())
        return self._index

    def iter_index(self):
        """The frame index as the scan goes (each :class:`FrameInfo` as soon as its frame is passed),
        for work that can start on the first frames; warns about a truncated last frame at the end."""
        if self._index is not None:
            yield from self._index
            return
        status, frames = {}, []
        for info in iter_index(self.path, status=status):
            frames.append(info)
            yield info
        if status["truncated"]:
            warnings.warn(f"{self.path}: {status['truncated']}; ignoring the incomplete last frame", stacklevel=2)
        self._index = frames

    def first_timestep(self):
        """Timestep of the first frame (reads one header only)."""
        frames, truncated = scan_index(self.path, limit=1)
        if not frames:
            raise InputError(f"{truncated}: the file holds no complete frame" if truncated else
                             "empty file: no frame found", path=self.path)
        return frames[0].timestep

    def time_of(self, info):
        """Time of an indexed frame [s]; NaN if the dump has no time and no ``dt`` was given."""
        try:
            u = get_units(info.header.get("units") or self.units, lj_scales=self.lj_scales)
        except NeqdiagError as exc:
            raise InputError(str(exc), path=self.path, frame=info.index, line=info.header.get("units_line")) from None
        if np.isfinite(info.time):
            return self._file_time(info.time * u.time, info.timestep, info.index)
        return info.timestep * self.dt if self.dt is not None else float("nan")

    def _file_time(self, t, step, k):
        """A frame's own time ``t`` [s]; a ``dt`` that contradicts it is said once (it was ignored silently)."""
        if self.dt is not None and not getattr(self, "_dt_told", False) and step \
                and not np.isclose(t, step * self.dt, rtol=1e-6, atol=0):
            self._dt_told = True
            # no frame in the text: with --workers each task's reader says it, and the same text is shown once
            warnings.warn(f"{self.path}: --dt {self.dt:g} s is not used for the times: the file gives them "
                          f"(ITEM: TIME, {t / step:g} s a step)", stacklevel=5)
        return t

    def __iter__(self):
        return self.read()

    def read(self, frames=None):
        """Yield snapshots: every frame, or the indexed ``frames`` (FrameInfo, in file order).

        Before each frame the file is checked to be the one opened (and indexed), not replaced or
        shrunk since (:func:`~neqdiag.io.lammps_index.check_unchanged`): such a file is an error
        naming the frame, not a truncated dump analysed in part. A file that grows (a run still
        appending) is read as far as its complete frames go.
        """
        self._prev_tilt, self._cut_warned, self._drift_said = None, False, False
        with ByteStream(self.path) as s:
            p = _Parser(self.path, s)
            if frames is not None:
                for info in frames:
                    check_unchanged(s, info.index, info=info)
                    s.seek(info.offset)
                    p.line = info.line - 1
                    p.units, p.units_line = info.header.get("units"), info.header.get("units_line")
                    p._pending = None
                    held = [self._frame(p, info.index, info)]
                    if held[0] is None:
                        return
                    yield held.pop()  # not held here while the caller uses it (see below)
                return
            k = 0
            while True:
                info = self._indexed(k)
                check_unchanged(s, k, info=info)
                held = [self._frame(p, k, info)]
                if held[0] is None:
                    if k == 0:
                        raise InputError(_no_frame("file ends before its first frame", s) if s.cut_short else
                                         "empty file: no frame found", path=self.path)
                    if s.cut_short and not self._cut_warned:
                        check_unchanged(s, k, "the compressed stream ends early", info)
                        self._warn_cut(k)
                    return
                # handed over, not kept: a local name would hold the frame while this generator waits
                # for the next request, i.e. through all of the caller's work on it (~10 MB per 100k
                # particles alive after the caller has dropped it, for as long as it analyses the cells)
                yield held.pop()
                k += 1

    def _indexed(self, k):
        """The index's entry of frame k where this reader has built its index, else None."""
        return self._index[k] if self._index is not None and k < len(self._index) else None

    def _unterminated(self, k, line):
        """A last atom line that reads but has no line end: LAMMPS ends every line, so the run may have
        stopped inside its last number (1.23 of 1.2345): said, the frame read as it is."""
        warnings.warn(f"{self.path}: frame {k}'s last atom line (line {line}) has no line end: the file may be cut "
                      "inside its last value (a run killed while writing); read as it is", stacklevel=5)

    def _warn_cut(self, k):
        warnings.warn(f"{self.path}: the compressed stream ends early (file cut short) after frame {k - 1}; "
                      "analysing the frames before the cut", stacklevel=4)

    def _truncated(self, p, k, why, info=None):
        """A frame cut off by the end of the file: the end of the dump, or an error if it is the first; an
        error naming the frame where the file changed while read, or the index (``info``) found it complete."""
        check_unchanged(p.s, k, why, info)
        if k == 0:
            raise InputError(_no_frame(why, p.s), path=self.path)
        self._cut_warned = True
        cut = _CUT if p.s.cut_short else ""
        warnings.warn(f"{self.path}: {why}{cut}; ignoring the incomplete last frame", stacklevel=5)
        return None

    def _frame(self, p, k, info):
        try:
            got = p.header(k)
        except _Truncated as exc:
            return self._truncated(p, k, str(exc), info)
        if got is None:  # the end of the file, between frames: one the index found is not there now
            check_unchanged(p.s, k, f"the file ends before frame {k}" if info is not None else None, info)
            return None
        h, offset, first = got
        _check_header(p, h, k, first)
        n = h["natoms"]
        start = p.line + 1
        h.setdefault("units", p.units)
        h.setdefault("units_line", p.units_line)
        room = p.s.max_lines(len(h["columns"]))
        if room is not None and n > room:  # NUMBER OF ATOMS beyond what the rest of the file can hold
            at = p.s.tell()
            found = p.s.skip_lines(n)
            if found < n:
                return self._truncated(p, k, short_block(k, found, n), info)
            # the lines are there: the file grew meanwhile (a run still writing it), or its last line is cut
            # short (then its own reading below says whether it is complete): read the block
            p.s.seek(at)
        fast = _parse_in_place(p.s, n, len(h["columns"]), self._plan(p, h, k), labels=self._label(h))
        if fast is not None:
            p.line += n
            if not p.s.ends_unterminated():
                return self._snapshot(p, h, None, k, start, block=fast)
            return self._last_frame(p, h, None, k, start, n, fast, info)
        raw, found = p.s.read_lines(n)
        p.line += found
        if found < n:
            return self._truncated(p, k, short_block(k, found, n), info)
        if n and not raw.endswith(b"\n"):  # the file ends inside the last atom line: truncated or not?
            return self._last_frame(p, h, raw, k, start, n, None, info)
        return self._snapshot(p, h, raw, k, start)

    def _last_frame(self, p, h, raw, k, start, n, block, info=None):
        """A frame whose last atom line has no line end: LAMMPS ends every line, so the file was cut inside
        it. An error on that line (a radius '0.0' of '0.0004') makes the frame the truncated one; an error
        elsewhere in the frame is the file's own, raised as such; a frame that reads is said and kept."""
        try:
            snap = self._snapshot(p, h, raw, k, start, block=block)
        except InputError as exc:
            if exc.line not in (None, start + n - 1):
                raise
            return self._truncated(p, k, short_block(k, n, n), info)
        self._unterminated(k, start + n - 1)
        return snap

    def _columns(self, p, h, k):
        cols = h["columns"]
        mapping = self.columns
        if mapping and mapping.get("type") in _LABEL_COLUMNS:  # names: read by _label, not as numbers
            mapping = {c: f for c, f in mapping.items() if c != "type"}
        try:  # their messages list the file's columns (renamed or not), shortened (columns.listing)
            cols = apply_mapping(cols, mapping)
            names, pos_set = needed_columns(cols, need_velocity=self.need_velocity)
        except (InputError, ValueError) as exc:
            raise p.err(str(exc), k, h["columns_line"]) from None
        return cols, names, pos_set

    def _drifted(self, k, h, axis, count, distance, diameter):
        """Say once a read that centres farther than a diameter outside a non-periodic face were moved onto it
        (:func:`~neqdiag.io.lammps_block._check_inside`)."""
        if getattr(self, "_drift_said", False):
            return
        self._drift_said = True
        flags = h["boundary"][axis] if len(h.get("boundary") or ()) == 3 else ""
        why = ("LAMMPS deletes atoms past a fixed face only at its next neighbour-list rebuild" if "f" in flags and
               not set(flags) & set("sm") else "LAMMPS re-shrinks a shrink-wrapped box only at neighbour-list "
               "rebuilds" if set(flags) & set("sm") else "LAMMPS moves no atom back between neighbour-list rebuilds")
        metres = distance * get_units(h.get("units") or self.units, lj_scales=self.lj_scales).length
        warnings.warn(f"{self.path}, frame {k}: {count} particle(s) up to {metres:.3g} m ("
                      f"{distance / diameter:.2g} diameters) outside the non-periodic {'xyz'[axis]} face"
                      f"{' (' + flags + ')' if flags else ''} were moved onto it: {why}, and a centre drifts up to "
                      "half the neighbour skin out before one (later frames are not reported)", stacklevel=5)

    def _label(self, h):
        """The index of the column whose type names (LAMMPS's ``typelabel``, ``element``) give the particle
        types, or None: that named by ``--columns type=...``, else one of them where the dump has no numeric
        ``type`` column, or where per-type values are given by name."""
        cols = h["columns"]
        given = (self.columns or {}).get("type")
        if given in _LABEL_COLUMNS and given in cols:
            return cols.index(given)
        if given is not None:
            return None
        by_name = any(not isinstance(t, (int, np.integer)) for opt in (self.type_diameter, self.type_density)
                      for t in (opt or {}))
        if "type" in cols and not by_name:
            return None
        return next((cols.index(c) for c in _LABEL_COLUMNS if c in cols), None)

    def _plan(self, p, h, k):
        """(file columns, names to parse, position set) for the in-place parse; None if the columns
        are wrong (the line-by-line path then reports it, after what it checks first)."""
        try:
            return self._columns(p, h, k)
        except InputError:
            return None

    def _snapshot(self, p, h, raw, k, start, block=None):
        """Snapshot from the atom lines ``raw``, or from the ``block`` parsed in place."""
        cols, names, pos_set = self._columns(p, h, k)
        index = {c: i for i, c in enumerate(cols)}
        if block is None:
            use = [index[c] for c in names]
            data, where = _parse_block(p, raw, len(cols), use, k, start, h["natoms"])
            col = {c: data[:, j] for j, c in zip(where, names)}
            finite = np.isfinite(data).all()
            n = len(data)
            pos = _columns3(data, [where[names.index(c)] for c in pos_set])
            vel = (_columns3(data, [where[names.index(c)] for c in VELOCITY])
                   if all(c in col for c in VELOCITY) else None)
        else:
            col, n, pos, vel, finite = block.col, block.n, block.pos, block.vel, not block.nonfinite
        extremes = block.extremes if block is not None else None
        if not finite:
            _check_finite(p, col, k, start)
        style = h.get("units") or self.units
        try:
            u = get_units(style, lj_scales=self.lj_scales)
        except NeqdiagError as exc:  # a unit style from ITEM: UNITS: name its line, quote it short
            raise p.err(str(exc).replace(repr(style), _quote(style)), k, h.get("units_line") or start - 1) from None
        box, tilt, periodic = h["box"], h["tilt"], h["periodic"]
        if pos_set[0].startswith("xs"):
            pos = _unscaled(pos, box, tilt)
            extremes = None
        attrs = {"boundary": " ".join(h["boundary"]), "columns": " ".join(h["columns"])}
        if vel is None:
            vel = np.zeros((n, 3))
            attrs[NO_VELOCITIES] = True
        if np.any(tilt):
            pos, vel = self._unshear(pos, vel, h, k, pos_set, attrs)
            extremes = None
        self._prev_tilt = (k, h)  # for the next frame's tilt rate (also where this one has no tilt)
        _check_integers(p, col, k, start, None if block is None else block.bad)
        ints = block.ints if block is not None else {c: col[c].astype(np.int64) for c in ("id", "type") if c in col}
        ids = ints.get("id")
        if ids is not None:
            _check_unique(p, ids, k, start)
        opts = {"diameter": self.diameter, "type_diameter": self.type_diameter, "type_density": self.type_density}
        try:
            j = self._label(h)
            labels = None if j is None else block.labels if block is not None else \
                column_tokens(raw, j)
            if labels is not None:  # types by name: codes in order of first appearance, sizes and densities by name
                types, named = species_codes(labels, self._species)
                ints = {**ints, "type": types}
                col["type"] = types.astype(np.float64)
                if named:
                    attrs["species"] = dict(self._species)
                    opts = per_species(opts, self._species, types)
            diam, mass = diameters_and_masses(col, n, **opts)
        except ValueError as exc:
            raise p.err(f"{exc}; the file has: {listing(h['columns'])}", k, h["columns_line"]) from None
        _check_positive(p, col, k, start)
        pos = _check_inside(p, pos, box, periodic, k, start, diam, extremes, skin=DEFAULT_SKIN.get(style, 0.0),
                            note=lambda *drift: self._drifted(k, h, *drift))
        omegas = None
        if all(c in col for c in ("omegax", "omegay", "omegaz")):
            omegas = np.column_stack([col[c] for c in ("omegax", "omegay", "omegaz")]) / u.time
        if all(c in col for c in VELOCITY):
            if block is None:
                fmts = [detect_digits(column_tokens(raw, index[c])) for c in VELOCITY]
                q = (np.column_stack([velocity_quantum(col[c], f) for c, f in zip(VELOCITY, fmts)])
                     if all(f is not None for f in fmts) else None)
            else:
                fmts, q = block.fmts, block.quanta
                for j, f in enumerate(fmts or ()):
                    if f[0] == "fixed":  # its printed zeros (0 from the parser) are rounded values too
                        fixed_quantum(col[VELOCITY[j]], f[1], out=q[:, j])
            if q is not None:
                attrs["velocity_quantum"] = _scaled(q, u.velocity)
                attrs["printed_precision"] = {c: format_name(f) for c, f in zip(VELOCITY, fmts)}
        if "type" in col:
            attrs["types"] = ints["type"]
        time = self._file_time(h["time"] * u.time, h["timestep"], k) if "time" in h else (
            h["timestep"] * self.dt if self.dt is not None else float("nan"))
        try:
            return Snapshot(
                positions=_scaled(pos, u.length), velocities=_scaled(vel, u.velocity),
                diameters=_scaled(diam, u.length), box=box * u.length, periodic=periodic, time=time,
                timestep=h["timestep"], masses=None if mass is None else _scaled(mass, u.mass), ids=ids, omegas=omegas,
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
                          "tilt rate is unknown (it needs a neighbouring frame, in this file or the run's files "
                          "before and after it, with a time: 'dump_modify time yes', or --dt)", stacklevel=5)
        return pos2, vel2

    def header_box(self, info):
        """The box of an indexed frame from its header alone (no atom line read), as the frame's snapshot
        has it: {'box': (3, 2) [m], 'tilt': xy xz yz [m], 'periodic', 'boundary': the three flags}.

        For the analysis grid of a shrink-wrapped box (one grid covering every frame's box) and for
        ``neqdiag info``. The binary and yaml readers share it (their index holds the same header items).
        """
        h = info.header
        try:
            length = get_units(h.get("units") or self.units, lj_scales=self.lj_scales).length
        except NeqdiagError as exc:  # 'units: lj' in the file without --lj-scales: where it says so
            raise InputError(str(exc), path=self.path, frame=info.index, line=h.get("units_line")) from None
        return {"box": np.asarray(h["box"], dtype=float) * length, "tilt": np.asarray(h["tilt"], dtype=float) * length,
                "periodic": tuple(h["periodic"]), "boundary": tuple(h["boundary"])}

    def _header_of(self, j):
        """The header items of frame j of this file (None if there is none), from the index where it is
        built, else from the headers only (a scan that skips the atom lines)."""
        if j < 0:
            return None
        frames = self._index if self._index is not None else scan_index(self.path, limit=j + 1)[0]
        return frames[j].header if j < len(frames) else None

    def _neighbour_header(self, side):
        """The previous file's last frame header (side 0) or the next file's first (side 1), or None."""
        path = self.neighbour_paths[side]
        if path is None:
            return None
        if side not in self._neighbours:
            try:
                with warnings.catch_warnings():  # that file's own reading says what is wrong with it
                    warnings.simplefilter("ignore")
                    self._neighbours[side] = self._edge_header(path, side)
            except (NeqdiagError, OSError):
                self._neighbours[side] = None
        return self._neighbours[side]

    @staticmethod
    def _edge_header(path, side):
        """The last (side 0) or first (side 1) frame header of another file of this format, or None."""
        frames, _ = scan_index(path, limit=None if side == 0 else 1)
        return frames[-1 if side == 0 else 0].header if frames else None

    def _tilt_rate(self, h, k):
        """d(xy, xz, yz)/dt (file units) of frame k from it and frame k - 1 (frame 0: with frame 1, or in a
        file of one frame with the neighbouring files' frames, see :attr:`neighbour_paths`), or None.

        Always that pair, wherever reading starts (the previous frame read, a --frames selection, a worker's
        task), so that serial and parallel runs give the same numbers to the last bit."""
        def t_of(hh):
            if "time" in hh:
                return hh["time"]
            return hh["timestep"] * self.dt / get_units(hh.get("units") or self.units,
                                                        lj_scales=self.lj_scales).time if self.dt else None

        cur = (t_of(h), h["tilt"], h["box"])
        prev = self._prev_tilt
        if prev is not None and prev[0] == k - 1:
            hh = prev[1]
        elif k > 0:
            hh = self._header_of(k - 1)
        else:  # frame 0: with frame 1; a file of one frame (one file per step) with the previous file's last
            # frame, else the next file's first (only then: another file may be large and compressed); a
            # neighbour at a step not before (after) this one is another run's
            hh = self._header_of(1)
            if hh is None:
                before = self._neighbour_header(0)
                if before is not None and before["timestep"] < h["timestep"]:
                    hh = before
                else:
                    after = self._neighbour_header(1)
                    hh = after if after is not None and after["timestep"] > h["timestep"] else None
        if hh is None:
            return None
        other = (t_of(hh), hh["tilt"], hh["box"])
        if cur[0] is None or other[0] is None or cur[0] == other[0]:
            return None
        lengths = (cur[2][:, 1] - cur[2][:, 0])
        d = np.asarray(cur[1]) - np.asarray(other[1])
        period = np.array([lengths[0], lengths[0], lengths[1]])  # LAMMPS flips xy, xz by lx, yz by ly
        d = d - period * np.round(d / period)
        return d / (cur[0] - other[0])


def _unscaled(s, box, tilt):
    """Box coordinates of the scaled positions ``s`` (xs ys zs) of a box ``box`` (lower corner, upper) with
    tilt factors xy xz yz, as LAMMPS's Domain::lamda2x adds them: x = lx xs + xy ys + xz zs + xlo,
    y = ly ys + yz zs + ylo, z = lz zs + zlo. Elementwise, not as a matrix product: BLAS would run it on a
    thread per core, threads that then spin on the cores the rest of the run needs."""
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = np.asarray(box, dtype=np.float64)
    xy, xz, yz = (float(t) for t in tilt)
    xs, ys, zs = s[:, 0], s[:, 1], s[:, 2]
    out = np.empty((len(s), 3))
    out[:, 0] = (xhi - xlo) * xs + xy * ys + xz * zs + xlo
    out[:, 1] = (yhi - ylo) * ys + yz * zs + ylo
    out[:, 2] = (zhi - zlo) * zs + zlo
    return out


def _scaled(values, factor):
    """values * factor as a new contiguous array; no arithmetic when the factor is 1 (x * 1.0 is x in IEEE
    arithmetic), no copy either when ``values`` is a contiguous array of its own."""
    if factor != 1.0:
        return values * factor
    return values.copy() if values.base is not None or not values.flags.c_contiguous else values


def _velocity_formats(snapshot, fmt, units):
    """(the formats of vx, vy, vz, whether their resolution is lost): those they were read with where
    relative (``%.6g``: a change of unit keeps their significant digits) or fixed (``%.2f``) in the unit
    style they were read in, else ``fmt``; lost where the snapshot has a resolution (``velocity_quantum``:
    printed digits, float32) that ``fmt`` does not keep."""
    printed = snapshot.attrs.get("printed_precision") or {}
    out = []
    for c in VELOCITY:
        f = printed.get(c) if isinstance(printed, dict) else None
        same = snapshot.attrs.get("velocity_printed_in", snapshot.units) == units  # fixed decimals: same unit
        keep = isinstance(f, str) and (re.fullmatch(r"%\.\d+g", f) or (re.fullmatch(r"%\.\d+f", f) and same))
        out.append(f if keep else fmt)
    lost = "velocity_quantum" in snapshot.attrs and fmt in out
    return out, lost


# LAMMPS 'dump custom' columns of type names: typelabel (labelmap, 2022 on) and element (dump_modify element)
_LABEL_COLUMNS = ("typelabel", "element")


def write_lammps_dump(path, snapshots, *, units="si", precision=9):
    """Write snapshots as a LAMMPS ``dump custom`` text file.

    Columns ``id type x y z vx vy vz radius`` (no ``vx vy vz`` for snapshots read without velocities,
    ``attrs[NO_VELOCITIES]``) and ``mass`` where the
    snapshots have masses; values converted from SI to the unit style
    ``units`` and printed with ``precision`` significant digits (17
    round-trips float64 exactly), except velocities read from a dump printed
    with ``%.<n>g`` (or ``%.<n>f`` in the same unit style): they keep that
    format (``printed_precision``), which loses nothing of them and keeps
    their precision floor for a later analysis; a resolution a text dump
    cannot keep (float32) is said. The box's boundary flags are those the
    snapshot was read with (``attrs['boundary']``, e.g. ``pp pp fm``: a
    shrink-wrapped axis stays one, so a later analysis still bins every frame on
    one grid covering all their boxes), else ``pp``/``ff`` from its periodic
    axes. ``snapshots`` may be any iterable (written as it streams). The
    file is written to a temporary name and renamed when complete, so a
    failed write leaves no partial dump. Returns the number of frames
    written.
    """
    from .._atomic import atomic_path

    u = get_units(units)
    if isinstance(snapshots, Snapshot):
        snapshots = [snapshots]
    fmt = f"%.{int(precision)}g"
    k, said, names = -1, False, {}
    with atomic_path(path) as tmp, open(tmp, "w", encoding="ascii") as fh:
        for s in snapshots:  # not enumerate: its reused result tuple would keep the last snapshot
            k += 1  # alive while the next one is read
            flags = " ".join(boundary_flags(s))  # the reader's flags (a shrink-wrapped 'fm' stays 'fm')
            ids = s.ids if s.ids is not None else np.arange(1, s.n_particles + 1)
            types = global_species(s, names)  # named species (XYZ): one type per name over the snapshots
            types = np.ones(s.n_particles, dtype=np.int64) if types is None else types
            if k == 0:
                fh.write(f"ITEM: UNITS\n{u.name}\n")
            if np.isfinite(s.time):
                fh.write(f"ITEM: TIME\n{float(s.time / u.time):.17g}\n")
            fh.write(f"ITEM: TIMESTEP\n{s.timestep if s.timestep >= 0 else k}\n")
            fh.write(f"ITEM: NUMBER OF ATOMS\n{s.n_particles}\nITEM: BOX BOUNDS {flags}\n")
            for lo, hi in s.box / u.length:
                fh.write(f"{float(lo):.17g} {float(hi):.17g}\n")
            mass, vel = s.masses is not None, not s.attrs.get(NO_VELOCITIES)  # no zeros for velocities not there
            fh.write("ITEM: ATOMS id type x y z" + " vx vy vz" * vel + " radius" + " mass" * mass + "\n")
            table = np.column_stack([
                ids, types, s.positions / u.length,
                *([s.velocities / u.velocity] if vel else []), 0.5 * s.diameters / u.length,
                *([s.masses / u.mass] if mass else []),
            ])
            vfmt, lost = _velocity_formats(s, fmt, u.name) if vel else ([], False)
            if lost and not said:
                said = True
                warnings.warn(f"{s.source or 'the input'}: its velocities' resolution (float32, or fixed decimals in "
                              f"another unit) is not kept in a text dump (written with {fmt}): their precision "
                              "floor (theta_floor) is lost; convert to .h5 to keep it", stacklevel=2)
            np.savetxt(fh, table, fmt=["%d", "%d"] + [fmt] * 3 + vfmt + [fmt] * (1 + mass))
            del s, ids, types, table  # this frame is done: not alive while the next one is read
    if names:  # a text dump has numbers for types: what each stands for is said
        warnings.warn(f"{path}: the species are written as types " + " ".join(f"{n}={c}" for n, c in names.items()),
                      stacklevel=2)
    return len(snapshots) if isinstance(snapshots, list) else k + 1
