import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag.criteria import (entropy_denominator, entropy_inelastic, entropy_thermal, entropy_velocity,
                              knudsen, knudsen_frac, knudsen_gran, knudsen_gran_log, knudsen_vel, shear_invariants)
from neqdiag.flags import FLAGS
from neqdiag.grid import Grid


def test_identity_w1_w2_equals_two_s_colon_s():
    """4/3 W1 + W2 = 2 S:S, S the traceless symmetric part of grad u, on random gradients."""
    rng = np.random.default_rng(1)
    g = rng.normal(size=(3, 3, 1000)) * 10 ** rng.uniform(-3, 3, size=1000)
    w1, w2 = shear_invariants(g)
    sym = 0.5 * (g + g.transpose(1, 0, 2))
    tr = np.trace(g) / 3.0
    s = sym - tr * np.eye(3)[:, :, None]
    np.testing.assert_allclose(4 / 3 * w1 + w2, 2 * np.sum(s * s, axis=(0, 1)), rtol=1e-12)


def test_denominator_value():
    """D = 2 ln(n / (2 pi theta)^1.5) - 3 against a direct evaluation."""
    n, th = 3.8e8, 2e-2
    assert entropy_denominator(n, th) == pytest.approx(2 * np.log(n / (2 * np.pi * th) ** 1.5) - 3)


def test_inelastic_part_value():
    """Eq. 4.3 with e = 0.9: 1.45 * 0.19^2 / D."""
    assert entropy_inelastic(0.9, 40.0) == pytest.approx(1.45 * 0.19**2 / 40)


def test_thermal_equals_seed_form():
    """Eq. 4.1 as implemented equals the seed's A (pi/theta)(...)(5 theta/2)|grad ln theta|^2 / D."""
    d, eps, g0, th, glt, D = 1e-3, 0.3, 2.5, 4e-3, 120.0, 30.0
    A = (5 * d / (64 * eps * g0)) ** 2 * (np.pi / th)
    seed = A * (1 + 12 / 5 * eps * g0) ** 2 * (5 * th / 2) * glt**2 / D
    assert entropy_thermal(d, eps, g0, glt**2, D) == pytest.approx(seed, rel=1e-13)


def test_velocity_part_seed_form():
    d, eps, g0, th, w, D = 6e-4, 0.1, 1.3, 1e-3, 25.0, 45.0
    A = (5 * d / (64 * eps * g0)) ** 2 * (np.pi / th)
    assert entropy_velocity(d, eps, g0, th, w, D) == pytest.approx(4 / 9 * A * (1 + 8 / 5 * eps * g0) ** 2 * w / D)


def test_knudsen_forms_agree():
    """Eqs. 3.8-3.10 are eq. 3.6 with their length scales."""
    d, g0, eps = 1e-3, 1.7, 0.2
    assert knudsen_frac(d, g0, eps, 5.0) == pytest.approx(knudsen(d, g0, eps, eps / 5.0))
    assert knudsen_gran(d, g0, eps, 0.3, 0.01) == pytest.approx(knudsen(d, g0, eps, 0.01 / 0.3))
    assert knudsen_vel(d, g0, eps, 7.0, 0.5) == pytest.approx(knudsen(d, g0, eps, 0.5 / 7.0))


def test_thermal_stable_as_theta_vanishes():
    """theta -> 0 at fixed |grad ln theta| stays finite: only D (logarithmic) changes."""
    th = np.logspace(-2, -20, 10)
    D = entropy_denominator(1e9, th)
    v = entropy_thermal(1e-3, 0.2, 1.5, 100.0**2, D)
    assert np.all(np.isfinite(v)) and np.all(v > 0)
    np.testing.assert_allclose(v * D, v[0] * D[0], rtol=1e-12)


def _col(v, shape):
    """A value or a list along x, broadcast to the grid."""
    v = np.asarray(v, float)
    return np.broadcast_to(v.reshape(-1, 1, 1) if v.ndim == 1 else v, shape).copy()


def _fields(count, eps, theta, u=None, shape=(4, 1, 1), h=1e-2, d=1e-3):
    count = _col(count, shape)
    grid = Grid(((0, shape[0] * h), (0, shape[1] * h), (0, shape[2] * h)), shape, (False,) * 3)
    data = {"count": count, "eps_s": _col(eps, shape),
            "n": count / grid.cell_volume, "d_p": np.full(shape, d),
            "theta": _col(theta, shape)}
    u = np.zeros((3,) + shape) if u is None else np.broadcast_to(u, (3,) + shape)
    for k, a in enumerate("xyz"):
        data[f"u_{a}"] = u[k]
    ds = xr.Dataset({k: (("x", "y", "z"), v) for k, v in data.items()}, coords=grid.coords())
    ds.attrs.update(cell_size_m=grid.spacing.tolist(), periodic=np.zeros(3, np.int8))
    return ds


def _has(flags, name):
    return (flags & FLAGS[name][0]) != 0


def test_flags_empty_single_dense():
    """Empty cells are NaN, single-particle cells inf, eps >= eps_max undefined; each flagged."""
    ds = _fields([0, 1, 50, 50], [0.0, 0.001, 0.2, 0.7], [np.nan, 0.0, 1e-2, 1e-2])
    out = nd.compute_criteria(ds, restitution=0.9, criteria="I_s,Kn_frac")
    f = out["flags"].values[:, 0, 0]
    assert _has(f[0], "empty") and np.isnan(out["I_s"].values[0, 0, 0])
    assert _has(f[1], "single_particle") and np.isinf(out["I_s"].values[1, 0, 0])
    assert _has(f[3], "eps_above_max") and not np.isfinite(out["Kn_frac"].values[3, 0, 0])
    assert not np.any(out["I_s"].values[np.isfinite(out["I_s"].values)] < 0)


def test_flag_nonpositive_denominator():
    """Very dilute, hot cells have D <= 0: flagged, I_s undefined, never negative."""
    ds = _fields(5, 1e-9, 1e4, shape=(3, 1, 1), h=1.0)
    out = nd.compute_criteria(ds, restitution=0.9, criteria="I_s")
    assert np.all(out["D"].values <= 0)
    assert np.all(_has(out["flags"].values, "nonpositive_denominator"))
    assert np.all(np.isnan(out["I_s"].values))


def test_flag_zero_velocity_kn_vel():
    """|u_s| = 0 makes Kn_vel infinite, flagged."""
    u = np.zeros((3, 4, 1, 1))
    u[0, :, 0, 0] = [0.0, 0.1, 0.2, 0.3]
    ds = _fields(50, 0.2, 1e-2, u=u)
    out = nd.compute_criteria(ds, restitution=0.9, criteria="Kn_vel")
    assert np.isinf(out["Kn_vel"].values[0, 0, 0]) and _has(out["flags"].values[0, 0, 0], "zero_velocity")
    assert np.all(np.isfinite(out["Kn_vel"].values[1:]))


def test_flag_no_stencil():
    """A lone occupied cell between empty ones has no velocity-gradient stencil."""
    ds = _fields([0, 50, 0, 0], [0.0, 0.2, 0.0, 0.0], [np.nan, 1e-2, np.nan, np.nan])
    for k in "xyz":
        ds[f"u_{k}"] = ds[f"u_{k}"].where(ds["count"] > 0)
    out = nd.compute_criteria(ds, restitution=0.9, criteria="I_s")
    assert _has(out["flags"].values[1, 0, 0], "no_gradient_stencil")
    assert np.isnan(out["I_s"].values[1, 0, 0])


def test_only_requested_criteria_are_computed():
    """Kn_frac alone never touches velocities or theta: it works on a Dataset without them."""
    ds = _fields(50, [0.1, 0.2, 0.3, 0.4], 1e-2)
    ds = ds.drop_vars(["u_x", "u_y", "u_z", "theta"]).assign(theta=ds["theta"] * np.nan)
    out = nd.compute_criteria(ds, restitution=0.9, criteria="Kn_frac")
    assert set(out.data_vars) == {"Kn_frac", "g0", "flags"}
    assert np.all(np.isfinite(out["Kn_frac"].values))


def test_unknown_criterion_and_bad_restitution():
    ds = _fields(50, 0.2, 1e-2)
    with pytest.raises(nd.NeqdiagError, match="unknown criterion"):
        nd.compute_criteria(ds, restitution=0.9, criteria="I_x")
    with pytest.raises(nd.NeqdiagError, match="restitution"):
        nd.compute_criteria(ds, restitution=1.5)


def test_flag_speed_within_noise_near_the_zero_velocity_plane():
    """Sampled shear: cells next to u_x = 0 have |u_s| within noise and are flagged; the walls are not."""
    from neqdiag.synthetic import Shear

    sc = Shear((6, 10, 6), 60)
    b = nd.bin_particles(sc.sample(seed=3), sc.grid)
    f = nd.compute_criteria(b, restitution=0.9, criteria="Kn_vel")["flags"].values
    hit = (f & FLAGS["speed_within_noise"][0]) != 0
    # |u| = gamma |y| against 2 sqrt(3 theta / 60) = 0.45 sqrt(theta); gamma L_y / 2 = sqrt(theta):
    # the two middle rows (|u| = 0.1 sqrt(theta)) are within noise, the outer rows (0.9 sqrt(theta)) are not
    assert hit[:, 4:6, :].mean() > 0.7
    assert not hit[:, [0, 9], :].any()


# --- the orchestration against a straightforward reference ----------------------------------------------------

def _reference_criteria(ds, restitution, criteria):
    """compute_criteria spelled out: one gradient() per field, formula functions applied once to the whole grid."""
    from neqdiag.closures import g0_limit, radial_distribution
    from neqdiag.criteria import expand_criteria

    wanted = expand_criteria(criteria)
    periodic = tuple(bool(p) for p in ds.attrs["periodic"])
    spacing = ds.attrs["cell_size_m"]
    count, eps, d_p, theta, n = (ds[k].values for k in ("count", "eps_s", "d_p", "theta", "n"))
    bit = {k: v[0] for k, v in FLAGS.items()}
    solids, single = count > 0, (count > 0) & (count < 2)
    flags = np.zeros(count.shape, np.int32)
    flags[~solids] |= bit["empty"]
    flags[single] |= bit["single_particle"]
    flags[(count >= 2) & (theta == 0)] |= bit["zero_theta"]
    with np.errstate(all="ignore"):
        g0 = radial_distribution(eps)
        flags[solids & (eps >= g0_limit())] |= bit["eps_above_max"]
        own = {"eps_s": np.ones(count.shape, bool), "theta": count >= 2, "u": count >= 1}
        names = {"eps_s": ["eps_s"], "theta": ["theta"], "u": ["u_x", "u_y", "u_z"]}
        grads, bad, low = {}, np.zeros(count.shape, bool), np.zeros(count.shape, bool)
        for field in ("eps_s", "theta", "u"):
            comps = []
            for name in names[field]:
                g, order = nd.gradient(ds[name].values, spacing, periodic=periodic, valid=own[field])
                bad |= own[field] & np.any(order == 3, axis=0)
                low |= own[field] & np.any(order == 2, axis=0)
                comps.append(g)
            grads[field] = np.stack(comps) if field == "u" else comps[0]
        flags[bad & solids] |= bit["no_gradient_stencil"]
        flags[low & solids] |= bit["low_order_gradient"]
        speed = np.sqrt(ds["u_x"].values ** 2 + ds["u_y"].values ** 2 + ds["u_z"].values ** 2)
        D = entropy_denominator(n, theta)
        D_ok = np.where(D > 0, D, np.nan)
        t2 = np.sum((grads["theta"] / theta) ** 2, axis=0)  # |grad theta / theta|^2 (spec: divided first)
        w1, w2 = shear_invariants(grads["u"])
        gnorm = np.sqrt(np.sum(grads["u"] ** 2, axis=(0, 1)))
        out = {"g0": g0, "D": D,
               "I_s_T": entropy_thermal(d_p, eps, g0, t2, D_ok),
               "I_s_vel": entropy_velocity(d_p, eps, g0, theta, 4.0 / 3.0 * w1 + w2, D_ok),
               "I_s_e": entropy_inelastic(restitution, D_ok)}
        out["I_s"] = out["I_s_T"] + out["I_s_vel"] + out["I_s_e"]
        out["Kn_frac"] = knudsen_frac(d_p, g0, eps, np.sqrt(np.sum(grads["eps_s"] ** 2, axis=0)))
        out["Kn_gran"] = knudsen_gran_log(d_p, g0, eps, np.sqrt(t2))
        out["Kn_vel"] = np.where((speed == 0) & np.isfinite(gnorm), np.inf, knudsen_vel(d_p, g0, eps, gnorm, speed))
        flags[solids & ~(D > 0) & ~single] |= bit["nonpositive_denominator"]
        flags[solids & (speed == 0)] |= bit["zero_velocity"]
        noise = 2.0 * np.sqrt(3.0 * np.where(count >= 2, theta, np.nan) / np.where(count > 0, count, np.nan))
        flags[solids & (count >= 2) & (speed < noise)] |= bit["speed_within_noise"]
    for c in nd.CRITERIA:
        out[c] = np.where(single, np.inf, np.where(solids, out[c], np.nan))
    for c in ("I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_gran"):  # theta = 0 in a cell of several: infinite
        out[c] = np.where((count >= 2) & (theta == 0), np.inf, out[c])
    return out, flags


def _random_binned(rng, shape, periodic):
    """Cell fields as binning leaves them: NaN where empty, theta = 0 for one particle, plus oddities."""
    h = 1e-3 * rng.uniform(0.5, 2, 3)
    grid = Grid(tuple((0.0, n * s) for n, s in zip(shape, h)), shape, periodic)
    count = rng.choice([0, 0, 1, 1, 2, 3, 5, 20], size=shape).astype(float)
    empty = count == 0
    eps = np.where(empty, 0.0, rng.uniform(0.001, 0.66, shape))  # some above eps_max
    theta = np.where(empty, np.nan, np.where(count == 1, 0.0, 10.0 ** rng.uniform(-6, 1, shape)))
    theta[(count >= 2) & (rng.random(shape) < 0.03)] = 0.0  # identical velocities
    theta[(count >= 2) & (rng.random(shape) < 0.02)] = 1e7  # hot enough for D <= 0
    data = {"count": count, "eps_s": eps, "n": count / grid.cell_volume,
            "d_p": np.where(empty, np.nan, 1e-3), "theta": theta}
    for k, a in enumerate("xyz"):
        u = np.where(empty, np.nan, rng.normal(size=shape) * 0.1)
        u[rng.random(shape) < 0.05] = 0.0
        data[f"u_{a}"] = u
    if rng.random() < 0.5:  # one velocity component missing in a cell: the components' masks differ
        data["u_y"][np.unravel_index(int(rng.integers(count.size)), shape)] = np.nan
    ds = xr.Dataset({k: (("x", "y", "z"), v) for k, v in data.items()}, coords=grid.coords())
    ds.attrs.update(cell_size_m=grid.spacing.tolist(), periodic=np.array(periodic, np.int8))
    return ds


@pytest.mark.parametrize("block", [None, 7])
def test_compute_criteria_matches_reference_bit_for_bit(block, monkeypatch):
    """Shared stencils, flags by bit arithmetic and block-wise evaluation change no bit, flag, NaN or dtype."""
    from neqdiag import criteria as crit

    if block:  # several blocks even on small grids
        monkeypatch.setattr(crit, "_BLOCK", block)
    rng = np.random.default_rng(11 if block else 12)
    for shape in [(6, 5, 4), (9, 4, 1), (1, 7, 3), (2, 2, 2), (8, 1, 1)]:
        for periodic in [(True, True, True), (False, False, False), (True, False, True)]:
            ds = _random_binned(rng, shape, periodic)
            res = nd.compute_criteria(ds, restitution=0.9, criteria=list(nd.CRITERIA))
            ref, flags = _reference_criteria(ds, 0.9, list(nd.CRITERIA))
            assert list(res.data_vars) == ["g0", "D", "I_s_T", "I_s_vel", "I_s_e", "I_s", "Kn_frac", "Kn_gran",
                                           "Kn_vel", "flags"]
            assert res["flags"].dtype == np.int32 and np.array_equal(res["flags"].values, flags), (shape, periodic)
            for name, v in ref.items():
                got = res[name].values
                assert got.dtype == np.float64 and res[name].dims == ("x", "y", "z")
                nan = np.isnan(v)
                assert np.array_equal(np.isnan(got), nan), (name, shape, periodic)
                assert np.array_equal(got[~nan].view(np.uint64), v[~nan].view(np.uint64)), (name, shape, periodic)


@pytest.mark.parametrize("theta0", [1e-2, 1e-160, 1e-170, 1e-250])
def test_tiny_theta_keeps_the_criteria_of_its_relative_gradient(theta0):
    """Spec section 3: I_s_T from |grad theta / theta|^2, so theta -> 0 neither overflows nor gives NaN.
    |grad theta|^2 / theta^2 underflowed to 0 / 0 below theta ~ 1e-154: I_s_T NaN and Kn_gran 0 with no
    flag (a zero Kn_gran counts as valid). theta = theta0 (1 + 10 x) along x: |grad ln theta| =
    10 / (1 + 10 x) whatever theta0; the central difference of a linear field is exact up to rounding,
    so the values agree with the analytic ones to ~1e-12 (a few roundings of O(1) numbers)."""
    box = np.array([[0, 0.05], [0, 0.01], [0, 0.01]])
    grid = Grid.from_box(box, (5, 1, 1), (False,) * 3)
    ds = nd.bin_particles(nd.Snapshot(np.array([[1e-4, 1e-4, 1e-4]]), np.zeros((1, 3)), 1e-4, box, (False,) * 3), grid)
    x = grid.centres(0)
    theta = theta0 * (1 + 10.0 * x)
    for name, value in (("count", 20), ("n_eff", 20), ("eps_s", 0.2), ("n", 2e7), ("d_p", 1e-3)):
        ds[name].values[...] = value
    for k in "xyz":
        ds[f"u_{k}"].values[...] = 0.0
        ds[f"theta_{k}"].values[:, 0, 0] = theta
    ds["theta"].values[:, 0, 0] = theta
    out = nd.compute_criteria(ds, restitution=0.9, criteria=["I_s_T", "Kn_gran"])
    g0 = 1 / (1 - (0.2 / 0.63) ** (1 / 3))  # Gidaspow 1994, the default closure (eps_max 0.63)
    D = 2 * np.log(2e7) - 3 * np.log(2 * np.pi * theta) - 3  # 2 ln(n / (2 pi theta)^1.5) - 3, in logs: > 0 here
    gl = 10 / (1 + 10 * x)
    i_t = (5e-3 / (64 * 0.2 * g0)) ** 2 * (1 + 2.4 * 0.2 * g0) ** 2 * 2.5 * np.pi * gl**2 / D  # eq. 4.1
    kn = 1e-3 * gl / (6 * np.sqrt(2) * g0 * 0.2)  # eq. 3.9
    inner = slice(1, 4)  # central differences (the two end cells take one-sided ones)
    np.testing.assert_allclose(out["I_s_T"].values[inner, 0, 0], i_t[inner], rtol=1e-12)
    np.testing.assert_allclose(out["Kn_gran"].values[inner, 0, 0], kn[inner], rtol=1e-12)
    assert not np.any(out["flags"].values)


def test_theta_zero_in_a_cell_of_several_gives_infinite_criteria_of_theta():
    """A cell whose particles all move with one velocity (theta = 0, flagged zero_theta): the criteria
    that involve theta are +inf, as for one particle (seed: theta = 0 -> infinite), so the cell is
    capped, not valid (I_s_e's limit 2 * 1.45 (1 - e^2)^2 / inf = 0 would call it valid); Kn_frac and
    Kn_vel, which do not involve theta, keep their values."""
    rng = np.random.default_rng(5)
    pos = np.column_stack([rng.random(400), rng.random(400), rng.random(400)])
    vel = rng.normal(size=(400, 3)) * 0.1
    grid = Grid(((0, 1),) * 3, (4, 1, 1))
    still = pos[:, 0] < 0.25  # the first cell moves as one
    vel[still] = [0.1, 0.2, 0.3]
    ds = nd.bin_particles(nd.Snapshot(positions=pos, velocities=vel, diameters=0.02, box=((0, 1),) * 3), grid)
    res = nd.compute_criteria(ds, restitution=0.9, criteria=list(nd.CRITERIA))
    assert res["flags"].values[0, 0, 0] & nd.FLAGS["zero_theta"][0]
    for c in ("I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_gran"):
        assert res[c].values[0, 0, 0] == np.inf, c
        assert np.all(np.isfinite(res[c].values[1:])), c
    for c in ("Kn_frac", "Kn_vel"):
        assert np.isfinite(res[c].values[0, 0, 0]) and res[c].values[0, 0, 0] > 0, c
    st = nd.CriterionStats()
    st.add(res["I_s_e"].values, ds["count"].values > 0)
    assert st.counts["capped"] >= 1 and st.counts["valid"] <= 3


@pytest.mark.parametrize("criteria", [None, "Kn_frac", "I_s_T"])
def test_two_cells_along_a_periodic_axis_warn(criteria):
    """Two cells on a periodic axis: each cell's two neighbours are the other cell, a central difference
    is 0 whatever the fields (as along a one-cell axis), which is said; not for I_s_e alone (no
    gradient), non-periodic or one-cell periodic axes."""
    import warnings

    rng = np.random.default_rng(3)
    ds = _random_binned(rng, (4, 3, 2), (False, True, True))
    with pytest.warns(UserWarning, match="2 cells along the periodic axis z: .* every gradient along z is 0"):
        res = nd.compute_criteria(ds, restitution=0.9, criteria=criteria)
    wanted = nd.criteria.expand_criteria(criteria)
    if "I_s_T" in wanted:  # the derivative along z is zero: |grad theta| comes from x and y only
        one = ds.isel(z=[0]).assign_attrs(ds.attrs)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            ref = nd.compute_criteria(one, restitution=0.9, criteria="I_s_T")
        np.testing.assert_array_equal(res["I_s_T"].values[:, :, :1], ref["I_s_T"].values)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nd.compute_criteria(ds, restitution=0.9, criteria="I_s_e")
        for shape, periodic in (((4, 3, 2), (True, True, False)), ((4, 3, 1), (True, True, True))):
            nd.compute_criteria(_random_binned(rng, shape, periodic), restitution=0.9)


@pytest.mark.parametrize("method", ["volume", "gaussian"])
def test_shared_mappings_call_single_only_a_cell_of_one_contributor(method):
    """With a shared mapping ``count`` sums fractions of particles: a cell may hold slivers of several
    particles (count < 2, theta > 0, a weighted variance of their velocities). The seed's N = 1 rule
    (theta = 0, criteria infinite) is for one contributor only: such cells get computed criteria and no
    ``single_particle`` flag; a cell reached by a single particle is still flagged and infinite."""
    rng = np.random.default_rng(20)
    L = 0.012
    pos = rng.random((96, 3)) * L  # a dilute gas, about 1.5 particles per cell
    snap = nd.Snapshot(pos, rng.normal(0, 0.1, (96, 3)), 4e-4, [[0, L]] * 3, (True, True, True))
    fields = nd.bin_particles(snap, Grid.from_box(snap.box, (4, 4, 4), snap.periodic), method=method)
    out = nd.compute_criteria(fields, restitution=0.9)
    count, n_eff, theta = (fields[k].values for k in ("count", "n_eff", "theta"))
    flags, i_s = out["flags"].values, out["I_s"].values
    slivers = (count > 0) & (count < 2) & (n_eff > 1)
    assert slivers.sum() >= 5 and np.all(theta[slivers] > 0)
    assert not np.any(_has(flags[n_eff > 1], "single_particle"))
    assert not np.any(np.isposinf(i_s[slivers]))
    why = _has(flags[slivers], "nonpositive_denominator") | _has(flags[slivers], "no_gradient_stencil")
    assert np.all(np.isfinite(i_s[slivers]) | why)  # finite, or NaN with the flag that says why
    alone = (count > 0) & (n_eff == 1)  # one contributor: exactly 1 (w^2 / w^2)
    assert np.all(_has(flags[alone], "single_particle")) and np.all(np.isposinf(i_s[alone]))
    assert np.all(theta[alone] == 0)


def test_a_cell_at_eps_max_within_rounding_is_flagged():
    """42 spheres of 1 mm in a cube sized so that eps_s = 0.63 = eps_max exactly in real numbers: the sum
    of their volumes rounds to 0.6299999999999989 (1.1e-15 below), where eq. 3.7 would give g0 ~ 1e15
    and Knudsen numbers ~ 1e-17 counted valid. Within rounding of the limit the cell is flagged and its
    g0 undefined, as at the limit itself; a cell clearly below it (1e-9 relative) keeps its finite g0."""
    d, n = 1e-3, 42
    rng = np.random.default_rng(42)
    for target, dense in ((0.63, True), (0.63 * (1 - 1e-9), False)):
        h = (n * np.pi * d**3 / 6 / target) ** (1 / 3)
        snap = nd.Snapshot(rng.random((n, 3)) * h, rng.normal(0, 0.1, (n, 3)), d, [[0, h]] * 3, (True,) * 3)
        fields = nd.bin_particles(snap, Grid.from_box(snap.box, (1, 1, 1), snap.periodic))
        out = nd.compute_criteria(fields, restitution=0.9)
        eps, g0 = float(fields["eps_s"].values.ravel()[0]), float(out["g0"].values.ravel()[0])
        assert abs(eps - target) < 1e-14
        assert _has(out["flags"].values.ravel()[0], "eps_above_max") == dense
        assert np.isnan(g0) == dense and (dense or 1e8 < g0 < 1e10)  # 3 / 1e-9 below the limit
        assert np.isnan(out["Kn_gran"].values.ravel()[0]) == dense


def test_fields_of_several_frames_are_refused_with_the_way_to_pick_one():
    """analyze() returns fields with a frame dimension: a bare ValueError of the gradients before."""
    from neqdiag.synthetic import Uniform

    one = Uniform((3, 3, 3), 10).fields()
    several = xr.concat([one, one], dim="frame")
    with pytest.raises(nd.NeqdiagError, match=r"these fields also have frame \(2\): select one, e\.g\. "
                                              r"ds\.isel\(frame=0\)"):
        nd.compute_criteria(several, restitution=0.9)
    nd.compute_criteria(several.isel(frame=0), restitution=0.9)
