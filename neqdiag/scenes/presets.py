"""Particle presets: the three particles of seed 002, Table 2.

Geldart A, B and D powders of the seed's fluidised beds, all with
rho_p = 1500 kg/m^3, normal restitution 0.9 and no friction. The seed's DEM
stiffness is not used here: each scene sets k_n from its own velocity
scale so that contacts stay short compared with the free flight (see
:func:`neqdiag.scenes.stiffness_for`), which is what the kinetic theory
being tested assumes.
"""

from ..errors import NeqdiagError

__all__ = ["PRESETS", "get_preset"]

PRESETS = {
    "geldart_a": {"d_p": 75e-6, "rho_p": 1500.0, "restitution": 0.9, "friction": 0.0},
    "geldart_b": {"d_p": 600e-6, "rho_p": 1500.0, "restitution": 0.9, "friction": 0.0},
    "geldart_d": {"d_p": 1.2e-3, "rho_p": 1500.0, "restitution": 0.9, "friction": 0.0},
}


def get_preset(name):
    """A copy of a preset by name (``geldart_a``, ``geldart_b``, ``geldart_d``)."""
    try:
        return dict(PRESETS[name])
    except KeyError:
        raise NeqdiagError(f"unknown particle preset {name!r}; expected one of {', '.join(PRESETS)}") from None
