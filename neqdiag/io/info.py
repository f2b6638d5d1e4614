"""What a dump holds, without analysing it: ``neqdiag info``.

Frame count, timesteps, times and particle counts come from the reader's
frame index (headers only); columns, box, boundary, units and printed
precision from the first frame (the only one parsed, unless none of its
particles moves: the printed precision then comes from the first of the next
frames whose particles move). A shrink-wrapped axis (LAMMPS boundary ``s`` or ``m``) follows the
particles: its extent over every frame comes from the frames' headers (the
readers' ``header_box``), the extent analyze's grid covers.
"""

import numpy as np

from ..errors import InputError
from ..grid import AXES
from . import _warn_repeats, open_dump
from .box import shrink_wrapped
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
    flat = [(r, i) for i in infos]
    _warn_repeats(flat, flat)  # as analyze says them: a timestep or time that repeats or goes down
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
        "diameters": sizes,
        "shrink_wrapped": _shrink_wrapped(path, format, used, first, infos),
    }
    out["precision"], out["precision_frame"] = _precision(path, format, used, first, infos)
    return out


def _precision_of(snap):
    """The printed precision of a snapshot's velocities, 'float32 (stored)' for a stored resolution, or None.
    A component whose printed values are all a bare 0 shows no format ('%.1g' from its one digit): 'not
    known' (a fixed-point '0.000000' does show its own)."""
    prec = snap.attrs.get("printed_precision")
    if prec is None and snap.attrs.get("velocity_quantum") is not None:
        prec = "float32 (stored)"
    if isinstance(prec, dict) and snap.n_particles:
        zero = {c: not np.any(snap.velocities[:, j]) for j, c in enumerate(("vx", "vy", "vz"))}
        prec = {c: "not known (every value 0)" if zero.get(c) and f == "%.1g" else f for c, f in prec.items()}
    return prec


_PRECISION_FRAMES = 10  # frames read after the first at most, for one whose particles move


def _tells(snap):
    """Whether a snapshot's velocities show their printed format: particles, some of them moving (a
    printed 0 says nothing of %g: a run at rest in its first frame gave '%.1g')."""
    return bool(snap.n_particles) and bool(np.any(snap.velocities))


def _precision(path, format, options, first, infos):
    """(the velocities' precision, the frame it comes from): the first frame's; where that frame holds no
    moving particle (a run that inserts them, 'dump_modify thresh', a run at rest at first), the first
    frame's that does, of the next _PRECISION_FRAMES that hold particles; (None, None) where the file
    holds no velocities; frame -1: no frame holds particles, -2: none of those frames' particles moves."""
    prec = _precision_of(first)
    if _tells(first) or (first.n_particles and prec is None):
        return prec, 0 if prec is not None else None
    # H5MD's index counts slots, not particles: there the frames are read until one holds particles
    rest = [i for i in infos[1:] if i.natoms != 0][:_PRECISION_FRAMES]
    held = bool(first.n_particles)
    if rest:
        with open_dump(path, format=format, **options) as r:
            for k, snap in zip((i.index for i in rest), r.read(rest)):
                if _tells(snap):
                    prec = _precision_of(snap)
                    return prec, k if prec is not None else None
                held = held or bool(snap.n_particles)
    return None, -2 if held else -1


def _shrink_wrapped(path, format, options, first, infos):
    """{axis: [lo, hi] [m] over every frame} for the axes the first frame's boundary flags shrink-wrap
    (``s`` or ``m``; the extent analyze's grid covers), {axis: None} where the frames' boxes are not known
    without their particles; None without such an axis."""
    axes = shrink_wrapped(first.attrs.get("boundary"), first.periodic)
    if not axes:
        return None
    out = {AXES[a]: None for a in axes}
    with open_dump(path, format=format, **options) as r:
        if not hasattr(r, "header_box"):
            return out
        boxes = [r.header_box(i) for i in infos]
    if any(b is None for b in boxes):
        return out
    return _extent(boxes, axes)


def _extent(boxes, axes):
    """{axis: [lo, hi] [m]} of the ``axes`` over the frames' ``boxes`` (``header_box``'s dicts)."""
    boxes = np.array([b["box"] for b in boxes])
    return {AXES[a]: [float(boxes[:, a, 0].min()), float(boxes[:, a, 1].max())] for a in axes}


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
                "precision_frame": None, "diameters": "not known without the column names",
                "shrink_wrapped": _unnamed_extent(r, infos, h)}


def _unnamed_extent(reader, infos, h):
    """:func:`_shrink_wrapped` from the headers of a binary dump without column names."""
    axes = shrink_wrapped(h["boundary"], h["periodic"])
    if not axes:
        return None
    return _extent([reader.header_box(i) for i in infos], axes)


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
    wrapped = d.get("shrink_wrapped")
    lines.append(f"  box {box} m{' in the first frame' if wrapped else ''}; periodic: {per}"
                 + (f"; boundary {d['boundary']}" if d["boundary"] else ""))
    for axis, extent in (wrapped or {}).items():
        if extent is None:
            lines.append(f"  {axis} shrink-wrapped: the box follows the particles; the frames' boxes are not known "
                         "without reading them (analyze grids on the first frame's box)")
        else:
            lines.append(f"  {axis} shrink-wrapped: [{extent[0]:.6g}, {extent[1]:.6g}] m over all {d['frames']} "
                         "frame(s) (analyze's grid covers every frame's box)")
    if d["tilt_m"]:
        lines.append(f"  triclinic tilt xy xz yz = {' '.join(f'{t:.6g}' for t in d['tilt_m'])} m "
                     "(mapped to the orthogonal cell)")
    lines.append(f"  units: {d['units']} (converted to SI)")
    if d["diameters"] != "in the file":
        lines.append(f"  particle diameters: {d['diameters']}")
    if d["precision"]:
        prec = d["precision"] if isinstance(d["precision"], str) else \
            ", ".join(f"{k} {v}" for k, v in d["precision"].items())
        at = d.get("precision_frame") or 0
        lines.append(f"  velocity precision: {prec}" + (f" (from frame {at}, the first whose particles move)"
                                                         if at > 0 else ""))
    elif d.get("precision_frame") == -1:
        lines.append("  velocity precision: not known (no frame holds particles)")
    elif d.get("precision_frame") == -2:
        lines.append(f"  velocity precision: not known (no particle moves in the first {_PRECISION_FRAMES + 1} "
                     "frames that hold particles: a printed 0 tells no format)")
    return "\n".join(lines)
