"""Volume of a sphere on each side of three perpendicular planes (for the volume mapping).

A sphere of radius R whose diameter does not exceed the cell size along any
axis crosses at most one cell face per axis, so the cell faces cut it into at
most eight pieces. With the planes at offsets (a, b, c) from the centre, in
units of R, the piece on the positive side of all three is

    V_oct(a, b, c) = integral_c^1 F(a, b, sqrt(1 - z^2)) dz,

F(a, b, r) the area of {x > a, y > b} inside the disc of radius r
(closed form, :func:`disc_quadrant_area`); the other seven pieces are the
same function of the mirrored offsets (-a, b, c), ... .

- At most one plane crossed: the pieces are spherical caps, exact
  (:func:`cap_fraction`).
- Two or three planes: the z integral is done by Gauss-Legendre quadrature
  on the sub-intervals between the kinks of F (where the slice radius meets
  |a|, |b| or sqrt(a^2 + b^2)); inside each the integrand is smooth except
  for (z - z_k)^(3/2) endpoint behaviour. With 8 nodes per sub-interval the
  error is below 1e-6 of the sphere volume (tested against closed forms and
  adaptive quadrature in tests/test_overlap.py).
"""

import numpy as np

__all__ = ["cap_fraction", "disc_quadrant_area", "octant_volume", "piece_fractions"]

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)
_T = 0.5 * (_NODES + 1.0)  # Gauss-Legendre on t in [0, 1]
_MAP = 0.5 * (1.0 - np.cos(np.pi * _T))
_JAC = 0.5 * _WEIGHTS * 0.5 * np.pi * np.sin(np.pi * _T)  # dt * dz/dt / (hi - lo)
_SPHERE = 4.0 * np.pi / 3.0


def cap_fraction(q):
    """Fraction of a unit sphere's volume on the side x > q of the plane x = q.

    The cap of height h = 1 - q has volume pi h^2 (3 - h) / 3, so the
    fraction is (1 - q)^2 (2 + q) / 4 for -1 <= q <= 1 (clipped outside).

    Examples
    --------
    >>> float(cap_fraction(0.0)), float(cap_fraction(-1.0)), float(cap_fraction(1.0))
    (0.5, 1.0, 0.0)
    """
    q = np.clip(np.asarray(q, dtype=np.float64), -1.0, 1.0)
    return (1.0 - q) ** 2 * (2.0 + q) / 4.0


def _g(x, r):
    """Primitive of sqrt(r^2 - x^2) for -r <= x <= r."""
    s = np.sqrt(np.maximum(r * r - x * x, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(r > 0, np.arcsin(np.clip(x / np.where(r > 0, r, 1.0), -1.0, 1.0)), 0.0)
    return 0.5 * (x * s + r * r * t)


def _half(a, r):
    """Area of {x > a} inside the disc of radius r."""
    ac = np.clip(a, -r, r)
    return 2.0 * (_g(r, r) - _g(ac, r))


def _quadrant_upper(a, b, r):
    """Area of {x > a, y > b} inside the disc, for b >= 0."""
    c = np.sqrt(np.maximum(r * r - b * b, 0.0))  # the chord y = b spans |x| < c
    lo = np.clip(a, -c, c)
    return np.maximum(_g(c, r) - _g(lo, r) - b * (c - lo), 0.0)


def disc_quadrant_area(a, b, r):
    """Area of {x > a, y > b} inside the disc x^2 + y^2 < r^2 (closed form).

    For b >= 0 it is the integral of sqrt(r^2 - x^2) - b over the part of
    the chord |x| < sqrt(r^2 - b^2) with x > a; for b < 0 the complement
    {x > a} minus the mirror image {x > a, y > -b}.

    Examples
    --------
    A quarter of the unit disc, and a half disc:

    >>> round(float(disc_quadrant_area(0.0, 0.0, 1.0)), 12) == round(np.pi / 4, 12)
    True
    >>> round(float(disc_quadrant_area(-2.0, 0.0, 1.0)), 12) == round(np.pi / 2, 12)
    True
    """
    a, b, r = (np.asarray(v, dtype=np.float64) for v in (a, b, r))
    up = _quadrant_upper(a, np.abs(b), r)
    return np.where(b >= 0, up, _half(a, r) - up)


def octant_volume(a, b, c):
    """Volume of {x > a, y > b, z > c} inside the unit sphere (a, b, c in [-1, 1]).

    Gauss-Legendre quadrature in z between the kinks of the slice area (see
    the module notes for the accuracy).

    Examples
    --------
    One octant of the unit sphere is pi / 6:

    >>> bool(abs(octant_volume(0.0, 0.0, 0.0) - np.pi / 6) < 1e-6 * 4 * np.pi / 3)
    True
    """
    a, b, c = np.broadcast_arrays(*(np.clip(np.asarray(v, np.float64), -1.0, 1.0) for v in (a, b, c)))
    shape = a.shape
    a, b, c = a.ravel(), b.ravel(), c.ravel()
    kinks = [np.sqrt(np.maximum(1.0 - d2, 0.0)) for d2 in (a * a, b * b, a * a + b * b)]
    pts = np.column_stack([c] + kinks + [-k for k in kinks] + [np.ones_like(c)])
    pts = np.sort(np.clip(pts, c[:, None], 1.0), axis=1)
    lo, hi = pts[:, :-1, None], pts[:, 1:, None]
    # z = lo + (hi - lo) (1 - cos(pi t)) / 2 clusters the nodes at both ends
    # of each sub-interval, where the slice area behaves like (z - z_k)^(3/2)
    z = lo + (hi - lo) * _MAP
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    f = disc_quadrant_area(a[:, None, None], b[:, None, None], r)
    vol = np.sum((hi - lo)[..., 0] * np.sum(f * _JAC, axis=-1), axis=-1)
    return vol.reshape(shape)


_SIGNS = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], dtype=np.float64)


def piece_fractions(q):
    """Volume fractions of a sphere in the eight pieces cut by three planes.

    Parameters
    ----------
    q : array_like, shape (M, 3)
        Plane offsets from the sphere centre along x, y, z, in units of the
        radius; -1 (or less) means no plane cuts the sphere along that axis.

    Returns
    -------
    ndarray, shape (M, 8)
        Fraction of the sphere on side ``_SIGNS[k]`` (+1: beyond the plane,
        -1: before it). Rows sum to 1 to round-off: the quadrature result is
        renormalised, so a mapping built on it conserves mass exactly.
    """
    q = np.clip(np.asarray(q, dtype=np.float64), -1.0, 1.0)
    crossed = np.sum(q > -1.0, axis=1)
    # sides: +1 -> cap beyond the plane, -1 -> the rest
    caps = cap_fraction(q)  # (M, 3)
    per_side = np.where(_SIGNS[None, :, :] > 0, caps[:, None, :], 1.0 - caps[:, None, :])
    out = np.prod(per_side, axis=2)  # exact when at most one axis is cut
    multi = crossed >= 2
    if np.any(multi):
        qm = q[multi]
        args = (qm[:, None, :] * _SIGNS[None, :, :]).reshape(-1, 3)  # mirrored offsets of each piece
        v = np.zeros(args.shape[0])
        some = np.all(args < 1.0, axis=1)  # a piece beyond an uncut axis' far side is empty
        v[some] = octant_volume(args[some, 0], args[some, 1], args[some, 2]) / _SPHERE
        out[multi] = v.reshape(-1, 8)
    return out / out.sum(axis=1, keepdims=True)
