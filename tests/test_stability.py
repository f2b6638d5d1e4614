"""Numerical stability over wide ranges (hypothesis property tests).

For every input in range, every criterion is finite and non-negative, or the
cell carries a flag saying why not; no RuntimeWarning escapes (pytest turns
RuntimeWarning into an error for the whole suite, see pyproject.toml).
"""

import numpy as np
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

import neqdiag as nd
from neqdiag.flags import FLAGS
from neqdiag.grid import Grid

WHY = sum(FLAGS[n][0] for n in ("empty", "single_particle", "eps_above_max", "nonpositive_denominator",
                                 "zero_velocity", "no_gradient_stencil", "zero_theta"))


def _check(out):
    flags = out["flags"].values
    for name in nd.CRITERIA:
        v = out[name].values
        ok = np.isfinite(v) & (v >= 0)
        assert np.all(ok | ((flags & WHY) != 0)), name
        assert not np.any(v[np.isfinite(v)] < 0), name


@st.composite
def field_sets(draw):
    shape = (draw(st.integers(1, 5)), draw(st.integers(1, 4)), draw(st.integers(1, 3)))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    size = int(np.prod(shape))
    count = rng.integers(0, 60, size).astype(float)
    count[rng.random(size) < 0.2] = 0
    count[rng.random(size) < 0.1] = 1
    lo_e, hi_e = sorted(draw(st.tuples(st.floats(-8, np.log10(0.7)), st.floats(-8, np.log10(0.7)))))
    eps = np.where(count > 0, 10 ** rng.uniform(lo_e, hi_e, size), 0.0)
    # + 0.0: hypothesis draws -0.0 too, and uniform(0.0, -0.0) is refused ('high - low < 0': its sign bit)
    lo_t, hi_t = (v + 0.0 for v in sorted(draw(st.tuples(st.floats(-20, 4), st.floats(-20, 4)))))
    theta = np.where(count >= 2, 10 ** rng.uniform(lo_t, hi_t, size), np.where(count == 1, 0.0, np.nan))
    theta[(count >= 2) & (rng.random(size) < 0.05)] = 0.0
    mean_speed = 10 ** draw(st.floats(-6, 3))
    u = np.where(count > 0, mean_speed * rng.normal(size=(3, size)), np.nan)
    u[:, (count > 0) & (rng.random(size) < 0.05)] = 0.0
    d_p = 10 ** draw(st.floats(-5, -2))
    h = d_p * 10 ** draw(st.floats(0, 1.5))
    periodic = tuple(draw(st.booleans()) for _ in range(3))
    grid = Grid([(0, n * h) for n in shape], shape, periodic)
    data = {"count": count, "eps_s": eps, "n": count / grid.cell_volume,
            "d_p": np.where(count > 0, d_p, np.nan), "theta": theta,
            "u_x": u[0], "u_y": u[1], "u_z": u[2]}
    ds = xr.Dataset({k: (("x", "y", "z"), v.reshape(shape)) for k, v in data.items()}, coords=grid.coords())
    ds.attrs.update(cell_size_m=grid.spacing.tolist(), periodic=np.array(periodic, np.int8))
    return ds


@settings(max_examples=150, deadline=None)
@given(field_sets(), st.sampled_from(["gidaspow_1994", "carnahan_starling_1969", "torquato_1995",
                                      "chialvo_sun_2012"]), st.floats(0.0, 1.0))
def test_criteria_finite_or_flagged(ds, closure, e):
    """Random cell fields over eps_s 1e-8..0.7, theta 1e-20..1e4, speeds 1e-6..1e3 m/s."""
    _check(nd.compute_criteria(ds, restitution=e, criteria=list(nd.CRITERIA), closure=closure))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-6, 6), st.floats(-3, 2), st.sampled_from([np.float32, np.float64]))
def test_particles_finite_or_flagged(seed, log_drift, log_sigma, dtype):
    """Random particles with a mean flow up to 1e6 times the fluctuations, float32 or float64."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    pos = (rng.random((n, 3)) * 0.01).astype(dtype)
    sigma = 10**log_sigma
    vel = (10**log_drift * sigma + sigma * rng.normal(size=(n, 3))).astype(dtype)
    d = float(rng.uniform(1e-4, 1e-3))
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=d, box=[(0, 0.01)] * 3, periodic=(True,) * 3)
    grid = Grid([(0, 0.01)] * 3, tuple(int(k) for k in rng.integers(1, 5, 3)), (True,) * 3)
    _check(nd.compute_criteria(nd.bin_particles(snap, grid), restitution=0.9, criteria=list(nd.CRITERIA)))


def test_stiff_limit_dense():
    """g0 -> infinity as eps_s -> eps_max: Kn -> 0 continuously; at and above eps_max: flagged."""
    eps = 0.63 * (1 - np.logspace(-1, -9, 9))
    ds = _uniform_column(eps)
    out = nd.compute_criteria(ds, restitution=0.9, criteria="Kn_frac")
    kn = out["Kn_frac"].values.ravel()
    assert np.all(np.isfinite(kn)) and np.all(np.diff(kn) < 0)
    ds2 = _uniform_column(np.array([0.63, 0.7, 0.8]))
    out2 = nd.compute_criteria(ds2, restitution=0.9, criteria="Kn_frac")
    assert np.all(out2["flags"].values & FLAGS["eps_above_max"][0])


def test_stiff_limit_theta_to_zero():
    """I_s_T at theta -> 0 with fixed |grad ln theta| stays finite and grows only through 1/D."""
    x = (np.arange(5) + 0.5) * 1e-2
    res = []
    for th0 in 10.0 ** np.arange(-2, -21, -3):
        ds = _uniform_column(np.full(5, 0.2), theta=th0 * np.exp(10 * x), h=1e-2)
        out = nd.compute_criteria(ds, restitution=0.9, criteria="I_s_T")
        res.append(out["I_s_T"].values[2, 0, 0] * entropy_d(ds)[2])
    np.testing.assert_allclose(res, res[0], rtol=1e-9)


def test_stiff_limit_speed_to_zero():
    """Kn_vel ~ 1/|u_s| as |u_s| -> 0, flagged infinite at exactly 0."""
    vals = []
    for u0 in (1e-2, 1e-5, 1e-8, 0.0):
        ds = _uniform_column(np.full(5, 0.2), u_x=u0 + 1e-3 * np.array([0, 0, 0, 0, 0.0]),
                             u_y=1e-3 * np.arange(5.0) - 2e-3)
        out = nd.compute_criteria(ds, restitution=0.9, criteria="Kn_vel")
        vals.append(out["Kn_vel"].values[2, 0, 0])
    assert vals[0] < vals[1] < vals[2] and np.isinf(vals[3])


def entropy_d(ds):
    from neqdiag.criteria import entropy_denominator

    return entropy_denominator(ds["n"].values, ds["theta"].values).ravel()


def _uniform_column(eps, theta=1e-2, u_x=0.1, u_y=0.0, h=3e-3):
    n = len(eps)
    shape = (n, 1, 1)
    grid = Grid([(0, n * h), (0, h), (0, h)], shape, (False,) * 3)
    col = lambda v: np.broadcast_to(np.asarray(v, float), (n,)).reshape(shape).copy()  # noqa: E731
    data = {"count": col(50), "eps_s": col(eps), "n": col(6 * np.asarray(eps) / (np.pi * 1e-9)),
            "d_p": col(1e-3), "theta": col(theta), "u_x": col(u_x), "u_y": col(u_y), "u_z": col(0.0)}
    ds = xr.Dataset({k: (("x", "y", "z"), v) for k, v in data.items()}, coords=grid.coords())
    ds.attrs.update(cell_size_m=grid.spacing.tolist(), periodic=np.zeros(3, np.int8))
    return ds
