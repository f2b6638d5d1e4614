"""Kinetic-theory predictions the DEM scenes are checked against.

Simple shear: seed 001 (Berzi, Jenkins & co., kinetic theory of granular
flows), eqs. 2-9 and their steady homogeneous balance eq. 14, with the
radial distribution chi_0 of seed 001 eq. 1 (:func:`neqdiag.closures.chialvo_sun_2012`,
Carnahan-Starling below eps_s = 0.4). Cooling: Haff's law with the Enskog
rate (:func:`neqdiag.scenes.setup.haff_time_enskog`).
"""

import numpy as np
from scipy.optimize import curve_fit

from ..closures import chialvo_sun_2012, radial_distribution
from ..criteria import entropy_inelastic, entropy_velocity

__all__ = ["shear_viscosity_factor", "shear_temperature_ratio", "shear_entropy_ratio", "haff_theta", "fit_haff"]


def shear_viscosity_factor(eps_s, restitution, chi0=None):
    r"""The factor J of the shear stress, seed 001 eq. 4 [-].

    .. math::
        J = \left\{\frac{1+e}{2} + \frac{\pi}{32}
            \frac{[5 + 2(1+e)(3e-1)\nu\chi_0][5 + 4(1+e)\nu\chi_0]}
                 {[24 - 6(1-e)^2 - 5(1-e^2)]\nu^2\chi_0^2}\right\}
            \left[1 + \frac{\pi}{12}\frac{5 - 3(2-e)}{3-e}\right]

    Parameters
    ----------
    eps_s : float
        Solid fraction nu [-].
    restitution : float
        Normal restitution e_n (e_eff for frictional spheres) [-].
    chi0 : float, optional
        Radial distribution at contact; default seed 001 eq. 1.

    Examples
    --------
    Hand calculation for nu = 0.2, e = 0.9 with the Carnahan-Starling chi_0 = 1.7578:

    >>> round(float(shear_viscosity_factor(0.2, 0.9)), 3)
    3.487
    """
    e, nu = restitution, eps_s
    x = nu * (chialvo_sun_2012(nu) if chi0 is None else chi0)
    brace = (1 + e) / 2 + np.pi / 32 * (5 + 2 * (1 + e) * (3 * e - 1) * x) * (5 + 4 * (1 + e) * x) / (
        (24 - 6 * (1 - e) ** 2 - 5 * (1 - e**2)) * x**2)
    return brace * (1 + np.pi / 12 * (5 - 3 * (2 - e)) / (3 - e))


def shear_temperature_ratio(eps_s, restitution, chi0=None, *, anisotropy=True):
    r"""Steady homogeneous shear: theta / (d_p gamma_dot)^2, seed 001 eq. 14 [-].

    .. math::
        \frac{T}{d^2\dot\gamma^2} = \frac{2J}{15(1-e^2)}
            \left[1 + \frac{26(1-e) H(\nu - 0.49)(\nu - 0.49)}{15(0.64 - \nu)}\right]

    from the balance s gamma_dot = Gamma of eqs. 3, 8 and 9 (production by
    the shear stress equals collisional dissipation with the correlation
    length L of eq. 9). ``anisotropy=False`` drops the bracketed
    anisotropy factor of J (eq. 4), a diagnostic only.

    Examples
    --------
    >>> round(float(shear_temperature_ratio(0.2, 0.9)), 3)
    2.447
    """
    e, nu = restitution, eps_s
    corr = 1 + 26 * (1 - e) * np.where(nu > 0.49, nu - 0.49, 0.0) / (15 * (0.64 - nu))
    j = shear_viscosity_factor(nu, e, chi0)
    if not anisotropy:
        j = j / (1 + np.pi / 12 * (5 - 3 * (2 - e)) / (3 - e))
    return 2 * j / (15 * (1 - e**2)) * corr


def shear_entropy_ratio(eps_s, restitution, *, closure=None, cell_height_over_d=0.0, theta_ratio=None):
    r"""Predicted I_s^vel / I_s^e of steady simple shear [-].

    In simple shear only W2 = gamma_dot^2 is non-zero (seed 002 eq. 3.5), so
    with eqs. 4.2 and 4.3 (the denominator D cancels)

    .. math::
        \frac{I_s^{vel}}{I_s^e} = \frac{\frac49 \pi (5/(64 \varepsilon_s g_0))^2
        (1 + \frac85 \varepsilon_s g_0)^2}{1.45 (1 - e^2)^2} \frac{d^2\dot\gamma^2}{\theta}

    with d^2 gamma_dot^2 / theta from :func:`shear_temperature_ratio` and g0
    the closure of the analysis (default seed 002 eq. 3.7). Centre binning
    on cells of height h adds the unresolved mean flow inside a cell,
    gamma_dot^2 h^2 / 12 to theta_x, i.e. gamma_dot^2 h^2 / 36 to theta;
    ``cell_height_over_d`` = h / d_p includes it, so the prediction is that
    of what neqdiag measures. ``theta_ratio`` replaces eq. 14 by a given
    theta / (d gamma_dot)^2 (e.g. the DEM's), to test the criteria alone.
    The ratio does not depend on the unit system.
    """
    g0 = radial_distribution(eps_s, closure)
    base = shear_temperature_ratio(eps_s, restitution) if theta_ratio is None else theta_ratio
    theta_over = base + cell_height_over_d**2 / 36.0
    one = 1.0  # unit D: it cancels in the ratio
    vel = entropy_velocity(1.0, eps_s, g0, theta_over, 1.0, one)
    return vel / entropy_inelastic(restitution, one)


def haff_theta(t, theta0, t0):
    """Haff's law theta0 / (1 + t / t0)^2 [m^2/s^2]."""
    return theta0 / (1.0 + t / t0) ** 2


def fit_haff(times, theta, n_particles):
    """Least-squares fit of Haff's law to theta(t) in log space.

    Each theta from N particles has a relative standard error sqrt(2/(3N))
    (chi-square with 3N degrees of freedom), the weight of every point.
    Returns (theta0, t0, standard error of t0).
    """
    t = np.asarray(times, float)
    y = np.log(np.asarray(theta, float))
    sigma = np.full(t.shape, np.sqrt(2.0 / (3.0 * n_particles)))

    def model(tt, ln0, t0):
        return ln0 - 2.0 * np.log1p(tt / t0)

    guess = (y[0], t[-1] / max(np.exp((y[0] - y[-1]) / 2) - 1, 1e-3))
    popt, pcov = curve_fit(model, t, y, p0=guess, sigma=sigma, absolute_sigma=True)
    return float(np.exp(popt[0])), float(popt[1]), float(np.sqrt(pcov[1, 1]))
