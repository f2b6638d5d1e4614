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

The choice depends only on the validity mask, not on the values: a
:class:`Stencils` is built once per mask and applied to every field that
shares it (theta; the three velocity components). Central differences are
taken by slicing over the whole grid; the few cells that need another stencil
are then overwritten through precomputed flat indices.
"""

import numpy as np

__all__ = ["gradient", "Stencils", "ORDER_CENTRAL", "ORDER_ONESIDED2", "ORDER_ONESIDED1", "ORDER_NONE"]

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


def _along(axis, s, ndim=3):
    """Index tuple selecting slice ``s`` along ``axis``."""
    return (slice(None),) * axis + (s,) + (slice(None),) * (ndim - axis - 1)


def _mask_at(ok, axis, k, periodic):
    """ok at index i + k along axis (as :func:`_shifted`, by slicing)."""
    if periodic:
        return np.roll(ok, -k, axis=axis)
    n = ok.shape[axis]
    out = np.zeros_like(ok)
    if abs(k) < n:
        out[_along(axis, slice(max(-k, 0), n - max(k, 0)), ok.ndim)] = \
            ok[_along(axis, slice(max(k, 0), n + min(k, 0)), ok.ndim)]
    return out


class _AxisStencil:
    """Stencil per cell along one axis for one validity mask.

    Cells that are not central are split, in the order of preference of the
    module docstring, into forward/backward second-order, forward/backward
    first-order and none; each keeps its flat cell indices and those of the
    neighbours its stencil touches.
    """

    def __init__(self, ok, axis, periodic):
        shape = ok.shape
        n = shape[axis]
        self.axis, self.n, self.periodic = axis, n, periodic
        empty = np.zeros(0, np.intp)
        self.f2 = self.b2 = self.f1 = self.b1 = empty
        if n == 1:
            self.rest = self.none = np.flatnonzero(~ok)
            self.rest_order = np.full(self.rest.size, ORDER_NONE, np.int_)
            self.first = empty
            return
        vm1, vp1, vm2, vp2 = (_mask_at(ok, axis, k, periodic) for k in (-1, 1, -2, 2))
        rest = np.flatnonzero(~(ok & vm1 & vp1))
        o, m1, p1, m2, p2 = (m.reshape(-1)[rest] for m in (ok, vm1, vp1, vm2, vp2))
        f2 = o & p1 & p2
        b2 = o & m1 & m2 & ~f2
        f1 = o & p1 & ~(f2 | b2)
        b1 = o & m1 & ~(f2 | b2 | f1)
        none = ~(f2 | b2 | f1 | b1)
        stride = int(np.prod(shape[axis + 1:], dtype=np.int64))
        coord = (rest // stride) % n

        def nb(sel, k):  # flat index of the neighbour at i + k of the selected cells
            return rest[sel] + ((coord[sel] + k) % n - coord[sel]) * stride

        self.rest = rest
        self.f2, self.f2_p1, self.f2_p2 = rest[f2], nb(f2, 1), nb(f2, 2)
        self.b2, self.b2_m1, self.b2_m2 = rest[b2], nb(b2, -1), nb(b2, -2)
        self.f1, self.f1_p1 = rest[f1], nb(f1, 1)
        self.b1, self.b1_m1 = rest[b1], nb(b1, -1)
        self.none = rest[none]
        self.first = rest[f1 | b1]
        self.rest_order = np.where(f2 | b2, ORDER_ONESIDED2, np.where(f1 | b1, ORDER_ONESIDED1, ORDER_NONE))

    def derivative(self, f, h, out):
        """Write d f / d x_axis into ``out`` (C-contiguous, shape of f).

        ``f`` is C-contiguous and finite (invalid cells zeroed). Every
        stencil's arithmetic is written exactly as in the module docstring,
        so each cell gets the same bits whichever way it is evaluated.
        """
        axis, n = self.axis, self.n
        flat_out = out.reshape(-1)
        if n == 1:
            out.fill(0.0)
        else:
            np.subtract(f[_along(axis, slice(2, None))], f[_along(axis, slice(None, -2))],
                        out=out[_along(axis, slice(1, -1))])
            lo, hi = _along(axis, slice(0, 1)), _along(axis, slice(n - 1, n))
            if self.periodic:
                np.subtract(f[_along(axis, slice(1, 2))], f[hi], out=out[lo])
                np.subtract(f[lo], f[_along(axis, slice(n - 2, n - 1))], out=out[hi])
            else:  # edge cells never use the central stencil; overwritten below
                out[lo] = 0.0
                out[hi] = 0.0
            out /= 2 * h
            ff = f.reshape(-1)
            flat_out[self.f2] = (-3 * ff[self.f2] + 4 * ff[self.f2_p1] - ff[self.f2_p2]) / (2 * h)
            flat_out[self.b2] = (3 * ff[self.b2] - 4 * ff[self.b2_m1] + ff[self.b2_m2]) / (2 * h)
            flat_out[self.f1] = (ff[self.f1_p1] - ff[self.f1]) / h
            flat_out[self.b1] = (ff[self.b1] - ff[self.b1_m1]) / h
        flat_out[self.none] = np.nan
        return out

    def order(self, shape):
        """Stencil order per cell (ORDER_* codes)."""
        order = np.zeros(shape, np.int_)
        order.reshape(-1)[self.rest] = self.rest_order
        return order


class Stencils:
    """Stencil choice on all three axes for one validity mask.

    Parameters
    ----------
    ok : array_like of bool, shape (nx, ny, nz)
        Cells whose value may be used.
    periodic : sequence of 3 bool
        Wrap-around per axis.

    Attributes
    ----------
    ok : ndarray of bool
        The mask.
    no_stencil : ndarray of bool
        Cells without a usable stencil on at least one axis (ORDER_NONE),
        invalid cells included.
    first_order : ndarray of bool
        Cells that use a first-order one-sided stencil on at least one axis.
    """

    def __init__(self, ok, periodic):
        self.ok = np.ascontiguousarray(ok, dtype=bool)
        if self.ok.ndim != 3:
            raise ValueError(f"mask must be 3-D (x, y, z), got shape {self.ok.shape}")
        self.axes = [_AxisStencil(self.ok, a, bool(periodic[a])) for a in range(3)]
        self.no_stencil = np.zeros(self.ok.shape, bool)
        self.first_order = np.zeros(self.ok.shape, bool)
        for ax in self.axes:
            self.no_stencil.reshape(-1)[ax.none] = True
            self.first_order.reshape(-1)[ax.first] = True

    def gradient(self, field, spacing, out=None):
        """Gradient of ``field`` [unit / m], shape (3, nx, ny, nz); NaN where no stencil.

        ``out`` (C-contiguous, float64, shape (3, nx, ny, nz)) receives it
        when given.
        """
        f = np.asarray(field, dtype=np.float64)
        if f.shape != self.ok.shape:
            raise ValueError(f"field shape {f.shape} does not match the mask's {self.ok.shape}")
        f0 = np.where(self.ok, f, 0.0)
        if out is None:
            out = np.empty((3,) + f.shape)
        with np.errstate(invalid="ignore"):
            for a, ax in enumerate(self.axes):
                ax.derivative(f0, float(spacing[a]), out[a])
        return out

    def order(self):
        """Stencil order per axis and cell, shape (3, nx, ny, nz) (ORDER_* codes)."""
        return np.stack([ax.order(self.ok.shape) for ax in self.axes])


def _derivative(f, valid, axis, h, periodic):
    """Derivative along one axis and the stencil order used per cell.

    ``f`` must hold finite values wherever ``valid`` is true.
    """
    ok = np.ascontiguousarray(valid, dtype=bool)
    ax = _AxisStencil(ok, axis, bool(periodic))
    f0 = np.ascontiguousarray(np.where(ok, f, 0.0), dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out = ax.derivative(f0, float(h), np.empty(f0.shape))
    return out, ax.order(ok.shape)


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
    st = Stencils(ok, periodic)
    return st.gradient(f, spacing), st.order()
