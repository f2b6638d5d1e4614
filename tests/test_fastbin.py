"""The C centre-mapping kernel (neqdiag/_ext/fastbin.c) against the numpy path it stands in for.

The kernel adds the particles into each cell in input order with the same IEEE operations
as numpy's bincount path (w v, ((1 w) dev) dev, w w), computes every field from the sums
with numpy's operations, and is compiled without fused multiply-add (-ffp-contract=off).
Each field must therefore agree bit for bit, NaN in the same cells: the comparisons are
exact (assert_array_equal), not within a tolerance.
"""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import neqdiag as nd
from neqdiag import binning
from neqdiag.grid import Grid

BOX = np.array([[0.0, 0.05], [-0.02, 0.02], [0.1, 0.13]])


def test_fast_kernel_is_built():
    """The C kernel builds on this project's machines (gcc is part of the platform)."""
    assert binning.HAVE_FAST_BINNING


def _both(monkeypatch, snap, grid, **kw):
    fast = nd.bin_particles(snap, grid, **kw)
    with monkeypatch.context() as m:
        m.setattr(binning, "_c_centre_fields", None)
        m.setattr(binning, "_c_cell_index", None)
        ref = nd.bin_particles(snap, grid, **kw)
    return fast, ref


def _assert_same(fast, ref):
    assert list(fast.data_vars) == list(ref.data_vars)
    for name in ref.data_vars:
        assert fast[name].dtype == ref[name].dtype == np.float64
        np.testing.assert_array_equal(fast[name].values, ref[name].values, err_msg=name)
    assert fast.identical(ref)  # attrs and coordinates as well


def _scene(seed, n, shape, periodic, *, masses=False, strided=False, float32=False):
    """n particles, about one per cell: a mix of empty, one-particle and crowded cells.

    Periodic axes get images up to two box lengths out (wrapped); non-periodic axes get
    particles exactly on both edges and a hair (within the edge tolerance) beyond them.
    The velocities have a fast mean flow along x (1e3 times the fluctuations) and none
    along z in part of the particles, so that some cells have theta_z = 0 exactly.
    """
    rng = np.random.default_rng(seed)
    lo, length = BOX[:, 0], BOX[:, 1] - BOX[:, 0]
    rel = rng.random((n, 3))
    if n:
        rel[: n // 4] = 0.99 * rel[0] + 0.01 * rng.random((n // 4, 3))  # a crowded corner
    for a in range(3):
        k = rng.integers(0, n, size=min(n, 6))
        if periodic[a]:
            rel[k, a] += rng.integers(-2, 3, size=k.size)
        elif n:
            rel[k[:3], a] = [0.0, 1.0, 1.0 + 0.5e-5 / shape[a]][: k[:3].size]
            rel[k[3:], a] = [-0.5e-5 / shape[a], 1.0, 0.0][: k[3:].size]
    pos = lo + rel * length
    vel = rng.normal(size=(n, 3)) * [1e-3, 1.0, 0.5] + [1e0, -2.0, 0.0]
    vel[: n // 2, 2] = 0.0
    d = rng.uniform(1e-4, 3e-4, n)
    if strided:  # columns of one wide table, as a reader may hand them over
        table = np.empty((n, 9))
        table[:, 2:5], table[:, 5:8], table[:, 8] = pos, vel, d
        pos, vel, d = table[:, 2:5], table[:, 5:8], table[:, 8]
    if float32:
        vel = vel.astype(np.float32)
    m = rng.uniform(1.0, 3.0, n) * 1e-8 if masses else None
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=d, box=BOX, periodic=periodic, masses=m)
    return snap, Grid(tuple(map(tuple, BOX)), shape, periodic)


@pytest.mark.parametrize("shape,periodic", [((6, 5, 4), (False, False, False)), ((6, 5, 4), (True, True, True)),
                                            ((7, 1, 3), (True, False, True)), ((1, 1, 1), (False, True, False)),
                                            ((9, 8, 1), (False, True, False))])
@pytest.mark.parametrize("weighting,masses", [("number", False), ("mass", True), ("mass", False)])
@pytest.mark.parametrize("unbiased", [False, True])
def test_fields_identical_to_numpy(monkeypatch, shape, periodic, weighting, masses, unbiased):
    """Every field, dtype, NaN pattern and attribute as the numpy path gives them."""
    snap, grid = _scene(1, int(np.prod(shape)) + 40, shape, periodic, masses=masses)
    fast, ref = _both(monkeypatch, snap, grid, weighting=weighting, unbiased=unbiased)
    _assert_same(fast, ref)
    count = ref["count"].values
    # the scene covers what it claims: empty, single-particle and crowded cells, theta_z = 0 exactly
    if count.size > 1:
        assert (count == 0).any() and (count == 1).any() and (count > 5).any()
        assert (ref["theta_z"].values[count > 1] == 0).any()


@pytest.mark.parametrize("strided,float32", [(True, False), (False, True), (True, True)])
def test_strided_and_float32_inputs(monkeypatch, strided, float32):
    """Columns of a wider table (strided views) and float32 velocities bin as the numpy path does."""
    snap, grid = _scene(2, 500, (5, 4, 3), (True, False, True), strided=strided, float32=float32)
    if strided:
        assert not snap.positions.flags.c_contiguous
    _assert_same(*_both(monkeypatch, snap, grid, weighting="mass"))


@pytest.mark.parametrize("n", [0, 1, 2])
def test_no_one_or_two_particles(monkeypatch, n):
    """Tiny snapshots: every cell empty, one particle (theta = 0), two particles."""
    snap, grid = _scene(3, n, (3, 2, 2), (False, True, False))
    for unbiased in (False, True):
        _assert_same(*_both(monkeypatch, snap, grid, unbiased=unbiased))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 300),
       shape=st.tuples(*[st.integers(1, 6)] * 3), periodic=st.tuples(*[st.booleans()] * 3),
       weighting=st.sampled_from(["number", "mass"]), unbiased=st.booleans())
def test_fields_identical_fuzzed(seed, n, shape, periodic, weighting, unbiased):
    """Random scenes, grids and options: the kernel and numpy agree bit for bit."""
    snap, grid = _scene(seed, n, shape, periodic, masses=seed % 2 == 1)
    fast = nd.bin_particles(snap, grid, weighting=weighting, unbiased=unbiased)
    c_fields, c_index = binning._c_centre_fields, binning._c_cell_index
    try:  # (hypothesis and the monkeypatch fixture do not mix: patch by hand)
        binning._c_centre_fields = binning._c_cell_index = None
        ref = nd.bin_particles(snap, grid, weighting=weighting, unbiased=unbiased)
    finally:
        binning._c_centre_fields, binning._c_cell_index = c_fields, c_index
    _assert_same(fast, ref)


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
def test_cell_index_identical_to_numpy(periodic):
    """The C cell index: same cells (edges, wrapped images) and dtype as numpy's ravel_multi_index."""
    snap, grid = _scene(4, 3000, (7, 5, 3), periodic)
    fast = binning.cell_index(snap.positions, grid)
    ref = binning._cell_index_numpy(snap.positions, grid)
    assert fast.dtype == ref.dtype
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
@pytest.mark.parametrize("n", [0, 1, 3000])
def test_binning_gives_the_cells_of_cell_index(periodic, n):
    """The cells the centre kernel hands on (for the precision floor) are numpy's ravel_multi_index, edges and
    wrapped images included; the fields are bin_particles'; the other mappings give none."""
    snap, grid = _scene(4, n, (7, 5, 3), periodic)
    fields, cells = binning.bin_with_cells(snap, grid)
    assert cells.dtype == np.int64
    np.testing.assert_array_equal(cells, binning._cell_index_numpy(snap.positions, grid))
    assert fields.identical(nd.bin_particles(snap, grid))
    assert binning.bin_with_cells(snap, grid, method="volume")[1] is None


def test_outside_grid_same_error(monkeypatch):
    """A particle beyond a non-periodic edge: the same error with or without the kernel."""
    snap, _ = _scene(5, 200, (4, 4, 4), (False, False, False))
    small = Grid(((0.0, 0.05), (-0.02, 0.01), (0.1, 0.13)), (4, 4, 4))  # y ends short of the particles
    messages = []
    for fast in (True, False):
        with monkeypatch.context() as m:
            if not fast:
                m.setattr(binning, "_c_centre_fields", None)
                m.setattr(binning, "_c_cell_index", None)
            with pytest.raises(nd.NeqdiagError, match="outside the non-periodic y range") as err:
                nd.bin_particles(snap, small)
            with pytest.raises(nd.NeqdiagError, match="outside the non-periodic y range"):
                binning.cell_index(snap.positions, small, source="f.dump")
        messages.append(str(err.value))
    assert messages[0] == messages[1]


def test_threads_share_the_kernel(monkeypatch):
    """Concurrent calls (the kernel releases the GIL and reuses its work memory) stay correct."""
    scenes = [_scene(10 + k, 20000, (12, 10, 8), (True, True, False), masses=True) for k in range(4)]
    with ThreadPoolExecutor(4) as pool:
        fast = list(pool.map(lambda sg: nd.bin_particles(*sg, weighting="mass"), scenes * 3))
    with monkeypatch.context() as m:
        m.setattr(binning, "_c_centre_fields", None)
        ref = [nd.bin_particles(*sg, weighting="mass") for sg in scenes]
    for k, ds in enumerate(fast):
        _assert_same(ds, ref[k % len(scenes)])


def test_grid_beyond_the_kept_work_memory(monkeypatch):
    """A grid whose accumulators exceed the 64 MiB the kernel keeps between calls (90 x 90 x 70 cells,
    72 MB) takes a block of its own: same fields."""
    snap, grid = _scene(6, 5000, (90, 90, 70), (True, False, True), masses=True)
    for _ in range(2):
        _assert_same(*_both(monkeypatch, snap, grid, weighting="mass"))


def test_kernel_refuses_a_grid_whose_cell_count_overflows():
    """2^31 cells per axis: the product wraps in 64 bits (2^93); the kernel refuses it instead of
    checking a wrapped size (bin_particles itself never gets there: numpy cannot allocate the fields)."""
    from neqdiag._ext import _fastbin

    pos, vel, d = np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2)
    with pytest.raises(OverflowError, match="grid too large"):
        _fastbin.centre_fields(pos, vel, d, d, None, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2**31, 2**31, 2**31),
                               (True, True, True), 1e-9, 1.0, False, np.zeros(12))


@pytest.mark.parametrize("weighted", [False, True])
def test_cells_of_one_velocity_bit_identical(monkeypatch, weighted):
    """Cells whose particles all share a velocity (u set to it, theta to 0) beside cells where one
    particle differs in the last place, and ordinary cells: the kernel equals numpy bit for bit."""
    rng = np.random.default_rng(7)
    n = 4000
    pos = rng.random((n, 3)) * (BOX[:, 1] - BOX[:, 0]) + BOX[:, 0]
    vel = rng.normal(size=(n, 3))
    grid = Grid(tuple(map(tuple, BOX)), (10, 8, 4))
    cell = binning.cell_index(pos, grid)
    for c in np.unique(cell)[::2]:  # every other occupied cell moves as one
        vel[cell == c] = np.round(rng.uniform(-1, 1, 3), 2)
    for c in np.unique(cell)[::8]:  # and in some of them one particle is a hair off
        i = np.flatnonzero(cell == c)[-1]
        vel[i, 1] = np.nextafter(vel[i, 1], -np.inf)
    masses = rng.uniform(1, 2, n) if weighted else None
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=1e-3, masses=masses, box=BOX)
    fast, ref = _both(monkeypatch, snap, grid, weighting="mass" if weighted else "number")
    _assert_same(fast, ref)
    assert np.count_nonzero(fast["theta"].values == 0) > 100  # the cells of one velocity are there


def test_one_velocity_with_signed_zeros_bit_identical(monkeypatch):
    """+0.0 and -0.0 (LAMMPS prints '-0') are one velocity: u is the first particle's, in the kernel and
    in numpy alike, sign of the zero included."""
    pos = np.array([[0.01, 0.0, 0.11], [0.02, 0.0, 0.12], [0.03, 0.0, 0.115], [0.04, 0.0, 0.12]])
    vel = np.array([[0.0, 1.0, -0.0], [-0.0, 1.0, 0.0], [-0.0, 1.0, 0.0], [-0.0, 1.0, 0.0]])
    snap = nd.Snapshot(positions=pos, velocities=vel, diameters=1e-3, box=BOX)
    grid = Grid(tuple(map(tuple, BOX)), (1, 1, 1))
    fast, ref = _both(monkeypatch, snap, grid)
    _assert_same(fast, ref)
    for out in (fast, ref):  # assert_array_equal takes -0.0 for 0.0: the signs, each
        assert not np.signbit(out["u_x"].values).any() and np.signbit(out["u_z"].values).all()
    assert fast["theta"].values.ravel().tolist() == [0.0]
