"""Linear spring-dashpot (Hooke) contacts with the damping set by the restitution.

For a normal force F_n = k_n delta - gamma_n v_n between two bodies of
reduced mass m* (m/2 for equal spheres, m for a sphere on a wall), the
overlap oscillates as a damped harmonic oscillator and leaves the contact
with velocity ratio e = exp(-pi c / sqrt(1 - c^2)), c the damping ratio.
Inverting gives the damping of the LIGGGHTS ``hooke`` model (see
data/bed/README.md) and of LAMMPS ``pair_style granular ... hooke``.
"""

import numpy as np

__all__ = ["sphere_mass", "hooke_damping", "contact_time", "restitution_from_damping"]


def sphere_mass(d_p, rho_p):
    """Mass of a sphere, rho_p pi d_p^3 / 6 [kg], d_p [m], rho_p [kg/m^3].

    >>> round(sphere_mass(1e-3, 2500) * 1e6, 4)
    1.309
    """
    return rho_p * np.pi * d_p**3 / 6.0


def hooke_damping(k_n, m_eff, restitution):
    r"""Normal damping gamma_n of a Hooke contact giving restitution e [kg/s].

    .. math:: \gamma_n = \sqrt{\frac{4 m^* k_n \ln^2 e}{\ln^2 e + \pi^2}}

    Parameters
    ----------
    k_n : float
        Normal stiffness [N/m].
    m_eff : float
        Reduced mass m* [kg].
    restitution : float
        Normal coefficient of restitution, 0 < e <= 1 [-].

    Examples
    --------
    The LIGGGHTS value of data/bed/README.md (k_n = 1976.5 N/m, m* = m/2 of a
    1 mm glass sphere, e = 0.9) is 2.411e-3 kg/s:

    >>> round(float(hooke_damping(1976.5, sphere_mass(1e-3, 2500) / 2, 0.9)) * 1e3, 3)
    2.411
    """
    le = np.log(restitution)
    return np.sqrt(4.0 * m_eff * k_n * le**2 / (le**2 + np.pi**2))


def contact_time(k_n, m_eff, restitution):
    r"""Duration of a Hooke contact, t_c = pi / sqrt(k_n/m* - (gamma_n / 2 m*)^2) [s].

    >>> round(float(contact_time(1976.5, sphere_mass(1e-3, 2500) / 2, 0.9)) * 1e5, 2)
    5.72
    """
    g = hooke_damping(k_n, m_eff, restitution)
    return np.pi / np.sqrt(k_n / m_eff - (g / (2.0 * m_eff)) ** 2)


def restitution_from_damping(k_n, m_eff, gamma_n):
    """Restitution of a Hooke contact with damping gamma_n [-] (inverse of :func:`hooke_damping`).

    >>> round(float(restitution_from_damping(2000.0, 1e-6, hooke_damping(2000.0, 1e-6, 0.8))), 12)
    0.8
    """
    c = gamma_n / (2.0 * np.sqrt(m_eff * k_n))
    return np.exp(-np.pi * c / np.sqrt(1.0 - c**2))
