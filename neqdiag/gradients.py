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
shares it (theta; the three velocity components at once). Central
differences are taken for the whole grid as shifts of the flattened array;
the cells that need another stencil (or sit on an edge plane, where the flat
shift reaches into the next grid line) are overwritten through precomputed
flat indices. Each cell's arithmetic is the formula above, in the same
order, so the result does not depend on how the cells were grouped.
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


# Stencil category of a cell from the 5-bit code ok | vp1 << 1 | vm1 << 2 | vp2 << 3 | vm2 << 4
# (vk: the cell at i + k is usable), in the module docstring's order of preference.
_CENTRAL, _FWD2, _BWD2, _FWD1, _BWD1, _NONE = range(6)
_STEPS = (1, -1, 2, -2)  # the neighbours i + k behind bits 1..4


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


def _classify(flat_ok, shape, axis, periodic):
    """Cells along ``axis`` that the flat central shift gets wrong, with their stencil.

    Returns
    -------
    rest : ndarray of intp
        Flat indices of the cells that are not central, or central across a
        periodic edge, or on an edge plane (all others are central).
    cat : ndarray of uint8
        Their category (_CENTRAL ... _NONE).
    nbs : ndarray of intp, shape (4, len(rest))
        Flat indices of their neighbours i + 1, i - 1, i + 2, i - 2 (wrapped
        on a periodic axis; the cell itself where beyond an edge).
    """
    n = shape[axis]
    if n == 1:
        rest = np.flatnonzero(~flat_ok)
        return rest, np.full(rest.size, _NONE, np.uint8), np.broadcast_to(rest, (4, rest.size))
    s = int(np.prod(shape[axis + 1:], dtype=np.int64))
    central = np.zeros(flat_ok.size, bool)
    np.logical_and(flat_ok[s:-s], flat_ok[2 * s:], out=central[s:-s])
    central[s:-s] &= flat_ok[:-2 * s]
    central = central.reshape(shape)
    central[_along(axis, 0)] = False  # edge planes: their flat neighbour is on another grid line
    central[_along(axis, n - 1)] = False
    rest = np.flatnonzero(~central)
    coord = (rest // s) % n
    there = coord + np.array(_STEPS)[:, None]
    if periodic:
        there %= n
        usable = np.ones(there.shape, bool)
    else:
        usable = (there >= 0) & (there < n)
        there = np.where(usable, there, coord)
    nbs = rest + (there - coord) * s
    usable &= flat_ok[nbs]
    code = flat_ok[rest].view(np.uint8) + np.sum(usable * np.array([2, 4, 8, 16], np.uint8)[:, None], axis=0,
                                                  dtype=np.uint8)
    return rest, np.take(_CATEGORY, code), nbs


class Stencils:
    """Stencil choice on all three axes for one validity mask and grid.

    Parameters
    ----------
    ok : array_like of bool, shape (nx, ny, nz)
        Cells whose value may be used.
    spacing : sequence of 3 float
        Cell sizes (dx, dy, dz) [m].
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

    Examples
    --------
    One mask, several fields:

    >>> ok = np.ones((4, 3, 1), bool); ok[1, 1, 0] = False
    >>> st = Stencils(ok, (0.1, 0.1, 0.1), (False, True, False))
    >>> st.gradient(np.ones((2, 4, 3, 1))).shape
    (2, 3, 4, 3, 1)
    >>> int(st.first_order.sum()), int(st.no_stencil.sum())
    (2, 1)
    """

    def __init__(self, ok, spacing, periodic):
        self.ok = np.ascontiguousarray(ok, dtype=bool)
        if self.ok.ndim != 3:
            raise ValueError(f"mask must be 3-D (x, y, z), got shape {self.ok.shape}")
        shape, size = self.ok.shape, self.ok.size
        self.h = tuple(float(h) for h in spacing)
        self._stride = [int(np.prod(shape[a + 1:], dtype=np.int64)) for a in range(3)]
        flat_ok = self.ok.reshape(-1)
        per_axis = [_classify(flat_ok, shape, a, bool(periodic[a])) for a in range(3)]
        self._order = []
        for rest, cat, _ in per_axis:
            order = np.zeros(size, np.uint8)
            order[rest] = np.take(_ORDER_OF, cat)
            self._order.append(order.reshape(shape))
        self.no_stencil = (self._order[0] == ORDER_NONE) | (self._order[1] == ORDER_NONE) | \
            (self._order[2] == ORDER_NONE)
        self.first_order = (self._order[0] == ORDER_ONESIDED1) | (self._order[1] == ORDER_ONESIDED1) | \
            (self._order[2] == ORDER_ONESIDED1)
        self._groups(per_axis, size)

    def _groups(self, per_axis, size):
        """Merge the three axes' fix-up cells into one list per kind of stencil.

        Entries index the flattened (3, nx, ny, nz) output (``dst``) and the
        flattened field (``i`` the cell, ``j1``, ``j2`` its neighbours). The
        two directions of a one-sided stencil share one list with per-entry
        coefficients (-3, 4, -1 forward, 3, -4, 1 backward; -1, 1 and 1, -1 at
        first order): c0 f_i + c1 f_j1 + c2 f_j2 rounds exactly as the
        docstring's formula, since multiplying by +-1, +-3, +-4 commutes with
        negation and x + (-y) is x - y in IEEE arithmetic.
        """
        rest = np.concatenate([r for r, _, _ in per_axis])
        cat = np.concatenate([c for _, c, _ in per_axis])
        nbs = np.concatenate([nb for _, _, nb in per_axis], axis=1)
        axis = np.repeat(np.arange(3), [r.size for r, _, _ in per_axis])
        perm = np.argsort(cat, kind="stable")
        bounds = np.searchsorted(cat[perm], np.arange(len(_ORDER_OF) + 1))

        def take(c0, c1):
            sel = perm[bounds[c0]:bounds[c1]]
            return sel, rest[sel], axis[sel] * size + rest[sel]

        h = np.array(self.h)
        sel, _, self._c_dst = take(_CENTRAL, _CENTRAL + 1)  # central across a periodic edge
        self._c_j1, self._c_j2 = nbs[0, sel], nbs[1, sel]
        self._c_div = (2 * h)[axis[sel]]
        sel, self._o2_i, self._o2_dst = take(_FWD2, _BWD2 + 1)
        fwd = cat[sel] == _FWD2
        self._o2_j1 = np.where(fwd, nbs[0, sel], nbs[1, sel])
        self._o2_j2 = np.where(fwd, nbs[2, sel], nbs[3, sel])
        self._o2_c = np.where(fwd, np.array([[-3.0], [4.0], [-1.0]]), np.array([[3.0], [-4.0], [1.0]]))
        self._o2_div = (2 * h)[axis[sel]]
        sel, self._o1_i, self._o1_dst = take(_FWD1, _BWD1 + 1)
        fwd = cat[sel] == _FWD1
        self._o1_j1 = np.where(fwd, nbs[0, sel], nbs[1, sel])
        self._o1_c = np.where(fwd, np.array([[-1.0], [1.0]]), np.array([[1.0], [-1.0]]))
        self._o1_div = h[axis[sel]]
        _, _, self._none_dst = take(_NONE, _NONE + 1)

    def gradient(self, field, out=None):
        """Gradient of one field or a stack of fields sharing the mask.

        Parameters
        ----------
        field : array_like, shape (..., nx, ny, nz)
            Cell values [any unit]; only the cells of the mask are read.
        out : ndarray, optional
            C-contiguous float64 array of shape (..., 3, nx, ny, nz) to fill.

        Returns
        -------
        ndarray, shape (..., 3, nx, ny, nz)
            d field / d x_k [unit / m]; NaN where no stencil exists.
        """
        f = np.asarray(field, dtype=np.float64)
        lead, shape = f.shape[:-3], self.ok.shape
        if f.shape[-3:] != shape:
            raise ValueError(f"field shape {f.shape} does not match the mask's {shape}")
        if out is None:
            out = np.empty(lead + (3,) + shape)
        elif out.shape != lead + (3,) + shape or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"out must be C-contiguous float64 of shape {lead + (3,) + shape}")
        m = int(np.prod(lead, dtype=np.int64))
        # invalid cells zeroed: the flat central shift reads them (results there are overwritten)
        ff = np.where(self.ok, f, 0.0).reshape(m, -1)
        o = out.reshape(m, 3, -1)
        with np.errstate(invalid="ignore"):
            for a in range(3):
                oa = o[:, a]
                if shape[a] == 1:  # pseudo-2D: no variation along this axis
                    oa.fill(0.0)
                    continue
                s = self._stride[a]
                oa[:, :s] = 0.0  # edge planes, overwritten below
                oa[:, -s:] = 0.0
                np.subtract(ff[:, 2 * s:], ff[:, :-2 * s], out=oa[:, s:-s])
                oa /= 2 * self.h[a]
            flat = o.reshape(m, -1)
            if self._c_dst.size:
                flat[:, self._c_dst] = (ff[:, self._c_j1] - ff[:, self._c_j2]) / self._c_div
            if self._o2_dst.size:
                c = self._o2_c
                flat[:, self._o2_dst] = (c[0] * ff[:, self._o2_i] + c[1] * ff[:, self._o2_j1]
                                         + c[2] * ff[:, self._o2_j2]) / self._o2_div
            if self._o1_dst.size:
                c = self._o1_c
                flat[:, self._o1_dst] = (c[0] * ff[:, self._o1_i] + c[1] * ff[:, self._o1_j1]) / self._o1_div
            if self._none_dst.size:
                flat[:, self._none_dst] = np.nan
        return out

    def order(self):
        """Stencil order per axis and cell, shape (3, nx, ny, nz) (ORDER_* codes)."""
        return np.stack(self._order).astype(np.int_)


def _derivative(f, valid, axis, h, periodic):
    """Derivative along one axis of an n-D field and the stencil order used per cell.

    The field is viewed as (before, n, after) and differentiated along the
    middle axis.
    """
    f = np.asarray(f, dtype=np.float64)
    n = f.shape[axis]
    view = (int(np.prod(f.shape[:axis], dtype=np.int64)), n, int(np.prod(f.shape[axis + 1:], dtype=np.int64)))
    ok = np.broadcast_to(np.asarray(valid, bool), f.shape).reshape(view)
    st = Stencils(ok, (1.0, h, 1.0), (False, bool(periodic), False))
    g = st.gradient(f.reshape(view))[1]
    return g.reshape(f.shape), st.order()[1].reshape(f.shape)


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
    st = Stencils(ok, spacing, periodic)
    return st.gradient(f), st.order()
