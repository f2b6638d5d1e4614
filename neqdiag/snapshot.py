"""The particle state of one frame, in SI units."""

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import NeqdiagError

__all__ = ["Snapshot", "MAX_PERIODIC_IMAGES", "MAX_LENGTH", "SPEED_OF_LIGHT", "NO_VELOCITIES"]

# Periodic coordinates (unwrapped xu, or drifted x) farther than this many box lengths from
# the box are refused: wrapping a coordinate |x| ~ 1e9 L keeps about 1e-7 L of its
# float64 precision (2^-52 x 1e9 L), a coordinate of 1e308 m keeps none.
MAX_PERIODIC_IMAGES = 1e9
# Box bounds beyond this [m] are refused: squares and cubes of cell sizes (volumes, the noise
# floor's 1 / h^2) must stay finite, and nothing simulated is 1e100 m (1e74 light years) wide.
MAX_LENGTH = 1e100
# Velocities at or above the speed of light [m/s] are no particle velocities (and their squares,
# summed in theta, could overflow): such values are a unit or column mistake.
SPEED_OF_LIGHT = 299792458.0
# A snapshot attribute (True) set by the readers where the input holds no velocities (``dump atom``,
# a table without velocity columns, read for Kn_frac alone): its velocities are zeros standing in,
# so the fields made of them (u, theta, theta_floor) are not defined and the analysis leaves them NaN.
NO_VELOCITIES = "no_velocities"


def _all_finite(arr):
    """Whether every value is finite: one sum (NaN and inf propagate), element-wise if it overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.sum(arr)):
            return True
    return bool(np.isfinite(arr).all())


def _extremes(arr):
    """(smallest, largest) value of a non-empty array, both finite only if every value is.

    numpy's min and max propagate NaN, and an infinity is an extreme: two passes give both
    the finiteness test and the bounds the other checks need.
    """
    return float(arr.min()), float(arr.max())


def _finite_pair(lo_hi):
    return math.isfinite(lo_hi[0]) and math.isfinite(lo_hi[1])


# values per dot product in _magnitude_bound: below the size (10^4) from which OpenBLAS spreads
# one dot product over threads (which spin on the cores the reader needs)
_BLOCK = 8192
_vecdot = getattr(np, "vecdot", None)  # numpy >= 2


def _magnitude_bound(arr):
    """A bound on |value| over a non-empty array, or None if some value is not finite.

    From the sum of squares, dot products of blocks of the array with themselves (one pass,
    about twice as fast as a min and a max): finite only if every value is (NaN and inf
    propagate; a square is never -inf). Rounding to nearest never takes a sum of non-negative
    terms below its largest term, and fl(x^2) >= x^2 (1 - 2^-53) unless x^2 underflows
    (|x| < 1.5e-154), so sqrt(sum) (1 + 1e-12) + 1e-150 bounds every |x|. Where the sum
    overflows (values beyond 1e154), the array is strided or small, or numpy has no vecdot:
    from the extremes.
    """
    flat = arr.reshape(-1) if arr.flags.c_contiguous else None
    if flat is not None and _vecdot is not None and flat.size >= _BLOCK:
        m = flat.size // _BLOCK * _BLOCK
        blocks, rest = flat[:m].reshape(-1, _BLOCK), flat[m:]
        with np.errstate(over="ignore", invalid="ignore"):
            s = float(_vecdot(blocks, blocks).sum()) + float(np.dot(rest, rest))
        if math.isfinite(s):
            return math.sqrt(s) * (1 + 1e-12) + 1e-150
    lo, hi = _extremes(arr)
    return max(-lo, hi) if math.isfinite(lo) and math.isfinite(hi) else None


def _as_array(name, value, shape):
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise NeqdiagError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


@dataclass
class Snapshot:
    """Positions, velocities and diameters of particles at one instant.

    All quantities are SI. Construction validates shapes, finiteness and
    positive diameters, so everything downstream can trust them.

    Parameters
    ----------
    positions : array_like, shape (N, 3)
        Particle centres [m].
    velocities : array_like, shape (N, 3)
        Translational velocities [m/s].
    diameters : array_like, shape (N,) or float
        Particle diameters [m]; a scalar applies to every particle.
    box : array_like, shape (3, 2)
        Lower and upper bounds of the orthogonal box along x, y, z [m].
    periodic : tuple of 3 bool
        Periodicity of each axis.
    time : float, optional
        Simulation time [s]; NaN if unknown.
    timestep : int, optional
        Integration step number; -1 if unknown.
    masses : array_like, shape (N,), optional
        Particle masses [kg].
    ids : array_like of int, shape (N,), optional
        Particle ids.
    omegas : array_like, shape (N, 3), optional
        Angular velocities [rad/s].
    units : str
        Unit style the data were converted from (recorded for provenance).
    source : str
        Where the frame came from (file name and frame index).
    """

    positions: np.ndarray
    velocities: np.ndarray
    diameters: np.ndarray
    box: np.ndarray
    periodic: tuple = (True, True, True)
    time: float = float("nan")
    timestep: int = -1
    masses: np.ndarray = None
    ids: np.ndarray = None
    omegas: np.ndarray = None
    units: str = "si"
    source: str = ""
    attrs: dict = field(default_factory=dict)

    def __post_init__(self):
        pos = np.asarray(self.positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise NeqdiagError(f"positions must have shape (N, 3), got {pos.shape}")
        n = pos.shape[0]
        self.positions = pos
        raw_v = np.asarray(self.velocities)
        if raw_v.dtype.kind == "f" and raw_v.dtype.itemsize < 8 and "velocity_quantum" not in self.attrs:
            # velocities given in float32 (or float16) carry one ulp of rounding: record it as the
            # readers do (neqdiag.io.precision.float_quantum), so that theta gets its precision floor
            self.attrs = {**self.attrs, "velocity_quantum": np.abs(np.spacing(raw_v)).astype(np.float64)}
        self.velocities = _as_array("velocities", raw_v, (n, 3))
        d = np.asarray(self.diameters, dtype=np.float64)
        self.diameters = np.full(n, float(d)) if d.ndim == 0 else _as_array("diameters", d, (n,))
        self.box = _as_array("box", self.box, (3, 2))
        self.periodic = tuple(bool(p) for p in self.periodic)
        if len(self.periodic) != 3:
            raise NeqdiagError("periodic must have three entries (x, y, z)")
        if self.masses is not None:
            self.masses = _as_array("masses", self.masses, (n,))
        if self.omegas is not None:
            self.omegas = _as_array("omegas", self.omegas, (n, 3))
        if self.ids is not None:
            self.ids = np.asarray(self.ids)
            if self.ids.shape != (n,):
                raise NeqdiagError(f"ids must have shape ({n},), got {self.ids.shape}")
        step = self.timestep
        if isinstance(step, (bool, np.bool_)) or not isinstance(step, (int, np.integer)) \
                or not -1 <= int(step) < 2**63:  # -1: unknown; the output holds it as int64, LAMMPS as bigint
            where = f" in {self.source}" if self.source else ""
            raise NeqdiagError(f"timestep {step!r}{where} is not a step within 64 bits (-1 for none)")
        self.timestep = int(step)
        self.time = float(self.time)
        if math.isinf(self.time):  # NaN is 'unknown'; an infinite time is a damaged one (ITEM: TIME inf)
            where = f" in {self.source}" if self.source else ""
            raise NeqdiagError(f"time {self.time} s{where} is not a finite number")
        self._validate()

    def _validate(self):
        # Each check first runs on one or two passes per array (positions and velocities: a bound
        # on |value| from their sum of squares; diameters and masses: min and max; omegas: a sum),
        # each finite only if every value is and bounding every value, and only where that does
        # not settle it as the element-wise test that finds the first offending particle: valid
        # frames, the usual case, cost a few passes. The checks and their order (which error a
        # frame with several faults gets) are those of the element-wise tests.
        where = f" in {self.source}" if self.source else ""
        ext = {}
        for name in ("positions", "velocities", "diameters", "masses", "omegas"):
            arr = getattr(self, name)
            if arr is None or not arr.size:
                continue
            if name == "omegas":  # no bound needed: one sum
                ok = _all_finite(arr)
            elif name in ("positions", "velocities"):  # a bound on |x| and |v| is what the checks need
                ext[name] = _magnitude_bound(arr)
                ok = ext[name] is not None
            else:
                ext[name] = _extremes(arr)
                ok = _finite_pair(ext[name])
            if not ok:
                bad = int(np.argwhere(~np.isfinite(arr.reshape(len(arr), -1)))[0, 0])
                raise NeqdiagError(f"non-finite {name}{where} (first at particle index {bad})")
        if "diameters" in ext and not ext["diameters"][0] > 0:
            bad = int(np.argmax(self.diameters <= 0))
            raise NeqdiagError(
                f"diameters must be positive{where}; particle index {bad} has "
                f"{float(self.diameters[bad])!r}"
            )
        self._validate_speed(where, ext.get("velocities"))
        # pi d^3 / 6 is finite for every d below 1e100 m (the cube is 1e300): test the largest only
        if "diameters" in ext and not ext["diameters"][1] < 1e100:
            with np.errstate(over="ignore"):
                finite_volume = np.isfinite(self.volumes)
            if not np.all(finite_volume):
                bad = int(np.argmax(~finite_volume))
                raise NeqdiagError(f"diameter of particle index {bad}{where} is {float(self.diameters[bad]):.6g} m: "
                                   "its volume overflows double precision")
        if not np.all(np.isfinite(self.box)):
            raise NeqdiagError(f"non-finite box bounds{where}: {self.box.tolist()}")
        if np.any(np.abs(self.box) > MAX_LENGTH):
            raise NeqdiagError(f"box bounds beyond {MAX_LENGTH:.0e} m{where}: {self.box.tolist()} (wrong units?)")
        if np.any(self.box[:, 1] <= self.box[:, 0]):
            raise NeqdiagError(f"box upper bounds must exceed lower bounds{where}: {self.box.tolist()}")
        with np.errstate(over="ignore"):
            length = self.box[:, 1] - self.box[:, 0]
        if not np.all(np.isfinite(length)):
            raise NeqdiagError(f"box edge lengths overflow double precision{where}: {self.box.tolist()}")
        with np.errstate(over="ignore"):
            volume = float(np.prod(length))
        if not np.isfinite(volume):
            raise NeqdiagError(f"box volume overflows double precision{where}: {self.box.tolist()}")
        self._validate_periodic(where, length, ext.get("positions"))
        if "masses" in ext and not ext["masses"][0] > 0:
            raise NeqdiagError(f"masses must be positive{where}")

    def _validate_speed(self, where, bound=None):
        """Refuse speeds at or above the speed of light (a unit or column mistake).

        ``bound``: a bound on every |v_i| (``_magnitude_bound``), computed here if not given.
        """
        v = self.velocities
        if not len(v):
            return
        # |v| <= sqrt(3) max|v_i|: below c / 2 for the largest component, every speed is below c
        if (bound if bound is not None else float(np.abs(v).max())) < 0.5 * SPEED_OF_LIGHT:
            return
        with np.errstate(over="ignore"):
            speed2 = np.einsum("ij,ij->i", v, v)
        if np.any(~(speed2 < SPEED_OF_LIGHT**2)):
            bad = int(np.argmax(~(speed2 < SPEED_OF_LIGHT**2)))
            raise NeqdiagError(
                f"velocity of particle index {bad}{where} is {v[bad].tolist()} m/s, at or above the "
                "speed of light: not a velocity (wrong units?)")

    def _validate_periodic(self, where, length, bound=None):
        """Refuse periodic coordinates so far out that wrapping them into the box loses every digit.

        ``bound``: a bound on every |x| (``_magnitude_bound``) that settles the usual case.
        """
        if self.n_particles == 0 or not any(self.periodic):
            return
        if bound is not None:
            # |x - lo| <= |x| + |lo|: every coordinate within reach of each periodic axis's lower bound
            # when that sum is (the factor covers its rounding)
            if all((bound + abs(float(self.box[a, 0]))) * (1 + 1e-12) <= MAX_PERIODIC_IMAGES * float(length[a])
                   for a in range(3) if self.periodic[a]):
                return
        for a in range(3):
            if not self.periodic[a]:
                continue
            col = self.positions[:, a]
            lo, reach = self.box[a, 0], MAX_PERIODIC_IMAGES * length[a]
            with np.errstate(over="ignore"):
                if max(abs(float(col.min()) - lo), abs(float(col.max()) - lo)) <= reach:
                    continue  # the extremes are within reach, so is every coordinate
                far = np.abs(col - lo) > reach
            if np.any(far):
                bad = int(np.argmax(far))
                raise NeqdiagError(
                    f"{'xyz'[a]} = {float(self.positions[bad, a]):.6g} m (particle index {bad}{where}) lies more "
                    f"than {MAX_PERIODIC_IMAGES:.0e} box lengths from the periodic box: not a position")

    @property
    def n_particles(self):
        """Number of particles."""
        return self.positions.shape[0]

    @property
    def volumes(self):
        """Particle volumes pi d^3 / 6 [m^3]."""
        return np.pi * self.diameters**3 / 6.0
