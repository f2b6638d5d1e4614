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
