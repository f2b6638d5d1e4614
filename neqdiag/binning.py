"""Map particles to cell fields: solid fraction, density, velocity, granular temperature.

Implements the particle-to-cell averages of section 3.2 of Zhao & Wang
(seed 002): for the N particles of a cell of volume V,

    eps_s = sum(pi d^3 / 6) / V,  n = N / V,
    u_k = sum(v_k) / N,  theta_k = sum((v_k - u_k)^2) / N,
    theta = (theta_x + theta_y + theta_z) / 3.

Every mapping (registry :data:`METHODS`) is written as shares a_pc >= 0 of
particle p in cell c with sum_c a_pc = 1, so mass and momentum are conserved
to round-off. The seed's ``centre`` mapping has a_pc = 1 in the cell of the
centre; ``volume`` shares the sphere's volume among the cells it overlaps
(:mod:`neqdiag.overlap`); ``gaussian`` uses a normalised Gaussian kernel
(:mod:`neqdiag.kernel`). With weights w_pc = a_pc m_p (m_p = 1 for the
seed's number average, the particle mass for ``weighting='mass'``):

    count = sum_p a_pc,  eps_s = sum_p a_pc pi d_p^3 / 6 / V,  n = count / V,
    u = sum w v / sum w,  theta_k = sum w (v_k - u_k)^2 / sum w.

theta is accumulated from deviations about the mean (two passes), never as
<v^2> - <v>^2, which cancels catastrophically when the mean flow is much
faster than the fluctuations. ``unbiased=True`` divides by
sum w - sum w^2 / sum w instead of sum w, which is N - 1 for the number
average (the N / (N - 1) correction) and the Kish effective count otherwise.

The centre mapping has a C fast path (neqdiag/_ext/fastbin.c, built at
install when a compiler is available): one pass for the cell index and every
sum, a second for the deviations about the cell means, with the same
floating-point operations in the same order as the numpy path here, so the
results are bit-identical; without it the numpy path runs.
"""

import math
import os
import warnings

import numpy as np

from ._xr import grid_axes, on_axes
from .errors import NeqdiagError
from .grid import AXES, Grid
from .kernel import CUTOFF, gaussian_layers
from .overlap import piece_fractions
from .snapshot import NO_VELOCITIES

try:
    from ._ext._fastbin import cell_index as _c_cell_index, centre_fields as _c_centre_fields
except ImportError:  # no compiler at install time
    _c_cell_index = _c_centre_fields = None

__all__ = ["bin_particles", "cell_index", "METHODS", "WEIGHTINGS", "HAVE_FAST_BINNING"]

HAVE_FAST_BINNING = _c_centre_fields is not None

# Tolerance for particles a hair outside a non-periodic box: the dump prints
# positions with finite precision (default %g: 6 significant digits).
_EDGE_TOL = 1e-5


def _geometry(grid):
    """The grid as the C kernels take it: lo, spacing, shape, periodic, edge tolerance."""
    return (tuple(grid.lo.tolist()), tuple(grid.spacing.tolist()), grid.shape, grid.periodic, _EDGE_TOL)


def cell_index(positions, grid, *, source=""):
    """Flat cell index of each particle by its centre.

    Periodic axes wrap; on non-periodic axes positions within a relative
    tolerance of the edge are clipped into the edge cell and anything further
    out is an error (the grid must cover every particle).
    """
    pos = np.asarray(positions, dtype=np.float64)
    if _c_cell_index is not None and pos.ndim == 2 and pos.shape[1] == 3:
        out = np.empty(pos.shape[0], dtype=np.int64)
        if _c_cell_index(pos, *_geometry(grid), out)[0] == 0:
            return out
        # a particle outside the grid (or a non-finite position, which Snapshot refuses before):
        # numpy's path names it
    return _cell_index_numpy(pos, grid, source=source)


def _cell_index_numpy(pos, grid, *, source=""):
    """cell_index in numpy (the fallback and the reference of the C kernel)."""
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
                    f"give grid bounds that cover them (--bounds; or, for an input that holds no box, a --box "
                    f"that does), or --periodic {AXES[a]} if that axis is periodic "
                    "and the input cannot say so (VTK, tables)"
                )
            i = np.clip(np.floor(rel).astype(np.int64), 0, n - 1)
        idx[:, a] = i
    return np.ravel_multi_index(idx.T, grid.shape)


def _centre(snapshot, grid, *, width=None):
    """Centre mapping: each particle belongs wholly to the cell of its centre."""
    if width is not None:
        raise NeqdiagError("the centre mapping takes no kernel width; drop --width or use --method gaussian")
    cell = cell_index(snapshot.positions, grid, source=snapshot.source)
    return [(cell, np.ones(cell.size), None)], {}


def _volume(snapshot, grid, *, width=None):
    """Volume mapping: each sphere shared among the cells it overlaps, by overlap volume.

    Needs cells at least one diameter wide along every axis with more than
    one cell, so that a sphere crosses at most one face per axis (eight
    pieces at most). Along single-cell axes the overlap is whole. Parts of a
    sphere beyond a non-periodic edge count in the edge cell (a particle
    touching a wall); periodic axes wrap.
    """
    if width is not None:
        raise NeqdiagError("the volume mapping takes no kernel width; drop --width or use --method gaussian")
    pos = snapshot.positions
    cell = cell_index(pos, grid, source=snapshot.source)
    idx = np.stack(np.unravel_index(cell, grid.shape), axis=1)
    radius = 0.5 * snapshot.diameters
    q = np.full(pos.shape, -1.0)
    plus = idx.copy()   # cell on the far side of the cutting plane (or the own cell)
    minus = idx.copy()  # cell on the near side
    for a in range(3):
        n, h = grid.shape[a], grid.spacing[a]
        if n == 1:
            continue
        if radius.size and 2 * radius.max() > h * (1 + 1e-12):  # (a frame may hold no particle)
            raise NeqdiagError(
                f"{snapshot.source + ': ' if snapshot.source else ''}the volume mapping needs cells at "
                f"least one particle diameter wide; along {AXES[a]} the cells are {h:.6g} m and the "
                f"largest diameter is {2 * radius.max():.6g} m (use fewer cells or --method centre/gaussian)")
        rel = (pos[:, a] - grid.lo[a]) / h
        if grid.periodic[a]:
            rel = np.mod(rel, n)
        off = (rel - idx[:, a]) * h  # distance from the cell's lower face
        low = off < radius
        high = (h - off) < radius
        q[low, a] = -off[low] / radius[low]  # plane below the centre: own cell is the '+' side
        minus[low, a] = idx[low, a] - 1
        q[high, a] = (h - off[high]) / radius[high]  # plane above: the next cell is '+'
        plus[high, a] = idx[high, a] + 1
        minus[high, a] = idx[high, a]
        for arr in (plus, minus):
            arr[:, a] = np.mod(arr[:, a], n) if grid.periodic[a] else np.clip(arr[:, a], 0, n - 1)
    frac = piece_fractions(q)
    signs = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)])
    layers = []
    for k, s in enumerate(signs):
        keep = np.flatnonzero(frac[:, k] > 0)  # most spheres lie in one or two cells
        if keep.size:
            ijk = np.where(s[None, :] > 0, plus[keep], minus[keep])
            layers.append((np.ravel_multi_index(ijk.T, grid.shape), frac[keep, k], keep))
    return layers, {"volume_quadrature": "exact caps; 8-node Gauss-Legendre in slices where a sphere "
                                         "crosses two or three faces, error < 1e-6 of its volume"}


def _gaussian(snapshot, grid, *, width=None):
    """Gaussian coarse-graining (see :mod:`neqdiag.kernel`)."""
    w = default_width(grid) if width is None else float(width)
    if not np.isfinite(w) or w <= 0:
        raise NeqdiagError(f"the Gaussian kernel width must be a positive length in metres, got {width}")
    cell_index(snapshot.positions, grid, source=snapshot.source)  # same coverage check as the others
    _check_kernel(w, grid, snapshot.n_particles)
    layers, cutoff = gaussian_layers(snapshot.positions, grid, w)
    return layers, {"kernel_width_m": w, "kernel_cutoff_widths": cutoff,
                    "kernel": "separable Gaussian exp(-x^2/(2 w^2)) per axis, truncated at "
                              f"{cutoff:g} w, normalised over the grid per particle"}


def _memory_bytes():
    """This machine's memory [bytes] (8 GiB where the system does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def _check_kernel(w, grid, n):
    """Refuse a kernel wider than the grid, or one whose shares would not fit in memory.

    Each particle is shared among prod(floor(6 w / h) + 1) cells (axes of several cells), all held at
    once (16 bytes each): a width of a box length made one 2500-particle frame take 47 s and 1.4 GB, and
    a run of them grow past 7 GB. The bound is half the machine's memory, so the default width (64 cells a
    particle in 3-D, ~1 kB) bins frames of millions of particles.
    """
    multi = [a for a in range(3) if grid.shape[a] > 1]
    extent = max((grid.bounds[a][1] - grid.bounds[a][0] for a in multi), default=0.0)
    if multi and w > extent:
        raise NeqdiagError(f"the Gaussian kernel width {w:g} m exceeds the grid ({extent:g} m along its longest "
                           "axis of several cells): every cell would average the whole box; give a --width below "
                           "the structures to resolve (default: half a cell)")
    shared = math.prod(int(np.floor(2 * CUTOFF * w / grid.spacing[a])) + 1 for a in multi)
    need, have = 16.0 * shared * n, 0.5 * _memory_bytes()
    if need > have:
        raise NeqdiagError(f"a Gaussian kernel of width {w:g} m shares each of the {n} particles among {shared} "
                           f"cells ({need / 2**30:.1f} GiB of shares for one frame, above half this machine's "
                           f"memory, {have / 2**30:.1f} GiB): give a smaller --width")


def default_width(grid):
    """Default Gaussian kernel width: half the smallest cell size over the axes with several cells [m]."""
    h = [grid.spacing[a] for a in range(3) if grid.shape[a] > 1] or list(grid.spacing)
    return 0.5 * float(min(h))


METHODS = {"centre": _centre, "volume": _volume, "gaussian": _gaussian}
WEIGHTINGS = ("number", "mass")


def _attrs(units, long_name):
    return {"units": units, "long_name": long_name}


def _take(values, pidx):
    return values if pidx is None else values[pidx]


def _accumulate(layers, values, ncell):
    """sum over layers of bincount(cell, share * values).

    A layer is (cell index, share, particle subset or None for all)."""
    out = np.zeros(ncell)
    for cell, share, pidx in layers:
        out += np.bincount(cell, share * _take(values, pidx), ncell)
    return out


def _sums_numpy(layers, snapshot, weight, volumes, ncell, *, at_particles):
    """Per-cell sums of any mapping's layers, two passes (numpy).

    Returns count, sum of volumes, sum of diameters, w1 = sum w, w2 = sum w^2,
    the means u_k = sum w v_k / w1 (NaN where w1 = 0) and t_k = sum w (v_k - u_k)^2 (about each cell's
    own mean: corrected for the mean's rounding, :func:`_corrected`).
    """
    count = _accumulate(layers, np.ones(snapshot.n_particles), ncell)
    vol_sum = _accumulate(layers, volumes, ncell)
    d_sum = _accumulate(layers, snapshot.diameters, ncell)
    w1 = _accumulate(layers, weight, ncell)
    w2 = np.zeros(ncell)
    for cell, share, pidx in layers:
        w2 += np.bincount(cell, (share * _take(weight, pidx)) ** 2, ncell)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(w1 > 0, 1.0 / w1, np.nan)
    u, t = [], []
    for k in range(3):
        v = snapshot.velocities[:, k]
        u_k = _accumulate(layers, weight * v, ncell) * inv
        if at_particles:  # the mean flow interpolated to each particle with the same shares
            u_p = np.zeros(v.size)
            for cell, share, pidx in layers:
                contrib = share * np.nan_to_num(u_k[cell])
                if pidx is None:
                    u_p += contrib
                else:
                    u_p[pidx] += contrib  # indices are unique within a layer
            t_k = _accumulate(layers, weight * (v - u_p) ** 2, ncell)
        else:  # deviations about each cell's own mean
            t_k, s_k = np.zeros(ncell), np.zeros(ncell)
            for cell, share, pidx in layers:
                dev = _take(v, pidx) - u_k[cell]
                wd = share * _take(weight, pidx) * dev
                t_k += np.bincount(cell, wd * dev, ncell)
                s_k += np.bincount(cell, wd, ncell)
            t_k = _corrected(t_k, s_k, inv)
        u.append(u_k)
        t.append(t_k)
    return count, vol_sum, d_sum, w1, w2, u, t, *_identical(layers, snapshot.velocities, ncell)


def _corrected(t, s, inv):
    """sum w dev^2 - (sum w dev)^2 / w1: the corrected two-pass sum of squares (Chan, Golub & LeVeque 1983).

    ``t`` = sum w dev^2 and ``s`` = sum w dev about the rounded cell mean, ``inv`` = 1 / w1. The mean's
    rounding error delta biases t by w1 delta^2; s = -w1 delta takes it out. It matters in fast, cold
    cells: the plain sum was ~3e-6 high at |u| / sqrt(theta) ~ 1e11 and 0.6-3.6 % high at 1e13-1e15
    (against the exact variance of the inputs); elsewhere it changes the last bits. Where rounding would take the difference below 0
    (all deviations alike to rounding), the plain sum is kept: never negative. The C kernel
    (``_ext/fastbin.c``) makes the same operations.
    """
    with np.errstate(invalid="ignore"):
        c = t - s * s * inv
        return np.where(c >= 0, c, t)


def _identical(layers, vel, ncell):
    """(ref, same): per cell the velocity of one of its particles, and whether every particle the
    layers put in the cell has that very velocity vector.

    In such a cell theta is 0 and u that velocity exactly; the mean's rounding (sum v / N need
    not be v) would otherwise leave theta ~ (1e-17 |v|)^2 and hide the cell from ``zero_theta``.
    ``ref`` is the first particle's (in the layers' order), as the C kernel takes it: any of them
    decides the test alike, but +0.0 and -0.0 are one velocity with two signs.
    """
    ref = np.full((ncell, 3), np.nan)
    unset = np.ones(ncell, dtype=bool)
    for cell, _, pidx in layers:
        cells, first = np.unique(cell, return_index=True)
        new = unset[cells]
        ref[cells[new]] = _take(vel, pidx)[first[new]]
        unset[cells] = False
    differs = np.zeros(ncell)
    for cell, _, pidx in layers:
        differs += np.bincount(cell, np.any(_take(vel, pidx) != ref[cell], axis=1), ncell)
    return ref, differs == 0


_FIELDS = ("count", "n_eff", "eps_s", "n", "d_p", "u_x", "theta_x", "u_y", "theta_y", "u_z", "theta_z", "theta")


def _finish(count, vol_sum, d_sum, w1, w2, u, t, ref, same, cell_volume, *, unbiased):
    """The cell fields (:data:`_FIELDS`) from the sums of :func:`_sums_numpy`."""
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_count = np.where(count > 0, 1.0 / count, np.nan)
        inv = np.where(w1 > 0, 1.0 / w1, np.nan)
        dof = w1 - w2 * inv if unbiased else w1
        inv_dof = np.where(dof > 0, 1.0 / np.where(dof > 0, dof, 1.0), np.nan)
        fields = {
            "count": count,
            "n_eff": np.where(w2 > 0, w1 * w1 / np.where(w2 > 0, w2, 1.0), 0.0),
            "eps_s": vol_sum / cell_volume,
            "n": count / cell_volume,
            "d_p": d_sum * inv_count,
        }
    single = (w1 > 0) & ~(dof > 0)  # one particle: theta = 0 (seed)
    same = same & (w1 > 0)  # particles all with one velocity: u is it, theta 0, exactly
    for k, name in enumerate(AXES):
        fields[f"u_{name}"] = np.where(same, ref[:, k], u[k])
        fields[f"theta_{name}"] = np.where(single | same, 0.0, t[k] * inv_dof)
    fields["theta"] = (fields["theta_x"] + fields["theta_y"] + fields["theta_z"]) / 3.0
    return fields


def _fields_fast(snapshot, grid, weight, volumes, *, unbiased, cells=None):
    """The fields of :func:`_finish` for the centre mapping from the C kernel, in one call.

    ``weight`` None is the number average (w = 1); ``cells`` (int64, one per
    particle, or None) receives each particle's cell as :func:`cell_index` gives it.
    Returns None where the kernel declines (a particle outside the grid, a
    non-finite position): the numpy path then reports it.
    """
    out = np.empty((len(_FIELDS), grid.n_cells))
    f64 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731 (Snapshot holds float64 already)
    status = _c_centre_fields(f64(snapshot.positions), f64(snapshot.velocities), f64(snapshot.diameters),
                              f64(volumes), None if weight is None else f64(weight), *_geometry(grid),
                              grid.cell_volume, bool(unbiased), out.reshape(-1), cells)[0]
    return None if status else dict(zip(_FIELDS, out))


def _no_velocities(fields, meta):
    """The velocity fields of an input without velocities: NaN (not defined), not the zeros its stand-in
    velocities would give (u = 0, theta = 0 read as measured, and every occupied cell flagged zero_theta)."""
    for name in ("u_x", "u_y", "u_z", "theta_x", "theta_y", "theta_z", "theta"):
        fields[name] = np.full_like(fields[name], np.nan)
        meta[name] = {**meta[name], "comment": "not defined: the input holds no velocities"}


def bin_particles(snapshot, grid, *, method="centre", width=None, weighting="number", unbiased=False):
    """Bin one snapshot to cell fields on ``grid``.

    Parameters
    ----------
    snapshot : Snapshot
        Particles in SI units.
    grid : Grid
        Cells to bin to; must cover every particle on non-periodic axes.
    method : str, default 'centre'
        Particle-to-cell mapping (:data:`METHODS`). ``'centre'`` is the
        seed's: a particle counts wholly in the cell holding its centre.
        ``'volume'``: shared by overlap volume. ``'gaussian'``: Gaussian
        kernel coarse-graining of width ``width``.
    width : float, optional
        Gaussian kernel width w [m] (``'gaussian'`` only); default half the
        smallest cell size.
    weighting : {'number', 'mass'}
        Average velocities and theta over particles (the seed) or weighted
        by particle mass (``Snapshot.masses``, or the volume when the dump
        has no masses: one material density).
    unbiased : bool, default False
        Apply the N / (N - 1) bias correction to theta (Kish effective N
        for fractional or mass weights). The seed's estimator is biased low
        by the factor (N - 1) / N.

    Returns
    -------
    xarray.Dataset
        Dims (x, y, z) with ``count`` [-] (particles, or sum of shares),
        ``n_eff`` [-] (Kish effective number (sum w)^2 / sum w^2 of the
        velocity average), ``eps_s`` [-], ``n`` [1/m^3], ``d_p`` [m]
        (number-mean diameter), ``u_x, u_y, u_z`` [m/s],
        ``theta_x, theta_y, theta_z, theta`` [m^2/s^2]. Cells without
        particles have eps_s = n = 0 and NaN for the other fields; cells with
        one particle have theta = 0 (seed definition). Attrs record the
        method, weighting, estimator and kernel width.
    """
    return bin_with_cells(snapshot, grid, method=method, width=width, weighting=weighting, unbiased=unbiased)[0]


def bin_with_cells(snapshot, grid, *, method="centre", width=None, weighting="number", unbiased=False):
    """:func:`bin_particles`, and the flat cell of each particle's centre (:func:`cell_index`'s int64
    array) where the binning found it on the way (the centre mapping's C kernel), else None: the
    pipeline's precision floor (:func:`neqdiag.io.checks.cell_theta_floor`) takes it instead of
    finding every particle's cell once more."""
    if method not in METHODS:
        raise NeqdiagError(f"unknown binning method {method!r}; expected one of {', '.join(METHODS)}")
    if weighting not in WEIGHTINGS:
        raise NeqdiagError(f"unknown weighting {weighting!r}; expected one of {', '.join(WEIGHTINGS)}")
    if not isinstance(grid, Grid):
        raise TypeError("grid must be a neqdiag.Grid")
    volumes = snapshot.volumes
    weight = None  # number average
    weighting_attr = weighting
    if weighting == "mass":
        weight = snapshot.masses if snapshot.masses is not None else volumes
        if snapshot.masses is None:  # right for one material only: say so, in the output too
            weighting_attr = "mass (by particle volume: the input has no masses; one material density)"
            warnings.warn(f"{snapshot.source or 'input'}: mass weighting without particle masses in the input: "
                          "weighted by particle volume, right for one material density only; give masses "
                          "(a mass column, --type-density TYPE=RHO) for a mixture", stacklevel=2)
    fields, extra, cells = None, {}, None
    if method == "centre" and width is None and _c_centre_fields is not None:
        cells = np.empty(snapshot.n_particles, dtype=np.int64)
        fields = _fields_fast(snapshot, grid, weight, volumes, unbiased=unbiased, cells=cells)
    if fields is None:
        cells = None
        layers, extra = METHODS[method](snapshot, grid, width=width)
        sums = _sums_numpy(layers, snapshot, np.ones(snapshot.n_particles) if weight is None else weight,
                           volumes, grid.n_cells, at_particles=method == "gaussian")
        fields = _finish(*sums, grid.cell_volume, unbiased=unbiased)
    estimator = ("mass-weighted" if weighting == "mass" else "number average") + (
        ", N/(N-1) corrected" if unbiased else " (seed 002)")
    meta = {
        "count": _attrs("1", "particles in the cell (sum of the mapping's shares)"),
        "n_eff": _attrs("1", "effective number of particles of the velocity average, (sum w)^2 / sum w^2"),
        "eps_s": _attrs("1", "solid volume fraction"),
        "n": _attrs("m-3", "particle number density"),
        "d_p": _attrs("m", "number-mean particle diameter"),
        "theta": _attrs("m2 s-2", f"granular temperature (theta_x + theta_y + theta_z) / 3, {estimator}"),
    }
    for name in AXES:
        meta[f"u_{name}"] = _attrs("m s-1", f"mean particle velocity, {name} component")
        meta[f"theta_{name}"] = _attrs("m2 s-2", f"velocity variance about the mean, {name}")
    if snapshot.attrs.get(NO_VELOCITIES):
        _no_velocities(fields, meta)
    data = {k: (AXES, v.reshape(grid.shape), meta[k]) for k, v in fields.items()}
    ds = on_axes(data, grid_axes(grid))
    ds.attrs.update(
        binning_method=method,
        weighting=weighting_attr,
        theta_estimator="unbiased" if unbiased else "biased",
        cell_size_m=grid.spacing.tolist(),
        periodic=np.array(grid.periodic, dtype=np.int8),
        **extra,
    )
    return ds, cells
