"""Simulation boxes of dumps: triclinic (sheared) boxes and their orthogonal cell.

A LAMMPS restricted-triclinic box has lattice vectors a = (lx, 0, 0),
b = (xy, ly, 0), c = (xz, yz, lz) from the lower corner (xlo, ylo, zlo).
Dumps print the *bounding box* of that parallelepiped plus the tilts; the
true box follows from the LAMMPS documentation (Howto triclinic):

    xlo = xlo_bound - min(0, xy, xz, xy + xz),  xhi = xhi_bound - max(0, xy, xz, xy + xz)
    ylo = ylo_bound - min(0, yz),               yhi = yhi_bound - max(0, yz)

Every lattice also tiles space with the orthogonal box lx x ly x lz: shift a
point by whole b and c vectors until its y and z lie in the box, then by
whole a vectors until x does. For a Lees-Edwards shear (``fix deform ... xy
... remap v``) the particles then bin into horizontal layers of constant
mean velocity. Shifting by b or c changes the particle's velocity by the
rate of change of that vector (``remap v``): LAMMPS does the same when it
re-wraps an atom, so the velocity of every particle shifted here gets the
same correction.

LAMMPS 2024+ can also write a *general* triclinic box (``BOX BOUNDS abc
origin``, and OVITO's LAMMPS dump export always does): the rows are the edge
vectors a, b, c, each followed by one component of the origin, and the
coordinates are in the frame of those vectors. In LAMMPS's restricted
orientation (a along +x, b in the xy plane with b_y > 0, c_z > 0) that is
the restricted box above (:func:`restricted_from_general`); a box rotated out
of it is refused rather than rotated, because the analysis grid would then
be axis-aligned in another frame than the one the user knows.

LAMMPS also names how each side of the box moves (``boundary``): ``p``
periodic, ``f`` fixed, ``s`` shrink-wrapped, ``m`` shrink-wrapped with a
minimum. A snapshot keeps them as its reader found them, in
``attrs['boundary']`` ("pp pp fm": lower and upper side of x, y, z); a
reader of another format may fill it too (H5MD: ``box/neqdiag_boundary``,
which neqdiag writes). :func:`boundary_flags` reads it back, checked
against the snapshot's periodic axes; :func:`shrink_wrapped` names the axes
whose box follows the particles, which the analysis grid must then cover in
every frame.
"""

import numbers

import numpy as np

from ..errors import NeqdiagError

__all__ = ["triclinic_from_bounds", "restricted_from_general", "GeneralBoxError", "orthogonal_cell", "parse_boundary",
           "boundary_flags", "shrink_wrapped", "periodic_flags"]

_LETTERS = frozenset("pfsm")  # LAMMPS's boundary styles: periodic, fixed, shrink-wrapped, shrink-wrapped with a minimum


def periodic_flags(periodic, what="periodic"):
    """(x, y, z) booleans from a readers' ``periodic`` option: three flags, or the letters of the periodic
    axes as the command line's ``--periodic`` takes them (``"xy"``; ``""`` for none); None stays None.

    >>> periodic_flags("xz"), periodic_flags([1, 0, 0])
    ((True, False, True), (True, False, False))
    """
    if periodic is None:
        return None
    if isinstance(periodic, str):
        if set(periodic.lower()) - set("xyz"):
            raise NeqdiagError(f"{what}: expected some of the axes x, y, z (such as 'xy'), found {periodic!r}")
        return tuple(a in periodic.lower() for a in "xyz")
    flags = np.asarray(periodic, dtype=object).reshape(-1) if np.ndim(periodic) else None
    # flags as booleans or numbers (1, 0, 1.0: what bool() took before); not strings, whose bool() is their length's
    if flags is None or len(flags) != 3 or not all(isinstance(f, (bool, np.bool_, numbers.Real)) for f in flags):
        raise NeqdiagError(f"{what}: expected three flags (x, y, z) or the periodic axes' letters (such as 'xy'), "
                           f"found {periodic!r}")
    return tuple(bool(f) for f in flags)


def parse_boundary(value, periodic=None):
    """Three LAMMPS boundary flags (``("pp", "pp", "fm")``) from ``value``, or None where it is not that.

    ``value``: text ("pp pp fm") or a sequence of three two-letter flags (str or bytes). A flag is a
    letter of ``pfsm`` for each side; ``p`` goes on both sides or neither (LAMMPS allows nothing else).
    With ``periodic`` (three bools) the flags must also agree with it: ``pp`` exactly on the periodic
    axes.
    """
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="replace")
    if isinstance(value, str):
        value = value.split()
    try:
        flags = tuple(f.decode("ascii", errors="replace") if isinstance(f, bytes) else str(f) for f in value)
    except TypeError:
        return None
    if len(flags) != 3 or any(len(f) != 2 or not set(f) <= _LETTERS or (f[0] == "p") != (f[1] == "p")
                              for f in flags):
        return None
    if periodic is not None and tuple(f == "pp" for f in flags) != tuple(bool(p) for p in periodic):
        return None
    return flags


def boundary_flags(snapshot):
    """The LAMMPS boundary flags of a snapshot's box: those its reader found (``attrs['boundary']``) where
    they agree with its periodic axes, else ``pp`` on the periodic axes and ``ff`` on the others."""
    flags = parse_boundary(snapshot.attrs.get("boundary"), snapshot.periodic)
    return flags or tuple("pp" if p else "ff" for p in snapshot.periodic)


def shrink_wrapped(flags, periodic):
    """Axes (0, 1, 2) whose box is shrink-wrapped (``s`` or ``m`` on either side) by the flags; [] without flags."""
    flags = parse_boundary(flags, periodic) if flags is not None else None
    return [a for a, f in enumerate(flags or ()) if not periodic[a] and any(c in "sm" for c in f)]


def triclinic_from_bounds(bounds):
    """True box (3, 2) and tilts (xy, xz, yz) from the bounding-box lines of a dump.

    Parameters
    ----------
    bounds : array_like, shape (3, 3)
        ``xlo_bound xhi_bound xy``, ``ylo_bound yhi_bound xz``,
        ``zlo_bound zhi_bound yz`` as printed by LAMMPS.

    Examples
    --------
    A unit cube sheared by xy = 0.25: the bounding box spans x in [0, 1.25].

    >>> box, tilt = triclinic_from_bounds([[0, 1.25, 0.25], [0, 1, 0], [0, 1, 0]])
    >>> box.tolist(), tilt.tolist()
    ([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]], [0.25, 0.0, 0.0])
    """
    b = np.asarray(bounds, dtype=np.float64)
    xy, xz, yz = b[0, 2], b[1, 2], b[2, 2]
    box = np.array([
        [b[0, 0] - min(0.0, xy, xz, xy + xz), b[0, 1] - max(0.0, xy, xz, xy + xz)],
        [b[1, 0] - min(0.0, yz), b[1, 1] - max(0.0, yz)],
        [b[2, 0], b[2, 1]],
    ])
    return box, np.array([xy, xz, yz])


# Off-axis components of a, b (a_y, a_z, b_z) up to this fraction of the longest edge count as zero:
# reading such a box as restricted leaves out a rotation by at most ~1e-12 rad, which moves no point by
# more than 1e-12 box lengths: a millionth of the 6-digit precision LAMMPS prints by default, and below
# anything a particle-scale analysis resolves. Writers that compute the vectors by a rotation of the
# restricted box leave residues of a few ulps (~1e-16 relative) there; LAMMPS and OVITO write exact zeros.
RESTRICTED_TOLERANCE = 1e-12


class GeneralBoxError(NeqdiagError):
    """A general triclinic box that is not in LAMMPS's restricted orientation; ``row`` is the edge
    vector at fault (0, 1, 2 for a, b, c)."""

    def __init__(self, message, row):
        super().__init__(message)
        self.row = row


def restricted_from_general(vectors, origin):
    """True box (3, 2) and tilts (xy, xz, yz) of a general triclinic box in restricted orientation.

    Parameters
    ----------
    vectors : array_like, shape (3, 3)
        Edge vectors a, b, c as rows, as ``ITEM: BOX BOUNDS abc origin`` prints them
        (the first three numbers of its three lines).
    origin : array_like of 3 float
        The lower corner (the last number of each line).

    Returns
    -------
    box, tilt : ndarray
        ``[[ox, ox + a_x], [oy, oy + b_y], [oz, oz + c_z]]`` and ``(b_x, c_x, c_y)``: the
        restricted box with lattice vectors a, b, c (see :func:`triclinic_from_bounds`).

    Raises
    ------
    GeneralBoxError
        If a is not along +x, b not in the xy plane with b_y > 0, or c_z <= 0 (a rotated or
        left-handed box), or a value is not finite.

    Examples
    --------
    >>> box, tilt = restricted_from_general([[1, 0, 0], [0.25, 2, 0], [0, -0.5, 3]], [-1, 0, 0.5])
    >>> box.tolist(), tilt.tolist()
    ([[-1.0, 0.0], [0.0, 2.0], [0.5, 3.5]], [0.25, 0.0, -0.5])
    """
    v = np.asarray(vectors, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float64)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(o))):
        row = int(np.argmax(~(np.isfinite(v).all(axis=1) & np.isfinite(o))))
        raise GeneralBoxError(f"the general triclinic box has a value that is not finite in edge vector "
                              f"{'abc'[row]} or the origin", row)
    tol = RESTRICTED_TOLERANCE * float(np.max(np.abs(v)))
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = v
    bad = [not (ax > 0 and abs(ay) <= tol and abs(az) <= tol), not (by > 0 and abs(bz) <= tol), not cz > 0]
    if any(bad):
        row = bad.index(True)
        raise GeneralBoxError(
            f"general triclinic box ('BOX BOUNDS abc origin') not in LAMMPS's restricted orientation (a along +x, "
            f"b in the xy plane with b_y > 0, c_z > 0): found {'abc'[row]} = ({v[row, 0]:g}, {v[row, 1]:g}, "
            f"{v[row, 2]:g}); neqdiag bins in axis-aligned cells and does not rotate particles: write the dump "
            "without 'dump_modify triclinic/general yes' (LAMMPS then writes the restricted box, 'BOX BOUNDS xy "
            "xz yz', and coordinates in it), or rotate the system into that orientation before exporting it", row)
    with np.errstate(over="ignore"):  # an overflowing upper bound is refused by the caller's bounds check
        box = np.array([[o[0], o[0] + ax], [o[1], o[1] + by], [o[2], o[2] + cz]])
    return box, np.array([bx, cx, cy])


def _lattice(box, tilt):
    lx, ly, lz = box[:, 1] - box[:, 0]
    xy, xz, yz = tilt
    return np.array([[lx, 0.0, 0.0], [xy, ly, 0.0], [xz, yz, lz]])  # rows a, b, c


def orthogonal_cell(positions, velocities, box, tilt, periodic, tilt_rate=None):
    """Map particles of a triclinic periodic box into its orthogonal cell.

    Parameters
    ----------
    positions, velocities : ndarray, shape (N, 3)
        Particle positions and velocities (any consistent units).
    box : ndarray, shape (3, 2)
        The true box (lower corner and lx, ly, lz), from :func:`triclinic_from_bounds`.
    tilt : array_like of 3 float
        Tilt factors xy, xz, yz.
    periodic : tuple of 3 bool
    tilt_rate : array_like of 3 float, optional
        d(xy, xz, yz)/dt [length/time]: the velocity change of a particle
        shifted by one b or c vector. None if unknown.

    Returns
    -------
    positions, velocities : ndarray
        Positions in the orthogonal box and velocities corrected for the
        b and c shifts.
    n_shifted : int
        Particles shifted by b or c (those LAMMPS had not yet re-wrapped).
        Their velocity correction needs ``tilt_rate``.
    """
    tilt = np.asarray(tilt, dtype=np.float64)
    if not np.any(tilt):
        return positions, velocities, 0
    lat = _lattice(box, tilt)
    if not periodic[0]:
        raise NeqdiagError("a tilted (triclinic) box needs a periodic x axis to map it to an orthogonal cell")
    pos = np.array(positions, dtype=np.float64)
    vel = np.array(velocities, dtype=np.float64)
    lo = box[:, 0]
    shifted = np.zeros(len(pos), dtype=bool)
    # c first (it moves y and x), then b (it moves x), then a
    for axis, vec, rate_of in ((2, lat[2], (1, 2)), (1, lat[1], (0,))):
        k = np.floor((pos[:, axis] - lo[axis]) / lat[axis, axis])
        if not periodic[axis] or not np.any(k):
            continue
        pos -= k[:, None] * vec
        moved = k != 0
        shifted |= moved
        if tilt_rate is not None:
            rate = np.zeros(3)
            if axis == 2:
                rate[0], rate[1] = tilt_rate[1], tilt_rate[2]
            else:
                rate[0] = tilt_rate[0]
            vel -= k[:, None] * rate
    pos[:, 0] = lo[0] + np.mod(pos[:, 0] - lo[0], lat[0, 0])
    return pos, vel, int(shifted.sum())
