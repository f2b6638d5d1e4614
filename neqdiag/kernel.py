"""Gaussian coarse-graining weights (the kernel of the ``gaussian`` mapping).

In the coarse-graining of Goldhirsch (Granular Matter 12, 239, 2010)
and MercuryDPM (Weinhart et al., Granular Matter 14, 289, 2012) a particle at
r_p contributes m_p phi(r - r_p) to the mass density at r, m_p v_p phi to
the momentum density and m_p v'_p v'_p phi to the kinetic stress. Here phi
is the separable Gaussian

    phi(r) = prod_a exp(-(x_a - x_pa)^2 / (2 w^2)),

truncated at |x_a - x_pa| <= 3 w along each axis (the neglected tail is
below exp(-4.5) = 1.1 % of the peak and 0.27 % of the mass per axis, and
the renormalisation below puts it back). The densities are sampled at the
cell centres, and each particle's weights are normalised over the grid
nodes it reaches (periodic images included, nodes beyond a non-periodic
edge dropped), so that sum over cells of (density x V) equals the particle
sum exactly: the share of particle p in cell c is

    a_pc = phi(r_c - r_p) / sum_c' phi(r_c' - r_p).

Along an axis with one cell the share is 1 (pseudo-2D). Velocity is
momentum over mass density; theta is built from deviations about the mean
velocity interpolated back to each particle with the same shares, which
removes the mean-flow (e.g. shear) contribution of a linear field that
deviations about the node value would leave in theta as (du/dy)^2 w^2.
Gradients are finite differences of the smooth node fields
(:mod:`neqdiag.gradients`): for w >= h / 2 the fields vary on the scale w,
and the central difference differs from the kernel-derivative gradient by
O(h^2) of the smoothed field.
"""

import itertools

import numpy as np

__all__ = ["gaussian_layers", "CUTOFF"]

CUTOFF = 3.0  # kernel truncation, in widths


def _axis_weights(x, lo, h, n, periodic, w):
    """Per-axis cell indices and normalised weights, shape (N, m).

    The node centres (j + 0.5) h within the cutoff c = 3 w of x are the m =
    floor(2 c / h) + 1 consecutive ones from ceil(x / h - 0.5 - c / h): only
    those are visited (4 per axis for w = h / 2).
    """
    if n == 1:
        return np.zeros((x.size, 1), np.int64), np.ones((x.size, 1))
    rel = (x - lo) / h
    c = CUTOFF * w / h
    m = int(np.floor(2 * c)) + 1
    start = np.ceil(rel - 0.5 - c).astype(np.int64)
    idx = start[:, None] + np.arange(m)[None, :]
    dist = (idx + 0.5 - rel[:, None]) * h
    g = np.exp(-0.5 * (dist / w) ** 2) * (np.abs(dist) <= CUTOFF * w)
    if periodic:
        idx = np.mod(idx, n)
    else:
        outside = (idx < 0) | (idx >= n)
        g[outside] = 0.0
        idx = np.clip(idx, 0, n - 1)
    total = g.sum(axis=1)
    # no node within 3 w (w << h, or only nodes beyond a wall): the particle's own cell
    lonely = total <= 0
    if np.any(lonely):
        own = np.floor(rel[lonely]).astype(np.int64)
        idx[lonely, 0] = np.mod(own, n) if periodic else np.clip(own, 0, n - 1)
        g[lonely] = 0.0
        g[lonely, 0] = 1.0
        total = g.sum(axis=1)
    return idx, g / total[:, None]


def gaussian_layers(positions, grid, width):
    """Shares of each particle in the grid cells, as layers (cell index, share).

    Each layer holds one cell index and one share per particle; the shares
    of a particle sum to 1 over the layers. Returns ``(layers, CUTOFF)``.
    """
    pos = np.asarray(positions, dtype=np.float64)
    per_axis = [_axis_weights(pos[:, a], grid.lo[a], grid.spacing[a], grid.shape[a], grid.periodic[a],
                              width) for a in range(3)]
    layers = []
    for combo in itertools.product(*(range(ix.shape[1]) for ix, _ in per_axis)):
        share = per_axis[0][1][:, combo[0]] * per_axis[1][1][:, combo[1]] * per_axis[2][1][:, combo[2]]
        if not np.any(share > 0):
            continue
        ijk = [per_axis[a][0][:, combo[a]] for a in range(3)]
        layers.append((np.ravel_multi_index(ijk, grid.shape), share, None))
    return layers, CUTOFF
