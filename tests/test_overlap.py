"""Sphere-plane pieces of the volume mapping against closed forms.

The quadrature of neqdiag.overlap claims an error below 1e-6 of the sphere
volume; the checks below use 2e-6 (the claim plus round-off of the
reference) where a closed form exists, and compare with adaptive quadrature
(scipy.integrate.quad, tolerance 1e-12) elsewhere.
"""

import numpy as np
import pytest
from scipy import integrate

from neqdiag.overlap import cap_fraction, disc_quadrant_area, octant_volume, piece_fractions

SPHERE = 4 * np.pi / 3


def test_cap_fraction_is_the_spherical_cap():
    """Cap of height h: pi h^2 (3 - h) / 3 (unit sphere)."""
    for q in (-0.9, -0.3, 0.0, 0.4, 0.95):
        h = 1 - q
        assert cap_fraction(q) == pytest.approx(np.pi * h**2 * (3 - h) / 3 / SPHERE, rel=1e-14)


def test_disc_quadrant_area_against_integration():
    """Closed-form disc-quadrant area equals direct integration of the chord lengths."""
    rng = np.random.default_rng(0)
    for a, b, r in rng.uniform([-1.2, -1.2, 0.2], [1.2, 1.2, 1.0], (40, 3)):
        def chord(x):
            s = np.sqrt(max(r * r - x * x, 0.0))
            return max(s - max(b, -s), 0.0)
        c = np.sqrt(max(r * r - b * b, 0))  # the chord's kinks at x = +-c
        kinks = [k for k in (c, -c) if max(a, -r) < k < r] or None
        ref = integrate.quad(chord, max(a, -r), r, points=kinks, epsabs=1e-13, limit=200)[0] if a < r else 0.0
        assert disc_quadrant_area(a, b, r) == pytest.approx(ref, abs=1e-10)


def test_octant_volume_closed_forms():
    """Octant pi/6; one plane: the cap; two planes through the centre: cap / 4 by symmetry."""
    assert octant_volume(0.0, 0.0, 0.0) == pytest.approx(np.pi / 6, abs=2e-6 * SPHERE)
    for q in (-0.7, 0.0, 0.3, 0.8):
        cap = SPHERE * cap_fraction(q)
        assert octant_volume(q, -1.0, -1.0) == pytest.approx(cap, abs=2e-6 * SPHERE)
        assert octant_volume(0.0, 0.0, q) == pytest.approx(cap / 4, abs=2e-6 * SPHERE)


def test_octant_volume_against_adaptive_quadrature():
    """Random planes: within 1e-6 of the sphere volume of an adaptive z-integral of the exact slices."""
    rng = np.random.default_rng(1)
    for a, b, c in rng.uniform(-1, 1, (25, 3)):
        kinks = [np.sqrt(max(1 - d2, 0)) for d2 in (a * a, b * b, a * a + b * b)]
        pts = [s * k for k in kinks for s in (1, -1) if c < s * k < 1]
        ref = integrate.quad(lambda z: float(disc_quadrant_area(a, b, np.sqrt(max(1 - z * z, 0)))), c, 1,
                             points=pts or None, epsabs=1e-13, epsrel=1e-12, limit=200)[0]
        assert abs(octant_volume(a, b, c) - ref) < 1e-6 * SPHERE


def test_piece_fractions_symmetric_cases():
    """Centre on a cell corner: 1/8 per piece; on an edge line: 1/4 in four pieces; rows sum to 1."""
    f = piece_fractions([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.3, -0.2, 0.6]])
    np.testing.assert_allclose(f[0], 1 / 8, atol=2e-6)
    assert np.sum(f[1] > 1e-12) == 4
    np.testing.assert_allclose(f[1][f[1] > 1e-12], 1 / 4, atol=2e-6)
    np.testing.assert_allclose(f.sum(axis=1), 1.0, rtol=1e-15)
