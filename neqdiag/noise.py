"""Sampling-noise floor of every criterion, per cell, for every mapping.

On an equilibrium sample (uniform fields, Maxwellian velocities) the true
gradients vanish, yet a finite sample measures positive I_s_T, I_s_vel and
Knudsen numbers: that is the noise floor. For each cell we ask what the
criterion would read on an equilibrium sample with the same cell counts,
fields and mapping.

Per-cell variances (Maxwellian velocities, N particles, fixed N):

- theta: 3 N theta / theta_true is chi-square with 3 (N - 1) degrees of
  freedom, so var(theta) / E[theta]^2 = 2 / (3 (N - 1)) for both the seed's
  and the N / (N - 1) corrected estimator;
- each mean-velocity component: var(u_i) = theta_i,true / N;
- solid fraction of a Poisson cell count: var(eps_s) = eps_s^2 / N
  (``positions='poisson'``, the default, and exact for the synthetic scenes).
  Real hard spheres fluctuate less: in a large cell var(N) = N S(0) with the
  Carnahan-Starling S(0) (:func:`structure_factor`; ``positions='hard_sphere'``). Cells of a few diameters lie in between: on
  the bundled LIGGGHTS HCS dump (eps_s = 0.15, S(0)^(1/2) = 0.56) the rms
  Kn_frac is 0.63-0.75 of the Poisson floor. The default therefore errs
  high for Kn_frac on dense real data (more cells flagged), never low.

A finite-difference gradient is a linear stencil sum_k c_k f_(i+k) / h, so
its variance is sum_k c_k^2 var(f_(i+k)) / h^2 with the neighbours' own
counts, using the stencil the gradient really used (central: 1/2, 1/2;
one-sided second order: 9/4, 4, 1/4; first order: 1, 1). For the centre
mapping the cell values are independent and this is exact to leading order
in 1/N (tests/test_noise.py checks it against the scatter of equilibrium
samples). The volume and Gaussian mappings share particles between cells,
which correlates neighbours; there no formula is used: a factor kappa per
field (theta, u, eps_s) is measured once per grid shape, kernel width and
diameter by resampling equilibrium samples through the same mapping and
gradients (:func:`calibrate`), and multiplies the independent-cell variance.

Each squared gradient norm entering a criterion is a quadratic form in
near-Gaussian gradient components, Q = g^T A g with diagonal covariance
diag(v): E[Q] = sum A_kk v_k and var Q = 2 v^T (A o A) v. Its upper quantile
is taken from the scaled chi-square with the same mean and variance
(Welch-Satterthwaite). With ``quantile=None`` :func:`noise_floor` returns
the expected I_s_T, I_s_vel and the rms Knudsen numbers; with
``quantile=0.95`` the value that noise alone exceeds in 5 % of cells, which
is the level a cell must exceed to count as resolved (flag
``below_noise_floor``). I_s_e has no gradient: an equilibrium sample reads
the same I_s_e, so it has no floor; I_s's floor is I_s_e plus the quantile
of I_s_T + I_s_vel.

Limits: the formulas are leading order in 1/N (on equilibrium samples the
mean I_s_T reads 0.82-0.95 of the floor at 10 particles per cell and
0.98-1.06 at 40); Kn_vel's floor divides by the measured |u_s|, so where
the speed is itself noise the flag says that the velocity gradient is not
resolved; with mass weights the centre mapping uses the Kish effective
count n_eff, while the calibrated kappa of the other mappings assumes
number weights.
"""

import functools
import math

import numpy as np
from scipy import special

from .criteria import (entropy_denominator, entropy_inelastic, entropy_thermal, entropy_velocity,
                       knudsen_frac, knudsen_gran, knudsen_vel)
from ._ext import scratch
from .errors import NeqdiagError
from .grid import AXES

try:
    from ._ext import _fastcrit
except ImportError:  # no compiler at install time: numpy does it
    _fastcrit = None

__all__ = ["noise_floor", "floor_fields", "structure_factor", "calibrate", "method_kappa", "POSITIONS",
           "FLOOR_QUANTILE", "FLOOR_CRITERIA"]

FLOOR_QUANTILE = 0.95
FLOOR_CRITERIA = ("I_s", "I_s_T", "I_s_vel", "Kn_frac", "Kn_gran", "Kn_vel")

def _shear_form():
    """2 S:S = (4/3) W1 + W2 (eq. 3.5) as a 9 x 9 quadratic form in g[i, j] = du_i/dx_j."""
    basis = np.eye(9).reshape(9, 3, 3)
    sym = 0.5 * (basis + basis.transpose(0, 2, 1))
    dev = sym - np.trace(basis, axis1=1, axis2=2)[:, None, None] / 3.0 * np.eye(3)
    return 2.0 * np.einsum("kij,mij->km", dev, dev)


_A_SHEAR = _shear_form()
_A_DIAG = np.diag(_A_SHEAR).copy()


def _shear_mean(v):
    """sum_k A_kk v_k over the 9 components ``v`` (9, ...): the shear form's mean under independent
    gradients of variances v, added left to right.

    Elementwise, not as BLAS's matrix-vector product: OpenBLAS runs that on a thread per core, whose
    threads then spin for a while on the cores that the reader (or another worker) needs.
    """
    out = _A_DIAG[0] * v[0]
    term = np.empty_like(out)
    for k in range(1, 9):
        out += np.multiply(_A_DIAG[k], v[k], out=term)
    return out


# The stencils of gradients.py in order of preference and their squared coefficients, as weights w0
# of s[i] and w1 of s[i+1] + s[i-1]; the one-sided second-order stencils add 0.25 s[i+-2]. s is zero
# in invalid cells and beyond a non-periodic edge, so in s[i+1] + s[i-1] the neighbour that a
# one-sided stencil leaves out adds an exact zero. Each case thus performs the operations of the
# straightforward form (tests/test_noise.py): central 0.25 (s[i+1] + s[i-1]); second order
# (2.25 s[i] + 4 s[i+-1]) + 0.25 s[i+-2]; first order s[i+-1] + s[i]; all divided by h^2.
CENTRAL, FORWARD2, BACKWARD2, FORWARD1, BACKWARD1, NO_STENCIL = range(6)
_W0 = np.array([0.0, 2.25, 2.25, 1.0, 1.0, np.nan])
_W1 = np.array([0.25, 4.0, 4.0, 1.0, 1.0, 0.0])


def _case_of_code():
    """Stencil case for each validity pattern code = 16 v[i] + 8 v[i+1] + 4 v[i-1] + 2 v[i+2] + v[i-2]."""
    case = np.full(32, NO_STENCIL, dtype=np.int8)
    for code in range(32):
        v0, vp1, vm1, vp2, vm2 = ((code >> b) & 1 for b in (4, 3, 2, 1, 0))
        tests = [v0 and vm1 and vp1, v0 and vp1 and vp2, v0 and vm1 and vm2, v0 and vp1, v0 and vm1]
        case[code] = next((k for k, t in enumerate(tests) if t), NO_STENCIL)
    return case


_CASE_OF_CODE = _case_of_code()


def _slab(ndim, axis, start, stop):
    idx = [slice(None)] * ndim
    idx[axis] = slice(start, stop)
    return tuple(idx)


def _shift(a, axis, k, periodic, out=None):
    """Contiguous a[i + k] along axis; beyond a non-periodic edge: 0 (False).

    One flat copy moves every element by k rows of the axis; the slab that
    wrapped into the wrong row (or off the end) is then overwritten.
    """
    a = np.ascontiguousarray(a)
    n = a.shape[axis]
    out = np.empty_like(a) if out is None else out
    assert out.flags.c_contiguous and out.shape == a.shape
    if periodic:
        k %= n
    elif abs(k) >= n:
        out[...] = 0
        return out
    flat, dst = a.reshape(-1), out.reshape(-1)
    step = abs(k) * math.prod(a.shape[axis + 1:])  # k rows of the axis in the flat array
    if k > 0:
        dst[:flat.size - step] = flat[step:]
        out[_slab(a.ndim, axis, n - k, n)] = a[_slab(a.ndim, axis, 0, k)] if periodic else 0
    elif k < 0:
        dst[step:] = flat[:flat.size - step]
        out[_slab(a.ndim, axis, 0, -k)] = 0
    else:
        dst[:] = flat
    return out


def _neighbour_sum(s, axis, periodic, out=None):
    """s[i+1] + s[i-1] along axis (in this order; zero beyond a non-periodic edge), contiguous.

    One flat addition gives every cell off the axis ends; the two end slabs,
    whose flat neighbours lie in other rows, are then redone.
    """
    s = np.ascontiguousarray(s)
    out = np.empty_like(s) if out is None else out
    assert out.flags.c_contiguous and out.shape == s.shape
    n, row = s.shape[axis], math.prod(s.shape[axis + 1:])
    flat, dst = s.reshape(-1), out.reshape(-1)
    np.add(flat[2 * row:], flat[:flat.size - 2 * row], out=dst[row:flat.size - row])
    first, last = _slab(s.ndim, axis, 0, 1), _slab(s.ndim, axis, n - 1, n)
    second, before_last = _slab(s.ndim, axis, 1, 2), _slab(s.ndim, axis, n - 2, n - 1)
    if periodic:
        np.add(s[second], s[last], out=out[first])
        np.add(s[first], s[before_last], out=out[last])
    else:
        out[first] = s[second]  # s[1] + 0
        out[last] = s[before_last]  # 0 + s[n - 2]
    return out


def _stencil_cases(valid, axis, periodic):
    """Stencil case (CENTRAL ... NO_STENCIL) that gradients.py uses in every cell for the mask ``valid``."""
    code = valid.astype(np.uint8) << 4
    for bit, k in ((3, 1), (2, -1), (1, 2), (0, -2)):
        shifted = _shift(valid, axis, k, periodic).view(np.uint8)
        shifted <<= bit
        code |= shifted
    return np.take(_CASE_OF_CODE, code.astype(np.intp))


class _Plan:
    """Where a mask's stencils along one axis are not central, and what they add there.

    Central cells, the bulk, take 0.25 (s[i+1] + s[i-1]) from whole-array
    operations; the other cells (``cells``, flat indices) are evaluated on
    their own from the weights, and the one-sided second-order ones add
    0.25 s at their neighbour at distance 2 (``far``: positions in ``cells``,
    ``far_at``: flat index of that neighbour).
    """

    def __init__(self, valid, axis, periodic):
        case = _stencil_cases(valid, axis, periodic).reshape(-1)
        self.none = np.flatnonzero(case == NO_STENCIL)
        self.cells = np.flatnonzero((case != CENTRAL) & (case != NO_STENCIL))
        sub = case[self.cells]
        self.w0, self.w1 = _W0[sub], _W1[sub]
        n, row = valid.shape[axis], math.prod(valid.shape[axis + 1:])
        self.far, self.far_at = [], []
        for which, k in ((FORWARD2, 2), (BACKWARD2, -2)):
            pos = np.flatnonzero(sub == which)
            at = self.cells[pos]
            line = at // row % n + k  # position of the neighbour along the axis (wraps only if periodic)
            self.far.append(pos)
            self.far_at.append(at + k * row - n * row * (line >= n) + n * row * (line < 0))


@functools.lru_cache(maxsize=16)
def _full_plan(shape, axis, periodic):
    """The plan of a mask valid everywhere (it depends on the grid only)."""
    return _Plan(np.ones(shape, bool), axis, periodic)


def _stencil_plan(valid, axis, periodic):
    if valid.all():
        return _full_plan(valid.shape, axis, periodic)
    return _Plan(valid, axis, periodic)


def _stencil_variance(var, valid, axis, h, periodic):
    """Variance of the finite difference of gradients.py for cell values of variance ``var``."""
    s = np.where(valid, var, 0.0)
    plan = _stencil_plan(valid, axis, periodic) if var.shape[axis] > 1 else None
    return _apply_stencil(s, plan, axis, h, periodic)


def _apply_stencil(s, plan, axis, h, periodic, out=None):
    """Stencil variance of masked values ``s`` (zero where not valid; shaped like the mask of ``plan``).

    The variance is linear in ``s`` for a fixed mask, so the cases are found
    once per mask (:class:`_Plan`) and applied to every field. Each cell
    performs exactly the operations of the straightforward form (see
    _W0). ``out``, if given, must be C-contiguous.
    """
    if s.shape[axis] == 1:
        if out is None:
            return np.zeros(s.shape)
        out[...] = 0.0
        return out
    out = _neighbour_sum(s, axis, periodic, out)
    flat, res = s.reshape(-1), out.reshape(-1)
    if plan.cells.size:
        part = plan.w1 * res[plan.cells]
        part += plan.w0 * flat[plan.cells]  # w0 s + w1 (s[i+1] + s[i-1])
        for pos, at in zip(plan.far, plan.far_at):
            if pos.size:
                part[pos] += 0.25 * flat[at]
    out *= 0.25
    if plan.cells.size:
        res[plan.cells] = part
    res[plan.none] = np.nan
    out /= h**2
    return out


@functools.lru_cache(maxsize=8)
def _chi2_table(q):
    """log(nu) grid and log(chi2_q(nu) / nu) on it, for fast interpolation.

    chi2.ppf(q, nu) / nu is smooth in log nu; linear interpolation on 20000
    nodes over nu in [0.1, 1e7] (spacing 8e-4 in log nu) is accurate to
    better than 1e-7 relative (checked in tests/test_noise.py) and a hundred
    times faster than calling ppf per cell. Scaled chi-squares of squared
    gradient norms have nu >= 0.5 (one Gaussian component, or a few unequal).
    """
    lognu = np.linspace(np.log(0.1), np.log(1e7), 20000)
    nu = np.exp(lognu)
    # chi2.ppf(q, nu) is 2 P^-1(nu / 2, q) (what scipy.stats computes, without importing scipy.stats)
    return lognu, np.log(2.0 * special.gammaincinv(0.5 * nu, q) / nu)


@functools.lru_cache(maxsize=8)
def _chi2_interp(q):
    """Nodes, values, slopes (0 after the last node) and 1 / spacing of :func:`_chi2_table`."""
    lognu, table = _chi2_table(q)
    slopes = np.append((table[1:] - table[:-1]) / (lognu[1:] - lognu[:-1]), 0.0)
    return lognu, table, slopes, (len(lognu) - 1) / (lognu[-1] - lognu[0])


def _interp_uniform(x, xp, fp, slopes, inv_step):
    """np.interp(x, xp, fp) for x in [xp[0], xp[-1]] (or NaN) on near-uniform nodes, by index arithmetic.

    The node left of x is floor(t), t = (x - xp[0]) / step. Linspace nodes
    and t carry rounding errors below 1e-10 in units of the step (a few ulp
    of |x| <= 20, times 1 / step ~ 1e3), so floor(t) is np.interp's node
    wherever t lies more than 1e-6 from an integer; the few other cells are
    settled by comparing x with the nodes themselves. The value is then
    np.interp's own slope[j] (x - xp[j]) + fp[j], the same to the bit; at
    x = xp[-1] the zero last slope gives fp[-1], as np.interp does.
    """
    t = np.subtract(x, xp[0])
    t *= inv_step
    np.fmax(t, 0.0, out=t)  # fmax/fmin map NaN to 0: no invalid cast below (the value stays NaN)
    np.fmin(t, len(xp) - 2, out=t)
    node = np.floor(t)
    t -= node  # the fractional part
    j = node.astype(np.intp)
    near = np.flatnonzero((t < 1e-6) | (t > 1.0 - 1e-6))
    if near.size:
        jn, xn = j.reshape(-1)[near], x.reshape(-1)[near]
        jn -= xn < xp[jn]
        jn += xn >= xp[jn + 1]
        j.reshape(-1)[near] = jn
    np.take(xp, j, out=node)
    np.subtract(x, node, out=t)
    out = np.take(slopes, j)
    out *= t
    out += np.take(fp, j, out=node)
    return out


def chi2_ppf_fast(q, nu):
    """chi2.ppf(q, nu) by interpolation in log nu (nu clipped to [0.1, 1e7])."""
    lognu, table, slopes, inv_step = _chi2_interp(float(q))
    nu = np.asarray(nu, dtype=float)
    shape = nu.shape
    nu = np.clip(nu.reshape(-1), 0.1, 1e7)
    x = np.log(nu)
    np.clip(x, lognu[0], lognu[-1], out=x)  # a no-op unless log rounds across the end nodes
    out = _interp_uniform(x, lognu, table, slopes, inv_step)
    np.exp(out, out=out)
    out *= nu
    return out.reshape(shape) if shape else out[0]


def _quantile_reference(mean, var, q):
    """Upper quantile of a scaled chi-square with the given mean and variance, cell by cell.

    nu = 2 mean^2 / var and scale = mean / nu; where var is not positive or
    nu not finite the distribution is a point mass at the mean.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = np.where(var > 0, 2.0 * mean**2 / np.where(var > 0, var, 1.0), np.inf)
        scale = np.where(mean > 0, mean / nu, 0.0)
        out = scale * chi2_ppf_fast(q, np.where(np.isfinite(nu) & (nu > 0), nu, 1.0))
    return np.where(np.isfinite(nu), out, mean)


def _quantile(mean, var, q):
    """:func:`_quantile_reference`, evaluated without its guards where they do not apply.

    Where mean > 0 and nu is positive and finite (so var > 0), the guards of
    the reference pass the values through: the same operations give the
    same bits. Where mean is NaN both give NaN. The other cells (zero
    variance, underflow, infinities) are handed to the reference.
    """
    mean, var = np.broadcast_arrays(np.asarray(mean, dtype=float), np.asarray(var, dtype=float))
    shape = mean.shape
    mean, var = mean.reshape(-1), var.reshape(-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        nu = np.multiply(mean, mean)
        nu *= 2.0
        nu /= var
        plain = mean > 0
        plain &= nu > 0
        plain &= nu < np.inf
        np.logical_not(plain, out=plain)
        np.copyto(nu, 1.0, where=plain)  # not used there (NaN, or from the reference); log(NaN) is slow
        out = chi2_ppf_fast(q, nu)
        out *= np.divide(mean, nu, out=nu)
        plain &= mean == mean  # not plain and not NaN
    other = np.flatnonzero(plain)
    if other.size:
        out[other] = _quantile_reference(mean[other], var[other], q)
    return out.reshape(shape)


POSITIONS = ("poisson", "hard_sphere")


def structure_factor(eps_s):
    """Hard-sphere S(0) = var(N) / N in a large volume, Carnahan-Starling [-].

    The compressibility route applied to the Carnahan-Starling equation of
    state Z = (1 + eps + eps^2 - eps^3) / (1 - eps)^3 (Carnahan & Starling,
    J. Chem. Phys. 51, 635, 1969): S(0) = [d(eps Z)/d eps]^-1
    = (1 - eps)^4 / (1 + 4 eps + 4 eps^2 - 4 eps^3 + eps^4).

    Examples
    --------
    By hand at eps = 0.15: 0.85^4 / (1 + 0.6 + 0.09 - 0.0135 + 0.0005) = 0.52201 / 1.67701:

    >>> round(float(structure_factor(0.15)), 4)
    0.3113
    """
    eps = np.asarray(eps_s, dtype=np.float64)
    return (1.0 - eps) ** 4 / (1.0 + 4.0 * eps + 4.0 * eps**2 - 4.0 * eps**3 + eps**4)


def _values(ds, name):
    """ds[name].values without building a DataArray (a tenth of the time)."""
    return ds.variables[name].values


def _masked(var, valid):
    """np.where(valid, np.nan_to_num(var), 0.0), with nan_to_num on the non-finite cells only."""
    s = np.where(valid, var, 0.0)
    bad = np.flatnonzero(~np.isfinite(s))
    if bad.size:
        s.reshape(-1)[bad] = np.nan_to_num(s.reshape(-1)[bad])
    return s


def _square_exponent(theta):
    """An even k per frame that centres the frame's positive thetas on 1 (the geometric middle of the
    smallest and the largest, times 2^-k, within a factor 4 of 1): the noise floors handle velocities
    times 2^(-k/2) and squares of velocities (theta, the variances of u) times 2^-k.

    Squares of those variances (theta^2 in the relative variance of theta, v^2 in the quantile of a
    sum of squared gradients) underflow below theta ~1e-154 m^2/s^2 and overflow above ~1e154: a
    Kn_gran floor read NaN there, a Kn_vel floor lost its digits. Every floor is a ratio in which
    the scale cancels (and the entropy denominator takes the true theta), and a power of two scales
    each operation exactly: the floors are the same to the bit wherever a frame's thetas span less
    than ~1e300 (below the speed of light, which Snapshot enforces, theta stays under 1e17 m^2/s^2).
    Centred, not scaled by the largest: one hot cell (a particle shot off) would push the others'
    squares below the smallest double. ``theta`` (x, y, z) or (frame, x, y, z); 0 where no theta is
    positive.
    """
    t = np.asarray(theta, dtype=np.float64)
    if not t.size:
        return 0
    axes = tuple(range(max(t.ndim - 3, 0), t.ndim))  # the spatial axes: each frame of a stack its own
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(t) & (t > 0)
        top = np.max(np.where(ok, t, 0.0), axis=axes, keepdims=True)
        bottom = np.min(np.where(ok, t, np.inf), axis=axes, keepdims=True)
    bottom = np.where(np.isfinite(bottom), bottom, 0.0)
    e = (np.frexp(top)[1] + np.frexp(bottom)[1]) // 2  # frexp: x = f 2^e, f in [0.5, 1); e = 0 for x = 0
    k = e - e % 2
    return k if np.any(k) else 0


def _scaled(a, k):
    """``a`` times 2^-k (exact); ``a`` itself where k is 0."""
    return np.ldexp(a, -k) if np.any(k) else a


def _component_variances(ds, kappa, positions="poisson", work=False, scale=0):
    """Per-component gradient variances of ln theta (3), u (9) and eps_s (3).

    ``work``: the C path may return work arrays (:func:`neqdiag._ext.scratch`)
    that the next call overwrites, for a caller that drops them before.
    ``scale``: those of u come times 2^-scale (see :func:`_square_exponent`).
    """
    h = np.asarray(ds.attrs["cell_size_m"], dtype=float)
    periodic = [bool(p) for p in np.atleast_1d(ds.attrs.get("periodic", (0, 0, 0)))]
    N = _values(ds, "count")
    theta = _scaled(_values(ds, "theta"), scale)
    unbiased = ds.attrs.get("theta_estimator", "biased") == "unbiased"
    # mass weights: the velocity averages have the Kish effective count n_eff (centre mapping;
    # the calibrated kappa of the other mappings assumes number weights)
    centre = ds.attrs.get("binning_method", "centre") in ("centre", "exact")
    Nv = _values(ds, "n_eff") if centre and ds.attrs.get("weighting") == "mass" and "n_eff" in ds else N
    if _fastcrit is not None:
        return _component_variances_c(ds, kappa, positions, h, periodic, N, Nv, theta, unbiased, work, scale)
    ok_t, ok_u = N >= 2, N >= 1
    shape = N.shape
    off = N.ndim - 3  # spatial axes are the last three (a leading frame axis is allowed)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        nm1 = np.where(Nv > 1, Nv - 1.0, np.nan)
        var_lnt = 2.0 / (3.0 * nm1)  # relative variance of theta, exact for fixed N
        true_factor = 1.0 if unbiased else Nv / nm1  # theta_true from the estimate
        var_eps = np.where(N > 0, _values(ds, "eps_s") ** 2 / N, 0.0)
        if positions == "hard_sphere":
            var_eps = var_eps * structure_factor(_values(ds, "eps_s"))
        # the stencils read the variances of valid cells only, with NaN -> 0 and inf -> max float
        s_t = _masked(var_lnt * theta**2, ok_t)
        var_u = np.empty((3,) + shape)
        for i, a in enumerate(AXES):
            th_i = _scaled(_values(ds, f"theta_{a}"), scale) if f"theta_{a}" in ds else theta
            np.divide(th_i * true_factor, Nv, out=var_u[i])
        s_u = _masked(var_u, ok_u)
    _one_particle_variances(s_u, ok_u, Nv, periodic)
    v_t = np.empty((3,) + shape)
    v_u = np.empty((3, 3) + shape)
    v_e = np.empty((3,) + shape)
    every = np.ones(shape, bool)  # every cell holds an eps_s
    fields = (("theta", ok_t, [(s_t, v_t)]), ("u", ok_u, [(s_u[i], v_u[i]) for i in range(3)]),
              ("eps_s", every, [(var_eps, v_e)]))
    for k, ok, pairs in fields:
        plans = [_stencil_plan(ok, off + j, periodic[j]) if shape[off + j] > 1 else None for j in range(3)]
        for s, v in pairs:  # field by field, all three axes while s is in cache
            for j, plan in enumerate(plans):
                _apply_stencil(s, plan, off + j, h[j], periodic[j], out=v[j])
                if kappa[k] != 1.0:
                    v[j] *= kappa[k]
    with np.errstate(divide="ignore", invalid="ignore"):
        v_t /= theta**2
    return v_t, v_u, v_e


def _one_particle_variances(s_u, ok_u, Nv, periodic):
    """The mean-velocity variances ``s_u`` (3, ...) of cells of one particle (n_eff = 1), in place.

    A single velocity scatters about the local mean by theta itself: var(u_i) = theta_i / 1. Its own
    theta is 0 by definition, which gave var = 0, as if the velocity of a one-particle neighbour were
    known exactly (equilibrium noise beside such cells then exceeded its 95 % floor in over 90 % of
    cells). theta_i is taken as the mean of the face neighbours that hold two or more (theta_true =
    s_u * n_eff there), else of all such cells of the grid (of its frame, with a leading frame axis).
    """
    ok, nv_all = ok_u.reshape(-1), np.ravel(Nv)
    at = np.flatnonzero(ok & (nv_all <= 1))
    if not at.size:
        return
    shape, off = ok_u.shape, ok_u.ndim - 3
    su = s_u.reshape(3, -1)  # a view: both callers pass contiguous arrays
    if _fastcrit is not None:  # the loops below in C, in their order (~2 ms a frame in numpy at 3000 such cells)
        total, n = np.empty((3, at.size)), np.empty(at.size)
        bad = _fastcrit.one_particle(at.astype(np.int64), np.ascontiguousarray(ok).view(np.uint8),
                                     np.ascontiguousarray(nv_all, dtype=np.float64), np.ascontiguousarray(su),
                                     shape, tuple(bool(p) for p in periodic), total, n)
        if bad >= 0:
            raise RuntimeError(f"one_particle: cell index {at[bad]} outside the grid {shape}")
    else:
        total, n = _one_particle_sums(at, ok, nv_all, su, shape, off, periodic)
    _lone_cells(total, n, at, s_u, ok_u, Nv, shape, off)
    su[:, at] = total / np.maximum(n, 1) / nv_all[at]
    if not np.shares_memory(su, s_u):
        s_u[...] = su.reshape(s_u.shape)  # (not contiguous: written back)


def _one_particle_sums(at, ok, nv_all, su, shape, off, periodic):
    """The sums over the face neighbours of two or more of :func:`_one_particle_variances`: (total (3, m),
    n (m)) for the cells ``at`` (flat indices), the numpy path of ``_fastcrit.one_particle``."""
    total, n = np.zeros((3, at.size)), np.zeros(at.size)
    for j in range(3):
        a = off + j
        if shape[a] == 1:
            continue
        stride = math.prod(shape[a + 1:])
        coord = at // stride % shape[a]
        for step in (-1, 1):  # gathered at the neighbours only: these cells are few
            k = coord + step
            inside = np.ones(k.size, bool) if periodic[j] else (k >= 0) & (k < shape[a])
            nb = (at + (k % shape[a] - coord) * stride)[inside]
            nv = nv_all[nb]
            w = ok[nb] & (nv > 1)
            total[:, inside] += su[:, nb] * (nv * w)  # theta_true = s_u * n_eff there
            n[inside] += w
    return total, n


def _lone_cells(total, n, at, s_u, ok_u, Nv, shape, off):
    """``total`` of the cells without a neighbour of two or more (n = 0): the grid's (frame's) mean, in place."""
    lone = n == 0
    if lone.any():
        many = ok_u & (Nv > 1)
        grid = tuple(range(off, 3 + off))
        cells = many.sum(axis=grid, keepdims=True)
        frame = at[lone] // math.prod(shape[off:])  # each lone cell's frame (0 without a frame axis)
        for i in range(3):
            true = np.where(many, s_u[i] * Nv, 0.0)  # a component at a time: 2x faster than all three at once
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.nan_to_num(true.sum(axis=grid, keepdims=True) / cells)
            total[i, lone] = mean.reshape(-1)[frame]  # one mean per frame: no grid-sized copy of it


def _component_variances_c(ds, kappa, positions, h, periodic, N, Nv, theta, unbiased, work=False, scale=0):
    """:func:`_component_variances` in the C kernels: the same operations cell by cell.

    One pass makes the masked cell variances and the masks, then one pass
    per field (all its components) the stencil variances of the three axes,
    times kappa (and over theta^2 for ln theta).
    """
    shape = N.shape
    flat = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), shape)).reshape(-1)
    size = math.prod(shape)
    th = [flat(_scaled(_values(ds, f"theta_{a}"), scale) if f"theta_{a}" in ds else theta) for a in AXES]
    theta, eps = flat(theta), flat(_values(ds, "eps_s"))
    ok_t, ok_u = scratch("noise_ok_t", shape, bool), scratch("noise_ok_u", shape, bool)
    s_t, s_u, var_eps = scratch("noise_s_t", shape), scratch("noise_s_u", (3,) + shape), scratch("noise_s_e", shape)
    _fastcrit.var_inputs(size, bool(unbiased), flat(N), flat(Nv), theta, *th, eps, ok_t.view(np.uint8),
                         ok_u.view(np.uint8), s_t, s_u, var_eps)
    _one_particle_variances(s_u, ok_u, Nv, periodic)
    if positions == "hard_sphere":
        with np.errstate(invalid="ignore", over="ignore"):
            var_eps = var_eps * structure_factor(eps.reshape(shape))
    new = scratch if work else (lambda name, shp: np.empty(shp))
    v_t, v_u, v_e = new("noise_v_t", (3,) + shape), new("noise_v_u", (3, 3) + shape), new("noise_v_e", (3,) + shape)
    every = np.ones(shape, bool)  # every cell holds an eps_s
    for k, ok, s, v, div in (("theta", ok_t, s_t[None], v_t[None], theta), ("u", ok_u, s_u, v_u, None),
                             ("eps_s", every, var_eps[None], v_e[None], None)):
        _stencil_variances_c(ok, s, v, kappa[k], h, periodic, div)
    return v_t, v_u, v_e


def _stencil_variances_c(ok, s, v, kappa, h, periodic, div=None):
    """Stencil variances of the masked variances ``s`` (m, ...) of m fields sharing the mask ``ok``.

    ``v`` (m, 3, ...) receives them along the three spatial axes (the last
    three of ``ok``), times ``kappa``, divided by ``div``^2 if given. The
    kernel performs the operations of :func:`_apply_stencil` cell by cell,
    reading the stencil case of each cell off the mask as it goes; a leading
    frame axis is done frame by frame.
    """
    grid = ok.shape[-3:]
    hsq = tuple(float(h[j] ** 2) for j in range(3))  # as _apply_stencil takes h**2
    per = tuple(bool(p) for p in periodic)
    m = s.shape[0]
    okf = np.ascontiguousarray(ok, dtype=bool).reshape((-1,) + grid)
    frames = okf.shape[0]
    if frames == 1:
        _fastcrit.stencil_var(okf[0].view(np.uint8), s, m, grid, hsq, per, float(kappa), div, v)
        return
    sf = np.ascontiguousarray(np.moveaxis(s.reshape((m, frames) + grid), 1, 0))
    df = None if div is None else div.reshape((frames, -1))
    vf = np.empty((frames, m, 3) + grid)
    for f in range(frames):
        _fastcrit.stencil_var(okf[f].view(np.uint8), sf[f], m, grid, hsq, per, float(kappa),
                              None if df is None else df[f], vf[f])
    v[...] = np.moveaxis(vf, 0, 2).reshape(v.shape)


def _diag_form(v):
    """Mean and variance of sum_k g_k^2 with var(g_k) = v[k].

    The squares are summed in place in np.sum's order along the first axis
    (one after the other), without the (k, cells) array of squares.
    """
    var = np.multiply(v[0], v[0])
    sq = np.empty_like(var)
    for vk in v[1:]:
        var += np.multiply(vk, vk, out=sq)
    var *= 2.0
    return np.sum(v, axis=0), var


def _shear_terms():
    """The non-zero (k, l, A_kl^2) of the shear form, k outer and l inner (einsum's order)."""
    a2 = _A_SHEAR**2
    return tuple((k, l, float(a2[k, l])) for k in range(9) for l in range(9) if a2[k, l] != 0)


_SHEAR_TERMS = _shear_terms()


def _shear_variance(v):
    """2 v^T (A o A) v for the 9 component variances v[k] (k = 3 i + j) of the shear form.

    Summed term by term over the 21 non-zero entries of A o A, each
    (v_k A_kl^2) v_l added in the order einsum adds all 81 (k outer, l
    inner), so it is einsum's value at a quarter of the cost. An infinite v
    would make einsum's 0 * inf terms NaN: where the sum is infinite, einsum
    decides.
    """
    acc = np.zeros(v.shape[1:])
    t = np.empty_like(acc)
    for k, l, a2 in _SHEAR_TERMS:
        if a2 == 1.0:  # v_k * 1.0 is v_k
            np.multiply(v[k], v[l], out=t)
        else:
            np.multiply(v[k], a2, out=t)
            t *= v[l]
        acc += t
    if np.isinf(acc).any():
        acc = np.einsum("k...,kl,l...->...", v, _A_SHEAR**2, v)
    return 2.0 * acc


# Most cells per block of the cell-by-cell part of noise_floor: its twenty-odd arrays of at most
# 128 kB stay in the L2 cache.
_BLOCK = 16384


def noise_floor(ds, g0, *, quantile=None, restitution=None, kappa=None, positions="poisson"):
    """The criteria that an equilibrium sample with the same cells would read.

    Parameters
    ----------
    ds : xarray.Dataset
        Binned fields (``count``, ``eps_s``, ``n``, ``d_p``, ``theta``,
        optionally ``theta_x..z``, ``u_x..z``) with dims (x, y, z) or
        (frame, x, y, z) and attrs ``cell_size_m``, ``periodic`` and
        ``binning_method``.
    g0 : array_like
        Radial distribution at contact per cell [-].
    quantile : float, optional
        None: expected I_s_T and I_s_vel, rms Kn_frac, Kn_gran, Kn_vel.
        A probability (e.g. 0.95): that quantile of each criterion's
        pure-noise distribution.
    restitution : float, optional
        Needed for the I_s floor (I_s_e plus the gradient parts' floor).
    kappa : dict, optional
        Neighbour-correlation factors ``theta``, ``u``, ``eps_s``; default 1
        for ``centre`` (and exact fields), :func:`calibrate` otherwise.
    positions : {'poisson', 'hard_sphere'}
        Count statistics of the solid fraction (see the module notes).

    Returns
    -------
    dict of ndarray
        ``I_s_T``, ``I_s_vel``, ``Kn_frac``, ``Kn_gran``, ``Kn_vel`` [-] and
        ``I_s`` when ``restitution`` is given. NaN where the cell has no
        particles or fewer than two (theta undefined).
    """
    return _noise_floor(ds, g0, quantile, restitution, kappa, positions, FLOOR_CRITERIA)


def _noise_floor(ds, g0, quantile, restitution, kappa, positions, wanted, crit=None):
    """:func:`noise_floor` of the criteria in ``wanted`` only (I_s only with ``restitution``).

    With ``crit`` (the criteria Dataset) the C path returns (floors, below)
    as :func:`floor_fields` needs them, floors NaN where fewer than two
    particles; the numpy path (no C extension, or an infinite shear
    variance) always returns the plain dict.
    """
    if positions not in POSITIONS:
        raise NeqdiagError(f"unknown positions statistics {positions!r}; expected one of {', '.join(POSITIONS)}")
    if kappa is None:
        kappa = method_kappa(ds)
    wanted = tuple(c for c in FLOOR_CRITERIA if c in wanted and (c != "I_s" or restitution is not None))
    k = _square_exponent(_values(ds, "theta"))  # v_u comes times 2^-k; theta and u are scaled alike below
    v_t, v_u, v_e = _component_variances(ds, kappa, positions, work=True, scale=k)  # dropped before the next call
    if _fastcrit is not None:
        fast = _floor_c(ds, g0, quantile, restitution, wanted, v_t, v_u, v_e, crit, k)
        if fast is not None:
            return fast
    shape = v_t.shape[1:]
    size = math.prod(shape)
    v_u = v_u.reshape((9, size))
    cells = {
        "v_t": v_t.reshape((3, size)), "v_u": v_u, "v_e": v_e.reshape((3, size)),
        "mW": _shear_mean(v_u),  # on the whole grid, as the C path takes it
        "eps": _values(ds, "eps_s"), "d_p": _values(ds, "d_p"), "theta": _values(ds, "theta"),
        "theta_s": _scaled(_values(ds, "theta"), k), "n": _values(ds, "n"), "g0": np.asarray(g0, dtype=float),
    }
    if "u_x" in ds:
        cells.update({f"u_{a}": _scaled(_values(ds, f"u_{a}"), k // 2) for a in AXES})
    flat = ("v_t", "v_u", "v_e", "mW")  # already (components, cells) or (cells,)
    cells = {k: (v if k in flat else np.broadcast_to(v, shape).reshape(-1)) for k, v in cells.items()}
    out = {}
    step = -(-size // -(-size // _BLOCK)) if size else 1  # equal blocks of at most _BLOCK cells
    for start in range(0, size, step):
        block = slice(start, start + step)
        part = _floor_cells({k: v[..., block] for k, v in cells.items()}, quantile, restitution, wanted)
        for k, v in part.items():
            if k not in out:
                out[k] = np.empty(size, dtype=v.dtype)
            out[k][block] = v
    if not out:  # no cells
        out = _floor_cells(cells, quantile, restitution, wanted)
    return {k: v.reshape(shape) for k, v in out.items()}


def _floor_cells(c, quantile, restitution, wanted):
    """noise_floor cell by cell, on flat blocks of cells ``c`` (a dict of arrays): ``theta_s``, ``v_u``,
    ``mW`` and ``u_*`` scaled as :func:`_square_exponent` says, ``theta`` (for the denominator) not."""
    eps, d_p, theta, g0 = c["eps"], c["d_p"], c["theta_s"], c["g0"]

    def pick(m, v):
        return m if quantile is None else _quantile(m, v, quantile)

    out = {}
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        D = entropy_denominator(c["n"], c["theta"])
        D = np.where(D > 0, D, np.nan)
        mT, varT = _diag_form(c["v_t"])
        if {"I_s_T", "Kn_gran"} & set(wanted):
            qT = pick(mT, varT)
        if {"I_s", "I_s_vel"} & set(wanted):
            mW, varW = c["mW"], _shear_variance(c["v_u"])
            cW = entropy_velocity(d_p, eps, g0, theta, 1.0, D)  # I_s_vel per unit (4/3 W1 + W2)
        cT = entropy_thermal(d_p, eps, g0, 1.0, D)  # I_s_T per unit |grad ln theta|^2
        if "I_s_T" in wanted:
            out["I_s_T"] = cT * qT
        if "I_s_vel" in wanted:
            out["I_s_vel"] = cW * pick(mW, varW)
        if "Kn_frac" in wanted:
            out["Kn_frac"] = knudsen_frac(d_p, g0, eps, np.sqrt(pick(*_diag_form(c["v_e"]))))
        if "Kn_gran" in wanted:
            out["Kn_gran"] = knudsen_gran(d_p, g0, eps, theta * np.sqrt(qT), theta)
        if "Kn_vel" in wanted:
            speed = np.sqrt(sum(c[f"u_{a}"] ** 2 for a in AXES)) if "u_x" in c else np.nan
            out["Kn_vel"] = knudsen_vel(d_p, g0, eps, np.sqrt(pick(*_diag_form(c["v_u"]))), speed)
        if "I_s" in wanted:
            mI, varI = cT * mT + cW * mW, cT**2 * varT + cW**2 * varW
            out["I_s"] = entropy_inelastic(restitution, D) + pick(mI, varI)
    return out


_FLOOR_BLOCK = 8192  # cells per block of the C floor kernels: their temporaries (64 kB a row) stay in cache

# the quadratic forms of the C kernels (fastcrit.c Q_*), and the one each criterion takes the quantile of
_Q_ROWS = ("T", "W", "E", "U", "I")
_FLOOR_ORDER = ("I_s_T", "I_s_vel", "Kn_frac", "Kn_gran", "Kn_vel", "I_s")
_Q_OF = {"I_s_T": "T", "Kn_gran": "T", "I_s_vel": "W", "Kn_frac": "E", "Kn_vel": "U", "I_s": "I"}


def _floor_c(ds, g0, quantile, restitution, wanted, v_t, v_u, v_e, crit=None, scale=0):
    """:func:`_floor_cells` on the whole grid in the C kernels (None: leave it to numpy).

    The kernels perform _floor_cells' operations cell by cell in the same
    order; the logarithms and exponentials (of the denominator and of
    :func:`chi2_ppf_fast`) are numpy's, taken between the kernels, and the
    cells that :func:`_quantile` hands to its reference get the reference
    here too. Numpy keeps the rare grids where a shear variance is infinite
    (there :func:`_shear_variance` asks einsum). With ``crit`` the floors
    come back masked (NaN where fewer than two particles) with the
    below-floor masks, as :func:`floor_fields` returns them.
    """
    shape = v_t.shape[1:]
    size = math.prod(shape)
    flat = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=float), shape)).reshape(-1)
    v_u = v_u.reshape((9, size))
    mW = _shear_mean(v_u)  # as _noise_floor takes it
    eps, d_p, theta, n = (flat(_values(ds, k)) for k in ("eps_s", "d_p", "theta", "n"))
    with np.errstate(divide="ignore", invalid="ignore"):
        logn, logt = np.log(np.where(n > 0, n, np.nan)), np.log(2.0 * np.pi * theta)  # entropy_denominator's
    theta = flat(_scaled(_values(ds, "theta"), scale))  # after the denominator's: as v_u (_square_exponent)
    rows = sorted({_Q_ROWS.index(_Q_OF[c]) for c in wanted})
    k = len(rows)
    present = [c for c in FLOOR_CRITERIA if c in wanted]
    has_u = "u_x" in ds and "Kn_vel" in wanted
    u = [flat(_scaled(_values(ds, f"u_{a}"), scale // 2)) for a in AXES] if has_u else None
    floors = np.empty((len(present), size))
    below = np.empty((len(present), size), dtype=bool) if crit is not None else None
    values = [flat(_values(crit, c)) if crit is not None and c in wanted else None for c in FLOOR_CRITERIA]
    c_e = 1.45 * (1.0 - restitution**2) ** 2 if restitution is not None else 0.0  # entropy_inelastic's numerator
    want = sum(1 << j for j, c in enumerate(FLOOR_CRITERIA) if c in wanted)
    fixed = (v_t.reshape((3, size)), v_u, v_e.reshape((3, size)), np.ascontiguousarray(mW), eps, d_p, theta,
             flat(g0), logn, logt)
    count = flat(_values(ds, "count")) if crit is not None else theta  # finish reads it only with crit
    # block by block: the temporaries stay in cache, and come from the same memory block after block
    step = min(size, _FLOOR_BLOCK) or 1
    work = {name: np.empty(rows_ * step, dtype=dt) for name, rows_, dt in
            (("coef", 3, float), ("mean", k, float), ("var", k, float), ("nu1", k, float), ("nuc", k, float),
             ("x", k, float), ("other", k, np.uint8))}
    for lo in range(0, size, step):
        hi = min(lo + step, size)
        blk = {name: w[: w.size // step * (hi - lo)].reshape((-1, hi - lo)) for name, w in work.items()}
        nu1, nuc, other = (None,) * 3 if quantile is None else (blk["nu1"], blk["nuc"], blk["other"])
        if _fastcrit.floor_nu(size, lo, hi, rows, _SHEAR_TERMS, *fixed, blk["coef"], blk["mean"], blk["var"], nu1, nuc,
                              other):
            return None  # an infinite shear variance
        x = None
        if quantile is not None:  # chi2_ppf_fast: numpy's log and exp around the interpolation
            lognu, table, slopes, inv_step = _chi2_interp(float(quantile))
            x = np.log(nuc, out=blk["x"])
            _fastcrit.interp(x, lognu, table, slopes, inv_step, lognu[0], lognu[-1])  # in place
            np.exp(x, out=x)
            at = np.flatnonzero(other)
            if at.size:
                with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
                    x.reshape(-1)[at] = _quantile_reference(blk["mean"].reshape(-1)[at], blk["var"].reshape(-1)[at],
                                                            quantile)
        _fastcrit.floor_finish(size, lo, hi, want, has_u, c_e, rows, x, nuc, nu1, blk["mean"], other, blk["coef"],
                               count, eps, d_p, theta, fixed[7], u, *values, floors,
                               None if below is None else below.view(np.uint8))
    order = [c for c in _FLOOR_ORDER if c in present]  # the order of _floor_cells' dict
    out = {c: floors[present.index(c)].reshape(shape) for c in order}
    if crit is None:
        return out
    return out, {c: below[present.index(c)].reshape(shape) for c in order}


def method_kappa(ds):
    """Neighbour-correlation factors for the mapping recorded in ``ds.attrs``."""
    method = ds.attrs.get("binning_method", "centre")
    if method in ("centre", "exact"):
        return {"theta": 1.0, "u": 1.0, "eps_s": 1.0}
    shape = tuple(int(s) for s in ds["count"].shape[-3:])
    active = tuple(s > 1 for s in shape)
    h = tuple(round(float(x), 15) for x in ds.attrs["cell_size_m"])
    width = ds.attrs.get("kernel_width_m")
    d = _values(ds, "d_p")
    d_p = float(np.nanmedian(d)) if np.any(np.isfinite(d)) else min(h)
    return calibrate(method, h, active, width=None if width is None else float(width),
                     d_p=float(f"{d_p:.3g}"))


@functools.lru_cache(maxsize=64)
def calibrate(method, spacing, active, *, width=None, d_p=None, per_cell=40, cells=8, samples=4, seed=12345):
    """Measure kappa (measured / independent-cell gradient variance) by resampling.

    Equilibrium samples (Poisson positions, unit-variance Maxwellian
    velocities, ``per_cell`` particles per cell of diameter ``d_p``) on a
    periodic grid of ``cells`` cells along each active axis with the given
    spacing are binned with ``method`` and differentiated; the mean squared
    gradient of theta, u and eps_s over all cells and ``samples`` draws,
    divided by the independent-cell prediction for the same counts, is
    kappa. With 8^3 cells and 4 draws each kappa carries a relative
    sampling error of a few per cent.
    """
    from .binning import bin_particles
    from .gradients import gradient
    from .grid import Grid
    from .snapshot import Snapshot

    rng = np.random.default_rng(seed)
    shape = tuple(cells if a else 1 for a in active)
    h = np.asarray(spacing, float)
    grid = Grid(tuple((0.0, float(n * hh)) for n, hh in zip(shape, h)), shape, (True, True, True))
    length = np.array(shape) * h
    d_p = float(d_p if d_p is not None else 0.5 * min(h))
    sums = {"theta": [0.0, 0.0], "u": [0.0, 0.0], "eps_s": [0.0, 0.0]}
    unit = {"theta": 1.0, "u": 1.0, "eps_s": 1.0}
    for _ in range(samples):
        total = rng.poisson(per_cell * np.prod(shape))
        snap = Snapshot(positions=rng.random((total, 3)) * length, velocities=rng.standard_normal((total, 3)),
                        diameters=d_p, box=np.column_stack([np.zeros(3), length]), periodic=(True,) * 3)
        ds = bin_particles(snap, grid, method=method, width=width)
        v_t, v_u, v_e = _component_variances(ds, unit)
        ok = ds["count"].values >= 2
        per = ds.attrs["periodic"]
        meas = {
            "theta": np.sum(gradient(ds["theta"].values, h, periodic=per)[0] ** 2, axis=0) / ds["theta"].values ** 2,
            "u": sum(np.sum(gradient(ds[f"u_{a}"].values, h, periodic=per)[0] ** 2, axis=0) for a in AXES),
            "eps_s": np.sum(gradient(ds["eps_s"].values, h, periodic=per)[0] ** 2, axis=0),
        }
        pred = {"theta": v_t.sum(axis=0), "u": v_u.sum(axis=(0, 1)), "eps_s": v_e.sum(axis=0)}
        for k in sums:
            sums[k][0] += float(np.nansum(meas[k][ok]))
            sums[k][1] += float(np.nansum(pred[k][ok]))
    return {k: (s[0] / s[1] if s[1] > 0 else 1.0) for k, s in sums.items()}


def floor_fields(fields, crit, wanted, *, restitution, quantile=FLOOR_QUANTILE, positions="poisson", kappa=None):
    """Noise-floor variables and 'not above the floor' masks for one frame.

    Returns ``(variables, below)``: ``variables`` maps ``<criterion>_floor``
    to (dims, values, attrs) for the gradient criteria in ``wanted``;
    ``below[c]`` marks cells with two or more particles whose finite value
    does not exceed the floor. Cells with fewer than two particles are left
    to their own flags.
    """
    floors = _noise_floor(fields, _values(crit, "g0"), quantile, restitution, kappa, positions, wanted, crit)
    count = _values(fields, "count")
    masked, masks = floors if isinstance(floors, tuple) else (None, None)  # the C path did the masking
    variables, below = {}, {}
    for c in wanted:
        if c not in FLOOR_CRITERIA:
            continue
        if masked is not None:
            below[c] = masks[c]
        else:
            f = floors[c]
            v = _values(crit, c)
            with np.errstate(invalid="ignore"):
                below[c] = (count >= 2) & np.isfinite(v) & np.isfinite(f) & (v <= f)
        attrs = {"units": "1", "long_name": f"{quantile:.0%} noise level of {c}: what an equilibrium sample "
                                            "with the same cell counts, fields and mapping exceeds by "
                                            f"noise alone in {1 - quantile:.0%} of cells",
                 "quantile": float(quantile)}
        variables[f"{c}_floor"] = (AXES, np.where(count >= 2, f, np.nan) if masked is None else masked[c], attrs)
    return variables, below
