"""H5MD particle files (HDF5 for molecular data, version 1.1): neqdiag's native particle format.

Layout read and written (``<g>`` is the particle group, default ``all``)::

    h5md/                      version = [1, 1]; author/ (name), creator/ (name, version)
    particles/<g>/box/         dimension = 3, boundary = ["periodic" | "none"] x 3
        edges/{value, step, time}          box lengths, time-dependent
        neqdiag_lower/{value, step, time}  lower corner (not defined by H5MD; optional)
    particles/<g>/position/{value, step, time}     value [frame][N][3], unit attribute
    particles/<g>/velocity/{value, step, time}
    particles/<g>/diameter/{value, step, time}     (or radius/...), [frame][N]
    particles/<g>/mass, id, species                 optional, same layout
    particles/<g>/neqdiag_velocity_quantum, box/neqdiag_tilt   provenance (optional)

Units come from each dataset's ``unit`` attribute (``m``, ``nm``,
``nm ps-1``, ...), converted to SI here; without one the ``units`` option
applies. A variable particle count is stored H5MD-style: arrays sized for
the largest frame, absent slots with ``id`` = -1 (and NaN values).
Files from other writers (MDAnalysis, LAMMPS ``dump h5md``) need not carry
a diameter: give ``diameter`` or ``type_diameter`` (with ``species``).
"""

import warnings

import numpy as np

from .. import __version__
from ..errors import InputError, NeqdiagError
from ..snapshot import Snapshot
from ..units import get_units
from . import register
from ._base import IndexedReader
from .box import orthogonal_cell
from .columns import diameters_and_masses
from .lammps import FrameInfo
from .precision import float_quantum

__all__ = ["H5mdReader", "write_h5md", "unit_factor"]

_PREFIX = {"": 1.0, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "μ": 1e-6, "n": 1e-9,
           "p": 1e-12, "f": 1e-15}
_BASE = {"m": 1.0, "s": 1.0, "g": 1e-3, "A": 1e-10, "Angstrom": 1e-10, "angstrom": 1e-10, "Å": 1e-10,
         "amu": 1.66053906660e-27, "u": 1.66053906660e-27, "Da": 1.66053906660e-27, "micron": 1e-6,
         "1": 1.0}


def _token_factor(tok, unit):
    base, exp = tok, 1
    for k in range(len(tok) - 1, -1, -1):  # trailing exponent such as s-1, m2
        if not (tok[k].isdigit() or tok[k] in "+-"):
            base, exp = tok[: k + 1], int(tok[k + 1:]) if k + 1 < len(tok) else 1
            break
    if base in _BASE:
        return _BASE[base] ** exp
    if len(base) > 1 and base[0] in _PREFIX and base[1:] in ("m", "s", "g"):
        return (_PREFIX[base[0]] * _BASE[base[1:]]) ** exp
    raise NeqdiagError(f"unknown unit {tok!r} in {unit!r}")


def unit_factor(unit):
    """SI value of one ``unit`` (H5MD/UDUNITS-style string such as ``'nm ps-1'``).

    >>> unit_factor("nm ps-1"), unit_factor("mm"), unit_factor("m/s")
    (1000.0, 0.001, 1.0)
    """
    text = unit.decode() if isinstance(unit, bytes) else str(unit)
    factor = 1.0
    num, _, den = text.replace("*", " ").partition("/")
    for tok in num.split():
        factor *= _token_factor(tok, text)
    for tok in den.split():
        factor /= _token_factor(tok, text)
    return factor


def _element(group, name):
    """(value dataset, step array or None, time array or None) of an H5MD element, or None."""
    if name not in group:
        return None
    obj = group[name]
    if hasattr(obj, "shape"):  # a plain dataset: time-independent
        return obj, None, None
    if "value" not in obj:
        return None
    step = obj["step"][()] if "step" in obj else None
    time = obj["time"] if "time" in obj else None
    return obj["value"], step, time


@register
class H5mdReader(IndexedReader):
    """Stream the frames of an H5MD file as SI snapshots.

    Parameters
    ----------
    path : str
    group : str, optional
        Particle group under ``/particles``; default ``all`` or the only one.
    units : str, default 'si'
        LAMMPS unit style for datasets without a ``unit`` attribute.
    diameter, type_diameter, type_density : optional
        As for :class:`neqdiag.io.lammps.LammpsDumpReader` (file units).
    """

    format = "h5md"
    extensions = (".h5", ".h5md", ".hdf5")
    options = ("units", "lj_scales", "diameter", "type_diameter", "type_density", "group", "need_velocity")

    def __init__(self, path, *, group=None, units="si", lj_scales=None, diameter=None, type_diameter=None,
                 type_density=None, need_velocity=True):
        import h5py

        self.path = str(path)
        self.units = get_units(units, lj_scales=lj_scales)
        self.diameter, self.type_diameter, self.type_density = diameter, type_diameter, type_density
        self.need_velocity = need_velocity
        try:
            self._f = h5py.File(self.path, "r")
        except OSError as exc:
            raise InputError(f"not an HDF5 file ({exc})", path=self.path) from None
        if "h5md" not in self._f or "particles" not in self._f:
            missing = [repr(n) for n in ("h5md", "particles") if n not in self._f]
            self._f.close()
            raise InputError(f"not an H5MD file: no {' and '.join(missing)} group{'s' * (len(missing) > 1)}",
                             path=self.path)
        groups = list(self._f["particles"])
        if group is None:
            group = "all" if "all" in groups else (groups[0] if len(groups) == 1 else None)
        if group not in groups:
            self._f.close()
            raise InputError(f"particle group {group!r} not found; the file has: {' '.join(groups)} (--group)",
                             path=self.path)
        self.group = group
        self._g = self._f["particles"][group]
        try:
            self._pos = self._check_position()
        except InputError:
            self._f.close()
            raise

    def _check_position(self):
        """The position element (value, step, time), its layout checked: value [frame][N][3], numeric."""
        where = f"particles/{self.group}/position"
        obj = self._g.get("position")
        if obj is None:
            raise InputError(f"particles/{self.group} has no 'position' element; it has: {' '.join(self._g)}",
                             path=self.path)
        if hasattr(obj, "shape") or "value" not in obj or "step" not in obj:
            missing = "a group with 'value' and 'step'" if hasattr(obj, "shape") else " and ".join(
                repr(n) for n in ("value", "step") if n not in obj) + " missing"
            raise InputError(f"{where} is not a time-dependent H5MD element ({missing})", path=self.path)
        value, step, time = _element(self._g, "position")
        _check_numeric(value, f"{where}/value", self.path)
        if value.ndim != 3 or value.shape[2] != 3:
            raise InputError(f"{where}/value has shape {value.shape}; expected (frames, particles, 3)",
                             path=self.path)
        if np.ndim(step) != 1 or len(step) != value.shape[0]:
            raise InputError(f"{where}/step has shape {np.shape(step)}; expected ({value.shape[0]},), one step "
                             "per frame of value", path=self.path)
        if time is not None and time.shape != (value.shape[0],):
            raise InputError(f"{where}/time has shape {time.shape}; expected ({value.shape[0]},)", path=self.path)
        return value, step, time

    def _per_particle(self, name, v, n_slots, k, tail=()):
        """A per-particle array read for frame k, its shape checked against the position's."""
        v = np.asarray(v)
        if v.ndim and v.shape != (n_slots, *tail):
            raise InputError(f"particles/{self.group}/{name} has {v.shape} values in this frame; position has "
                             f"{n_slots} particles, so expected {(n_slots, *tail)}", path=self.path, frame=k)
        if v.dtype.kind not in "biuf":
            raise InputError(f"particles/{self.group}/{name} holds {v.dtype} values; expected numbers",
                             path=self.path, frame=k)
        return v

    @staticmethod
    def guess_can_open(path):
        with open(path, "rb") as fh:
            return fh.read(8) == b"\x89HDF\r\n\x1a\n"

    def close(self):
        if self._f:
            self._f.close()

    def _scale(self, dataset, dim):
        """SI factor of a dataset: its unit attribute, else the unit style's."""
        unit = dataset.attrs.get("unit")
        if unit is not None:
            return unit_factor(unit)
        return {"length": self.units.length, "velocity": self.units.velocity, "mass": self.units.mass,
                "time": self.units.time}[dim]

    def index(self):
        value, step, time = self._pos
        times = np.full(len(step), np.nan) if time is None else np.asarray(time[()], float) * self._scale(time, "time")
        return [FrameInfo(self.path, k, -1, -1, int(step[k]), int(value.shape[1]), float(times[k]))
                for k in range(len(step))]

    def first_timestep(self):
        return int(self._pos[1][0])

    def _at(self, name, step, k_pos, required=False):
        """Value of element ``name`` at ``step``; (None, None) if absent (an error if ``required``)."""
        el = _element(self._g, name)
        if el is None:
            return None, None
        value, steps, _ = el
        if steps is None:
            return value[()], value
        hit = np.flatnonzero(np.asarray(steps) == step)
        if not len(hit):
            if required:
                raise InputError(f"particles/{self.group}/{name} has no value at step {step}", path=self.path,
                                 frame=k_pos)
            return None, None
        if len(hit) > 1:
            # the same step written more than once (a rerun appended to a file): take the
            # occurrence with the rank of this position frame among the position frames of that step
            pos_steps = self._pos[1]
            rank = int(np.count_nonzero(np.asarray(pos_steps[:k_pos]) == step)) if pos_steps is not None else 0
            return value[int(hit[min(rank, len(hit) - 1)])], value
        return value[int(hit[0])], value

    def _box(self, step, k):
        box_g = self._g.get("box")
        if box_g is None:
            raise InputError(f"particles/{self.group} has no 'box' group", path=self.path, frame=k)
        boundary = [b.decode() if isinstance(b, bytes) else str(b) for b in box_g.attrs.get("boundary", [])]
        if len(boundary) != 3 or any(b not in ("periodic", "none") for b in boundary):
            raise InputError(f"box boundary attribute must be three of 'periodic'/'none', found {boundary}",
                             path=self.path, frame=k)
        edges, ds = self._at_group(box_g, "edges", step, k)
        edges = np.asarray(edges)
        if edges.dtype.kind not in "biuf" or edges.shape not in ((3,), (3, 3)):
            raise InputError(f"particles/{self.group}/box/edges is {edges.dtype} of shape {edges.shape} in this "
                             "frame; expected 3 numbers (or a 3 x 3 matrix)", path=self.path, frame=k)
        scale = self._scale(ds, "length")
        edges = edges.astype(float) * scale
        tilt = np.zeros(3)
        if edges.shape == (3, 3):
            if np.any(np.triu(edges, 1)):
                raise InputError("box edges matrix is not in restricted form (a along x, b in the xy plane)",
                                 path=self.path, frame=k)
            tilt = np.array([edges[1, 0], edges[2, 0], edges[2, 1]])
            edges = np.diag(edges).copy()
        lower = None
        if "neqdiag_lower" in box_g:
            lower, ds_l = self._at_group(box_g, "neqdiag_lower", step, k)
            lower = np.asarray(lower, float) * self._scale(ds_l, "length")
        return edges, tilt, lower, tuple(b == "periodic" for b in boundary)

    def _at_group(self, parent, name, step, k):
        el = _element(parent, name)
        if el is None:
            raise InputError(f"particles/{self.group}/box has no '{name}'", path=self.path, frame=k)
        value, steps, _ = el
        if steps is None:
            return value[()], value
        hit = np.flatnonzero(np.asarray(steps) == step)
        j = int(hit[0]) if len(hit) else int(np.searchsorted(steps, step, side="right") - 1)
        return value[max(j, 0)], value

    def _frame(self, info):
        k, step = info.index, info.timestep
        value = self._pos[0]
        pos = np.asarray(value[k], dtype=np.float64) * self._scale(value, "length")
        n_slots = len(pos)
        ids, _ = self._at("id", step, k)
        if ids is not None:
            ids = self._per_particle("id", ids, n_slots, k)
        present = slice(None) if ids is None else ids >= 0
        if not isinstance(present, slice) and present.all():
            present = slice(None)  # every slot filled: views, not copies
        pos = pos[present]
        vel, vds = self._at("velocity", step, k, required=self.need_velocity)
        if vel is None:
            if self.need_velocity:
                raise InputError(f"particles/{self.group} has no 'velocity' element", path=self.path, frame=k)
            vel_si, quantum = np.zeros_like(pos), None
        else:
            raw_v = self._per_particle("velocity", vel, n_slots, k, (3,))[present]
            vel_si = raw_v.astype(np.float64) * self._scale(vds, "velocity")
            quantum = float_quantum(raw_v) * self._scale(vds, "velocity") if raw_v.dtype.itemsize < 8 else None
        col, scales = {}, {}
        for name in ("diameter", "radius", "mass", "species"):
            v, ds = self._at(name, step, k)
            if v is not None:
                v = self._per_particle(name, v, n_slots, k)
                col["type" if name == "species" else name] = (v[present] if v.ndim else np.full(len(pos), v)).astype(float)
                if name != "species":
                    scales[name] = self._scale(ds, "mass" if name == "mass" else "length")
        try:
            d, m = diameters_and_masses(col, len(pos), diameter=self.diameter, type_diameter=self.type_diameter,
                                        type_density=self.type_density)
        except ValueError as exc:
            raise InputError(f"{exc}; particles/{self.group} has: {' '.join(self._g)}", path=self.path,
                             frame=k) from None
        if "radius" in col or "diameter" in col:
            d = d * scales["radius" if "radius" in col else "diameter"]
        else:
            d = d * self.units.length
        if m is not None:
            m = m * (scales["mass"] if "mass" in col else self.units.mass)
        edges, tilt, lower, periodic = self._box(step, k)
        lower = self._lower(pos, edges, lower, periodic, k)
        box = np.column_stack([lower, lower + edges])
        attrs = {"file_units": self._file_units()}
        if np.any(tilt):
            pos, vel_si, _ = orthogonal_cell(pos, vel_si, box, tilt, periodic)
            attrs["tilt"] = tilt
        if quantum is not None:
            attrs["velocity_quantum"] = quantum
        extra, _ = self._at("neqdiag_velocity_quantum", step, k)
        if extra is not None:
            attrs["velocity_quantum"] = self._per_particle("neqdiag_velocity_quantum", extra, n_slots, k,
                                                           (3,))[present]
            prec = self._g.attrs.get("neqdiag_printed_precision")
            if prec is not None:
                attrs["printed_precision"] = dict(p.split("=", 1) for p in str(prec).split())
        if "neqdiag_tilt" in self._g["box"]:
            attrs["tilt"] = np.asarray(self._at_group(self._g["box"], "neqdiag_tilt", step, k)[0], float)
        if "type" in col:
            attrs["types"] = col["type"].astype(np.int64)
        omegas, _ = self._at("neqdiag_angular_velocity", step, k)
        try:
            return Snapshot(positions=pos, velocities=vel_si, diameters=d, box=box, periodic=periodic,
                            time=info.time, timestep=step, masses=m,
                            ids=None if ids is None else np.asarray(ids)[present].astype(np.int64),
                            omegas=None if omegas is None else self._per_particle(
                                "neqdiag_angular_velocity", omegas, n_slots, k, (3,))[present].astype(float),
                            units="si", source=f"{self.path}, frame {k}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path, frame=k) from None

    def _file_units(self):
        """The unit attributes found, e.g. 'position nm, velocity nm ps-1, time ps'."""
        out = []
        for name in ("position", "velocity", "diameter", "radius", "mass"):
            el = _element(self._g, name)
            if el is not None:
                unit = el[0].attrs.get("unit")
                out.append(f"{name} {unit if unit is not None else '(none: --units ' + self.units.name + ')'}")
        t = self._pos[2]
        if t is not None and t.attrs.get("unit") is not None:
            out.append(f"time {t.attrs.get('unit')}")
        return ", ".join(out)

    def _lower(self, pos, edges, lower, periodic, k):
        """Lower box corner: stored, else 0 if the particles fit [0, L], else the particles' minimum."""
        if lower is not None:
            return lower
        lo = np.zeros(3)
        tol = 1e-6 * edges
        pmin, pmax = pos.min(axis=0), pos.max(axis=0)
        for a in range(3):
            if pmin[a] >= -tol[a] and pmax[a] <= edges[a] + tol[a]:
                continue
            if pmin[a] >= -edges[a] / 2 - tol[a] and pmax[a] <= edges[a] / 2 + tol[a]:
                lo[a] = -edges[a] / 2
                continue
            lo[a] = pmin[a]
            if not periodic[a]:
                warnings.warn(f"{self.path}, frame {k}: the file gives no box origin and the particles do not "
                              f"fit [0, L] along {'xyz'[a]}; taking the box from their minimum", stacklevel=4)
        return lo


def _check_numeric(dataset, where, path):
    if dataset.dtype.kind not in "biuf":
        raise InputError(f"{where} holds {dataset.dtype} values; expected numbers", path=path)


def _td(group, name, shape_tail, dtype, unit=None, fill=np.nan):
    g = group.create_group(name)
    # one frame per chunk, particles in blocks of 32768: a frame reads as a few contiguous chunks
    per_particle = len(shape_tail) >= 1 and shape_tail[0] == 0
    chunks = (1, 32768, *shape_tail[1:]) if per_particle else (256, *shape_tail)
    maxshape = (None, None, *shape_tail[1:]) if per_particle else (None, *shape_tail)
    v = g.create_dataset("value", shape=(0, *shape_tail), maxshape=maxshape, dtype=dtype, chunks=chunks,
                         fillvalue=fill)
    if unit:
        v.attrs["unit"] = unit
    g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
    t = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
    t.attrs["unit"] = "s"
    return g


def _append(g, value, step, time):
    """Append one sample to a time-dependent element (its own step/time: H5MD allows any sampling)."""
    v = g["value"]
    k = v.shape[0]
    n = value.shape[0] if value.ndim else 0
    if value.ndim and n > v.shape[1]:
        v.resize(n, axis=1)
    v.resize(k + 1, axis=0)
    if value.ndim:
        v[k, :n] = value
    else:
        v[k] = value
    for name, x in (("step", step), ("time", time)):
        g[name].resize(k + 1, axis=0)
        g[name][k] = x


# element name -> (parent, H5MD name, per-particle shape tail, dtype, unit, fill)
_ELEMENTS = {
    "edges": ("box", "edges", (3,), np.float64, "m", np.nan),
    "lower": ("box", "neqdiag_lower", (3,), np.float64, "m", np.nan),
    "tilt": ("box", "neqdiag_tilt", (3,), np.float64, "m", np.nan),
    "position": ("g", "position", (0, 3), np.float64, "m", np.nan),
    "velocity": ("g", "velocity", (0, 3), np.float64, "m s-1", np.nan),
    "diameter": ("g", "diameter", (0,), np.float64, "m", np.nan),
    "id": ("g", "id", (0,), np.int64, None, -1),
    "mass": ("g", "mass", (0,), np.float64, "kg", np.nan),
    "species": ("g", "species", (0,), np.int32, None, -1),
    "omega": ("g", "neqdiag_angular_velocity", (0, 3), np.float64, "s-1", np.nan),
    "quantum": ("g", "neqdiag_velocity_quantum", (0, 3), np.float64, "m s-1", np.nan),
}


def write_h5md(path, snapshots, *, group="all", author="neqdiag user", overwrite=True):
    """Write snapshots to an H5MD 1.1 file, SI units, streaming (one frame in memory).

    Positions, velocities, diameters, box (edges, boundary and the lower
    corner), ids, species, masses and angular velocities are stored, so that
    reading the file back gives the same snapshots. Written atomically.

    Returns the number of frames written.
    """
    import h5py

    from .._atomic import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp, h5py.File(tmp, "w") as f:
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1], dtype=np.int32)
        h.create_group("author").attrs["name"] = author
        c = h.create_group("creator")
        c.attrs["name"], c.attrs["version"] = "neqdiag", __version__
        g = f.create_group("particles").create_group(group)
        box = g.create_group("box")
        box.attrs["dimension"] = np.int32(3)
        made, k = {}, -1
        for k, s in enumerate(snapshots):
            if k == 0:
                box.attrs["boundary"] = np.array(["periodic" if p else "none" for p in s.periodic], dtype="S8")
            elif tuple(s.periodic) != tuple(b == b"periodic" for b in box.attrs["boundary"]):
                raise NeqdiagError(f"{s.source}: boundary changes between frames; H5MD stores one per group")
            if "printed_precision" in s.attrs:
                g.attrs["neqdiag_printed_precision"] = " ".join(
                    f"{c}={f}" for c, f in s.attrs["printed_precision"].items())
            step, t = (s.timestep if s.timestep >= 0 else k), s.time
            ids = s.ids if s.ids is not None else np.arange(1, s.n_particles + 1)
            values = {"edges": s.box[:, 1] - s.box[:, 0], "lower": s.box[:, 0], "position": s.positions,
                      "velocity": s.velocities, "diameter": s.diameters, "id": ids, "mass": s.masses,
                      "species": s.attrs.get("types"), "omega": s.omegas,
                      "quantum": s.attrs.get("velocity_quantum"), "tilt": s.attrs.get("tilt")}
            for name, v in values.items():
                if v is None:
                    continue  # not sampled at this step
                if name not in made:
                    parent, h5name, tail, dtype, unit, fill = _ELEMENTS[name]
                    made[name] = _td(box if parent == "box" else g, h5name, tail, dtype, unit, fill)
                _append(made[name], np.asarray(v), step, t)
        if not made:
            raise NeqdiagError("no frame to write")
        return k + 1
