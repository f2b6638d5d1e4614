import numpy as np
import pytest

from neqdiag.gradients import ORDER_CENTRAL, ORDER_NONE, ORDER_ONESIDED1, ORDER_ONESIDED2, Stencils, gradient


def _grid(n=(6, 5, 4), h=(0.1, 0.2, 0.3)):
    axes = [(np.arange(k) + 0.5) * s for k, s in zip(n, h)]
    return np.meshgrid(*axes, indexing="ij"), h


def test_linear_field_exact_everywhere():
    """Central and one-sided second-order stencils are exact for linear fields."""
    (x, y, z), h = _grid()
    f = 3 * x - 2 * y + 0.5 * z + 1
    g, order = gradient(f, h)
    np.testing.assert_allclose(g[0], 3, rtol=1e-12)
    np.testing.assert_allclose(g[1], -2, rtol=1e-12)
    np.testing.assert_allclose(g[2], 0.5, rtol=1e-12)
    assert set(np.unique(order)) <= {ORDER_CENTRAL, ORDER_ONESIDED2}


def test_quadratic_exact_with_second_order_stencils():
    """Second-order stencils differentiate x^2 exactly (truncation is f''' h^2)."""
    (x, _, _), h = _grid()
    g, _ = gradient(x**2, h)
    np.testing.assert_allclose(g[0], 2 * x, rtol=1e-12)


def test_periodic_wraps():
    """On a periodic axis a sine sampled on the full period has a central derivative at every cell."""
    n, L = 32, 1.0
    xc = (np.arange(n) + 0.5) * L / n
    f = np.sin(2 * np.pi * xc)[:, None, None]
    g, order = gradient(f, (L / n, 1, 1), periodic=(True, False, False))
    assert np.all(order[0] == ORDER_CENTRAL)
    k, h = 2 * np.pi, L / n
    # central difference of sin(kx) gives cos(kx) sin(kh)/h exactly
    np.testing.assert_allclose(g[0, :, 0, 0], k * np.cos(k * xc) * np.sin(k * h) / (k * h), atol=1e-12)


def test_single_cell_axis_zero():
    """A pseudo-2D axis with one cell contributes a zero derivative."""
    f = np.random.default_rng(0).random((4, 4, 1))
    g, _ = gradient(f, (1, 1, 1))
    assert np.all(g[2] == 0)


def test_fallback_avoids_invalid_cells():
    """A stencil that would touch an invalid (empty) cell falls back to one that avoids it."""
    x = (np.arange(8) + 0.5) * 0.1
    f = (2 * x + 1)[:, None, None] * np.ones((8, 1, 1))
    valid = np.ones_like(f, bool)
    valid[4] = False
    f_bad = f.copy()
    f_bad[4] = 1e9  # garbage in the invalid cell must not leak
    g, order = gradient(f_bad, (0.1, 1, 1), valid=valid)
    ok = valid[:, 0, 0]
    np.testing.assert_allclose(g[0, ok, 0, 0], 2.0, rtol=1e-10)
    assert order[0, 3, 0, 0] == ORDER_ONESIDED2  # backward from 3 uses 2, 1
    assert order[0, 5, 0, 0] == ORDER_ONESIDED2  # forward from 5 uses 6, 7
    assert np.isnan(g[0, 4, 0, 0]) and order[0, 4, 0, 0] == ORDER_NONE


def test_first_order_and_no_stencil():
    """Isolated pairs use a first-order difference; an isolated cell has no stencil (NaN)."""
    f = np.array([1.0, 2.0, 0.0, 5.0, 0.0])[:, None, None]
    valid = np.array([True, True, False, True, False])[:, None, None]
    g, order = gradient(f, (1, 1, 1), valid=valid)
    assert order[0, 0, 0, 0] == ORDER_ONESIDED1 and g[0, 0, 0, 0] == pytest.approx(1.0)
    assert order[0, 3, 0, 0] == ORDER_NONE and np.isnan(g[0, 3, 0, 0])


# --- the fast path (Stencils) against a cell-by-cell reference -------------------------------------------------

def _reference_gradient(f, spacing, periodic, valid):
    """The module docstring's rule, one cell and one axis at a time (slow, obvious)."""
    f = np.asarray(f, float)
    ok = np.asarray(valid, bool) & np.isfinite(f)
    grad = np.full((3,) + f.shape, np.nan)
    order = np.full((3,) + f.shape, ORDER_NONE)
    for axis in range(3):
        n, h = f.shape[axis], float(spacing[axis])
        for cell in np.ndindex(f.shape):
            if not ok[cell]:
                continue
            if n == 1:
                grad[(axis,) + cell], order[(axis,) + cell] = 0.0, ORDER_CENTRAL
                continue

            def at(k):  # the value at i + k, or None where beyond an edge or invalid
                j = cell[axis] + k
                if periodic[axis]:
                    j %= n
                elif not 0 <= j < n:
                    return None
                c = cell[:axis] + (j,) + cell[axis + 1:]
                return f[c] if ok[c] else None

            f0, p1, m1, p2, m2 = f[cell], at(1), at(-1), at(2), at(-2)
            if p1 is not None and m1 is not None:
                g, o = (p1 - m1) / (2 * h), ORDER_CENTRAL
            elif p1 is not None and p2 is not None:
                g, o = (-3 * f0 + 4 * p1 - p2) / (2 * h), ORDER_ONESIDED2
            elif m1 is not None and m2 is not None:
                g, o = (3 * f0 - 4 * m1 + m2) / (2 * h), ORDER_ONESIDED2
            elif p1 is not None:
                g, o = (p1 - f0) / h, ORDER_ONESIDED1
            elif m1 is not None:
                g, o = (f0 - m1) / h, ORDER_ONESIDED1
            else:
                continue
            grad[(axis,) + cell], order[(axis,) + cell] = g, o
    return grad, order


def _same_bits(a, b):
    """Equal NaN pattern and identical bits elsewhere (so -0.0 differs from 0.0)."""
    nan = np.isnan(a)
    return np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.uint64), b[~nan].view(np.uint64))


def _random_case(rng):
    shape = tuple(int(rng.choice([1, 2, 3, 4, 7])) for _ in range(3))
    scale = 10.0 ** rng.uniform(-6, 6)
    f = rng.normal(size=shape) * scale
    f[rng.random(shape) < 0.15] = 0.0  # exact zeros: the sign of a zero result must match too
    f[rng.random(shape) < 0.1] = -0.0
    f[rng.random(shape) < 0.1] = np.nan
    f[rng.random(shape) < 0.03] = np.inf
    valid = rng.random(shape) > rng.uniform(0, 0.6)
    periodic = tuple(bool(p) for p in rng.integers(0, 2, 3))
    spacing = tuple(rng.uniform(1e-3, 2.0, 3))
    return f, valid, periodic, spacing


def test_gradient_bit_identical_to_cell_by_cell_reference():
    """Random masks, NaN/inf, signed zeros, 1- to 7-cell axes, periodic or walled: same bits, same orders."""
    rng = np.random.default_rng(20261213)
    for _ in range(300):
        f, valid, periodic, spacing = _random_case(rng)
        g_ref, o_ref = _reference_gradient(f, spacing, periodic, valid)
        with np.errstate(invalid="ignore", over="ignore"):
            g, o = gradient(f, spacing, periodic=periodic, valid=valid)
        assert g.dtype == np.float64 and o.dtype == o_ref.dtype == np.int_
        assert np.array_equal(o, o_ref), (f.shape, periodic)
        assert _same_bits(g, g_ref), (f.shape, periodic)


def test_stencils_shared_by_stacked_fields_and_without_zeroing():
    """One Stencils for a stack of fields gives each field's own gradient(), with or without zeroing."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        f, valid, periodic, spacing = _random_case(rng)
        ok = valid & np.isfinite(f)
        fields = np.stack([np.where(ok, f, np.nan), np.where(ok, 2 * f + 1, 0.0), np.where(ok, -f, 1e300)])
        st = Stencils(ok, spacing, periodic)
        with np.errstate(all="ignore"):
            stacked = st.gradient(fields)
            unzeroed = st.gradient(fields, zero_invalid=False)
        for k in range(3):
            alone = gradient(fields[k], spacing, periodic=periodic, valid=ok)[0]
            assert _same_bits(stacked[k], alone) and _same_bits(unzeroed[k], alone)
        assert np.array_equal(st.no_stencil, np.any(st.order() == ORDER_NONE, axis=0))
        assert np.array_equal(st.first_order, np.any(st.order() == ORDER_ONESIDED1, axis=0))


def test_all_valid_stencils_are_shared_and_read_only():
    """The all-valid mask's Stencils is built once per grid and cannot be changed by a caller."""
    a = Stencils.all_valid((4, 5, 1), (0.1, 0.2, 0.3), (True, False, False))
    assert a is Stencils.all_valid((4, 5, 1), [0.1, 0.2, 0.3], (1, 0, 0))
    with pytest.raises(ValueError):
        a.no_stencil[0, 0, 0] = True
    f = np.random.default_rng(2).random((4, 5, 1))
    assert _same_bits(a.gradient(f), gradient(f, (0.1, 0.2, 0.3), periodic=(True, False, False))[0])


def test_derivative_helper_keeps_its_signature():
    """_derivative(f, valid, axis, h, periodic) -> (derivative, order) along one axis of an n-D array."""
    from neqdiag.gradients import _derivative

    rng = np.random.default_rng(8)
    f = rng.random((5, 6))
    valid = rng.random((5, 6)) > 0.3
    d, o = _derivative(np.where(valid, f, 0.0), valid, 1, 0.5, True)
    g_ref, o_ref = _reference_gradient(f[:, :, None], (1.0, 0.5, 1.0), (False, True, False), valid[:, :, None])
    assert _same_bits(d, g_ref[1, :, :, 0]) and np.array_equal(o, o_ref[1, :, :, 0])
