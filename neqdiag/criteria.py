"""The entropy criterion I_s and the Knudsen numbers of seed 002.

Formula functions (numpy in, numpy out) cite their equation; the driver
:func:`compute_criteria` evaluates the requested criteria on a binned
Dataset, computes only the gradients they need, and flags every cell where a
criterion is undefined instead of returning a silent NaN.

All inputs SI: d_p [m], n [1/m^3], theta [m^2/s^2], velocity gradients [1/s].
The entropy denominator takes the logarithm of a dimensional number, so its
value depends on the unit system; it is defined here in SI as in the seed.
"""

import warnings

import numpy as np

from ._ext import scratch
from ._xr import on_axes
from .closures import g0_limit, radial_distribution
from .errors import NeqdiagError
from .flags import FLAGS, flag_attrs
from .gradients import masked_gradient
from .grid import AXES

try:
    from ._ext._fastcrit import criteria as _c_criteria
except ImportError:  # no compiler at install time: numpy does it
    _c_criteria = None

__all__ = [
    "CRITERIA",
    "entropy_denominator",
    "shear_invariants",
    "entropy_thermal",
    "entropy_velocity",
    "entropy_inelastic",
    "knudsen",
    "knudsen_frac",
    "knudsen_gran",
    "knudsen_vel",
    "compute_criteria",
]

CRITERIA = ("I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_frac", "Kn_gran", "Kn_vel")
THETA_CRITERIA = ("I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_gran")  # infinite where theta = 0 (zero_theta)
_SQRT2_6 = 6.0 * np.sqrt(2.0)


def entropy_denominator(n, theta):
    r"""Denominator of the entropy criterion, seed 002 eq. 3.4.

    .. math:: D = 2 \ln\frac{n}{(2 \pi \theta)^{3/2}} - 3

    evaluated as 2 ln n - 3 ln(2 pi theta) - 3 so that extreme n or theta do
    not overflow the power.

    Parameters
    ----------
    n : array_like
        Number density [1/m^3].
    theta : array_like
        Granular temperature [m^2/s^2].

    Returns
    -------
    ndarray
        D [-] in SI; +inf where theta = 0, NaN where n <= 0.

    Examples
    --------
    n = 1e9 /m^3 and 2 pi theta = 1 m^2/s^2 give D = 2 ln 1e9 - 3 = 38.45:

    >>> round(float(entropy_denominator(1e9, 1 / (2 * np.pi))), 4)
    38.4465
    """
    n = np.asarray(n, dtype=np.float64)
    theta = np.asarray(theta, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * np.log(np.where(n > 0, n, np.nan)) - 3.0 * np.log(2.0 * np.pi * theta) - 3.0


def shear_invariants(grad_u):
    r"""The velocity-gradient invariants W1 and W2 of seed 002, eq. 3.5.

    .. math::
        W_1 = \tfrac12\left[(\partial_x u_x - \partial_y u_y)^2
              + (\partial_x u_x - \partial_z u_z)^2 + (\partial_y u_y - \partial_z u_z)^2\right]

        W_2 = (\partial_y u_x + \partial_x u_y)^2 + (\partial_z u_x + \partial_x u_z)^2
              + (\partial_z u_y + \partial_y u_z)^2

    (4/3) W1 + W2 equals 2 S:S, S the traceless symmetric part of grad u.

    Parameters
    ----------
    grad_u : array_like, shape (3, 3, ...)
        grad_u[i, j] = d u_i / d x_j [1/s].

    Returns
    -------
    W1, W2 : ndarray
        [1/s^2].

    Examples
    --------
    Simple shear u_x = 2 y: W1 = 0, W2 = 4.

    >>> g = np.zeros((3, 3)); g[0, 1] = 2.0
    >>> [float(w) for w in shear_invariants(g)]
    [0.0, 4.0]
    """
    g = np.asarray(grad_u, dtype=np.float64)
    d = [g[0, 0], g[1, 1], g[2, 2]]
    w1 = 0.5 * ((d[0] - d[1]) ** 2 + (d[0] - d[2]) ** 2 + (d[1] - d[2]) ** 2)
    w2 = (g[0, 1] + g[1, 0]) ** 2 + (g[0, 2] + g[2, 0]) ** 2 + (g[1, 2] + g[2, 1]) ** 2
    return w1, w2


def _prefactor(d_p, eps_s, g0):
    """(5 d_p / (64 eps_s g0))^2 [m^2], the common factor of eqs. 4.1-4.2."""
    return (5.0 * d_p / (64.0 * eps_s * g0)) ** 2


def entropy_thermal(d_p, eps_s, g0, grad_ln_theta_sq, denominator):
    r"""Temperature-gradient part of the entropy criterion, seed 002 eq. 4.1.

    .. math::
        I_s^T = \left(\frac{5 d_p}{64 \varepsilon_s g_0}\right)^2 \frac{\pi}{\theta}
                \left(1 + \tfrac{12}{5}\varepsilon_s g_0\right)^2
                \frac{5\theta}{2} |\nabla \ln\theta|^2 / D

    The theta of pi/theta cancels the theta of the bracket; it is evaluated
    as (5 pi / 2) |grad theta / theta|^2, so theta -> 0 neither overflows nor
    gives NaN.

    Parameters
    ----------
    d_p : array_like
        Particle diameter [m].
    eps_s : array_like
        Solid fraction [-].
    g0 : array_like
        Radial distribution at contact [-].
    grad_ln_theta_sq : array_like
        |grad theta / theta|^2 [1/m^2].
    denominator : array_like
        D of :func:`entropy_denominator` [-].

    Returns
    -------
    ndarray
        I_s^T [-].

    Examples
    --------
    d_p = 1 mm, eps_s g0 = 5/12 with g0 = 2, |grad ln theta| = 100 /m, D = 20:

    >>> v = entropy_thermal(1e-3, 5 / 24, 2.0, 1e4, 20.0)
    >>> bool(np.isclose(v, (5e-3 / (64 * 5 / 12)) ** 2 * 4 * 2.5 * np.pi * 1e4 / 20))
    True
    """
    a = _prefactor(d_p, eps_s, g0) * (1.0 + 2.4 * eps_s * g0) ** 2
    return a * 2.5 * np.pi * grad_ln_theta_sq / denominator


def entropy_velocity(d_p, eps_s, g0, theta, w, denominator):
    r"""Velocity-gradient part of the entropy criterion, seed 002 eq. 4.2.

    .. math::
        I_s^{vel} = \frac49 \left(\frac{5 d_p}{64 \varepsilon_s g_0}\right)^2
                    \frac{\pi}{\theta} \left(1 + \tfrac85\varepsilon_s g_0\right)^2
                    \left(\tfrac43 W_1 + W_2\right) / D

    Parameters
    ----------
    theta : array_like
        Granular temperature [m^2/s^2].
    w : array_like
        (4/3) W1 + W2 of :func:`shear_invariants` [1/s^2].

    Other parameters as :func:`entropy_thermal`.

    Returns
    -------
    ndarray
        I_s^vel [-].
    """
    a = _prefactor(d_p, eps_s, g0) * (1.0 + 1.6 * eps_s * g0) ** 2
    return (4.0 / 9.0) * a * np.pi * w / (theta * denominator)


def entropy_inelastic(restitution, denominator):
    r"""Inelastic part of the entropy criterion, seed 002 eq. 4.3.

    .. math:: I_s^e = 1.45 (1 - e^2)^2 / D

    Parameters
    ----------
    restitution : float
        Normal coefficient of restitution e [-].
    denominator : array_like
        D [-].

    Examples
    --------
    e = 0.9 and D = 38.45 give the inelastic floor of about 1.4e-3 that the
    seed's I_s PDFs peak at:

    >>> round(float(entropy_inelastic(0.9, 38.45)), 6)
    0.001361
    """
    return 1.45 * (1.0 - restitution**2) ** 2 / np.asarray(denominator, dtype=np.float64)


def knudsen(d_p, g0, eps_s, length):
    r"""Knudsen number of seed 002, eq. 3.6.

    .. math:: Kn = \frac{d_p}{6\sqrt2\, g_0 \varepsilon_s L}

    Parameters
    ----------
    d_p : array_like
        Particle diameter [m].
    g0 : array_like
        Radial distribution at contact [-].
    eps_s : array_like
        Solid fraction [-].
    length : array_like
        Macroscopic length scale L [m].

    Examples
    --------
    >>> round(float(knudsen(1e-3, 1.0, 0.1, 1e-2)), 6)
    0.117851
    """
    return d_p / (_SQRT2_6 * g0 * eps_s * length)


def knudsen_frac(d_p, g0, eps_s, grad_eps_norm):
    r"""Kn with L = eps_s / |grad eps_s|, seed 002 eq. 3.8 [-].

    .. math:: Kn_{frac} = \frac{d_p |\nabla\varepsilon_s|}{6\sqrt2\, g_0 \varepsilon_s^2}

    ``grad_eps_norm`` is the Euclidean norm of grad eps_s [1/m].
    """
    return d_p * grad_eps_norm / (_SQRT2_6 * g0 * eps_s**2)


def knudsen_gran(d_p, g0, eps_s, grad_theta_norm, theta):
    r"""Kn with L = theta / |grad theta|, seed 002 eq. 3.9 [-].

    .. math:: Kn_{gran} = \frac{d_p |\nabla\theta|}{6\sqrt2\, g_0 \varepsilon_s \theta}

    ``grad_theta_norm`` is the Euclidean norm of grad theta [m/s^2], theta
    in [m^2/s^2].
    """
    return d_p * grad_theta_norm / (_SQRT2_6 * g0 * eps_s * theta)


def knudsen_gran_log(d_p, g0, eps_s, grad_ln_theta_norm):
    r"""Kn_gran of seed 002 eq. 3.9 from |grad ln theta| = |grad theta| / theta [1/m] [-].

    .. math:: Kn_{gran} = \frac{d_p\, |\nabla\theta / \theta|}{6\sqrt2\, g_0 \varepsilon_s}

    The form :func:`compute_criteria` uses: the ratio is taken per component before the
    norm, so a theta of 1e-170 m^2/s^2 gives the same Kn as one of 1 m^2/s^2 with the same
    relative gradient (the norm of grad theta and theta both underflow there).

    Examples
    --------
    >>> round(float(knudsen_gran_log(1e-3, 2.0, 0.3, 10.0)), 6)  # 1e-2 / (6 sqrt2 * 0.6)
    0.001964
    """
    return d_p * grad_ln_theta_norm / (_SQRT2_6 * g0 * eps_s)


def knudsen_vel(d_p, g0, eps_s, grad_u_norm, speed):
    r"""Kn with L = |u_s| / |grad u_s|, seed 002 eq. 3.10 [-].

    .. math:: Kn_{vel} = \frac{d_p |\nabla u_s|}{6\sqrt2\, g_0 \varepsilon_s |u_s|}

    ``grad_u_norm`` is the Frobenius norm of the velocity-gradient tensor
    [1/s], ``speed`` the magnitude of the mean velocity [m/s]. Not Galilean
    invariant: it diverges where the mean velocity vanishes.
    """
    return d_p * grad_u_norm / (_SQRT2_6 * g0 * eps_s * speed)


# Which gradients each criterion needs.
_NEEDS = {
    "I_s": {"theta", "u"},
    "I_s_T": {"theta"},
    "I_s_vel": {"u"},
    "I_s_e": set(),
    "Kn_frac": {"eps_s"},
    "Kn_gran": {"theta"},
    "Kn_vel": {"u"},
}

_LONG_NAMES = {
    "I_s": "entropy criterion I_s (seed 002 eq. 3.4)",
    "I_s_T": "temperature-gradient part of I_s (eq. 4.1)",
    "I_s_vel": "velocity-gradient part of I_s (eq. 4.2)",
    "I_s_e": "inelastic part of I_s (eq. 4.3)",
    "Kn_frac": "Knudsen number, L = eps_s/|grad eps_s| (eq. 3.8)",
    "Kn_gran": "Knudsen number, L = theta/|grad theta| (eq. 3.9)",
    "Kn_vel": "Knudsen number, L = |u_s|/|grad u_s| (eq. 3.10)",
}


def parse_criteria(criteria):
    """Normalise a criteria selection (names or a comma-separated string)."""
    if criteria is None:
        return ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]
    if isinstance(criteria, str):
        criteria = [c.strip() for c in criteria.split(",") if c.strip()]
    out = []
    for c in criteria:
        if c not in CRITERIA:
            raise NeqdiagError(f"unknown criterion {c!r}; expected some of {', '.join(CRITERIA)}")
        if c not in out:
            out.append(c)
    if not out:
        raise NeqdiagError("no criteria requested")
    return out


# eps_s = sum(pi d^3 / 6) / V carries the rounding of its sum, up to (N + 1) 2^-53 relative for N
# particles: 1e-12 covers any cell of up to ~9000 particles. Within that band below a closure's limit
# eps_s cannot be told from the limit (42 spheres making exactly eps_max = 0.63 of a cell sum to 1.1e-15
# below it), and g0 there exceeds 10^12: such cells count as at the limit (flag ``eps_above_max``).
EPS_ROUNDING = 1e-12


def particles(ds):
    """Particles of each cell, as the seed's rules for N = 0, N = 1 and N >= 2 read them [-].

    With the seed's centre mapping this is ``count``. The shared mappings
    (``volume``, ``gaussian``) spread a particle over several cells, so
    ``count`` sums fractions: a cell holding slivers of three particles may
    have count 0.2 and a positive theta, a weighted variance of three
    velocities. There the contributors decide: ``n_eff`` = (sum w)^2 / sum
    w^2 is exactly 1 for a single contributor and above 1 for two or more.
    Returned: 0 without solids, 1 for one contributor, else max(count, 2).
    """
    count = ds.variables["count"].values
    if ds.attrs.get("binning_method", "centre") in ("centre", "exact") or "n_eff" not in ds.variables:
        return count
    n_eff = ds.variables["n_eff"].values
    return np.where(count > 0, np.where(n_eff > 1, np.maximum(count, 2.0), 1.0), 0.0)


def _flag(flags, mask, name):
    """Set flag ``name`` on the cells of ``mask`` (in place)."""
    np.bitwise_or(flags, mask * np.int32(FLAGS[name][0]), out=flags)


def _gradients(ds, needs, count, periodic):
    """Gradients of the fields ``needs`` asks for, with the cells lacking a stencil.

    The stencil choice depends only on the validity mask: the fields sharing
    one (the three velocity components, usually) are differentiated in one
    pass (:func:`neqdiag.gradients.masked_gradient`).

    Returns
    -------
    grads : dict
        ``eps_s``, ``theta`` (3, ...) and ``u`` (3, 3, ...), u[i, j] = d u_i / d x_j.
    bad_stencil, low_order : ndarray of bool
        Cells (valid for the field) with no stencil, or a first-order one, on
        some axis of some needed gradient.
    """
    spacing = ds.attrs["cell_size_m"]
    shape = count.shape
    valid_for = {"eps_s": None, "theta": count >= 2, "u": count >= 1}
    grads, bad_stencil, low_order = {}, np.zeros(shape, bool), np.zeros(shape, bool)
    for field in sorted(needs):
        names = [f"u_{a}" for a in AXES] if field == "u" else [field]
        values = [np.asarray(ds.variables[name].values, dtype=np.float64) for name in names]
        own = valid_for[field]
        ok = [np.isfinite(v) if own is None else own & np.isfinite(v) for v in values]
        out = scratch(f"grad_{field}", (len(names), 3) + shape)  # used inside compute_criteria only
        # components with the same mask share one pass
        same = all(np.array_equal(ok[0], o) for o in ok[1:])
        groups = [list(range(len(names)))] if same else [[k] for k in range(len(names))]
        for ks in groups:
            sel = slice(ks[0], ks[-1] + 1)
            no_stencil, first_order = masked_gradient(ok[ks[0]], values[sel], spacing, periodic, out[sel])
            # the flags count cells valid for the field (all cells, for eps_s)
            bad_stencil |= no_stencil if own is None else own & no_stencil
            low_order |= first_order if own is None else own & first_order
        grads[field] = out if field == "u" else out[0]
    return grads, bad_stencil, low_order


def evaluate(wanted, *, eps_s, n, d_p, theta, g0, grads, restitution, speed=None):
    """The requested criteria from cell fields and their gradients (no flags).

    ``grads`` holds ``eps_s`` (3, ...), ``theta`` (3, ...) and ``u``
    (3, 3, ...) with u[i, j] = d u_i / d x_j, as needed by ``wanted``.
    Shared by :func:`compute_criteria` (finite differences) and the
    synthetic scenes (analytic gradients). Cells with D <= 0 get NaN for the
    I_s parts, never a negative value; |u_s| = 0 gives Kn_vel = inf.
    """
    out = {}
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if any(c.startswith("I_s") for c in wanted):
            D = entropy_denominator(n, theta)
            out["D"] = D
            D_ok = np.where(D > 0, D, np.nan)
        if "I_s_T" in wanted or "Kn_gran" in wanted:
            # |grad theta / theta|^2, divided before squaring: |grad theta|^2 / theta^2 underflowed to
            # 0 / 0 below theta ~ 1e-154 (NaN I_s_T, zero Kn_gran, no flag)
            gl2 = np.sum((grads["theta"] / theta) ** 2, axis=0)
        if "I_s_T" in wanted:
            out["I_s_T"] = entropy_thermal(d_p, eps_s, g0, gl2, D_ok)
        if "I_s_vel" in wanted:
            w1, w2 = shear_invariants(grads["u"])
            out["I_s_vel"] = entropy_velocity(d_p, eps_s, g0, theta, 4.0 / 3.0 * w1 + w2, D_ok)
        if "I_s_e" in wanted:
            out["I_s_e"] = entropy_inelastic(restitution, D_ok)
        if "I_s" in wanted:
            out["I_s"] = out["I_s_T"] + out["I_s_vel"] + out["I_s_e"]
        if "Kn_frac" in wanted:
            out["Kn_frac"] = knudsen_frac(d_p, g0, eps_s, np.sqrt(np.sum(grads["eps_s"] ** 2, axis=0)))
        if "Kn_gran" in wanted:
            out["Kn_gran"] = knudsen_gran_log(d_p, g0, eps_s, _norm_of_squares(gl2, grads["theta"], theta))
        if "Kn_vel" in wanted:
            gnorm = np.sqrt(np.sum(grads["u"] ** 2, axis=(0, 1)))
            kn = knudsen_vel(d_p, g0, eps_s, gnorm, speed)
            out["Kn_vel"] = np.where((speed == 0) & np.isfinite(gnorm), np.inf, kn)
    return out


def _norm_of_squares(q, grad, theta):
    """sqrt(q), q the sum of the squares of grad / theta over axis 0; where the squares overflowed (theta 1e157
    times below its neighbours' over a cell: a finite Kn_gran of 1e157 came out +inf, unflagged), the norm
    from the components scaled by the largest (:func:`_scaled_norm`)."""
    out = np.sqrt(q)
    over = np.isinf(q)
    if np.any(over):
        out = np.array(out, copy=True)
        out[over] = _scaled_norm(grad[:, over] / theta[over])
    return out


def _scaled_norm(r):
    """Euclidean norm over axis 0 of ``r`` (3, cells) as m sqrt(sum (r / m)^2), m the largest magnitude (m
    itself where it is infinite); the C kernel's scaled_norm3, operation for operation."""
    m = np.max(np.abs(r), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = r / m
        return np.where(np.isinf(m), m, m * np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]))


_BLOCK = 1 << 15  # cells per block of the element-wise evaluation: its temporaries stay in cache


def _evaluate_blocks(wanted, fields, grads, restitution):
    """:func:`evaluate` on blocks of cells (element-wise, so the same numbers as in one go).

    Large grids gain from it: each block's dozens of temporaries fit in the
    processor cache instead of streaming through memory.
    """
    shape = fields["eps_s"].shape
    size = fields["eps_s"].size
    if size <= _BLOCK:
        return evaluate(wanted, grads=grads, restitution=restitution, **fields)
    flat = {k: None if v is None else np.reshape(v, -1) for k, v in fields.items()}
    gflat = {k: v.reshape(v.shape[:-3] + (-1,)) for k, v in grads.items()}
    # equal blocks, so none holds a single cell: numpy sums the nine squares of one cell's
    # velocity gradient pairwise, those of a run of cells one after the other
    bounds = np.linspace(0, size, -(-size // _BLOCK) + 1).astype(np.int64)
    out = {}
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        sl = slice(int(lo), int(hi))
        part = evaluate(wanted, grads={k: v[..., sl] for k, v in gflat.items()}, restitution=restitution,
                        **{k: None if v is None else v[sl] for k, v in flat.items()})
        for k, v in part.items():
            out.setdefault(k, np.empty(size, v.dtype))[sl] = v
    return {k: v.reshape(shape) for k, v in out.items()}


def _cells_numpy(wanted, var, count, g0, eps_max, grads, bad_stencil, low_order, floor, restitution):
    """The per-cell part of :func:`compute_criteria` in numpy: criteria (filled) and flags.

    ``count``: the particles of each cell as :func:`particles` gives them. The
    reference of :func:`_cells_c`, and the path without the C extension.
    """
    eps = var["eps_s"].values
    d_p = var["d_p"].values
    theta = var["theta"].values
    solids = count > 0
    several = count >= 2
    flags = np.zeros(count.shape, dtype=np.int32)
    _flag(flags, ~solids, "empty")
    single = solids & ~several
    _flag(flags, single, "single_particle")
    _flag(flags, several & (theta == 0), "zero_theta")
    if floor is not None:
        from .io.precision import UNRESOLVED_FRACTION

        with np.errstate(invalid="ignore"):
            unresolved = several & (floor > UNRESOLVED_FRACTION * theta)
        _flag(flags, unresolved, "theta_unresolved")
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dense = solids & (eps >= eps_max)
        _flag(flags, dense, "eps_above_max")
        out = {"g0": g0}
        _flag(flags, bad_stencil & solids, "no_gradient_stencil")
        _flag(flags, low_order & solids, "low_order_gradient")

        speed = np.sqrt(sum(var[f"u_{a}"].values ** 2 for a in AXES)) if "Kn_vel" in wanted else None
        out.update(_evaluate_blocks(wanted, dict(eps_s=eps, n=var["n"].values, d_p=d_p, theta=theta, g0=g0,
                                                 speed=speed), grads, restitution))
        if "D" in out:
            _flag(flags, several & ~(out["D"] > 0), "nonpositive_denominator")
        if "Kn_vel" in wanted:
            _flag(flags, solids & (speed == 0), "zero_velocity")
            # the mean of N velocities scatters by sqrt(theta / N) per component: a speed
            # below twice sqrt(3 theta / N) is not distinguishable from zero
            noise = 2.0 * np.sqrt(3.0 * np.where(several, theta, np.nan) / np.where(solids, count, np.nan))
            _flag(flags, several & (speed < noise), "speed_within_noise")

    # empty cells NaN; seed: one particle -> infinite criteria; and theta = 0 in a cell of several
    # (one velocity: a rigid or frozen group) -> infinite criteria of theta (the seed's rule for
    # theta = 0; I_s_e's limit would be 0, counting a cell without thermal motion as valid)
    fill = np.where(single, np.inf, np.nan)
    still = several & (theta == 0)
    for c in CRITERIA:
        if c in out:
            out[c] = np.where(several, out[c], fill)
            if c in THETA_CRITERIA:
                out[c] = np.where(still, np.inf, out[c])
    return out, flags


# the selection as the C kernel's bit mask, and the flags it sets in the order it takes them
_WANT_BITS = {"I_s": 1, "I_s_T": 2, "I_s_vel": 4, "I_s_e": 8, "Kn_frac": 16, "Kn_gran": 32, "Kn_vel": 64}
_C_FLAGS = tuple(FLAGS[f][0] for f in ("empty", "single_particle", "zero_theta", "theta_unresolved",
                                       "eps_above_max", "no_gradient_stencil", "low_order_gradient",
                                       "nonpositive_denominator", "zero_velocity", "speed_within_noise"))


def _cells_c(wanted, var, count, g0, eps_max, grads, bad_stencil, low_order, floor, restitution):
    """:func:`_cells_numpy` in one pass of the C kernel (neqdiag/_ext/fastcrit.c).

    The kernel performs the operations of :func:`evaluate` and of the flags
    in the same order; only the two logarithms of the entropy denominator
    are taken here, with numpy, whose SIMD logarithm rounds differently from
    the C library's. The results are bit-identical (tests/test_fastcrit.py).
    """
    from .io.precision import UNRESOLVED_FRACTION

    flat = lambda a: np.ascontiguousarray(a, dtype=np.float64).reshape(-1)
    shape = count.shape
    count = flat(count)
    theta = flat(var["theta"].values)
    size = count.size
    out = {"g0": g0}
    any_is = any(c.startswith("I_s") for c in wanted)
    logn = logt = theta  # placeholders the kernel does not read without an I_s part
    if any_is:
        n = flat(var["n"].values)
        logn = np.log(np.where(n > 0, n, np.nan))
        logt = np.log(2.0 * np.pi * theta)
        out["D"] = np.empty(shape)
    for c in ("I_s_T", "I_s_vel", "I_s_e", "I_s", "Kn_frac", "Kn_gran", "Kn_vel"):  # evaluate's order
        if c in wanted:
            out[c] = np.empty(shape)
    flags = np.empty(shape, dtype=np.int32)
    g = {k: np.ascontiguousarray(grads[k]) if k in grads else None for k in ("theta", "u", "eps_s")}
    u = [flat(var[f"u_{a}"].values) for a in AXES] if "Kn_vel" in wanted else None
    c_e = 1.45 * (1.0 - restitution**2) ** 2  # entropy_inelastic's numerator, as Python computes it
    _c_criteria(size, sum(_WANT_BITS[c] for c in wanted), _C_FLAGS, float(eps_max), c_e,
                float(UNRESOLVED_FRACTION), count, flat(var["eps_s"].values), flat(var["d_p"].values), theta,
                flat(g0), logn, logt, None if floor is None else flat(floor),
                np.ascontiguousarray(bad_stencil).view(np.uint8), np.ascontiguousarray(low_order).view(np.uint8),
                g["theta"], g["u"], g["eps_s"], u, *(out.get(k) for k in ("D", "I_s_T", "I_s_vel", "I_s_e", "I_s",
                                                                         "Kn_frac", "Kn_gran", "Kn_vel")), flags)
    return out, flags


def _check_periodic_cells(shape, periodic, needs):
    """Warn about a periodic axis of two cells where gradients are needed: both neighbours of a cell
    are the other cell, so every central difference along it is 0, as along a one-cell axis; a
    variation of the fields along it is not resolved (fine for a statistically uniform direction)."""
    for a in range(3):
        if needs and periodic[a] and shape[a] == 2:
            warnings.warn(
                f"the grid has 2 cells along the periodic axis {AXES[a]}: a central difference there takes "
                f"the same cell on both sides, so every gradient along {AXES[a]} is 0 (as for one cell); "
                f"use at least 3 cells along {AXES[a]} to resolve a variation along it", stacklevel=2)


def expand_criteria(criteria):
    """Requested criteria plus the parts I_s is made of."""
    wanted = parse_criteria(criteria)
    if "I_s" in wanted:
        wanted += [c for c in ("I_s_T", "I_s_vel", "I_s_e") if c not in wanted]
    return wanted


def compute_criteria(ds, *, restitution, criteria=None, closure=None, closure_kwargs=None, theta_floor=None):
    """Evaluate criteria on a binned Dataset (from :func:`neqdiag.bin_particles`).

    Parameters
    ----------
    ds : xarray.Dataset
        Cell fields with dims (x, y, z) and attrs ``cell_size_m``, ``periodic``.
    restitution : float
        Normal restitution coefficient e, 0 <= e <= 1 [-].
    criteria : sequence of str or str, optional
        Any of ``I_s, I_s_T, I_s_vel, I_s_e, Kn_frac, Kn_gran, Kn_vel``;
        default I_s and the three Knudsen numbers. ``I_s`` brings its three
        parts. Only the gradients the selection needs are computed.
    closure : str, optional
        g0 closure name (see :data:`neqdiag.closures.G0_CLOSURES`); default
        seed eq. 3.7 with eps_max = 0.63.
    closure_kwargs : dict, optional
        Extra parameters of the closure (e.g. ``{"eps_max": 0.64}``).
    theta_floor : array_like, optional
        Per-cell bias of theta from the velocities' printed or stored
        precision [m^2/s^2] (:func:`neqdiag.io.precision.theta_floor`);
        cells where it exceeds a tenth of theta are flagged ``theta_unresolved``.

    Returns
    -------
    xarray.Dataset
        The requested criteria [-], plus ``g0``, ``D`` (when an I_s part is
        requested) and ``flags`` (bit mask, see :data:`neqdiag.flags.FLAGS`).
        Empty cells are NaN and flagged ``empty``; one-particle cells are +inf
        and flagged ``single_particle``; cells of several particles with theta
        = 0 (one velocity) have +inf for the criteria of theta
        (:data:`THETA_CRITERIA`) and are flagged ``zero_theta``; every other
        undefined value is NaN or inf with a flag saying why. No value is negative.
    """
    if not 0.0 <= float(restitution) <= 1.0:
        raise NeqdiagError(f"restitution must lie in [0, 1], got {restitution}")
    dims = ds["count"].dims if "count" in ds else ()
    if tuple(d for d in dims if d not in AXES):
        extra = ", ".join(f"{d} ({ds.sizes[d]})" for d in dims if d not in AXES)
        raise NeqdiagError(f"compute_criteria takes the cells of one frame (dims x, y, z); these fields also "
                           f"have {extra}: select one, e.g. ds.isel(frame=0)")
    wanted = expand_criteria(criteria)
    needs = set().union(*(_NEEDS[c] for c in wanted))
    kw = dict(closure_kwargs or {})
    periodic = tuple(bool(p) for p in np.atleast_1d(ds.attrs.get("periodic", (0, 0, 0))))

    var = ds.variables  # Variables, not DataArrays: no coordinate bookkeeping per access
    count = particles(ds)
    _check_periodic_cells(count.shape, periodic, needs)
    floor = None
    if theta_floor is not None:
        floor = np.asarray(theta_floor, dtype=np.float64).reshape(count.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        eps = var["eps_s"].values
        eps_lim = g0_limit(closure, **kw) * (1.0 - EPS_ROUNDING)
        g0 = radial_distribution(eps, closure, **kw)
        g0 = np.where(eps >= eps_lim, np.nan, g0)  # at the limit within rounding: undefined, flagged
        grads, bad_stencil, low_order = _gradients(ds, needs, count, periodic)
        cells = _cells_c if _c_criteria is not None else _cells_numpy
        out, flags = cells(wanted, var, count, g0, eps_lim, grads, bad_stencil, low_order, floor,
                           float(restitution))
    data = {}
    for name, v in out.items():
        attrs = {"units": "1", "long_name": _LONG_NAMES.get(name, name)}
        if name == "g0":
            attrs["long_name"] = f"radial distribution at contact ({closure or 'gidaspow_1994'})"
        if name == "D":
            attrs["long_name"] = "entropy denominator 2 ln(n/(2 pi theta)^1.5) - 3, SI"
        data[name] = (AXES, v, attrs)
    data["flags"] = (AXES, flags, flag_attrs())
    res = on_axes(data, ds)
    res.attrs.update(restitution=float(restitution), g0_closure=closure or "gidaspow_1994")
    return res
