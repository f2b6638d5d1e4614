"""Synthetic scenes with analytic truth, for testing neqdiag and other codes.

Each scene prescribes smooth fields (solid fraction, granular temperature,
mean velocity) with analytic gradients. From it one can

- draw a particle sample (:meth:`Scene.sample`): Poisson positions with the
  local number density, Maxwellian velocities about the local mean with the
  local theta, seeded and reproducible;
- get the exact fields on a grid (:meth:`Scene.fields`), in the layout of
  :func:`neqdiag.bin_particles`, for field-level tests of the gradients;
- get the exact criteria at the cell centres (:meth:`Scene.truth`), from
  the analytic gradients.

Cells are cubes sized so that a cell holds ``per_cell`` particles on
average at the reference number density n0 = 6 eps_s0 / (pi d_p^3).
"""

import numpy as np
import xarray as xr

from .closures import g0_limit, radial_distribution
from .criteria import CRITERIA, evaluate, expand_criteria
from .errors import NeqdiagError
from .grid import AXES, Grid
from .snapshot import Snapshot

__all__ = ["Scene", "Uniform", "ThetaGradient", "Shear", "Hole", "SCENES", "make_scene"]


class Scene:
    """Base class: subclasses define :meth:`_fields` with analytic gradients."""

    name = "scene"
    periodic = (True, True, True)

    def __init__(self, cells=(8, 8, 8), per_cell=50, *, eps_s=0.2, theta=1e-2, d_p=1e-3,
                 restitution=0.9):
        self.cells = tuple(int(c) for c in cells)
        if len(self.cells) != 3 or min(self.cells) < 1:
            raise NeqdiagError(f"cells must be three positive integers, got {cells}")
        if per_cell <= 0:
            raise NeqdiagError(f"per_cell must be positive, got {per_cell}")
        self.per_cell = float(per_cell)
        self.eps_s0, self.theta0, self.d_p = _real(eps_s, "eps_s"), _real(theta, "theta"), _real(d_p, "d_p")
        self.restitution = _real(restitution, "restitution")
        # the analysis refuses these too (restitution) or flags every cell (eps_s >= eps_max, theta = 0):
        # a scene's exact criteria would mean nothing there
        if not 0.0 <= self.restitution <= 1.0:
            raise NeqdiagError(f"restitution must lie in [0, 1], got {restitution}")
        if not 0.0 < self.eps_s0 < g0_limit():
            raise NeqdiagError(f"eps_s must lie in (0, {g0_limit()}) (eq. 3.7's maximum packing), got {eps_s}")
        if not self.theta0 > 0.0:
            raise NeqdiagError(f"theta must be positive (the particles are drawn from a Maxwellian of that "
                               f"temperature), got {theta} m^2/s^2")
        if not self.d_p > 0.0:
            raise NeqdiagError(f"d_p must be positive, got {d_p} m")
        self.n0 = 6.0 * self.eps_s0 / (np.pi * self.d_p**3)
        self.h = (self.per_cell / self.n0) ** (1.0 / 3.0)
        self.length = np.array(self.cells) * self.h
        self.lo = self._origin()
        self.grid = Grid(tuple(zip(self.lo, self.lo + self.length)), self.cells, self.periodic)

    def _origin(self):
        return np.zeros(3)

    # -- fields -------------------------------------------------------------
    def _fields(self, x, y, z):
        """Return dict: eps_s, theta, u (3, ...), grad_eps (3, ...),
        grad_theta (3, ...), grad_u (3, 3, ...) at the points."""
        raise NotImplementedError

    def _at_centres(self):
        xc, yc, zc = np.meshgrid(*(self.grid.centres(a) for a in range(3)), indexing="ij")
        return self._fields(xc, yc, zc)

    def fields(self, *, count=None):
        """Exact fields at the cell centres, laid out like :func:`bin_particles`.

        ``count`` is the expected number of particles, n V, unless given: a
        field-level test on fine grids can set it high so that no cell is
        treated as a one-particle cell.
        """
        f = self._at_centres()
        n = 6.0 * f["eps_s"] / (np.pi * self.d_p**3)
        data = {
            "count": n * self.grid.cell_volume if count is None else np.full(self.cells, float(count)),
            "eps_s": f["eps_s"],
            "n": n,
            "d_p": np.full(self.cells, self.d_p),
            "theta": f["theta"],
        }
        for k, a in enumerate(AXES):
            data[f"u_{a}"] = f["u"][k]
            data[f"theta_{a}"] = f["theta"]
        ds = xr.Dataset({k: (AXES, np.broadcast_to(v, self.cells).copy()) for k, v in data.items()},
                        coords=self.grid.coords())
        ds.attrs.update(binning_method="exact", cell_size_m=self.grid.spacing.tolist(),
                        periodic=np.array(self.periodic, dtype=np.int8), scene=self.name)
        return ds

    def truth(self, criteria=CRITERIA, *, closure=None):
        """Exact fields and criteria at the cell centres (analytic gradients)."""
        ds = self.fields()
        f = self._at_centres()
        wanted = expand_criteria(list(criteria))
        shape = self.cells
        grads = {
            "eps_s": np.broadcast_to(f["grad_eps"], (3,) + shape),
            "theta": np.broadcast_to(f["grad_theta"], (3,) + shape),
            "u": np.broadcast_to(f["grad_u"], (3, 3) + shape),
        }
        eps = ds["eps_s"].values
        g0 = radial_distribution(eps, closure)
        speed = np.sqrt(np.sum(np.broadcast_to(f["u"], (3,) + shape) ** 2, axis=0))
        out = evaluate(wanted, eps_s=eps, n=ds["n"].values, d_p=ds["d_p"].values,
                       theta=ds["theta"].values, g0=g0, grads=grads,
                       restitution=self.restitution, speed=speed)
        for name, v in out.items():
            ds[name] = (AXES, np.broadcast_to(v, shape).copy(), {"units": "1", "long_name": f"exact {name}"})
        ds["g0"] = (AXES, g0, {"units": "1"})
        ds.attrs.update(restitution=self.restitution, per_cell=self.per_cell, d_p=self.d_p,
                        description=self.describe())
        return ds

    def describe(self):
        return f"{self.name}: eps_s0={self.eps_s0}, theta0={self.theta0} m2/s2, d_p={self.d_p} m"

    # -- particles ----------------------------------------------------------
    def sample(self, *, seed=0):
        """Draw particles: Poisson positions, Maxwellian velocities.

        Positions follow an inhomogeneous Poisson process with intensity
        n(x) = n0 eps_s(x) / eps_s0, by thinning a homogeneous one at the
        highest density. Velocities are u(x) + sqrt(theta(x)) N(0, 1) per
        component.
        """
        rng = np.random.default_rng(seed)
        peak = self._peak_ratio()
        total = rng.poisson(self.per_cell * np.prod(self.cells) * peak)
        pos = self.lo + rng.random((total, 3)) * self.length
        f = self._fields(pos[:, 0], pos[:, 1], pos[:, 2])
        keep = rng.random(total) < np.broadcast_to(f["eps_s"], (total,)) / (self.eps_s0 * peak)
        pos = pos[keep]
        th = np.broadcast_to(f["theta"], (total,))[keep]
        u = np.stack([np.broadcast_to(c, (total,))[keep] for c in f["u"]], axis=1)
        vel = u + np.sqrt(th)[:, None] * rng.standard_normal(pos.shape)
        return Snapshot(positions=pos, velocities=vel, diameters=self.d_p,
                        box=np.column_stack([self.lo, self.lo + self.length]),
                        periodic=self.periodic, time=0.0, timestep=0,
                        ids=np.arange(1, len(pos) + 1), source=f"synthetic {self.name} seed {seed}")

    def _peak_ratio(self):
        return 1.0


def _zeros_like(x):
    return np.zeros(np.shape(x))


class Uniform(Scene):
    """(a) Uniform equilibrium: constant eps_s, theta and drift velocity.

    True I_s_T = I_s_vel = 0, so I_s = I_s_e; Kn_frac = Kn_gran = 0; Kn_vel = 0
    with a non-zero drift, infinite (flagged) without.
    """

    name = "uniform"

    def __init__(self, cells=(8, 8, 8), per_cell=50, *, drift=(0.0, 0.0, 0.0), **kw):
        self.drift = np.asarray(drift, dtype=float)
        if self.drift.shape != (3,) or not np.all(np.isfinite(self.drift)):
            raise NeqdiagError(f"drift must be three finite velocities [m/s], got {drift}")
        super().__init__(cells, per_cell, **kw)

    def _fields(self, x, y, z):
        z0 = _zeros_like(x)
        return {
            "eps_s": z0 + self.eps_s0,
            "theta": z0 + self.theta0,
            "u": np.stack([z0 + d for d in self.drift]),
            "grad_eps": np.zeros((3,) + z0.shape),
            "grad_theta": np.zeros((3,) + z0.shape),
            "grad_u": np.zeros((3, 3) + z0.shape),
        }


class ThetaGradient(Scene):
    """(b) theta = theta0 exp(a x) at uniform eps_s and zero mean flow.

    |grad ln theta| = a everywhere: I_s_T and Kn_gran are known in every
    cell. ``ratio`` = theta(x_hi) / theta(x_lo) sets a = ln(ratio) / L_x.
    The x axis is bounded (not periodic).
    """

    name = "theta_gradient"
    periodic = (False, True, True)

    def __init__(self, cells=(16, 4, 4), per_cell=50, *, ratio=np.e**2, **kw):
        self.ratio = _real(ratio, "ratio")
        if not self.ratio > 0:
            raise NeqdiagError(f"ratio = theta(x_hi) / theta(x_lo) must be positive, got {ratio}")
        super().__init__(cells, per_cell, **kw)
        self.a = np.log(self.ratio) / self.length[0]

    def _fields(self, x, y, z):
        z0 = _zeros_like(x)
        a = np.log(self.ratio) / self.length[0]
        th = self.theta0 * np.exp(a * (x - self.lo[0]))
        return {
            "eps_s": z0 + self.eps_s0,
            "theta": th,
            "u": np.zeros((3,) + z0.shape),
            "grad_eps": np.zeros((3,) + z0.shape),
            "grad_theta": np.stack([a * th, z0, z0]),
            "grad_u": np.zeros((3, 3) + z0.shape),
        }

    def _peak_ratio(self):
        return 1.0


class Shear(Scene):
    """(c) Linear shear u_x = gamma_dot * y at uniform eps_s and theta.

    Only W2 = gamma_dot^2 is non-zero. y runs from -L_y/2 to L_y/2 and is
    bounded; x and z are periodic. Kn_vel diverges on the plane y = 0.
    ``gamma_dot`` defaults to 2 sqrt(theta) / L_y (the mean speed reaches
    sqrt(theta) at the walls). Binning a linear profile adds the sub-cell
    variance gamma_dot^2 h^2 / 12 to theta_x: the default keeps it below
    2e-3 theta for 8 or more cells in y.
    """

    name = "shear"
    periodic = (True, False, True)

    def __init__(self, cells=(8, 8, 4), per_cell=50, *, gamma_dot=None, **kw):
        self._gamma = gamma_dot
        super().__init__(cells, per_cell, **kw)
        self.gamma_dot = (_real(gamma_dot, "gamma_dot") if gamma_dot is not None
                          else 2 * np.sqrt(self.theta0) / self.length[1])

    def _origin(self):
        return np.array([0.0, -0.5 * self.cells[1] * self.h, 0.0])

    def _fields(self, x, y, z):
        z0 = _zeros_like(x)
        g = self.gamma_dot if hasattr(self, "gamma_dot") else 0.0
        gu = np.zeros((3, 3) + z0.shape)
        gu[0, 1] = g
        return {
            "eps_s": z0 + self.eps_s0,
            "theta": z0 + self.theta0,
            "u": np.stack([g * y, z0, z0]),
            "grad_eps": np.zeros((3,) + z0.shape),
            "grad_theta": np.zeros((3,) + z0.shape),
            "grad_u": gu,
        }


class Hole(Scene):
    """(d) A smooth low-eps_s hole (a bubble-like region) with a hot core.

    eps_s = eps_s0 (1 - depth G), theta = theta0 (1 + boost G),
    G = exp(-r^2 / (2 s^2)), r the distance from the box centre over the
    axes with more than one cell (a cylinder in a pseudo-2D grid), s =
    ``width`` times the shortest such box length. Zero mean flow.
    """

    name = "hole"
    periodic = (True, True, True)

    def __init__(self, cells=(16, 16, 1), per_cell=50, *, depth=0.8, boost=1.0, width=0.15, **kw):
        self.depth, self.boost, self.width = (_real(depth, "depth"), _real(boost, "boost"),
                                              _real(width, "width"))
        if not 0 <= self.depth < 1:
            raise NeqdiagError(f"depth must lie in [0, 1), got {depth}")
        if not self.boost > -1 or not np.isfinite(self.boost):  # theta0 (1 + boost G) > 0 everywhere
            raise NeqdiagError(f"boost must be finite and above -1 (theta stays positive), got {boost}")
        if not 0 < self.width < np.inf:
            raise NeqdiagError(f"width must be positive and finite, got {width}")
        super().__init__(cells, per_cell, **kw)
        axes = [a for a in range(3) if self.cells[a] > 1]
        self.axes = axes
        self.centre = self.lo + 0.5 * self.length
        self.s = self.width * min(self.length[a] for a in axes)

    def _fields(self, x, y, z):
        pts = [x, y, z]
        z0 = _zeros_like(x)
        r2 = z0.copy()
        for a in self.axes:
            r2 = r2 + (pts[a] - self.centre[a]) ** 2
        G = np.exp(-r2 / (2 * self.s**2))
        # dG/dx_a = -G (x_a - c_a) / s^2
        dG = np.stack([(-G * (pts[a] - self.centre[a]) / self.s**2) if a in self.axes else z0
                       for a in range(3)])
        return {
            "eps_s": self.eps_s0 * (1 - self.depth * G),
            "theta": self.theta0 * (1 + self.boost * G),
            "u": np.zeros((3,) + z0.shape),
            "grad_eps": -self.eps_s0 * self.depth * dG,
            "grad_theta": self.theta0 * self.boost * dG,
            "grad_u": np.zeros((3, 3) + z0.shape),
        }


SCENES = {"uniform": Uniform, "theta_gradient": ThetaGradient, "shear": Shear, "hole": Hole}


def _real(value, name):
    """``value`` as a finite float, or a clear error naming the parameter."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise NeqdiagError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise NeqdiagError(f"{name} must be finite, got {value!r}")
    return x


def make_scene(name, cells, per_cell, **kwargs):
    """Build a scene by name: ``uniform``, ``theta_gradient``, ``shear``, ``hole``."""
    try:
        cls = SCENES[name]
    except KeyError:
        raise NeqdiagError(f"unknown scene {name!r}; expected one of {', '.join(SCENES)}") from None
    return cls(cells, per_cell, **kwargs)


def write_scene(name, path, *, cells, per_cell, frames=1, seed=0, overwrite=False, **params):
    """Write ``frames`` independent samples of a scene as a LAMMPS text dump
    (SI, ``%.9g``) and ``<stem>.truth.nc`` with its exact fields and criteria.

    Returns the path of the truth file.
    """
    import os

    from ._atomic import atomic_path
    from .io.lammps import write_lammps_dump

    scene = make_scene(name, cells, per_cell, **params)
    stem = str(path)
    for ext in (".dump", ".lammpstrj", ".txt"):
        if stem.endswith(ext):
            stem = stem[: -len(ext)]
            break
    truth_path = stem + ".truth.nc"
    for p in (path, truth_path):
        if os.path.exists(p) and not overwrite:
            raise NeqdiagError(f"{p}: exists; pass --overwrite to replace it")
    if frames < 1:
        raise NeqdiagError(f"frames must be at least 1, got {frames}")
    snaps = []
    for k in range(frames):
        s = scene.sample(seed=seed + k)
        # independent samples, not a run: frame k is step k, and no simulated time (no ITEM: TIME, which
        # read 0 for every frame: a time that stands still)
        s.timestep, s.time = k, float("nan")
        snaps.append(s)
    write_lammps_dump(path, snaps)
    truth = scene.truth()
    truth.attrs.update(scene=name, seed=seed, frames=frames, dump=os.path.basename(str(path)),
                       note="exact fields and criteria at the cell centres, analytic gradients, SI")
    with atomic_path(truth_path) as tmp:
        truth.to_netcdf(tmp, engine="netcdf4")
    return truth_path
