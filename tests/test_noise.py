"""Noise floor (neqdiag.noise) against the measured scatter of equilibrium samples.

Tolerances: a criterion's pure-noise value is a weighted chi-square with
3-9 degrees of freedom, relative sd ~0.6-0.8 per cell; neighbouring cells
share particles through the stencils (effective sample ~ cells / 7). With
2 draws of 8^3 cells that is ~150 independent values: the mean's relative
standard error is ~6 %, and the leading-order (1/N) formulas are biased by
O(1/N) = 2.5 % at N = 40, so means must agree within 20 %. The fraction of
cells above the 95 % level is binomial with ~150 effective trials:
sd = sqrt(0.05 * 0.95 / 150) = 0.018; the band 0.05 +- 0.045 is 2.5 sd.
"""

import os

import numpy as np
import pytest

import neqdiag as nd
from neqdiag.grid import Grid
from neqdiag.io import iter_frames
from neqdiag.noise import _quantile, calibrate, noise_floor
from neqdiag.pipeline import analyze_frames
from neqdiag.synthetic import Uniform

HCS = os.path.join(os.path.dirname(__file__), "..", "data", "hcs", "dump.hcs.liggghts.gz")
GRADIENT = ("I_s_T", "I_s_vel", "Kn_frac", "Kn_gran", "Kn_vel")


def test_quantile_of_equal_components_is_the_chi_square_quantile():
    """Three equal variances s: the moment-matched quantile is s * chi2_3 quantile (exact)."""
    from scipy.stats import chi2

    s = 0.7
    q = _quantile(np.array(3 * s), np.array(2 * 3 * s**2), 0.95)
    # the quantile is interpolated from a table accurate to 1e-7 (noise._chi2_table)
    assert float(q) == pytest.approx(s * chi2.ppf(0.95, 3), rel=1e-7)


def test_centre_needs_no_correlation_factor():
    """Resampling calibration of the centre mapping gives kappa = 1 (cells independent).

    8^3 cells x 4 draws: the mean squared gradient has a relative standard error of ~5 %;
    |kappa - 1| < 0.15 is 3 standard errors.
    """
    kappa = calibrate("centre", (3e-3, 3e-3, 3e-3), (True, True, True), d_p=1e-3)
    for k, v in kappa.items():
        assert abs(v - 1) < 0.15, (k, v)


@pytest.mark.parametrize("method", ["centre", "volume", "gaussian"])
def test_floor_matches_equilibrium_scatter(method):
    """Uniform equilibrium: mean I_s parts and rms Knudsen numbers equal the floor; ~5 % exceed the 95 % level."""
    sc = Uniform((8, 8, 8), 40, drift=(0.05, 0.0, 0.0))
    meas = {k: [] for k in GRADIENT}
    mean = {k: [] for k in GRADIENT}
    above = {k: [] for k in GRADIENT}
    for seed in range(2):
        b = nd.bin_particles(sc.sample(seed=seed), sc.grid, method=method)
        m = nd.compute_criteria(b, restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")
        f = noise_floor(b, m["g0"].values)
        q = noise_floor(b, m["g0"].values, quantile=0.95)
        ok = b["count"].values >= 2
        for k in GRADIENT:
            meas[k].append(m[k].values[ok])
            mean[k].append(f[k][ok])
            above[k].append(m[k].values[ok] > q[k][ok])
    for k in GRADIENT:
        r, p = np.concatenate(meas[k]), np.concatenate(mean[k])
        ratio = r.mean() / p.mean() if k.startswith("I_s") else np.sqrt(np.mean(r**2) / np.mean(p**2))
        assert abs(ratio - 1) < 0.2, (k, ratio)
        assert abs(np.mean(np.concatenate(above[k])) - 0.05) < 0.045, k


def _hcs_ratio(frames, n):
    meas, floor = [], []
    for s in frames:
        g = Grid.from_box(s.box, (n, n, n), s.periodic)
        b = nd.bin_particles(s, g)
        m = nd.compute_criteria(b, restitution=0.9, criteria="I_s")
        f = noise_floor(b, m["g0"].values)
        ok = b["count"].values >= 2
        meas.append(((m["I_s_T"] + m["I_s_vel"]) / m["I_s_e"]).values[ok])
        floor.append(((f["I_s_T"] + f["I_s_vel"]) / m["I_s_e"]).values[ok])
    return np.concatenate(meas), np.concatenate(floor)


def test_floor_reproduces_real_liggghts_homogeneous_cooling():
    """Real LIGGGHTS HCS (4000 spheres, eps_s = 0.15, e = 0.9), first 3 frames (before clustering).

    The true gradients vanish, so (I_s_T + I_s_vel) / I_s_e is noise: its mean over cells must
    equal the floor's. Measured (centre binning, cells pooled over 3 frames): 4^3 cells (62 per
    cell) median 0.016, mean 0.019 vs floor 0.017; 5^3 (32): 0.048, 0.057 vs 0.056; 6^3 (18.5):
    0.125, 0.171 vs 0.162; 7^3 (11.7): 0.28, 0.43 vs 0.43. 3 x 64 cells (4^3) give a ~12 %
    standard error of the mean (chi-square-like values with ~6 degrees of freedom, neighbours
    correlated); 25 % is 2 standard errors. From 62 to 11.7 per cell the ratio grows 24x
    (1/N alone: 5x; the rest is the smaller cell size h, as the floor scales like 1/(N h^2)).
    """
    frames = list(iter_frames([HCS], units="si"))[:3]
    for n in (4, 7):
        meas, floor = _hcs_ratio(frames, n)
        assert abs(meas.mean() / floor.mean() - 1) < 0.25, (n, meas.mean(), floor.mean())
    # the noise grows as the cells shrink, like 1/(N h^2) ~ h^-5: (7/4)^5 = 16x (measured 24x)
    assert _hcs_ratio(frames[:1], 7)[0].mean() > 10 * _hcs_ratio(frames[:1], 4)[0].mean()


def test_floor_flag_and_summary():
    """Pure noise: most cells are flagged below_noise_floor and the summary reports the fraction."""
    sc = Uniform((6, 6, 6), 30, drift=(0.1, 0.0, 0.0))
    ds, summary = analyze_frames([sc.sample(seed=0)], cells=(6, 6, 6), restitution=0.9, bootstrap=0)
    bit = nd.FLAGS["below_noise_floor"][0]
    names = list(nd.FLAGS)
    assert bit == 512 and names.index("below_noise_floor") == names.index("theta_unresolved") + 1  # after 256
    nf = summary["noise_floor"]
    flagged = np.count_nonzero(ds["flags"].values & bit)
    assert nf["flagged_cells"] == flagged and nf["flagged_fraction"] == pytest.approx(flagged / 216)
    # each gradient criterion exceeds its 95 % level in ~5 % of pure-noise cells
    for c in ("I_s", "Kn_frac", "Kn_gran", "Kn_vel"):
        frac = summary["criteria"][c]["noise_floor"]["below_floor_fraction"]
        assert 0.85 < frac <= 1.0, (c, frac)
        assert f"{c}_floor" in ds
    assert nf["flagged_fraction"] > 0.99  # any of four criteria not above its floor


def test_real_hard_spheres_lie_between_the_poisson_and_hard_sphere_floors():
    """HCS frame 0 (random non-overlapping insertion): Kn_frac rms below the Poisson floor, above S(0).

    Measured 0.63-0.75 of the Poisson rms for 4-8 cells per axis; the large-cell hard-sphere
    limit sqrt(S(0)) = 0.56 at eps_s = 0.15 is a lower bound (finite cells fluctuate more).
    With 64-512 cells the rms estimates carry 5-10 % sampling error, well inside the bracket.
    """
    s = next(iter_frames([HCS], units="si"))
    for n in (4, 6):
        g = Grid.from_box(s.box, (n, n, n), s.periodic)
        b = nd.bin_particles(s, g)
        m = nd.compute_criteria(b, restitution=0.9, criteria="Kn_frac")
        rms = np.sqrt(np.mean(m["Kn_frac"].values ** 2))
        poisson = np.sqrt(np.mean(noise_floor(b, m["g0"].values)["Kn_frac"] ** 2))
        hard = np.sqrt(np.mean(noise_floor(b, m["g0"].values, positions="hard_sphere")["Kn_frac"] ** 2))
        assert hard < rms < poisson, (n, hard, rms, poisson)


def test_mass_weighted_floor_uses_the_effective_count():
    """Mass-weighted averages of unequal masses are noisier: the floor follows n_eff, not N.

    Log-normal masses (sigma = 1) give n_eff / N = exp(-1) = 0.37: a floor built on N would be
    2.7 times too low. Tolerance as in test_floor_matches_equilibrium_scatter (20 %).
    """
    sc = Uniform((8, 8, 8), 60, drift=(0.05, 0.0, 0.0))
    s = sc.sample(seed=5)
    s.masses = np.random.default_rng(6).lognormal(0.0, 1.0, s.n_particles)
    b = nd.bin_particles(s, sc.grid, weighting="mass")
    m = nd.compute_criteria(b, restitution=0.9, criteria="I_s_vel")
    ok = b["count"].values >= 2
    floor = noise_floor(b, m["g0"].values)["I_s_vel"][ok]
    ratio = m["I_s_vel"].values[ok].mean() / floor.mean()
    assert abs(ratio - 1) < 0.2, ratio
    assert np.mean(b["n_eff"].values[ok] / b["count"].values[ok]) < 0.5


def test_floor_of_a_multi_frame_dataset_equals_the_per_frame_floors():
    """Dims (frame, x, y, z): the stencils run along x, y, z only, frame by frame."""
    sc = Uniform((6, 5, 4), 20)
    snaps = [sc.sample(seed=k) for k in range(2)]
    ds, _ = analyze_frames(snaps, cells=(6, 5, 4), restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")
    both = noise_floor(ds, ds["g0"].values)
    for k in range(2):
        one = ds.isel(frame=k)
        single = noise_floor(one, one["g0"].values)
        for c in GRADIENT:
            np.testing.assert_allclose(both[c][k], single[c], rtol=1e-12)


def test_structure_factor_is_the_carnahan_starling_compressibility():
    """S(0) = 1 / d(eps Z)/d eps with Z the Carnahan-Starling compressibility factor (numerical derivative)."""
    from neqdiag.noise import structure_factor

    def z(e):
        return (1 + e + e * e - e**3) / (1 - e) ** 3

    for e in (0.05, 0.2, 0.4, 0.55):
        h = 1e-6
        slope = ((e + h) * z(e + h) - (e - h) * z(e - h)) / (2 * h)  # O(h^2) ~ 1e-12 error
        assert float(structure_factor(e)) == pytest.approx(1 / slope, rel=1e-8)


def test_fast_chi2_quantile_matches_scipy():
    """The interpolated chi-square quantile equals scipy's to 1e-7 over nu in [0.1, 1e7]."""
    from scipy import stats

    from neqdiag.noise import chi2_ppf_fast

    nu = np.logspace(-1, 7, 5001)
    for q in (0.9, 0.95, 0.99):
        np.testing.assert_allclose(chi2_ppf_fast(q, nu), stats.chi2.ppf(q, nu), rtol=1e-7)


# --- the fast paths of neqdiag.noise against the straightforward forms they replace ---------------
# Every fast path performs, cell by cell, the same floating-point operations in the same order as
# the forms below (the stencil weights add exact zeros, the table lookup is np.interp's own formula,
# the shear variance adds einsum's non-zero terms in einsum's order), so results must be identical
# to the bit, NaN for NaN; only the shear variance is compared with a tolerance (einsum's internal
# summation order is numpy's to change: 21 non-negative terms, at most 21 roundings of 1.1e-16).


def _ref_shifted(f, valid, axis, k, periodic):
    n = f.shape[axis]
    idx = np.arange(n) + k
    inside = np.ones(n, bool) if periodic else (idx >= 0) & (idx < n)
    idx = idx % n if periodic else np.clip(idx, 0, n - 1)
    shape = [1] * f.ndim
    shape[axis] = n
    return np.take(f, idx, axis=axis), np.take(valid, idx, axis=axis) & inside.reshape(shape)


def _ref_stencil_variance(var, valid, axis, h, periodic):
    """The variance of gradients.py's finite difference, case by case with np.select."""
    if var.shape[axis] == 1:
        return np.zeros(var.shape)
    s = np.where(valid, var, 0.0)
    sm1, vm1 = _ref_shifted(s, valid, axis, -1, periodic)
    sp1, vp1 = _ref_shifted(s, valid, axis, +1, periodic)
    sm2, vm2 = _ref_shifted(s, valid, axis, -2, periodic)
    sp2, vp2 = _ref_shifted(s, valid, axis, +2, periodic)
    cases = [0.25 * (sp1 + sm1), 2.25 * s + 4.0 * sp1 + 0.25 * sp2, 2.25 * s + 4.0 * sm1 + 0.25 * sm2,
             sp1 + s, sm1 + s]
    conds = [valid & vm1 & vp1, valid & vp1 & vp2, valid & vm1 & vm2, valid & vp1, valid & vm1]
    return np.select(conds, cases, np.nan) / h**2


def _ref_quantile(mean, var, q):
    from neqdiag.noise import _chi2_table

    lognu, table = _chi2_table(q)
    with np.errstate(divide="ignore", invalid="ignore"):
        nu = np.where(var > 0, 2.0 * mean**2 / np.where(var > 0, var, 1.0), np.inf)
        scale = np.where(mean > 0, mean / nu, 0.0)
        arg = np.clip(np.where(np.isfinite(nu) & (nu > 0), nu, 1.0), 0.1, 1e7)
        out = scale * (np.exp(np.interp(np.log(arg), lognu, table)) * arg)
    return np.where(np.isfinite(nu), out, mean)


def _ref_one_particle(var_u, ok_u, Nv, periodic, off):
    """var(u_i) of one-particle cells: theta_i of the face neighbours of two or more, else of the grid."""
    one, many = ok_u & (Nv <= 1), ok_u & (Nv > 1)
    true = np.where(many, var_u * Nv, 0.0)
    total, n = np.zeros(var_u.shape), np.zeros(var_u.shape)
    for j in range(3):
        if var_u.shape[off + j] == 1:
            continue
        for k in (-1, 1):
            t, valid = _ref_shifted(true, many, off + j, k, periodic[j])
            total += np.where(valid, t, 0.0)
            n += valid
    grid = tuple(range(off, off + 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.nan_to_num(true.sum(axis=grid, keepdims=True) / many.sum(axis=grid, keepdims=True))
        return np.where(one, np.where(n > 0, total / np.maximum(n, 1), mean) / Nv, var_u)


def _ref_noise_floor(ds, g0, quantile, restitution, kappa, positions="poisson"):
    """noise_floor as first written: whole arrays, np.select stencils, np.interp, einsum."""
    from neqdiag.criteria import (entropy_denominator, entropy_inelastic, entropy_thermal, entropy_velocity,
                                  knudsen_frac, knudsen_gran, knudsen_vel)
    from neqdiag.noise import _A_SHEAR, structure_factor

    h = np.asarray(ds.attrs["cell_size_m"], dtype=float)
    periodic = [bool(p) for p in np.atleast_1d(ds.attrs["periodic"])]
    N, theta, eps = ds["count"].values, ds["theta"].values, ds["eps_s"].values
    mass = ds.attrs.get("weighting") == "mass" and "n_eff" in ds
    Nv = ds["n_eff"].values if mass and ds.attrs.get("binning_method") in ("centre", "exact") else N
    with np.errstate(divide="ignore", invalid="ignore"):
        nm1 = np.where(Nv > 1, Nv - 1.0, np.nan)
        var_lnt = 2.0 / (3.0 * nm1)
        true_factor = 1.0 if ds.attrs.get("theta_estimator") == "unbiased" else Nv / nm1
        var_eps = np.where(N > 0, eps**2 / np.where(N > 0, N, 1.0), 0.0)
        if positions == "hard_sphere":
            var_eps = var_eps * structure_factor(eps)
    off = N.ndim - 3
    sv = _ref_stencil_variance
    v_t = np.stack([kappa["theta"] * sv(np.nan_to_num(var_lnt * theta**2), N >= 2, off + j, h[j], periodic[j])
                    for j in range(3)])
    with np.errstate(divide="ignore", invalid="ignore"):
        v_t = v_t / theta**2
    v_u = np.zeros((3, 3) + N.shape)
    for i, a in enumerate("xyz"):
        with np.errstate(divide="ignore", invalid="ignore"):
            var_u = np.nan_to_num(ds[f"theta_{a}"].values * true_factor / Nv)
        var_u = _ref_one_particle(var_u, N >= 1, Nv, periodic, off)
        for j in range(3):
            v_u[i, j] = kappa["u"] * sv(var_u, N >= 1, off + j, h[j], periodic[j])
    v_e = np.stack([kappa["eps_s"] * sv(var_eps, np.ones(N.shape, bool), off + j, h[j], periodic[j])
                    for j in range(3)])
    v9 = v_u.reshape((9,) + N.shape)
    d_p, g0 = ds["d_p"].values, np.asarray(g0, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        D = entropy_denominator(ds["n"].values, theta)
        D = np.where(D > 0, D, np.nan)
        mT, varT = np.sum(v_t, axis=0), 2.0 * np.sum(v_t**2, axis=0)
        mW = sum(np.diag(_A_SHEAR)[k] * v9[k] for k in range(9))  # A is diagonal in the mean: 9 terms
        varW = 2.0 * np.einsum("k...,kl,l...->...", v9, _A_SHEAR**2, v9)
        mE, varE = np.sum(v_e, axis=0), 2.0 * np.sum(v_e**2, axis=0)
        mF, varF = np.sum(v9, axis=0), 2.0 * np.sum(v9**2, axis=0)
        pick = (lambda m, v: m) if quantile is None else (lambda m, v: _ref_quantile(m, v, quantile))
        cT = entropy_thermal(d_p, eps, g0, 1.0, D)
        cW = entropy_velocity(d_p, eps, g0, theta, 1.0, D)
        speed = np.sqrt(sum(ds[f"u_{a}"].values ** 2 for a in "xyz"))
        return {
            "I_s_T": cT * pick(mT, varT),
            "I_s_vel": cW * pick(mW, varW),
            "Kn_frac": knudsen_frac(d_p, g0, eps, np.sqrt(pick(mE, varE))),
            "Kn_gran": knudsen_gran(d_p, g0, eps, theta * np.sqrt(pick(mT, varT)), theta),
            "Kn_vel": knudsen_vel(d_p, g0, eps, np.sqrt(pick(mF, varF)), speed),
            "I_s": entropy_inelastic(restitution, D) + pick(cT * mT + cW * mW, cT**2 * varT + cW**2 * varW),
        }


def _random_masks(rng, shape):
    yield np.ones(shape, bool)
    yield np.zeros(shape, bool)
    for p in (0.97, 0.85, 0.5, 0.15):
        yield rng.random(shape) < p


@pytest.mark.parametrize("shape", [(9, 7, 6), (5, 1, 4), (2, 3, 4), (1, 1, 8), (2, 4, 5, 3)])
def test_stencil_variance_is_the_straightforward_form(shape):
    """Per-mask plans give np.select's values to the bit: every mask density, periodic or not, 1-2 cell axes."""
    from neqdiag.noise import _stencil_variance

    rng = np.random.default_rng(sum(shape))
    var = rng.random(shape) * 10.0 ** rng.integers(-6, 6, shape)
    var[rng.random(shape) < 0.1] = 0.0
    for valid in _random_masks(rng, shape):
        for axis in range(len(shape) - 3, len(shape)):
            for periodic in (False, True):
                fast = _stencil_variance(var, valid, axis, 0.3, periodic)
                np.testing.assert_array_equal(fast, _ref_stencil_variance(var, valid, axis, 0.3, periodic))


def test_stencil_variance_propagates_infinities_like_the_straightforward_form():
    """A huge (inf) variance reaches exactly the cells whose stencil reads it; invalid cells read 0."""
    from neqdiag.noise import _stencil_variance

    rng = np.random.default_rng(3)
    var = rng.random((8, 6, 5))
    var[2, 3, 1] = np.inf
    for valid in _random_masks(rng, var.shape):
        for axis, periodic in ((0, False), (1, True), (2, False)):
            np.testing.assert_array_equal(_stencil_variance(var, valid, axis, 1.0, periodic),
                                          _ref_stencil_variance(var, valid, axis, 1.0, periodic))


def test_table_lookup_is_np_interp():
    """Index arithmetic on the uniform log-nu table returns np.interp's value, also at and next to nodes."""
    from neqdiag.noise import _chi2_table, chi2_ppf_fast

    lognu, table = _chi2_table(0.95)
    rng = np.random.default_rng(0)
    nodes = np.exp(lognu[rng.integers(0, len(lognu), 2000)])
    nu = np.concatenate([
        np.logspace(-3, 9, 20001), rng.uniform(0.05, 2e7, 5000), nodes, np.nextafter(nodes, 0), np.nextafter(nodes, 1e9),
        [0.0, -1.0, 0.1, 1e7, np.nextafter(0.1, 1), np.nextafter(1e7, 0), np.inf, 1.0, 0.5, 3.0, np.nan]])
    arg = np.clip(nu, 0.1, 1e7)
    expected = np.exp(np.interp(np.log(arg), lognu, table)) * arg
    np.testing.assert_array_equal(chi2_ppf_fast(0.95, nu), expected)
    assert chi2_ppf_fast(0.95, 3.0) == expected[-2] and np.ndim(chi2_ppf_fast(0.95, 3.0)) == 0
    # in log nu itself: exactly at every node, one ulp either side, the ends, NaN
    from neqdiag.noise import _chi2_interp, _interp_uniform

    xp, fp, slopes, inv_step = _chi2_interp(0.95)
    x = np.concatenate([xp, np.nextafter(xp[1:], -np.inf), np.nextafter(xp[:-1], np.inf),
                        rng.uniform(xp[0], xp[-1], 5000), [np.nan]])
    np.testing.assert_array_equal(_interp_uniform(x, xp, fp, slopes, inv_step), np.interp(x, xp, fp))


def test_quantile_is_the_guarded_form():
    """The unguarded fast path plus the reference on special cells equals the fully guarded form to the bit."""
    rng = np.random.default_rng(1)
    mean = rng.random(4000) * 10.0 ** rng.integers(-8, 4, 4000)
    var = 2 * mean**2 / rng.uniform(0.3, 50.0, 4000)
    mean[:40], var[40:80], var[80:90], mean[90:100] = np.nan, 0.0, np.nan, 0.0
    mean[100:110], var[110:120], mean[120:130], var[130:140] = 1e-200, 1e-300, np.inf, np.inf
    mean[140:150], var[150:160] = -1.0, -1.0
    np.testing.assert_array_equal(_quantile(mean, var, 0.95), _ref_quantile(mean, var, 0.95))
    np.testing.assert_array_equal(_quantile(mean.reshape(40, 100), var.reshape(40, 100), 0.9),
                                  _ref_quantile(mean, var, 0.9).reshape(40, 100))


def test_shear_variance_is_the_einsum():
    """2 v^T (A o A) v from its 21 non-zero terms equals the 81-term einsum (rtol: 21 roundings, see above)."""
    from neqdiag.noise import _A_SHEAR, _shear_variance

    rng = np.random.default_rng(2)
    v = rng.random((9, 500)) * 10.0 ** rng.integers(-5, 5, (9, 500))
    v[:, :10] = 0.0
    v[3, 10:20] = np.nan
    v[4, 20:30] = np.inf  # einsum's 0 * inf terms make these NaN
    with np.errstate(invalid="ignore"):
        ref = 2.0 * np.einsum("k...,kl,l...->...", v, _A_SHEAR**2, v)
        np.testing.assert_allclose(_shear_variance(v), ref, rtol=21 * 1.2e-16, atol=0)


def _frames_with_sparse_cells():
    """Real LIGGGHTS HCS frames on grids from 62 to 2 particles per cell, and a non-periodic scene with holes."""
    frames = list(iter_frames([HCS], units="si"))[:2]
    for n in (4, 12):
        for s in frames:
            yield s, Grid.from_box(s.box, (n, n, n), s.periodic)
    sc = Uniform((9, 7, 1), 3, drift=(0.05, 0.0, 0.0))
    s = sc.sample(seed=4)
    box = np.asarray(s.box, float)
    yield s, Grid(tuple(map(tuple, box)), (9, 7, 1), (False, False, False))


@pytest.mark.parametrize("quantile", [None, 0.95])
def test_floor_is_the_straightforward_floor_on_real_data(quantile):
    """noise_floor and floor_fields equal the whole-array form to the bit; the below masks are identical."""
    from neqdiag.noise import floor_fields

    kappa = {"theta": 1.0, "u": 1.0, "eps_s": 1.0}
    for s, grid in _frames_with_sparse_cells():
        b = nd.bin_particles(s, grid)
        m = nd.compute_criteria(b, restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")
        ref = _ref_noise_floor(b, m["g0"].values, quantile, 0.9, kappa)
        got = noise_floor(b, m["g0"].values, quantile=quantile, restitution=0.9, kappa=kappa)
        assert list(got) == ["I_s_T", "I_s_vel", "Kn_frac", "Kn_gran", "Kn_vel", "I_s"]
        for c in got:
            np.testing.assert_array_equal(got[c], ref[c], err_msg=c)
        if quantile is None:
            continue
        wanted = ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"]
        variables, below = floor_fields(b, m, wanted, restitution=0.9, quantile=quantile, kappa=kappa)
        count = b["count"].values
        for c in wanted:
            v = m[c].values
            with np.errstate(invalid="ignore"):
                mask = (count >= 2) & np.isfinite(v) & np.isfinite(ref[c]) & (v <= ref[c])
            np.testing.assert_array_equal(below[c], mask, err_msg=c)
            np.testing.assert_array_equal(variables[f"{c}_floor"][1], np.where(count >= 2, ref[c], np.nan))


def test_floor_of_calibrated_mappings_and_hard_spheres_is_the_straightforward_floor():
    """kappa != 1 (gaussian mapping), mass weights (n_eff) and hard-sphere counts: identical to the bit."""
    sc = Uniform((6, 5, 4), 6, drift=(0.05, 0.0, 0.0))
    s = sc.sample(seed=7)
    s.masses = np.random.default_rng(8).lognormal(0.0, 0.5, s.n_particles)
    for method, weighting in (("gaussian", "number"), ("centre", "mass")):
        b = nd.bin_particles(s, sc.grid, method=method, weighting=weighting)
        m = nd.compute_criteria(b, restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")
        kappa = nd.noise.method_kappa(b)
        for positions in ("poisson", "hard_sphere"):
            ref = _ref_noise_floor(b, m["g0"].values, 0.95, 0.9, kappa, positions)
            got = noise_floor(b, m["g0"].values, quantile=0.95, restitution=0.9, positions=positions)
            for c in got:
                np.testing.assert_array_equal(got[c], ref[c], err_msg=(method, weighting, positions, c))


def test_floor_of_a_frame_stack_is_the_straightforward_floor():
    """Dims (frame, x, y, z), a non-periodic grid with empty cells: identical to the bit."""
    sc = Uniform((7, 5, 4), 2)
    snaps = [sc.sample(seed=k) for k in range(2)]
    ds, _ = analyze_frames(snaps, cells=(7, 5, 4), restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")
    assert ds["count"].ndim == 4 and np.any(ds["count"].values < 2)
    kappa = {"theta": 1.0, "u": 1.0, "eps_s": 1.0}
    ref = _ref_noise_floor(ds, ds["g0"].values, 0.95, 0.9, kappa)
    got = noise_floor(ds, ds["g0"].values, quantile=0.95, restitution=0.9, kappa=kappa)
    for c in got:
        np.testing.assert_array_equal(got[c], ref[c], err_msg=c)


def test_a_one_particle_neighbour_carries_its_velocity_noise():
    """Equilibrium with planes of 40 and of 1 particle per cell (alternating in x, periodic): the velocity
    gradient of a 40-particle cell differences two single velocities, each scattered by theta itself. The
    floor took their variance as 0 (theta = 0 in a one-particle cell), and 96 % (I_s_vel) and 98 %
    (Kn_vel) of the cells exceeded their 95 % level; now ~5 %. Trials: 2 draws x 256 cells, sharing
    neighbours in threes along x (~170 independent): sd 0.017, the module's band 0.05 +- 0.045 (2.6 sd)."""
    from neqdiag.snapshot import Snapshot

    h, n, theta = 4e-3, 8, 0.01
    above = {"I_s_vel": [], "Kn_vel": []}
    for seed in range(2):
        rng = np.random.default_rng(seed)
        per = np.where(np.arange(n) % 2 == 0, 40, 1)[:, None, None] * np.ones((n, n, n), int)
        corner = np.repeat(np.indices((n, n, n)).reshape(3, -1).T, per.reshape(-1), axis=0)
        pos = (corner + rng.uniform(0.05, 0.95, corner.shape)) * h
        vel = np.array([0.3, -0.2, 0.1]) + rng.normal(0.0, np.sqrt(theta), pos.shape)
        s = Snapshot(positions=pos, velocities=vel, diameters=np.full(len(pos), 5e-4),
                     box=np.array([[0.0, n * h]] * 3), periodic=(True, True, True))
        b = nd.bin_particles(s, Grid.from_box(s.box, (n, n, n), s.periodic))
        m = nd.compute_criteria(b, restitution=0.9, criteria="I_s,Kn_vel")
        q = noise_floor(b, m["g0"].values, quantile=0.95)
        full = b["count"].values == 40
        for k in above:
            above[k].append(m[k].values[full] > q[k][full])
    for k, a in above.items():
        assert abs(np.mean(np.concatenate(a)) - 0.05) < 0.045, (k, np.mean(np.concatenate(a)))
