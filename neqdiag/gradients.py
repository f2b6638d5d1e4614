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
the cells that need another stencil (or sit on an end plane of a periodic
axis, where the flat shift reaches into the next grid line) are overwritten
through precomputed flat indices. Each cell's arithmetic is the formula
above, in the same order, so the result does not depend on how the cells
were grouped: it is bit for bit that of a cell-by-cell evaluation.
"""

import functools

import numpy as np

try:
    from ._ext._fastcrit import grad as _c_grad
except ImportError:  # no compiler at install time: Stencils does it
    _c_grad = None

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


_STEPS = (1, -1, 2, -2)  # neighbours i + k a stencil may read


@functools.lru_cache(maxsize=8)
def _layout(shape, periodic):
    """Index bookkeeping shared by every mask on one grid (read-only arrays).

    Per axis with more than one cell (None otherwise): its flat ``stride``
    and, on a periodic axis, ``coord`` (every cell's index along the axis),
    ``offset[k]`` (flat offset of the neighbour i + k, wrapped, per index)
    and ``wrap``: the cells of the first and last plane with their
    neighbours i + 1 and i - 1 across the wrap.
    """
    size = int(np.prod(shape, dtype=np.int64))
    cells = np.arange(size).reshape(shape)
    out = []
    for a, n in enumerate(shape):
        if n == 1:
            out.append(None)
            continue
        s = int(np.prod(shape[a + 1:], dtype=np.int64))
        ax = {"stride": s}
        if periodic[a]:
            line = np.arange(n, dtype=np.min_scalar_type(n)).reshape((1,) * a + (n,) + (1,) * (2 - a))
            ax["coord"] = np.broadcast_to(line, shape).reshape(-1)
            ax["offset"] = {k: ((np.arange(n) + k) % n - np.arange(n)) * s for k in _STEPS}
            lo, hi = cells[_along(a, 0)].reshape(-1), cells[_along(a, n - 1)].reshape(-1)
            ax["wrap"] = (np.concatenate([lo, hi]), np.concatenate([lo + s, hi - (n - 1) * s]),
                          np.concatenate([lo + (n - 1) * s, hi - s]))
            for arr in (ax["coord"], *ax["offset"].values(), *ax["wrap"]):
                arr.flags.writeable = False
        out.append(ax)
    return out


def _neighbour_masks(ok, axis, stride, periodic):
    """v[k] (flat, k = +-1, +-2): the cell at i + k along ``axis`` exists and is valid.

    A flat shift by k strides, then the |k| end planes it pushed across the
    end: wrapped around on a periodic axis, invalid otherwise.
    """
    shape, size = ok.shape, ok.size
    n, flat_ok = shape[axis], ok.reshape(-1)
    v = {}
    for k in _STEPS:
        vk = np.empty(size, bool)
        if abs(k) * stride < size:
            if k > 0:
                vk[:-k * stride] = flat_ok[k * stride:]
            else:
                vk[-k * stride:] = flat_ok[:k * stride]
        lo, hi = (n - min(k, n), n) if k > 0 else (0, min(-k, n))
        ends = vk.reshape(shape)[_along(axis, slice(lo, hi))]
        ends[...] = np.take(ok, (np.arange(lo, hi) + k) % n, axis=axis) if periodic else False
        v[k] = vk
    return v


def _categories(ok, v):
    """Each cell's stencil along one axis (boolean masks), in the module docstring's order of preference.

    Returns central, forward and backward second order, forward and backward
    first order, none (invalid cells included).
    """
    central = ok & v[1] & v[-1]
    left = ok & ~central
    fwd2 = left & v[1] & v[2]
    left &= ~fwd2
    bwd2 = left & v[-1] & v[-2]
    left &= ~bwd2
    fwd1 = left & v[1]
    left &= ~fwd1
    bwd1 = left & v[-1]
    none = ~(ok & (v[1] | v[-1]))
    return central, fwd2, bwd2, fwd1, bwd1, none


class Stencils:
    """Stencil choice on all three axes for one validity mask and grid.

    Central differences are taken for the whole grid at once, as shifts of
    the flattened field by the axis' stride. That is right for every cell
    except those whose central stencil is not usable and, on a periodic
    axis, those on the first and last plane (their flat neighbour lies on
    another grid line). These are overwritten through precomputed flat
    indices, grouped by kind of stencil.

    The stencil choice is read off the mask shifted the same way (by +-1 and
    +-2 strides), with the planes that a shift pushes across an end set from
    the wrapped-around planes (periodic axis) or to invalid.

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
    One mask, several fields. A hole at (1, 1) on a 4 x 3 grid (x walled,
    y periodic): its four neighbours fall back to first order; the hole and
    the wall cell (0, 1) cut off by it have no x stencil.

    >>> ok = np.ones((4, 3, 1), bool); ok[1, 1, 0] = False
    >>> st = Stencils(ok, (0.1, 0.1, 0.1), (False, True, False))
    >>> st.gradient(np.ones((2, 4, 3, 1))).shape
    (2, 3, 4, 3, 1)
    >>> np.argwhere(st.first_order[..., 0]).tolist(), np.argwhere(st.no_stencil[..., 0]).tolist()
    ([[1, 0], [1, 2], [2, 1], [3, 1]], [[0, 1], [1, 1]])
    """

    def __init__(self, ok, spacing, periodic):
        self.ok = np.ascontiguousarray(ok, dtype=bool)
        if self.ok.ndim != 3:
            raise ValueError(f"mask must be 3-D (x, y, z), got shape {self.ok.shape}")
        shape, size = self.ok.shape, self.ok.size
        self.h = tuple(float(h) for h in spacing)
        periodic = tuple(bool(p) for p in periodic)
        self.stride = [int(np.prod(shape[a + 1:], dtype=np.int64)) for a in range(3)]
        flat_ok = self.ok.reshape(-1)
        self._order = []
        self.no_stencil = np.zeros(size, bool)
        self.first_order = np.zeros(size, bool)
        groups = {"cw": [], "o2": [], "o1": [], "none": []}
        for a, lay in enumerate(_layout(shape, periodic)):
            if lay is None:  # one cell: zero derivative, NaN at invalid cells
                none = ~flat_ok
                self._order.append((none.view(np.uint8) * np.uint8(ORDER_NONE)).reshape(shape))
                self.no_stencil |= none
                groups["none"].append((a, np.flatnonzero(none)))
                continue
            v = _neighbour_masks(self.ok, a, lay["stride"], periodic[a])
            central, fwd2, bwd2, fwd1, bwd1, none = _categories(flat_ok, v)
            first = fwd1 | bwd1
            self._order.append(((fwd2 | bwd2).view(np.uint8) * np.uint8(ORDER_ONESIDED2)
                                + first.view(np.uint8) * np.uint8(ORDER_ONESIDED1)
                                + none.view(np.uint8) * np.uint8(ORDER_NONE)).reshape(shape))
            self.no_stencil |= none
            self.first_order |= first
            if periodic[a]:  # central cells on the end planes: the flat shift took the wrong neighbour
                cells, plus, minus = lay["wrap"]
                sel = central[cells]
                groups["cw"].append((a, cells[sel], plus[sel], minus[sel]))

            def neighbours(i, k):
                if periodic[a]:
                    return i + np.take(lay["offset"][k], lay["coord"][i])
                return i + k * lay["stride"]  # a usable stencil never reaches beyond a non-periodic edge

            for name, (fwd, bwd), steps in (("o2", (fwd2, bwd2), 2), ("o1", (fwd1, bwd1), 1)):
                i_f, i_b = np.flatnonzero(fwd), np.flatnonzero(bwd)
                groups[name].append((a, np.concatenate([i_f, i_b]),
                                     *[np.concatenate([neighbours(i_f, k), neighbours(i_b, -k)])
                                       for k in range(1, steps + 1)],
                                     np.repeat([True, False], [i_f.size, i_b.size])))
            groups["none"].append((a, np.flatnonzero(none)))
        self.no_stencil = self.no_stencil.reshape(shape)
        self.first_order = self.first_order.reshape(shape)
        self._merge(groups, size)

    @classmethod
    def all_valid(cls, shape, spacing, periodic):
        """Stencils for a mask without invalid cells (shared, read-only: built once per grid)."""
        return _all_valid(tuple(int(n) for n in shape), tuple(float(h) for h in spacing),
                          tuple(bool(p) for p in periodic))

    def _merge(self, groups, size):
        """One list per kind of fix-up over the three axes.

        ``dst`` indexes the flattened (3, nx, ny, nz) output; ``i``, ``j1``,
        ``j2`` the flattened field (the cell and its neighbours i + 1, i + 2
        for a forward stencil, i - 1, i - 2 for a backward one). The two
        directions of a one-sided stencil share one list with per-entry
        coefficients (-3, 4, -1 forward, 3, -4, 1 backward; -1, 1 and 1, -1 at
        first order): c0 f_i + c1 f_j1 + c2 f_j2 rounds exactly as the
        docstring's formula, since multiplying by +-1, +-3, +-4 commutes with
        negation and x + (-y) is x - y in IEEE arithmetic.
        """
        h = np.array(self.h)
        cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, np.intp)

        def dst(g):  # axis a, cell i -> index in the flattened (3, nx, ny, nz) output
            return cat([p[0] * size + p[1] for p in g])

        cw = groups["cw"]
        self._cw = (dst(cw), cat([p[2] for p in cw]), cat([p[3] for p in cw]),
                    cat([np.full(p[1].size, 2 * h[p[0]]) for p in cw]))
        o2 = groups["o2"]
        fwd = cat([p[4] for p in o2]).astype(bool)
        self._o2 = (dst(o2), cat([p[1] for p in o2]), cat([p[2] for p in o2]), cat([p[3] for p in o2]),
                    np.where(fwd, np.array([[-3.0], [4.0], [-1.0]]), np.array([[3.0], [-4.0], [1.0]])),
                    cat([np.full(p[1].size, 2 * h[p[0]]) for p in o2]))
        o1 = groups["o1"]
        fwd = cat([p[3] for p in o1]).astype(bool)
        self._o1 = (dst(o1), cat([p[1] for p in o1]), cat([p[2] for p in o1]),
                    np.where(fwd, np.array([[-1.0], [1.0]]), np.array([[1.0], [-1.0]])),
                    cat([np.full(p[1].size, h[p[0]]) for p in o1]))
        self._none = dst(groups["none"])

    def gradient(self, field, out=None, *, zero_invalid=True):
        """Gradient of one field or a stack of fields sharing the mask.

        Parameters
        ----------
        field : array_like, shape (..., nx, ny, nz)
            Cell values [any unit]; only the cells of the mask are read.
        out : ndarray, optional
            C-contiguous float64 array of shape (..., 3, nx, ny, nz) to fill.
        zero_invalid : bool, default True
            Zero the invalid cells of a copy first. Central differences are
            taken everywhere and overwritten where a stencil would touch an
            invalid cell, so the result is the same either way; without the
            copy, NaN, inf or huge values there may raise floating-point
            warnings (callers that silence them can skip it).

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
        ff = (np.where(self.ok, f, 0.0) if zero_invalid else f).reshape(m, -1)
        o = out.reshape(m, 3, -1)
        with np.errstate(invalid="ignore"):
            for a in range(3):
                oa, s = o[:, a], self.stride[a]
                if shape[a] == 1:  # pseudo-2D: no variation along this axis
                    oa.fill(0.0)
                    continue
                oa[:, :s] = 0.0  # no flat neighbour: edge cells, overwritten below
                oa[:, -s:] = 0.0
                np.subtract(ff[:, 2 * s:], ff[:, :-2 * s], out=oa[:, s:-s])
                oa /= 2 * self.h[a]
            for fr, flat in zip(ff, o.reshape(m, -1)):
                self._fix(fr, flat)
        return out

    def _fix(self, f, out):
        """Overwrite the cells of one flat field's flat gradient that need a non-central stencil."""
        dst, j1, j2, div = self._cw
        if dst.size:
            out[dst] = (f[j1] - f[j2]) / div
        dst, i, j1, j2, c, div = self._o2
        if dst.size:
            out[dst] = (c[0] * f[i] + c[1] * f[j1] + c[2] * f[j2]) / div
        dst, i, j1, c, div = self._o1
        if dst.size:
            out[dst] = (c[0] * f[i] + c[1] * f[j1]) / div
        if self._none.size:
            out[self._none] = np.nan

    def order(self):
        """Stencil order per axis and cell, shape (3, nx, ny, nz) (ORDER_* codes)."""
        return np.stack(self._order).astype(np.int_)


@functools.lru_cache(maxsize=8)
def _all_valid(shape, spacing, periodic):
    st = Stencils(np.ones(shape, bool), spacing, periodic)
    for arr in vars(st).values():
        for a in arr if isinstance(arr, (list, tuple)) else [arr]:
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
    return st


def masked_gradient(ok, values, spacing, periodic, out):
    """Gradients of fields sharing one validity mask, and the mask's stencil flags.

    The same numbers as ``Stencils(ok, spacing, periodic).gradient(values,
    out=out, zero_invalid=False)``: the C kernel (neqdiag/_ext/fastcrit.c)
    chooses each cell's stencil from the mask as it goes and evaluates the
    module docstring's formula with the same operations, so it skips the
    index bookkeeping that pays off only when a mask serves many calls.

    Parameters
    ----------
    ok : ndarray of bool, shape (nx, ny, nz)
    values : ndarray of float64, shape (m, nx, ny, nz), or a sequence of m such fields
    spacing, periodic : sequences of 3
        As :class:`Stencils`.
    out : ndarray of float64, shape (m, 3, nx, ny, nz), C-contiguous

    Returns
    -------
    no_stencil, first_order : ndarray of bool, shape (nx, ny, nz)
        As the attributes of :class:`Stencils`.
    """
    ok = np.ascontiguousarray(ok, dtype=bool)
    if _c_grad is None or ok.ndim != 3:
        st = Stencils.all_valid(ok.shape, spacing, periodic) if ok.all() else Stencils(ok, spacing, periodic)
        st.gradient(np.asarray(values), out=out, zero_invalid=False)
        return st.no_stencil, st.first_order
    fields = [np.ascontiguousarray(v, dtype=np.float64) for v in values]  # no copy of contiguous fields
    m = len(fields)
    if any(f.shape != ok.shape for f in fields) or out.shape != (m, 3) + ok.shape or not out.flags.c_contiguous:
        raise ValueError(f"values {[f.shape for f in fields]} and out {out.shape} do not match the mask {ok.shape}")
    no_stencil, first_order = np.empty(ok.shape, bool), np.empty(ok.shape, bool)
    _c_grad(ok.view(np.uint8), fields, m, ok.shape, tuple(float(h) for h in spacing),
            tuple(bool(p) for p in periodic), out, no_stencil.view(np.uint8), first_order.view(np.uint8))
    return no_stencil, first_order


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
