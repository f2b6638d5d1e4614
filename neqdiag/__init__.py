"""neqdiag: where does Navier-Stokes-order continuum theory hold for the particle phase?

Pipeline: read particle dumps (:mod:`neqdiag.io`) -> bin to cell fields
(:func:`bin_particles`) -> gradients -> criteria (:func:`compute_criteria`)
-> statistics (:class:`CriterionStats`), following Zhao & Wang's
CFD-DEM analysis (seed 002).
"""

from ._lazy_dask import install as _lazy_dask

_lazy_dask()  # xarray would import dask (~0.4 s) to check that numpy arrays are not dask arrays

from .binning import bin_particles  # noqa: E402
from .closures import G0_CLOSURES, radial_distribution
from .criteria import CRITERIA, compute_criteria
from .errors import InputError, NeqdiagError
from .flags import FLAGS
from .gradients import gradient
from .grid import Grid
from .snapshot import Snapshot
from .stats import CriterionStats, categorize, validity_fraction
from .structures import find_structures
from .units import get_units

__version__ = "0.1.0"

__all__ = [
    "bin_particles",
    "G0_CLOSURES",
    "radial_distribution",
    "CRITERIA",
    "compute_criteria",
    "InputError",
    "NeqdiagError",
    "FLAGS",
    "gradient",
    "Grid",
    "Snapshot",
    "CriterionStats",
    "categorize",
    "validity_fraction",
    "find_structures",
    "get_units",
]
