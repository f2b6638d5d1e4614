"""What a dump holds, without analysing it: ``neqdiag info``.

Frame count, timesteps, times and particle counts come from the reader's
frame index (headers only); columns, box, boundary, units and printed
precision from the first frame (the only one parsed).
"""

import numpy as np

from ..errors import InputError
from . import open_dump
from .lammps_binary import UnnamedColumns

__all__ = ["describe", "format_info"]


def describe(path, *, format=None, **options):
    """A dict describing one input file (see :func:`format_info` for the fields).

    Needs neither velocities nor diameters: a file without them is described, and says so.
    """
    options.setdefault("need_velocity", False)
    sizes, used = "in the file", options
    try:
        first, r, infos = _first(path, format, options)
    except _NoFrame as none:
        return {"path": str(path), "format": str(none), "frames": 0}
    except InputError as exc:
        if isinstance(exc, UnnamedColumns):  # an old binary dump: what its headers say
            return _unnamed(path, format, options)
        if "no 'radius' or 'diameter'" not in str(exc):
            raise
        # a stand-in size only to read the frame: negligible, so that a box from the particles' extent is
        # not widened by half of it (a diameter of 1 gave +-0.5 m around particles within +-0.006 m)
        used = {**options, "diameter": 1e-30}
        first, r, infos = _first(path, format, used)
        sizes = "not in the file (give --diameter or --type-diameter)"
    counts = np.array([i.natoms for i in infos])
    steps = [i.timestep for i in infos]
    times = [r.time_of(i) for i in infos]
    out = {
        "path": str(path),
        "format": r.format,
        "frames": len(infos),
        "timesteps": (steps[0], steps[-1]) if steps else None,
        "times_s": (times[0], times[-1]) if times and np.isfinite(times[0]) else None,
        "particles": (int(counts.min()), int(counts.max())) if counts.size and counts.min() >= 0
        else (first.n_particles, first.n_particles),
        # H5MD's index counts slots (a frame's empty ones hold id -1 or the fill value): the first and last
        # frames' particles say whether the count changes
        "first_last_particles": (first.n_particles, _last_count(path, format, used, infos)
                                 if r.format == "h5md" and len(infos) > 1 else first.n_particles),
        "columns": first.attrs.get("columns") or first.attrs.get("point_data"),
        "box_m": first.box.tolist(),
        "periodic": first.periodic,
        "boundary": first.attrs.get("boundary"),
        "tilt_m": None if "tilt" not in first.attrs else [float(t) for t in first.attrs["tilt"]],
        "tilted_stored": "tilt" in first.attrs,
        "units": first.attrs.get("file_units") or first.units,
        "precision": first.attrs.get("printed_precision"),
        "diameters": sizes,
    }
    q = first.attrs.get("velocity_quantum")
    if q is not None and out["precision"] is None:
        out["precision"] = "float32 (stored)"
    return out


def _last_count(path, format, options, infos):
    """Particles in the last frame of an H5MD file (its index counts slots, not particles)."""
    with open_dump(path, format=format, **options) as r:
        return next(iter(r.read(infos[-1:]))).n_particles


def _first(path, format, options):
    with open_dump(path, format=format, **options) as r:
        infos = r.index()
        if not infos:  # a LIGGGHTS bounding-box file: the box of its particle file, no frame of its own
            raise _NoFrame(r.format)
        return next(iter(r.read(infos[:1]))), r, infos


def _unnamed(path, format, options):
    """A binary dump without column names (LIGGGHTS, LAMMPS before 2019) described from its headers alone."""
    from ..units import get_units

    with open_dump(path, format=format, **options) as r:
        infos = r.index()
        h = infos[0].header
        length = get_units(h.get("units") or r.units, lj_scales=r.lj_scales).length
        counts = [i.natoms for i in infos]
        return {"path": str(path), "format": r.format, "frames": len(infos),
                "timesteps": (infos[0].timestep, infos[-1].timestep), "times_s": None,
                "particles": (min(counts), max(counts)),
                "columns": f"{h['size_one']} without names (name them in the order of the dump command: --columns "
                           "id=1,type=2,x=3,...)",
                "box_m": (np.asarray(h["box"]) * length).tolist(), "periodic": h["periodic"],
                "boundary": " ".join(h["boundary"]),
                "tilt_m": [float(t) * length for t in h["tilt"]] if np.any(h["tilt"]) else None, "tilted_stored": False,
                "units": f"{h.get('units') or r.units} (none in the file: --units)", "precision": None,
                "diameters": "not known without the column names"}


class _NoFrame(Exception):
    """An input that holds no frame of particles (its reader gives an empty index)."""


def format_info(d):
    """Human-readable lines for :func:`describe`'s dict."""
    if not d["frames"]:
        why = " (a LIGGGHTS bounding-box file: the box of its particle file)" if d["format"] == "vtk" else ""
        return f"{d['path']}: {d['format']}, no frame of particles{why}"
    lo, hi = d["particles"]
    count = f"{lo if lo == hi else f'{lo} to {hi}'} particles"
    a, b = d.get("first_last_particles", (hi, hi))
    if d["format"] == "h5md" and (a, b) != (hi, hi):
        count = f"{hi} particle slots per frame ({a} particles in the first frame, {b} in the last)"
    lines = [f"{d['path']}: {d['format']}, {d['frames']} frame(s), {count}"]
    if d["timesteps"] and d["timesteps"][0] >= 0:
        lines.append(f"  timesteps {d['timesteps'][0]} to {d['timesteps'][1]}")
    if d["times_s"]:
        lines.append(f"  time {d['times_s'][0]:.6g} to {d['times_s'][1]:.6g} s")
    if d["columns"]:
        lines.append(f"  columns: {d['columns']}")
    box = " x ".join(f"[{a:.6g}, {b:.6g}]" for a, b in d["box_m"])
    per = "".join(a for a, p in zip("xyz", d["periodic"]) if p) or "none"
    lines.append(f"  box {box} m; periodic: {per}" + (f"; boundary {d['boundary']}" if d["boundary"] else ""))
    if d["tilt_m"]:
        lines.append(f"  triclinic tilt xy xz yz = {' '.join(f'{t:.6g}' for t in d['tilt_m'])} m "
                     "(mapped to the orthogonal cell)")
    lines.append(f"  units: {d['units']} (converted to SI)")
    if d["diameters"] != "in the file":
        lines.append(f"  particle diameters: {d['diameters']}")
    if d["precision"]:
        prec = d["precision"] if isinstance(d["precision"], str) else \
            ", ".join(f"{k} {v}" for k, v in d["precision"].items())
        lines.append(f"  velocity precision: {prec}")
    return "\n".join(lines)
