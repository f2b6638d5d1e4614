"""Map particles to cell fields: solid fraction, density, velocity, granular temperature.

Implements the particle-to-cell averages of section 3.2 of Zhao & Wang
(seed 002): for the N particles of a cell of volume V,

    eps_s = sum(pi d^3 / 6) / V,  n = N / V,
    u_k = sum(v_k) / N,  theta_k = sum((v_k - u_k)^2) / N,
    theta = (theta_x + theta_y + theta_z) / 3.

theta is accumulated from deviations about the cell mean (two passes), never
as <v^2> - <v>^2, which cancels catastrophically when the mean flow is much
faster than the fluctuations.
"""

import numpy as np
import xarray as xr

from .errors import NeqdiagError
from .grid import AXES, Grid

__all__ = ["bin_particles", "cell_index", "METHODS"]

# Tolerance for particles a hair outside a non-periodic box: the dump prints
# positions with finite precision (default %g: 6 significant digits).
_EDGE_TOL = 1e-5


def cell_index(positions, grid, *, source=""):
    """Flat cell index of each particle by its centre.

    Periodic axes wrap; on non-periodic axes positions within a relative
    tolerance of the edge are clipped into the edge cell and anything further
    out is an error (the grid must cover every particle).
    """
    pos = np.asarray(positions, dtype=np.float64)
    lo, hi, h = grid.lo, grid.hi, grid.spacing
    idx = np.empty(pos.shape, dtype=np.int64)
    for a in range(3):
        n = grid.shape[a]
        rel = (pos[:, a] - lo[a]) / h[a]
        if grid.periodic[a]:
            i = np.floor(rel).astype(np.int64) % n
        else:
            tol = _EDGE_TOL * n
            out = (rel < -tol) | (rel > n + tol)
            if np.any(out):
                k = int(np.argmax(out))
                raise NeqdiagError(
                    f"{source + ': ' if source else ''}{int(out.sum())} particle(s) lie outside the "
                    f"non-periodic {AXES[a]} range [{lo[a]:.6g}, {hi[a]:.6g}] m of the grid "
                    f"(first: particle index {k} at {AXES[a]} = {pos[k, a]:.6g} m); "
                    "give grid bounds that cover them"
                )
            i = np.clip(np.floor(rel).astype(np.int64), 0, n - 1)
        idx[:, a] = i
    return np.ravel_multi_index(idx.T, grid.shape)


def _centre_weights(snapshot, grid):
    """Centre mapping: each particle belongs wholly to the cell of its centre."""
    return cell_index(snapshot.positions, grid, source=snapshot.source)


METHODS = {"centre": _centre_weights}


def _attrs(units, long_name):
    return {"units": units, "long_name": long_name}


def bin_particles(snapshot, grid, *, method="centre"):
    """Bin one snapshot to cell fields on ``grid``.

    Parameters
    ----------
    snapshot : Snapshot
        Particles in SI units.
    grid : Grid
        Cells to bin to; must cover every particle on non-periodic axes.
    method : str, default 'centre'
        Particle-to-cell mapping. ``'centre'`` is the seed's: a particle
        counts wholly in the cell holding its centre.

    Returns
    -------
    xarray.Dataset
        Dims (x, y, z) with ``count`` [-], ``eps_s`` [-], ``n`` [1/m^3],
        ``d_p`` [m] (number-mean diameter), ``u_x, u_y, u_z`` [m/s],
        ``theta_x, theta_y, theta_z, theta`` [m^2/s^2]. Cells without
        particles have eps_s = n = 0 and NaN for the other fields; cells with
        one particle have theta = 0 (seed definition).
    """
    if method not in METHODS:
        raise NeqdiagError(f"unknown binning method {method!r}; expected one of {', '.join(METHODS)}")
    if not isinstance(grid, Grid):
        raise TypeError("grid must be a neqdiag.Grid")
    cell = METHODS[method](snapshot, grid)
    ncell, vol = grid.n_cells, grid.cell_volume
    count = np.bincount(cell, minlength=ncell).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(count > 0, 1.0 / count, np.nan)
        fields = {
            "count": count,
            "eps_s": np.bincount(cell, snapshot.volumes, ncell) / vol,
            "n": count / vol,
            "d_p": np.bincount(cell, snapshot.diameters, ncell) * inv,
        }
        theta = np.zeros(ncell)
        for k, name in enumerate(AXES):
            v = snapshot.velocities[:, k]
            u = np.bincount(cell, v, ncell) * inv
            dev = v - u[cell]  # second pass: deviations about the cell mean
            th = np.bincount(cell, dev * dev, ncell) * inv
            fields[f"u_{name}"] = u
            fields[f"theta_{name}"] = th
            theta += th
        fields["theta"] = theta / 3.0
    meta = {
        "count": _attrs("1", "number of particle centres in the cell"),
        "eps_s": _attrs("1", "solid volume fraction"),
        "n": _attrs("m-3", "particle number density"),
        "d_p": _attrs("m", "number-mean particle diameter"),
        "theta": _attrs("m2 s-2", "granular temperature (theta_x + theta_y + theta_z) / 3"),
    }
    for name in AXES:
        meta[f"u_{name}"] = _attrs("m s-1", f"mean particle velocity, {name} component")
        meta[f"theta_{name}"] = _attrs("m2 s-2", f"velocity variance about the cell mean, {name}")
    data = {k: (AXES, v.reshape(grid.shape), meta[k]) for k, v in fields.items()}
    ds = xr.Dataset(data, coords=grid.coords())
    ds.attrs.update(
        binning_method=method,
        cell_size_m=grid.spacing.tolist(),
        periodic=np.array(grid.periodic, dtype=np.int8),
    )
    return ds
