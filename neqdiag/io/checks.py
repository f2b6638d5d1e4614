"""Checks on binned fields that point back at the input file.

Readers cannot see everything that is wrong with a file: a radius column in
the wrong unit only shows once particles are binned, as solid fractions
above 1. The checks here turn such signs into one-line messages that name
the file and frame, and compute the per-cell precision floor of theta from
the velocity quanta the reader recorded.
"""

import warnings

import numpy as np

from ..binning import cell_index
from ..errors import InputError
from ..snapshot import MAX_LENGTH
from .precision import theta_floor

__all__ = ["cell_theta_floor", "check_solid_fraction", "check_span", "check_three_dimensional", "checked_box", "drifted_in",
           "geometric_eps_bound", "MAX_OVERFULL_FRACTION"]

# More than this fraction of the cells with particles at eps_s > 1 cannot be
# soft-sphere overlap or cells smaller than the particles: the sizes are wrong.
MAX_OVERFULL_FRACTION = 0.1


def checked_box(box, path, what="box"):
    """``box`` (3, 2) if its bounds are finite with each upper above its lower, else an error naming
    ``path``, the file the box came from (a LIGGGHTS bounding-box file, an archive's ``box`` array): a NaN
    bound would otherwise turn the positions clipped against it into NaN, said as "non-finite positions"."""
    box = np.asarray(box, dtype=np.float64)
    if box.shape != (3, 2) or not np.all(np.isfinite(box)) or not np.all(box[:, 1] > box[:, 0]):
        raise InputError(f"{what} {box.tolist()}: expected finite bounds, each upper above its lower", path=path)
    if np.any(np.abs(box) > MAX_LENGTH):  # as the Snapshot refuses it, but naming where the box came from
        raise InputError(f"{what} {box.tolist()}: bounds beyond {MAX_LENGTH:.0e} m (wrong units?)", path=path)
    return box


def drifted_in(pos, box, periodic, d, path, kind, skin=0.0):
    """Clip centres at most one diameter (or ``skin``: LAMMPS's default neighbour skin where the box is
    LIGGGHTS's, see ``lammps_block.DEFAULT_SKIN``) outside a face of the box along an axis not declared
    periodic.

    As for text dumps (``lammps_block._check_inside``): LIGGGHTS and LAMMPS re-wrap and re-shrink only
    at neighbour-list rebuilds, so a centre may lie a fraction of the skin outside, and so do the
    exports of other codes. ``kind`` (e.g. "VTK files", "tables"; None: an input that says which axes
    are periodic) carry no boundary flags, so the axis may also be periodic and not declared: the
    warning says so (the grid would otherwise refuse the
    particle with advice to widen it, wrong for a periodic axis). If any centre lies farther out along
    an axis, nothing moves along it: the grid's error names the first.
    """
    checked_box(box, path)  # before any clipping against it
    dmax = float(np.max(d, initial=0.0))
    tol = max(dmax, float(skin))
    out = pos
    for a in range(3):
        lo, hi = box[a]
        if periodic[a] or not len(pos):
            continue
        mn, mx = pos[:, a].min(), pos[:, a].max()  # NaN where any is: the reader refuses those, nothing moves
        if (mn >= lo and mx <= hi) or not (mn >= lo - tol and mx <= hi + tol):
            continue
        if out is pos:
            out = pos.copy()
        out[:, a] = np.clip(pos[:, a], lo, hi)
        axis = "xyz"[a]
        advice = f"; {kind} carry no boundary flags: if {axis} is periodic, pass --periodic {axis}" if kind else ""
        how = "less than a diameter" if max(lo - mn, mx - hi) <= dmax else \
            f"up to {max(lo - mn, mx - hi):.3g} m, less than the default neighbour skin,"
        warnings.warn(f"{path}: particles {how} outside the box along {axis} (between "
                      f"neighbour-list rebuilds) were moved onto its face{advice}", stacklevel=4)
    return out


def cell_theta_floor(snapshot, grid, cells=None):
    """Per-cell theta floor [m^2/s^2] shaped like the grid, or None if the reader recorded no quanta.

    Uses the centre mapping (the cell of each particle's centre); ``cells``: those cells if known
    already (:func:`neqdiag.binning.cell_index`'s array, as the binning gives it on the way).
    """
    q = snapshot.attrs.get("velocity_quantum")
    if q is None or snapshot.n_particles == 0:
        return None
    cell = cell_index(snapshot.positions, grid, source=snapshot.source) if cells is None else cells
    return theta_floor(q, cell, grid.n_cells).reshape(grid.shape)


def check_solid_fraction(fields, snapshot, grid):
    """Refuse (or, where the geometry allows it, warn about) many cells with eps_s > 1.

    Counting particles by their centres, a cell can hold more sphere volume than its own: the
    spheres whose centres lie in it stay inside the cell grown by a diameter on each axis, so
    eps_s <= 0.7405 (the densest packing) * prod(1 + d / h) for cells h wide, which exceeds 1
    below about 9 diameters. A cell beyond that bound (with a 10 % margin for soft-sphere
    overlap) cannot hold non-overlapping spheres of these sizes: the sizes are in the wrong unit.
    """
    count = fields["count"].values
    eps = fields["eps_s"].values
    solids = count > 0
    n_solid = int(solids.sum())
    over = int(np.count_nonzero(eps[solids] > 1.0))
    if n_solid == 0 or over <= MAX_OVERFULL_FRACTION * n_solid:
        return
    src = snapshot.source or "input"
    largest = float(eps[solids].max())
    msg = (f"{src}: eps_s > 1 in {over} of {n_solid} cells with particles (largest {largest:.3g}): "
           "the radius/diameter values are probably in the wrong unit (a diameter in a 'radius' column, "
           "or mm in an SI dump?); check the file, --units and --diameter")
    # particles wider than the whole box cannot be real either
    box_edge = float(np.min(snapshot.box[:, 1] - snapshot.box[:, 0]))
    if largest > geometric_eps_bound(snapshot.diameters, grid) or float(np.mean(snapshot.diameters)) > box_edge:
        raise InputError(msg)
    warnings.warn(msg + " (the cells are not much larger than the particles, so this may be real)",
                  stacklevel=3)


# particles that span less than this share of the grid along every axis: a box and positions in different
# units (a box given in mm numbers, read as metres, puts every particle in one corner cell)
MIN_SPAN = 1e-2
MIN_SPAN_PARTICLES = 10


def check_span(snapshot, grid):
    """Warn where the particles (at least :data:`MIN_SPAN_PARTICLES`) span less than :data:`MIN_SPAN` of
    the grid along every axis: the analysis of such a frame puts them in a cell or two, which is seldom what
    was meant, and the likeliest cause is a box in another unit than the positions (``--box`` in mm numbers,
    a box without a unit)."""
    if snapshot.n_particles < MIN_SPAN_PARTICLES:
        return
    pos = snapshot.positions
    lengths = grid.hi - grid.lo
    # A sample's span never exceeds the whole's: where ~1000 evenly spread particles already span enough
    # along some axis, so do all (exact, and ~100x cheaper than a min and max over an (N, 3) array's
    # axis 0, which took 2 ms a 100k-particle frame, 5 % of its analysis).
    sample = pos[::max(1, len(pos) // 1024)]
    if np.any(np.ptp(sample, axis=0) >= MIN_SPAN * lengths):
        return
    span = pos.max(axis=0) - pos.min(axis=0)
    share = span / lengths
    if np.all(share < MIN_SPAN):
        src = snapshot.source or "input"
        warnings.warn(f"{src}: its {snapshot.n_particles} particles span at most {float(share.max()):.2g} of the grid "
                      f"along every axis ({' x '.join(f'{v:.3g}' for v in span)} m in "
                      f"{' x '.join(f'{v:.3g}' for v in lengths)} m): are the box (--box, or the file's) and the "
                      "positions in the same unit?", stacklevel=3)


def check_three_dimensional(snapshot):
    """Refuse a LAMMPS two-dimensional run: every particle at z = 0 exactly, none moving along z, z periodic.

    LAMMPS's ``dimension 2`` requires a periodic z and keeps z = 0 and vz = 0 exactly; the dump does
    not say it is 2-D. The criteria are three-dimensional (eps_s: sphere volume per cell volume, theta
    over three velocity components, the 3-D kinetic theory), so such a run gave numbers that depended
    on the box's arbitrary z extent (p(I_s) 0.998 in a box one diameter deep, 0.000 in LAMMPS's usual
    -0.5 0.5). Only that signature is refused: a 3-D run's frame whose particles happen to lie in one
    plane at rest (a frozen floor before the insertion, a lattice created at rest, a hopper emptied
    down to its floor) is analysed as what it is. One particle, or none, says nothing of the dimension.
    The MercuryDPM reader refuses 2-D files on their header. Particles that lie in one plane, none moving
    across it, some moving in it, in any other file (another code's 2-D run written with z = 0, or a
    monolayer) are analysed with a warning: the numbers depend on the box's depth across the plane.
    """
    pos, vel = snapshot.positions, snapshot.velocities
    if len(pos) < 2:
        return
    planar = [a for a in range(3) if _in_a_plane(pos[:, a], vel[:, a])]
    if not planar:
        return
    if planar[-1] != 2 or pos[0, 2] != 0 or not snapshot.periodic[2]:  # (z = 0: refused whatever x and y do)
        _warn_planar(snapshot, planar[-1])
        return
    raise InputError(
        f"{snapshot.source or 'input'}: all {len(pos)} particles lie at z = 0 in a z-periodic box and none "
        "moves along z (vz = 0): a LAMMPS two-dimensional run ('dimension 2'); neqdiag's criteria are "
        "three-dimensional (eps_s by sphere volume per cell volume, theta over three velocity components), "
        "so its results would depend on the box's z extent: not analysed")


def _in_a_plane(x, v):
    """Whether every particle has the same coordinate ``x`` and a zero velocity ``v`` along one axis (O(1)
    for almost every 3-D frame: its first, middle and last particles differ)."""
    x0 = x[0]
    if x[-1] != x0 or x[len(x) // 2] != x0:
        return False
    return not np.any(x != x0) and not np.any(v)


# particles a frame needs for the planar warning: two or three at one height say nothing of the dimension
PLANAR_MIN = 10


def _warn_planar(snapshot, axis):
    """A frame whose particles all lie in one plane and none moves across it (another DEM code's 2-D run,
    or a monolayer) whose particles move in the plane, not all alike: analysed, with what its numbers
    depend on. At rest (a frozen layer, a lattice created at rest) or moving as one (a wall of particles
    before the insertion) it says nothing."""
    name = "xyz"[axis]
    v = snapshot.velocities
    if len(v) < PLANAR_MIN or not np.any(v.max(axis=0) != v.min(axis=0)):
        return
    lo, hi = snapshot.box[axis]
    warnings.warn(f"{snapshot.source or 'input'}: all {len(snapshot.positions)} particles lie in the plane "
                  f"{name} = {snapshot.positions[0, axis]:g} m and none moves along {name}: a two-dimensional run "
                  f"(disks), or a monolayer? The criteria are three-dimensional: eps_s counts spheres in the "
                  f"box's depth along {name} ({hi - lo:g} m) and theta averages three velocity components, so for "
                  "a 2-D run the numbers depend on that depth", stacklevel=3)


def geometric_eps_bound(diameters, grid, *, overlap_margin=1.1):
    """The largest centre-binned eps_s that spheres of these ``diameters`` can give on ``grid`` [-].

    0.7405 (pi / sqrt(18), the densest packing of equal spheres) times the volume of a cell grown by
    the largest diameter along each axis over its own volume, times ``overlap_margin`` (soft spheres
    overlap by a few per cent of their volume).

    >>> from neqdiag import Grid
    >>> round(geometric_eps_bound([1.0], Grid(((0, 30), (0, 30), (0, 30)), (10, 10, 10))), 3)
    1.93
    """
    d = float(np.max(diameters)) if np.size(diameters) else 0.0
    with np.errstate(over="ignore"):  # spheres 1e100 cells wide: no bound (inf), not a RuntimeWarning
        grow = np.prod(1.0 + d / np.asarray(grid.spacing, dtype=float))
        return float(np.pi / np.sqrt(18.0) * grow * overlap_margin)


def first_duplicate(ids):
    """(index of a repeated id, index of its first occurrence), or None when every id is unique.

    O(N) for compact ids (a mark per value: a byte each, a fraction of a count per value's eight), else
    one sort, which also runs to name the pair when one repeats.
    """
    ids = np.asarray(ids)
    if not len(ids):
        return None
    lo, hi = ids.min(), ids.max()
    if 0 <= lo and hi < 8 * len(ids):
        seen = np.zeros(int(hi) + 1, dtype=bool)
        seen[ids] = True
        if np.count_nonzero(seen) == len(ids):
            return None
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if not len(dup):
        return None
    return int(order[dup[0] + 1]), int(order[dup[0]])
