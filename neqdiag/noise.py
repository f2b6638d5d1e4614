"""Sampling-noise floor of the criteria for centre binning and central differences.

On an equilibrium sample (uniform fields, Maxwellian velocities) the true
I_s_T and I_s_vel vanish, yet a finite sample of N particles per cell
measures positive values: that is the noise floor. To leading order in 1/N,
for interior cells (central differences, cell sizes h_j along the axes with
more than one cell):

- theta from N particles has relative variance 2 / (3 N), so each component
  of the central difference of ln theta has variance 1 / (3 N h_j^2);
- each mean-velocity component has variance theta / N, so d u_i / d x_j has
  variance v_j = theta / (2 N h_j^2);
- E[(4/3) W1 + W2] = (4/3) sum_i v_i + sum_{i != j} v_j (from eq. 3.5);
- the solid fraction of a Poisson cell count has relative variance 1 / N.

Inserting these expectations in eqs. 4.1 and 4.2 gives the expected I_s_T
and I_s_vel of pure noise; the Knudsen numbers get the rms of the noise in
their gradient norms. Edge cells (one-sided stencils) are noisier than this.
"""

import numpy as np

from .criteria import entropy_denominator, entropy_thermal, entropy_velocity, knudsen_frac, knudsen_gran

__all__ = ["noise_floor"]


def noise_floor(ds, g0):
    """Expected criteria of a pure-noise (equilibrium) sample with the same cells.

    Parameters
    ----------
    ds : xarray.Dataset
        Binned fields (``count``, ``eps_s``, ``n``, ``d_p``, ``theta``) with
        attrs ``cell_size_m``.
    g0 : array_like
        Radial distribution at contact per cell [-].

    Returns
    -------
    dict of ndarray
        ``I_s_T`` and ``I_s_vel``: expected values [-]; ``Kn_frac`` and
        ``Kn_gran``: rms values [-] that noise alone produces.
    """
    shape = ds["count"].shape[-3:]
    h = np.asarray(ds.attrs["cell_size_m"], dtype=float)
    active = np.array([s > 1 for s in shape])
    c = np.where(active, 1.0 / h**2, 0.0)  # 1/h_j^2 on axes that have neighbours
    N = ds["count"].values
    eps, d_p, theta = ds["eps_s"].values, ds["d_p"].values, ds["theta"].values
    with np.errstate(divide="ignore", invalid="ignore"):
        D = entropy_denominator(ds["n"].values, theta)
        D = np.where(D > 0, D, np.nan)
        gl2 = c.sum() / (3.0 * N)
        w = theta / (2.0 * N) * (4.0 / 3.0 * c.sum() + 2.0 * c.sum())  # each j pairs with 2 i != j
        return {
            "I_s_T": entropy_thermal(d_p, eps, g0, gl2, D),
            "I_s_vel": entropy_velocity(d_p, eps, g0, theta, w, D),
            "Kn_frac": knudsen_frac(d_p, g0, eps, eps * np.sqrt(c.sum() / (2.0 * N))),
            "Kn_gran": knudsen_gran(d_p, g0, eps, theta * np.sqrt(gl2), theta),
        }
