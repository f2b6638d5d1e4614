import numpy as np
import pytest

import neqdiag as nd
from neqdiag.grid import Grid


def _snap(pos, vel, d=1e-3, box=((0, 1), (0, 1), (0, 1)), periodic=(False,) * 3):
    return nd.Snapshot(positions=pos, velocities=vel, diameters=d, box=box, periodic=periodic)


def test_fields_by_hand():
    """Two cells along x: eps_s, n, u and theta by the formulas of section 3.2."""
    pos = np.array([[0.1, 0.5, 0.5], [0.2, 0.5, 0.5], [0.3, 0.5, 0.5], [0.8, 0.5, 0.5]])
    vel = np.array([[1.0, 0, 0], [2.0, 0, 3.0], [3.0, 0, 0], [5.0, 1.0, 0]])
    g = Grid(((0, 1), (0, 1), (0, 1)), (2, 1, 1))
    ds = nd.bin_particles(_snap(pos, vel, d=0.1), g)
    v = np.pi * 0.1**3 / 6
    np.testing.assert_allclose(ds["count"].values.ravel(), [3, 1])
    np.testing.assert_allclose(ds["eps_s"].values.ravel(), [3 * v / 0.5, v / 0.5])
    np.testing.assert_allclose(ds["n"].values.ravel(), [6, 2])
    np.testing.assert_allclose(ds["u_x"].values.ravel(), [2.0, 5.0])
    np.testing.assert_allclose(ds["theta_x"].values.ravel(), [2 / 3, 0.0])
    np.testing.assert_allclose(ds["theta_z"].values.ravel(), [2.0, 0.0])
    np.testing.assert_allclose(ds["theta"].values.ravel(), [(2 / 3 + 0 + 2) / 3, 0.0])
    assert ds["eps_s"].attrs["units"] == "1" and ds["theta"].attrs["units"] == "m2 s-2"
    assert ds["x"].attrs["units"] == "m"


def test_empty_cells():
    g = Grid(((0, 1), (0, 1), (0, 1)), (4, 1, 1))
    ds = nd.bin_particles(_snap([[0.1, 0.5, 0.5], [0.15, 0.5, 0.5]], np.zeros((2, 3))), g)
    assert ds["count"].values.ravel().tolist() == [2, 0, 0, 0]
    assert ds["eps_s"].values[1, 0, 0] == 0 and np.isnan(ds["theta"].values[1, 0, 0])


def test_theta_stable_under_fast_mean_flow():
    """Mean flow 1e6 times the fluctuations: two-pass theta keeps its digits (float32 input too)."""
    rng = np.random.default_rng(0)
    n = 2000
    pos = rng.random((n, 3))
    fluct = rng.normal(size=(n, 3)) * 1e-3
    g = Grid(((0, 1), (0, 1), (0, 1)), (2, 2, 2))
    ref = nd.bin_particles(_snap(pos, fluct), g)["theta"].values
    for dtype in (np.float64, np.float32):
        vel = (fluct + np.array([1e3, -2e3, 5e2])).astype(dtype)
        th = nd.bin_particles(_snap(pos, vel), g)["theta"].values
        # float32 holds 1e3 to ~6e-5 absolute: fluctuations of 1e-3 keep ~1e-2 relative
        tol = 1e-6 if dtype is np.float64 else 0.1
        np.testing.assert_allclose(th, ref, rtol=tol)


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("U, sigma, n", [(1e4, 1e-10, 1000), (1e3, 1e-12, 27), (1e3, 1e-11, 1000)])
def test_theta_of_fast_cold_cells_is_the_exact_variance_of_the_inputs(monkeypatch, fast, U, sigma, n):
    """|u| / sqrt(theta) = 1e13-1e15 (a reviewer's cases): the sum of squared deviations about the rounded
    mean was 0.6-1.6 % high (the mean's rounding error squared, times N); the corrected two-pass sum takes
    it out. Against the exact variance of the float64 inputs (Fractions): each deviation v - fl(mean) is
    exact (Sterbenz: both lie within a factor 2), so what is left is the rounding of the sums of n terms,
    n eps ~ 1e-13 relative; 1e-12 allows a factor 10. Both the C kernel and the numpy path."""
    from fractions import Fraction

    from neqdiag import binning

    rng = np.random.default_rng(4)
    vel = rng.normal(0, sigma, (n, 3)) + np.array([U, -U / 3, U / 7])
    pos = rng.uniform(0, 1, (n, 3))
    if not fast:
        monkeypatch.setattr(binning, "_c_centre_fields", None)
    ds = nd.bin_particles(_snap(pos, vel, d=1e-4), Grid(((0, 1), (0, 1), (0, 1)), (1, 1, 1)))
    for k, a in enumerate("xyz"):
        v = [Fraction(float(x)) for x in vel[:, k]]
        mean = sum(v) / n
        exact = float(sum((x - mean) ** 2 for x in v) / n)
        # (not pytest.approx: its absolute tolerance, 1e-12 unless given, would pass any theta here)
        assert abs(float(ds[f"theta_{a}"].values.ravel()[0]) / exact - 1) < 1e-12, a


def test_periodic_wrap_and_edge_clip():
    """Periodic axes wrap; a particle exactly on a closed upper edge goes to the edge cell."""
    g = Grid(((0, 1), (0, 1), (0, 1)), (2, 1, 1), (True, False, False))
    pos = [[1.25, 0.5, 0.5], [-0.25, 1.0, 0.5]]
    ds = nd.bin_particles(_snap(pos, np.zeros((2, 3)), periodic=(True, False, False)), g)
    assert ds["count"].values.ravel().tolist() == [1, 1]


def test_outside_nonperiodic_box_is_an_error():
    g = Grid(((0, 1), (0, 1), (0, 1)), (2, 1, 1))
    with pytest.raises(nd.NeqdiagError, match="outside the non-periodic y range"):
        nd.bin_particles(_snap([[0.5, 1.5, 0.5]], np.zeros((1, 3))), g)


def test_pseudo_2d_grid():
    """One cell in depth (like the seed's 180 x 30 x 1)."""
    rng = np.random.default_rng(2)
    pos = rng.random((500, 3)) * [0.18, 0.03, 0.006]
    g = Grid(((0, 0.18), (0, 0.03), (0, 0.006)), (18, 3, 1))
    ds = nd.bin_particles(_snap(pos, rng.normal(size=(500, 3))), g)
    assert ds.sizes == {"x": 18, "y": 3, "z": 1}
    assert ds["count"].sum() == 500


def test_snapshot_validation():
    with pytest.raises(nd.NeqdiagError, match="diameters must be positive"):
        _snap([[0.5, 0.5, 0.5]], [[0, 0, 0]], d=-1.0)
    with pytest.raises(nd.NeqdiagError, match="non-finite velocities"):
        _snap([[0.5, 0.5, 0.5]], [[np.nan, 0, 0]])
    with pytest.raises(nd.NeqdiagError, match="shape"):
        _snap([[0.5, 0.5]], [[0, 0, 0]])


def test_mass_and_momentum_of_centre_mapping_conserved():
    """Sum over cells of eps_s V and of count * u equals the particle sums."""
    rng = np.random.default_rng(3)
    pos, vel = rng.random((1000, 3)), rng.normal(size=(1000, 3))
    g = Grid(((0, 1), (0, 1), (0, 1)), (5, 4, 3))
    s = _snap(pos, vel, d=rng.uniform(1e-3, 2e-3, 1000))
    ds = nd.bin_particles(s, g)
    assert float((ds["eps_s"] * g.cell_volume).sum()) == pytest.approx(s.volumes.sum(), rel=1e-12)
    mom = (ds["count"] * ds["u_x"]).fillna(0).sum()
    assert float(mom) == pytest.approx(vel[:, 0].sum(), rel=1e-10, abs=1e-12)


def _one_velocity_per_cell(seed, cells=60, per=(2, 30)):
    """``cells`` cells along x, each holding 2-29 particles that all move with one random velocity
    (values like 0.1 that no double holds exactly, so the mean sum(v) / N is often not v itself: in
    about 40 % of such cells its rounding left theta ~ (1e-17 |v|)^2 instead of 0)."""
    rng = np.random.default_rng(seed)
    pos, vel, want = [], [], []
    for c in range(cells):
        k = int(rng.integers(*per))
        v = np.round(rng.uniform(-2, 2, 3), 3)
        pos.append(np.column_stack([(c + 0.1 + 0.8 * rng.random(k)) / cells, rng.random(k), rng.random(k)]))
        vel.append(np.tile(v, (k, 1)))
        want.append(v)
    return np.vstack(pos), np.vstack(vel), np.array(want)


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("weighting", ["number", "mass"])
def test_particles_with_one_velocity_have_theta_zero_exactly(monkeypatch, fast, weighting):
    """Every particle of a cell with the same velocity vector: theta = 0 and u = that velocity, exactly
    (then flagged zero_theta), in the C kernel and the numpy path, number or mass weighted."""
    from neqdiag import binning

    if not fast:
        monkeypatch.setattr(binning, "_c_centre_fields", None)
    pos, vel, want = _one_velocity_per_cell(1)
    masses = np.random.default_rng(2).uniform(1, 3, len(pos))
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=1e-3, masses=masses, box=((0, 1),) * 3)
    ds = nd.bin_particles(snap, Grid(((0, 1),) * 3, (len(want), 1, 1)), weighting=weighting)
    assert np.all(ds["theta"].values == 0.0)
    for k, a in enumerate("xyz"):
        assert np.array_equal(ds[f"u_{a}"].values.ravel(), want[:, k])
        assert np.all(ds[f"theta_{a}"].values == 0.0)
    crit = nd.compute_criteria(ds, restitution=0.9)
    assert np.all(crit["flags"].values & nd.FLAGS["zero_theta"][0])


@pytest.mark.parametrize("fast", [True, False])
def test_one_particle_a_hair_off_is_not_one_velocity(monkeypatch, fast):
    """One particle of a cell one unit in the last place faster: theta > 0 (no zero_theta), the
    other cells unchanged."""
    from neqdiag import binning

    if not fast:
        monkeypatch.setattr(binning, "_c_centre_fields", None)
    pos, vel, want = _one_velocity_per_cell(3, cells=8)
    vel[5, 2] = np.nextafter(vel[5, 2], np.inf)  # particle 5 lies in the first cell (>= 2 per cell)
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=1e-3, box=((0, 1),) * 3)
    ds = nd.bin_particles(snap, Grid(((0, 1),) * 3, (8, 1, 1)))
    theta = ds["theta"].values.ravel()
    assert theta[0] > 0 and np.all(theta[1:] == 0)


@pytest.mark.parametrize("method", ["volume", "gaussian"])
def test_one_velocity_in_the_other_mappings(method):
    """Volume and Gaussian mappings: a scene moving as one rigid body (every particle one velocity)
    has theta = 0 in every cell and u that velocity."""
    rng = np.random.default_rng(4)
    pos = rng.random((3000, 3))
    v = np.array([0.1, -0.7, 0.3])
    snap = nd.Snapshot(positions=pos, velocities=np.tile(v, (3000, 1)), diameters=0.02, box=((0, 1),) * 3)
    ds = nd.bin_particles(snap, Grid(((0, 1),) * 3, (5, 5, 5)), method=method)
    assert np.all(ds["theta"].values == 0.0)
    for k, a in enumerate("xyz"):
        assert np.all(ds[f"u_{a}"].values == v[k])


def test_mass_weighting_without_masses_says_it_weights_by_volume():
    """No masses in the input: mass weighting falls back to particle volume (right for one material
    only), with a warning and an attribute that say so; with masses neither."""
    import warnings

    rng = np.random.default_rng(0)
    pos, vel, d = rng.random((50, 3)), rng.normal(size=(50, 3)), rng.uniform(1e-3, 2e-3, 50)
    g = Grid(((0, 1), (0, 1), (0, 1)), (2, 1, 1))
    with pytest.warns(UserWarning, match="mass weighting without particle masses"):
        ds = nd.bin_particles(_snap(pos, vel, d=d), g, weighting="mass")
    assert ds.attrs["weighting"].startswith("mass (by particle volume")
    by_volume = nd.bin_particles(nd.Snapshot(positions=pos, velocities=vel, diameters=d, masses=d**3,
                                             box=((0, 1),) * 3), g, weighting="mass")
    np.testing.assert_allclose(ds["u_x"].values, by_volume["u_x"].values, rtol=1e-12)  # volume ~ d^3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with_masses = nd.bin_particles(nd.Snapshot(positions=pos, velocities=vel, diameters=d,
                                                   masses=rng.uniform(1, 2, 50), box=((0, 1),) * 3), g,
                                       weighting="mass")
    assert with_masses.attrs["weighting"] == "mass"


def test_a_kernel_whose_shares_cannot_fit_in_memory_is_refused():
    """Each particle is shared among prod(floor(6 w / h) + 1) cells, held at once: 16 bytes each. A width
    below the grid's extent but many cells wide is refused before anything is allocated."""
    from neqdiag.errors import NeqdiagError
    from neqdiag.synthetic import Uniform

    sc = Uniform((20, 20, 20), 15)
    s = sc.sample(seed=0)
    extent = sc.grid.bounds[0][1] - sc.grid.bounds[0][0]
    with pytest.raises(NeqdiagError, match=rf"shares each of the {s.n_particles} particles among 1295029 cells \(\d+\.\d GiB"):
        nd.bin_particles(s, sc.grid, method="gaussian", width=0.9 * extent)
