"""Unit systems of DEM codes and their conversion to SI.

Everything inside neqdiag is SI (m, kg, s). Readers convert at the boundary
with the factors below. The styles are those of the LAMMPS ``units`` command
that make sense for granular runs; reduced ``lj`` units have no SI meaning
unless the user supplies the length, mass and time scales.
"""

from dataclasses import dataclass

from .errors import NeqdiagError

__all__ = ["UnitSystem", "UNIT_STYLES", "get_units"]


@dataclass(frozen=True)
class UnitSystem:
    """SI value of one unit of length, mass and time of a unit style."""

    name: str
    length: float  # [m]
    mass: float  # [kg]
    time: float  # [s]

    @property
    def velocity(self):
        """SI value of one velocity unit [m/s]."""
        return self.length / self.time


# LAMMPS documentation of the `units` command: si (m, kg, s), cgs (cm, g, s),
# micro (um, pg, us), nano (nm, ag, ns).
UNIT_STYLES = {
    "si": UnitSystem("si", 1.0, 1.0, 1.0),
    "cgs": UnitSystem("cgs", 1e-2, 1e-3, 1.0),
    "micro": UnitSystem("micro", 1e-6, 1e-15, 1e-6),
    "nano": UnitSystem("nano", 1e-9, 1e-21, 1e-9),
}


def get_units(style, *, lj_scales=None):
    """Return the :class:`UnitSystem` for a LAMMPS unit style name.

    Parameters
    ----------
    style : str
        One of ``si``, ``cgs``, ``micro``, ``nano``, or ``lj``.
    lj_scales : tuple of float, optional
        (length [m], mass [kg], time [s]) of one reduced unit; required for
        ``lj``, whose values have no SI meaning on their own.
    """
    key = str(style).strip().lower()
    if key == "lj":
        if lj_scales is None:
            raise NeqdiagError(
                "reduced 'lj' units have no SI meaning: give the length, mass and "
                "time scales of one reduced unit (lj_scales / --lj-scales L M T)"
            )
        length, mass, time = (float(v) for v in lj_scales)
        if not all(v > 0 for v in (length, mass, time)):
            raise NeqdiagError(f"lj scales must be positive, got {lj_scales}")
        return UnitSystem("lj", length, mass, time)
    try:
        return UNIT_STYLES[key]
    except KeyError:
        raise NeqdiagError(
            f"unknown unit style {style!r}; expected one of "
            f"{', '.join(sorted(UNIT_STYLES))} or lj with scales"
        ) from None
