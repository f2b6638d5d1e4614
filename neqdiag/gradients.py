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


# Stencil category of a cell from the 5-bit code ok | vp1 << 1 | vm1 << 2 | vp2 << 3 | vm2 << 4
# (v*k: the cell at i + k is usable), in the module docstring's order of preference.
_CENTRAL, _FWD2, _BWD2, _FWD1, _BWD1, _NONE = range(6)


def _category(code):
    ok, vp1, vm1, vp2, vm2 = (bool(code >> b & 1) for b in range(5))
    if not ok:
        return _NONE
    for cat, usable in ((_CENTRAL, vm1 and vp1), (_FWD2, vp1 and vp2), (_BWD2, vm1 and vm2),
                        (_FWD1, vp1), (_BWD1, vm1)):
        if usable:
            return cat
    return _NONE


_CATEGORY = np.array([_category(c) for c in range(32)], dtype=np.uint8)
_ORDER_OF = np.array([ORDER_CENTRAL, ORDER_ONESIDED2, ORDER_ONESIDED2, ORDER_ONESIDED1, ORDER_ONESIDED1,
                      ORDER_NONE], dtype=np.uint8)


class _AxisStencil:
    """Stencil per cell along one axis for one validity mask.

    Cells are sorted into the categories central, forward/backward second
    order, forward/backward first order and none; every non-central category
    keeps its flat cell indices and those of the neighbours its stencil
    touches, so applying it to a field is a few gathers.
    """

    def __init__(self, ok, axis, periodic):
        shape = ok.shape
        n = shape[axis]
        self.axis, self.n, self.periodic = axis, n, periodic
        if n == 1:
            self.cells = {_NONE: np.flatnonzero(~ok)}
            self.order = np.where(ok, ORDER_CENTRAL, ORDER_NONE).astype(np.uint8)
            return
        shifted = {k: _mask_at(ok, axis, k, periodic) for k in (1, -1, 2, -2)}
        # most cells are central: classify only the others
        rest = np.flatnonzero(~(ok & shifted[1] & shifted[-1]))
        code = ok.reshape(-1)[rest].view(np.uint8)
        for bit, k in ((1, 1), (2, -1), (3, 2), (4, -2)):
            code = code | (shifted[k].reshape(-1)[rest].view(np.uint8) << np.uint8(bit))
        cat = np.take(_CATEGORY, code)
        self.order = np.zeros(shape, np.uint8)
        self.order.reshape(-1)[rest] = np.take(_ORDER_OF, cat)
        # group the cells by category, keeping their order (sorted flat indices gather fastest)
        by_cat = rest[np.argsort(cat, kind="stable")]
        ends = np.cumsum(np.bincount(cat, minlength=len(_ORDER_OF)))
        stride = int(np.prod(shape[axis + 1:], dtype=np.int64))
        self.cells, self.neighbours = {}, {}
        for c, steps in ((_FWD2, (1, 2)), (_BWD2, (-1, -2)), (_FWD1, (1,)), (_BWD1, (-1,)), (_NONE, ())):
            idx = by_cat[ends[c - 1]:ends[c]]
            self.cells[c] = idx
            if steps and periodic:
                coord = (idx // stride) % n
                self.neighbours[c] = [idx + ((coord + k) % n - coord) * stride for k in steps]
            elif steps:  # a usable stencil never reaches beyond a non-periodic edge
                self.neighbours[c] = [idx + k * stride for k in steps]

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
            cells, nb = self.cells, self.neighbours
            i, (p1, p2) = cells[_FWD2], nb[_FWD2]
            flat_out[i] = (-3 * ff[i] + 4 * ff[p1] - ff[p2]) / (2 * h)
            i, (m1, m2) = cells[_BWD2], nb[_BWD2]
            flat_out[i] = (3 * ff[i] - 4 * ff[m1] + ff[m2]) / (2 * h)
            i, (p1,) = cells[_FWD1], nb[_FWD1]
            flat_out[i] = (ff[p1] - ff[i]) / h
            i, (m1,) = cells[_BWD1], nb[_BWD1]
            flat_out[i] = (ff[i] - ff[m1]) / h
        flat_out[self.cells[_NONE]] = np.nan
        return out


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
            self.no_stencil |= ax.order == ORDER_NONE
            self.first_order |= ax.order == ORDER_ONESIDED1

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
        return np.stack([ax.order for ax in self.axes]).astype(np.int_)


def _derivative(f, valid, axis, h, periodic):
    """Derivative along one axis and the stencil order used per cell.

    ``f`` must hold finite values wherever ``valid`` is true.
    """
    ok = np.ascontiguousarray(valid, dtype=bool)
    ax = _AxisStencil(ok, axis, bool(periodic))
    f0 = np.ascontiguousarray(np.where(ok, f, 0.0), dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out = ax.derivative(f0, float(h), np.empty(f0.shape))
    return out, ax.order.astype(np.int_)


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
