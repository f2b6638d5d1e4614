import numpy as np
import pytest

from neqdiag.gradients import ORDER_CENTRAL, ORDER_NONE, ORDER_ONESIDED1, ORDER_ONESIDED2, gradient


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
