"""Finite-difference gradients of cell fields, aware of empty cells and boundaries.

Stencil choice per cell and axis, in order of preference:

1. central, second order: (f[i+1] - f[i-1]) / (2 h);
2. one-sided, second order: (-3 f[i] + 4 f[i+1] - f[i+2]) / (2 h), or its mirror;
3. one-sided, first order: (f[i+1] - f[i]) / h, or its mirror;
4. none: NaN, and the cell is flagged.

A stencil is usable only if every cell it touches holds a valid value (for
example: the cell has particles). Periodic axes wrap around; non-periodic axes
have no neighbours beyond the edge, so edge cells use one-sided stencils. An
axis with a single cell (pseudo-2D) contributes a zero derivative.
"""

import numpy as np

__all__ = ["gradient", "ORDER_CENTRAL", "ORDER_ONESIDED2", "ORDER_ONESIDED1", "ORDER_NONE"]

ORDER_CENTRAL, ORDER_ONESIDED2, ORDER_ONESIDED1, ORDER_NONE = 0, 1, 2, 3


def _shifted(f, valid, axis, k, periodic):
    """f and valid at index i + k along axis; beyond a non-periodic edge: invalid."""
    n = f.shape[axis]
    idx = np.arange(n) + k
    if periodic:
        idx %= n
        inside = np.ones(n, bool)
    else:
        inside = (idx >= 0) & (idx < n)
        idx = np.clip(idx, 0, n - 1)
    shape = [1] * f.ndim
    shape[axis] = n
    fs = np.take(f, idx, axis=axis)
    vs = np.take(valid, idx, axis=axis) & inside.reshape(shape)
    return fs, vs


def _derivative(f, valid, axis, h, periodic):
    """Derivative along one axis and the stencil order used per cell."""
    n = f.shape[axis]
    if n == 1:
        return np.where(valid, 0.0, np.nan), np.where(valid, ORDER_CENTRAL, ORDER_NONE)
    fm1, vm1 = _shifted(f, valid, axis, -1, periodic)
    fp1, vp1 = _shifted(f, valid, axis, +1, periodic)
    fm2, vm2 = _shifted(f, valid, axis, -2, periodic)
    fp2, vp2 = _shifted(f, valid, axis, +2, periodic)
    central = (fp1 - fm1) / (2 * h)
    fwd2 = (-3 * f + 4 * fp1 - fp2) / (2 * h)
    bwd2 = (3 * f - 4 * fm1 + fm2) / (2 * h)
    fwd1 = (fp1 - f) / h
    bwd1 = (f - fm1) / h
    use_c = valid & vm1 & vp1
    use_f2 = valid & vp1 & vp2
    use_b2 = valid & vm1 & vm2
    use_f1 = valid & vp1
    use_b1 = valid & vm1
    with np.errstate(invalid="ignore"):
        out = np.select([use_c, use_f2, use_b2, use_f1, use_b1], [central, fwd2, bwd2, fwd1, bwd1], np.nan)
    order = np.select(
        [use_c, use_f2 | use_b2, use_f1 | use_b1],
        [ORDER_CENTRAL, ORDER_ONESIDED2, ORDER_ONESIDED1],
        ORDER_NONE,
    )
    return out, order


def gradient(field, spacing, *, periodic=(False, False, False), valid=None):
    """Gradient of a 3-D cell field.

    Parameters
    ----------
    field : array_like, shape (nx, ny, nz)
        Cell values [any unit].
    spacing : sequence of 3 float
        Cell sizes (dx, dy, dz) [m].
    periodic : sequence of 3 bool
        Wrap-around per axis.
    valid : array_like of bool, optional
        Cells whose value may be used; default: finite values.

    Returns
    -------
    grad : ndarray, shape (3, nx, ny, nz)
        d field / d x_k [unit / m]; NaN where no stencil exists.
    order : ndarray of int, shape (3, nx, ny, nz)
        Stencil used: 0 central, 1 one-sided second order, 2 one-sided first
        order, 3 none.

    Examples
    --------
    >>> import numpy as np
    >>> x = (np.arange(4) + 0.5) * 0.1
    >>> f = (2.0 * x)[:, None, None] * np.ones((4, 1, 1))
    >>> g, order = gradient(f, (0.1, 1.0, 1.0))
    >>> np.round(g[0, :, 0, 0], 12).tolist(), order[0, :, 0, 0].tolist()
    ([2.0, 2.0, 2.0, 2.0], [1, 0, 0, 1])
    """
    f = np.asarray(field, dtype=np.float64)
    if f.ndim != 3:
        raise ValueError(f"field must be 3-D (x, y, z), got shape {f.shape}")
    ok = np.isfinite(f) if valid is None else (np.asarray(valid, bool) & np.isfinite(f))
    grads, orders = [], []
    for axis in range(3):
        g, o = _derivative(np.where(ok, f, 0.0), ok, axis, float(spacing[axis]), bool(periodic[axis]))
        grads.append(g)
        orders.append(o)
    return np.stack(grads), np.stack(orders)
