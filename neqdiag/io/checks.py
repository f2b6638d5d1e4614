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
from .precision import theta_floor

__all__ = ["cell_theta_floor", "check_solid_fraction", "MAX_OVERFULL_FRACTION"]

# More than this fraction of the cells with particles at eps_s > 1 cannot be
# soft-sphere overlap or cells smaller than the particles: the sizes are wrong.
MAX_OVERFULL_FRACTION = 0.1


def cell_theta_floor(snapshot, grid):
    """Per-cell theta floor [m^2/s^2] shaped like the grid, or None if the reader recorded no quanta.

    Uses the centre mapping (the cell of each particle's centre).
    """
    q = snapshot.attrs.get("velocity_quantum")
    if q is None or snapshot.n_particles == 0:
        return None
    cell = cell_index(snapshot.positions, grid, source=snapshot.source)
    return theta_floor(q, cell, grid.n_cells).reshape(grid.shape)


def check_solid_fraction(fields, snapshot, grid):
    """Refuse (or, for cells smaller than the particles, warn about) many cells with eps_s > 1."""
    count = fields["count"].values
    eps = fields["eps_s"].values
    solids = count > 0
    n_solid = int(solids.sum())
    over = int(np.count_nonzero(eps[solids] > 1.0))
    if n_solid == 0 or over <= MAX_OVERFULL_FRACTION * n_solid:
        return
    src = snapshot.source or "input"
    msg = (f"{src}: eps_s > 1 in {over} of {n_solid} cells with particles (largest {eps.max():.3g}): "
           "the radius/diameter values are probably in the wrong unit (a diameter in a 'radius' column, "
           "or mm in an SI dump?); check the file, --units and --diameter")
    # cells well above the particle volume cannot be overfull by geometry; particles wider than the
    # whole box cannot be real
    box_edge = float(np.min(snapshot.box[:, 1] - snapshot.box[:, 0]))
    if grid.cell_volume > float(np.mean(snapshot.volumes)) * 2.0 or float(np.mean(snapshot.diameters)) > box_edge:
        raise InputError(msg)
    warnings.warn(msg + " (the cells are not much larger than the particles, so this may be real)",
                  stacklevel=3)
