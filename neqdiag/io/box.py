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
"""

import numpy as np

from ..errors import NeqdiagError

__all__ = ["triclinic_from_bounds", "orthogonal_cell"]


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
