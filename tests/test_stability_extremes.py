"""Stability on extremes through the whole pipeline: float32 vs float64 input, the cancellation case,
the entropy denominator crossing zero on real particles, and no RuntimeWarning from the noise floor,
bootstrap and structure code on extreme particle sets (pytest turns RuntimeWarning into an error)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import neqdiag as nd
from neqdiag.flags import FLAGS
from neqdiag.grid import Grid
from neqdiag.io.lammps import write_lammps_dump
from neqdiag.pipeline import analyze, analyze_frame, analyze_frames
from neqdiag.synthetic import ThetaGradient

UNRESOLVED = FLAGS["theta_unresolved"][0]
NONPOS_D = FLAGS["nonpositive_denominator"][0]


def _pair(drift_ratio, seed=0):
    """The same particles with float64 and float32 velocities: theta-gradient scene plus a mean flow along y.

    Positions are made float32-exact, so both inputs bin identically and only the velocity
    rounding differs.
    """
    scene = ThetaGradient(cells=(8, 2, 2), per_cell=2000, theta=1e-2, ratio=np.e**2)
    s = scene.sample(seed=seed)
    pos = s.positions.astype(np.float32).astype(np.float64)
    vel = s.velocities.copy()
    vel[:, 1] += drift_ratio * np.sqrt(1e-2)  # U = ratio x sigma of the coldest cell
    kw = dict(positions=pos, diameters=s.diameters, box=s.box, periodic=s.periodic, ids=s.ids)
    grid = Grid.from_box(s.box, scene.cells, s.periodic)
    return nd.Snapshot(velocities=vel, **kw), nd.Snapshot(velocities=vel.astype(np.float32), **kw), grid


def _frame(snap, grid):
    return analyze_frame(snap, grid, restitution=0.9, criteria=["I_s_T", "I_s_e", "Kn_frac", "Kn_gran"])


def test_float32_snapshot_records_its_velocity_quantum():
    """A float32 Snapshot built in Python carries one ulp per value, like the readers' float32 inputs."""
    v = np.array([[1e5, 0.1, -3.0]], dtype=np.float32)
    s = nd.Snapshot(positions=np.zeros((1, 3)) + 0.5, velocities=v, diameters=0.01, box=[(0, 1)] * 3)
    np.testing.assert_array_equal(s.attrs["velocity_quantum"], [[2.0**-7, 2.0**-27, 2.0**-22]])
    s64 = nd.Snapshot(positions=np.zeros((1, 3)) + 0.5, velocities=v.astype(float), diameters=0.01, box=[(0, 1)] * 3)
    assert "velocity_quantum" not in s64.attrs


def test_float32_agrees_with_float64_to_float32_precision():
    """Mean flow 1e6 x the fluctuations: float32 still resolves theta; results agree within its rounding.

    Tolerance on theta, per cell of N particles: rounding each velocity component to float32
    adds an error uniform over one ulp q, which biases theta by floor = mean(sum_c q_c^2) / 36
    and adds noise of variance 4 theta floor / (3 N) (the cross term 2 delta v' / N summed over
    3 components, divided by 3); we allow bias + 6 standard deviations. The criteria that carry
    theta follow from it: r = tol / theta per cell; ln theta changes by ln(e^2) / 8 = 0.25 per cell,
    and with 2000 particles a cell's ln theta carries sample noise sqrt(2 / 3N) = 0.018, so the
    difference of two cells is 0.25 +- 0.026: above 0.15 (4 sigma). A first-order (edge) gradient
    of ln theta then changes by at most 2 r / 0.15 = 13.3 r relative, so Kn_gran (|grad theta| /
    theta) by 15 r, I_s_T (|grad ln theta|^2 / D) by 27 r + 3 r / |D|, I_s_e (1 / D) by 3 r / |D|
    (D = 2 ln n - 3 ln(2 pi theta) - 3). Kn_frac depends on positions
    only: identical. (Kn_vel and I_s_vel hang on differences of mean velocities between cells,
    which here are pure sample noise, so no relative bound exists for them; not compared.)
    """
    s64, s32, grid = _pair(1e6)
    a, b = _frame(s64, grid), _frame(s32, grid)
    n = a["count"].values
    assert n.min() >= 1500
    q = np.abs(np.spacing(s32.velocities.astype(np.float32))).astype(float)
    cell = nd.binning.cell_index(s32.positions, grid)
    floor = (np.bincount(cell, (q**2).sum(axis=1), grid.n_cells) / np.bincount(cell, minlength=grid.n_cells)
             / 36).reshape(grid.shape)
    th = a["theta"].values
    tol = floor + 6 * np.sqrt(4 * th * floor / (3 * n))
    assert np.all(np.abs(b["theta"].values - th) <= tol)
    r = tol / th
    D = np.abs(a["D"].values) if "D" in a else np.abs(2 * np.log(a["n"].values) - 3 * np.log(2 * np.pi * th) - 3)
    np.testing.assert_array_equal(b["Kn_frac"].values, a["Kn_frac"].values)
    for name, rel in (("Kn_gran", 15 * r), ("I_s_T", 27 * r + 3 * r / D), ("I_s_e", 3 * r / D)):
        assert np.all(np.abs(b[name].values - a[name].values) <= rel * a[name].values), name
    # resolved: rounding supplies far less than 10 % of theta, so no cell is flagged
    assert not np.any(b["flags"].values & UNRESOLVED)


def test_float32_cannot_carry_theta_at_1e8_drift_and_says_so():
    """Mean flow 1e8 x the fluctuations: one float32 ulp at U is 8 x sigma, theta is rounding noise.

    Every cell must carry theta_unresolved (its theta_floor is known from the dtype), none may pass
    the rounding noise off as a temperature.
    """
    _, s32, grid = _pair(1e8)
    b = _frame(s32, grid)
    assert np.all(b["flags"].values & UNRESOLVED)
    assert np.all(b["theta_floor"].values > 0.1 * b["theta"].values)


def test_entropy_denominator_crossing_zero_on_particles(tmp_path):
    """Dilute, hot cells (D <= 0) next to dense, cold ones, through dump -> reader -> pipeline.

    D = 2 ln n - 3 ln(2 pi theta) - 3 (seed eq. 3.4) computed here from each cell's count and volume:
    every cell with D <= 0 is flagged nonpositive_denominator with NaN I_s parts, every other cell
    has a finite, positive I_s, no I_s is negative, and the summary counts the flagged cells.
    """
    rng = np.random.default_rng(1)
    L, cells = 0.01, (4, 1, 1)
    parts = []
    for k, (count, sigma) in enumerate([(400, 0.01), (400, 0.02), (8, 300.0), (6, 500.0)]):
        x = rng.uniform(k * L / 4, (k + 1) * L / 4, count)
        pos = np.column_stack([x, rng.uniform(0, L, (count, 2))])
        parts.append((pos, rng.normal(0, sigma, (count, 3))))
    pos = np.concatenate([p for p, _ in parts])
    vel = np.concatenate([v for _, v in parts])
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=1e-4, box=[(0, L)] * 3, periodic=(True,) * 3,
                       timestep=0, time=0.0)
    path = tmp_path / "hot.dump"
    write_lammps_dump(path, snap, precision=17)
    ds, summary = analyze(str(path), cells=cells, restitution=0.9, criteria="I_s")
    f = ds.isel(frame=0)
    n = f["count"].values / (L**3 / 4)
    D = 2 * np.log(n) - 3 * np.log(2 * np.pi * f["theta"].values) - 3
    hot = D <= 0
    assert hot.sum() == 2 and (~hot).sum() == 2  # the test holds both kinds of cell
    flags = f["flags"].values
    assert np.all((flags[hot] & NONPOS_D) != 0) and np.all((flags[~hot] & NONPOS_D) == 0)
    for name in ("I_s", "I_s_T", "I_s_vel", "I_s_e"):
        v = f[name].values
        assert np.all(np.isnan(v[hot])), name
        assert np.all(np.isfinite(v[~hot]) & (v[~hot] > 0)), name
    assert not np.any(f["I_s"].values < 0)
    assert summary["flags"]["nonpositive_denominator"] == 2


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-8, 8), st.floats(-9, 2), st.integers(1, 60),
       st.sampled_from([np.float32, np.float64]))
def test_floor_bootstrap_structures_quiet_on_extremes(seed, log_drift, log_sigma, n, dtype):
    """Noise floor, bootstrap and bubble classification on tiny, drifting, cold or hot particle sets:
    no RuntimeWarning (an error here), every flag count consistent with the cells."""
    rng = np.random.default_rng(seed)
    sigma = 10.0**log_sigma
    drift = min(10.0**log_drift * sigma, 1e7)  # below the speed of light, which Snapshot refuses
    vel = (drift + sigma * rng.normal(size=(n, 3))).astype(dtype)
    snap = nd.Snapshot(positions=rng.random((n, 3)) * 0.01, velocities=vel, diameters=float(rng.uniform(1e-4, 2e-3)),
                       box=[(0, 0.01)] * 3, periodic=(True, True, False), timestep=int(seed % 1000))
    _, summary = analyze_frames([snap], cells=(3, 2, 4), restitution=0.9, bootstrap=4, seed=1,
                                   structures="bubbles")
    assert all(0 <= v <= 24 for v in summary["flags"].values())


@pytest.mark.parametrize("scale", [1e-80, 1e-130, 1e80])
def test_knudsen_floors_do_not_depend_on_the_velocity_scale(scale):
    """theta of 1e-163 to 1e157 m^2/s^2: the Knudsen floors (ratios of velocity noise to velocities,
    and Kn_frac) are those of the same particles at scale 1. theta^2 under- or overflowed there, and
    every Kn_gran floor read NaN below theta ~1e-154.

    rtol: the scaled velocities are one rounding (1.1e-16) off the exact multiples; theta's sums over the
    cell's 20 particles and the ratios after them keep that below ~1e-14."""
    from neqdiag.synthetic import Uniform

    sc = Uniform((6, 5, 4), 20, drift=(0.05, 0.0, 0.0))
    base, scaled = sc.sample(seed=3), sc.sample(seed=3)
    scaled.velocities = scaled.velocities * scale
    ref, _ = analyze_frames([base], cells=(6, 5, 4), restitution=0.9)
    got, _ = analyze_frames([scaled], cells=(6, 5, 4), restitution=0.9)
    for name in ("Kn_frac_floor", "Kn_gran_floor", "Kn_vel_floor"):
        r, g = ref[name].values, got[name].values
        assert np.isfinite(r).sum() > 100, name  # most of the 120 cells: a real comparison
        np.testing.assert_array_equal(np.isnan(g), np.isnan(r), err_msg=name)
        np.testing.assert_allclose(g, r, rtol=1e-12, err_msg=name)


def test_one_hot_cell_leaves_the_floors_of_cells_far_from_it_unchanged():
    """The floors' scale is centred on a frame's thetas: scaled by the largest, one cell 1e200 times hotter
    (a particle shot off) pushed every other cell's theta^2 below the smallest double (their Kn_gran and
    I_s_T floors NaN). Cells whose stencils do not reach it keep their floors to the bit (exact scaling;
    20 particles a cell: no one-particle cell takes a grid-wide mean)."""
    from neqdiag.noise import noise_floor
    from neqdiag.synthetic import Uniform

    sc = Uniform((8, 6, 5), 20)
    b = nd.bin_particles(sc.sample(seed=2), sc.grid)
    g0 = nd.compute_criteria(b, restitution=0.9, criteria="I_s,Kn_frac,Kn_gran,Kn_vel")["g0"].values
    ref = noise_floor(b, g0, quantile=0.95, restitution=0.9)
    hot = b.copy(deep=True)
    for v in ("theta", "theta_x", "theta_y", "theta_z"):
        hot[v].values[0, 0, 0] *= 1e200
    got = noise_floor(hot, g0, quantile=0.95, restitution=0.9)
    far = np.zeros(b["theta"].shape, bool)
    far[4:, 3:, 3:] = True  # no axis-aligned stencil (periodic) of these reaches cell (0, 0, 0)
    for name in ref:
        assert np.isfinite(ref[name][far]).all(), name
        np.testing.assert_array_equal(got[name][far], ref[name][far], err_msg=name)
