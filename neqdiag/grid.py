"""The Eulerian grid of cells that particles are binned to."""

from dataclasses import dataclass, field

import numpy as np

from .errors import NeqdiagError

__all__ = ["Grid", "AXES"]

AXES = ("x", "y", "z")


MAX_CELLS = 10**9  # beyond any machine's memory at ~0.4 kB a cell (pipeline.BYTES_PER_CELL)


@dataclass(frozen=True)
class Grid:
    """A regular, orthogonal grid of ``shape`` cells spanning ``bounds``.

    Parameters
    ----------
    bounds : array_like, shape (3, 2)
        Lower and upper edges along x, y, z [m].
    shape : tuple of 3 int
        Number of cells along x, y, z; 1 along an axis gives a pseudo-2D grid.
    periodic : tuple of 3 bool
        Whether each axis wraps around (for binning and for gradients).
    source : str, optional
        Where the grid was taken from (the file and frame of the first frame analysed), for messages;
        not part of the grid's identity.
    """

    bounds: tuple
    shape: tuple
    periodic: tuple = (False, False, False)
    source: str = field(default="", compare=False)

    def __post_init__(self):
        b = np.asarray(self.bounds, dtype=float)
        if b.shape != (3, 2) or not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise NeqdiagError(f"grid bounds must be 3 (lo, hi) pairs with hi > lo, got {self.bounds}")
        shape = tuple(int(s) for s in self.shape)
        if len(shape) != 3 or min(shape) < 1:
            raise NeqdiagError(f"cells must be three positive integers, got {self.shape}")
        if shape[0] * shape[1] * shape[2] > MAX_CELLS:  # each cell holds ~40 float64 fields and work arrays
            raise NeqdiagError(f"cells {shape[0]} x {shape[1]} x {shape[2]}: more than {MAX_CELLS:.0e} cells "
                               "(about 0.4 kB of memory each); use fewer")
        object.__setattr__(self, "bounds", tuple(map(tuple, b.tolist())))
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "periodic", tuple(bool(p) for p in self.periodic))

    @classmethod
    def from_box(cls, box, shape, periodic, source=""):
        """Grid whose cells tile a simulation box exactly."""
        return cls(tuple(map(tuple, np.asarray(box, float).tolist())), tuple(shape), tuple(periodic), source=source)

    @property
    def lo(self):
        return np.array([b[0] for b in self.bounds])

    @property
    def hi(self):
        return np.array([b[1] for b in self.bounds])

    @property
    def spacing(self):
        """Cell edge lengths (dx, dy, dz) [m]."""
        return (self.hi - self.lo) / np.array(self.shape)

    @property
    def cell_volume(self):
        """Volume of one cell [m^3]."""
        return float(np.prod(self.spacing))

    @property
    def n_cells(self):
        return int(np.prod(self.shape))

    def centres(self, axis):
        """Cell-centre coordinates along one axis (0, 1, 2) [m]."""
        lo, h, n = self.lo[axis], self.spacing[axis], self.shape[axis]
        return lo + (np.arange(n) + 0.5) * h

    def coords(self):
        """Cell-centre coordinates as a dict for xarray, with units."""
        return {
            name: (name, self.centres(i), {"units": "m", "long_name": f"cell centre {name}"})
            for i, name in enumerate(AXES)
        }
