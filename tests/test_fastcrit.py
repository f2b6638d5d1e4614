"""The C kernels of the cell-level stages (neqdiag/_ext/fastcrit.c) against the numpy code they stand in for.

Each kernel performs, cell by cell, the IEEE operations of the numpy path in the same order
(setup.py compiles it with -ffp-contract=off, so no multiply-add is fused), and the logarithms and
exponentials stay numpy's. The results must therefore be the same bits, signed zeros included, NaN
in the same cells: every comparison here is exact, none within a tolerance. The numpy path is the
reference (the C module switched off with monkeypatch), so these tests also run the fallback that
an install without a compiler uses.

The inputs are synthetic cell fields with the edge cases the kernels branch on: empty cells,
one-particle cells (theta = 0), theta = 0 with several particles, eps_s at or above the closure's
maximum, a non-positive entropy denominator, zero and tiny mean velocities, NaN and infinite
variances, periodic and walled axes, one-cell axes (pseudo-2D), holes next to walls (one-sided and
first-order stencils), and a leading frame axis where the function takes one.
"""

import numpy as np
import pytest
import xarray as xr

import neqdiag as nd
from neqdiag import criteria, gradients, noise
from neqdiag.io import precision
from neqdiag.noise import FLOOR_CRITERIA

SHAPES = [((6, 5, 4), (True, False, True)), ((7, 5, 1), (False, True, False)), ((9, 4, 1), (True, True, True)),
          ((2, 3, 5), (False, False, False)), ((1, 1, 1), (True, True, True)), ((3, 1, 6), (True, False, False)),
          ((2, 2, 2), (True, True, True))]
CRITERIA = ["I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_frac", "Kn_gran", "Kn_vel"]


def test_kernels_are_built():
    """The C kernels build on this project's machines (gcc is part of the platform)."""
    from neqdiag._ext import _fastcrit  # noqa: F401

    assert gradients._c_grad is not None and criteria._c_criteria is not None and noise._fastcrit is not None
    assert precision._c_theta_floor is not None


def _same_bits(fast, ref, what=""):
    """Same dtype and shape, NaN in the same places, every other value the same bits (signed zeros too)."""
    fast, ref = np.asarray(fast), np.asarray(ref)
    assert fast.dtype == ref.dtype and fast.shape == ref.shape, what
    if fast.dtype.kind != "f":
        np.testing.assert_array_equal(fast, ref, err_msg=what)
        return
    nan = np.isnan(ref)
    np.testing.assert_array_equal(np.isnan(fast), nan, err_msg=f"{what}: NaN pattern")
    bits = np.uint64 if fast.dtype.itemsize == 8 else np.uint32
    np.testing.assert_array_equal(fast[~nan].view(bits), ref[~nan].view(bits), err_msg=what)


def _fields(seed, shape, periodic, *, frames=None, mass=False, unbiased=False):
    """Binned-looking cell fields with every edge case the kernels branch on.

    Empty cells hold what the binning writes there (eps_s = n = 0, NaN
    elsewhere), one-particle cells theta = 0; among the others some have
    theta = 0, eps_s above 0.63, a temperature so high that D <= 0, a mean
    velocity of exactly zero or far below its noise.
    """
    rng = np.random.default_rng(seed)
    full = shape if frames is None else (frames,) + shape
    h = (1e-3 * (1 + seed % 3), 2e-3, 1.5e-3)
    volume = h[0] * h[1] * h[2]
    count = rng.choice([0, 1, 2, 3, 7, 40], size=full, p=[0.2, 0.15, 0.15, 0.2, 0.2, 0.1]).astype(float)
    solids, several = count > 0, count >= 2
    pick = lambda p: rng.random(full) < p
    eps = np.where(solids, rng.uniform(0.01, 0.7, full), 0.0)
    d_p = np.where(solids, rng.uniform(1e-3, 2e-3, full), np.nan)
    n = count / volume
    u = rng.normal(0.0, 1.0, (3,) + full) * 10.0 ** rng.integers(-3, 2, (3,) + full)
    u[:, pick(0.1)] = 0.0
    u[:, pick(0.1)] *= 1e-9
    u[:, ~solids] = np.nan
    th = rng.uniform(0.0, 1.0, (3,) + full) * 10.0 ** rng.integers(-6, 1, (3,) + full)
    th[:, pick(0.05) & several] = 0.0
    th[:, pick(0.05) & several] = 1e12  # D <= 0
    th[:, count == 1] = 0.0
    th[:, ~solids] = np.nan
    theta = (th[0] + th[1] + th[2]) / 3.0
    n_eff = np.where(solids, count * rng.uniform(0.3, 1.0, full), 0.0)
    dims = ("x", "y", "z") if frames is None else ("frame", "x", "y", "z")
    data = {"count": count, "n_eff": n_eff, "eps_s": eps, "n": n, "d_p": d_p, "theta": theta}
    for i, a in enumerate("xyz"):
        data[f"u_{a}"], data[f"theta_{a}"] = u[i], th[i]
    coords = {a: (np.arange(k) + 0.5) * hh for a, k, hh in zip("xyz", shape, h)}
    ds = xr.Dataset({k: (dims, v) for k, v in data.items()}, coords=coords)
    ds.attrs.update(binning_method="centre", weighting="mass" if mass else "number",
                    theta_estimator="unbiased" if unbiased else "biased", cell_size_m=list(h),
                    periodic=np.array(periodic, dtype=np.int8))
    return ds


@pytest.fixture
def numpy_only(monkeypatch):
    """A context in which every cell-level stage takes its numpy path."""

    def off():
        ctx = monkeypatch.context()
        m = ctx.__enter__()
        m.setattr(gradients, "_c_grad", None)
        m.setattr(criteria, "_c_criteria", None)
        m.setattr(noise, "_fastcrit", None)
        m.setattr(precision, "_c_theta_floor", None)
        return ctx

    return off


def _both(numpy_only, fn):
    fast = fn()
    ctx = numpy_only()
    try:
        ref = fn()
    finally:
        ctx.__exit__(None, None, None)
    return fast, ref


# ---- gradients -----------------------------------------------------------------------------


@pytest.mark.parametrize("shape,periodic", SHAPES)
@pytest.mark.parametrize("density", [1.0, 0.8, 0.4])
def test_masked_gradient_matches_stencils(numpy_only, shape, periodic, density):
    """Gradients and stencil flags of the kernel equal Stencils' for masks with holes, walls and 1-cell axes.

    Invalid cells hold NaN and inf: neither may leak into a valid cell's stencil.
    """
    rng = np.random.default_rng(int(density * 10) + len(shape))
    for m in (1, 3):
        ok = rng.random(shape) < density
        values = rng.normal(size=(m,) + shape) * 10.0 ** rng.integers(-5, 5, (m,) + shape)
        values[:, ~ok] = np.where(rng.random((~ok).sum()) < 0.5, np.nan, np.inf)
        values[:, ok & (rng.random(shape) < 0.1)] = -0.0  # signed zeros go through unchanged

        def run():
            out = np.empty((m, 3) + shape)
            ns, fo = gradients.masked_gradient(ok, values, (0.1, 0.25, 3e-3), periodic, out)
            return out, ns, fo

        (g, ns, fo), (g_ref, ns_ref, fo_ref) = _both(numpy_only, run)
        _same_bits(g, g_ref, "gradient")
        _same_bits(ns, ns_ref, "no_stencil")
        _same_bits(fo, fo_ref, "first_order")


# ---- criteria ------------------------------------------------------------------------------


@pytest.mark.parametrize("shape,periodic", SHAPES)
@pytest.mark.parametrize("wanted", [CRITERIA, ["I_s", "Kn_frac", "Kn_gran", "Kn_vel"], ["Kn_vel"], ["I_s_e"],
                                    ["I_s_vel", "Kn_frac"]])
def test_compute_criteria_matches_numpy(numpy_only, shape, periodic, wanted):
    """compute_criteria (gradients, criteria, fill and flags) is the numpy path's Dataset, bit for bit."""
    seed = len(wanted) + shape[0]
    ds = _fields(seed, shape, periodic)
    rng = np.random.default_rng(seed)
    floor = np.where(rng.random(shape) < 0.5, ds["theta"].values * rng.uniform(0, 0.3, shape), np.nan)
    fast, ref = _both(numpy_only, lambda: nd.compute_criteria(ds, restitution=0.9, criteria=wanted, theta_floor=floor))
    assert list(fast.data_vars) == list(ref.data_vars)
    assert fast.identical(ref)
    for name in ref.data_vars:
        _same_bits(fast[name].values, ref[name].values, name)


def test_inputs_hold_the_edge_cases():
    """The synthetic fields of these tests reach every flag the kernels set (else the tests above prove less)."""
    flags = np.concatenate([nd.compute_criteria(_fields(seed, shape, periodic), restitution=0.9, criteria=CRITERIA,
                                                theta_floor=np.full(shape, 1e-4))["flags"].values.ravel()
                            for seed, (shape, periodic) in enumerate(SHAPES)])
    for name in ("empty", "single_particle", "zero_theta", "eps_above_max", "theta_unresolved", "zero_velocity",
                 "speed_within_noise", "nonpositive_denominator", "no_gradient_stencil", "low_order_gradient"):
        assert np.any(flags & nd.flags.FLAGS[name][0]), f"no cell flagged {name}"


def test_compute_criteria_closures_and_restitution(numpy_only):
    """Other closures (another eps limit) and e = 0 or 1 go through the kernel the same way."""
    ds = _fields(3, (6, 5, 4), (True, False, True))
    for closure, kw, e in ((None, {"eps_max": 0.5}, 1.0), ("torquato_1995", None, 0.0), ("carnahan_starling_1969", None, 0.5)):
        fast, ref = _both(numpy_only, lambda: nd.compute_criteria(ds, restitution=e, criteria=CRITERIA, closure=closure,
                                                                  closure_kwargs=kw))
        assert fast.identical(ref)
        for name in ref.data_vars:
            _same_bits(fast[name].values, ref[name].values, name)


def test_compute_criteria_large_grid_blocks(numpy_only):
    """Above the numpy path's block size (2^15 cells) the kernel's one pass still matches it."""
    ds = _fields(5, (40, 30, 30), (True, True, False))
    fast, ref = _both(numpy_only, lambda: nd.compute_criteria(ds, restitution=0.8, criteria=CRITERIA))
    assert fast.identical(ref)
    for name in ref.data_vars:
        _same_bits(fast[name].values, ref[name].values, name)


# ---- noise floors --------------------------------------------------------------------------


@pytest.mark.parametrize("shape,periodic", SHAPES)
@pytest.mark.parametrize("mass,unbiased,positions", [(False, False, "poisson"), (True, True, "hard_sphere")])
def test_component_variances_match_numpy(numpy_only, shape, periodic, mass, unbiased, positions):
    """Stencil variances of ln theta, u and eps_s, with kappa != 1 on one field."""
    ds = _fields(7, shape, periodic, mass=mass, unbiased=unbiased)
    kappa = {"theta": 1.0, "u": 0.7, "eps_s": 1.3}
    fast, ref = _both(numpy_only, lambda: noise._component_variances(ds, kappa, positions))
    for f, r, name in zip(fast, ref, ("v_t", "v_u", "v_e")):
        _same_bits(f, r, name)


@pytest.mark.parametrize("shape,periodic", SHAPES)
@pytest.mark.parametrize("quantile", [None, 0.95, 0.5])
def test_floor_fields_match_numpy(numpy_only, shape, periodic, quantile):
    """floor_fields' variables (names, attrs, values) and below-floor masks equal the numpy path's."""
    ds = _fields(11, shape, periodic)
    crit = nd.compute_criteria(ds, restitution=0.9, criteria=CRITERIA)
    for wanted in (CRITERIA, ["Kn_vel"], ["I_s", "Kn_gran"]):
        (var, below), (var_ref, below_ref) = _both(
            numpy_only, lambda: noise.floor_fields(ds, crit, wanted, restitution=0.9,
                                                   quantile=0.95 if quantile is None else quantile))
        assert list(var) == list(var_ref) and list(below) == list(below_ref)
        for k in var_ref:
            assert var[k][0] == var_ref[k][0] and var[k][2] == var_ref[k][2]
            _same_bits(var[k][1], var_ref[k][1], k)
        for k in below_ref:
            _same_bits(below[k], below_ref[k], k)
    # no gradient criterion asked for: no floor
    assert _both(numpy_only, lambda: noise.floor_fields(ds, crit, ["I_s_e"], restitution=0.9)) == (({}, {}),) * 2
    # the expected floors (quantile=None) and I_s without a restitution, through noise_floor
    for restitution in (None, 0.7):
        fast, ref = _both(numpy_only, lambda: noise.noise_floor(ds, crit["g0"].values, quantile=quantile,
                                                                restitution=restitution))
        assert list(fast) == list(ref)
        for k in ref:
            _same_bits(fast[k], ref[k], k)


def test_floor_fields_large_grid_blocks(numpy_only):
    """More cells than a block of the C floor kernels (8192) and of the numpy path (16384): the same bits."""
    ds = _fields(19, (30, 30, 25), (True, False, True))
    crit = nd.compute_criteria(ds, restitution=0.9, criteria=CRITERIA)
    (var, below), (var_ref, below_ref) = _both(numpy_only, lambda: noise.floor_fields(ds, crit, CRITERIA,
                                                                                        restitution=0.9))
    for k in var_ref:
        _same_bits(var[k][1], var_ref[k][1], k)
    for k in below_ref:
        _same_bits(below[k], below_ref[k], k)


def test_noise_floor_frame_axis_and_positions(numpy_only):
    """A leading frame axis, mass weights, the unbiased estimator and hard-sphere counts."""
    ds = _fields(13, (5, 4, 3), (True, False, True), frames=3, mass=True, unbiased=True)
    g0 = nd.closures.radial_distribution(ds["eps_s"].values)
    for positions in noise.POSITIONS:
        fast, ref = _both(numpy_only, lambda: noise.noise_floor(ds, g0, quantile=0.95, restitution=0.9,
                                                                positions=positions))
        for k in ref:
            _same_bits(fast[k], ref[k], k)


def test_noise_floor_reference_cells(numpy_only):
    """Cells whose quantile the numpy path hands to its reference (zero variance, mean 0) and infinite
    variances (einsum decides there: the C path gives the grid back to numpy)."""
    ds = _fields(17, (6, 5, 4), (False, True, False))
    count = ds["count"].values
    sparse = ds.copy(deep=True)
    sparse["count"].values[...] = np.where(np.arange(count.size).reshape(count.shape) % 5 == 0, count, 0.0)
    huge = ds.copy(deep=True)
    huge["theta_x"].values[count >= 2] = 1e300  # var(u_x) overflows to inf
    for case in (sparse, huge):
        crit = nd.compute_criteria(case, restitution=0.9, criteria=CRITERIA)
        fast, ref = _both(numpy_only, lambda: noise.floor_fields(case, crit, CRITERIA, restitution=0.9))
        for k in ref[0]:
            _same_bits(fast[0][k][1], ref[0][k][1], k)
        for k in ref[1]:
            _same_bits(fast[1][k], ref[1][k], k)


def test_interp_matches_numpy_at_nodes():
    """The kernel's interpolation equals _interp_uniform at and a hair beside nodes, beyond the ends and at NaN."""
    from neqdiag._ext import _fastcrit

    lognu, table, slopes, inv_step = noise._chi2_interp(0.95)
    rng = np.random.default_rng(3)
    x = np.concatenate([lognu[::97], np.nextafter(lognu[::89], np.inf), np.nextafter(lognu[::83], -np.inf),
                        rng.uniform(lognu[0], lognu[-1], 5000), [lognu[0], lognu[-1], np.nan]])
    # chi2_ppf_fast clips to the nodes before it interpolates; the kernel clips itself
    ref = noise._interp_uniform(np.clip(x, lognu[0], lognu[-1]), lognu, table, slopes, inv_step)
    fast = x.copy()
    _fastcrit.interp(fast, lognu, table, slopes, inv_step, lognu[0], lognu[-1])
    _same_bits(fast, ref)


# ---- precision floor -----------------------------------------------------------------------


def test_theta_floor_matches_numpy(numpy_only):
    """Per-cell precision floor: the same sums in particle order; empty cells NaN; a bad index is numpy's error."""
    rng = np.random.default_rng(2)
    q = 10.0 ** rng.integers(-9, -2, (5000, 3)) * rng.choice([0.0, 1.0], (5000, 3), p=[0.1, 0.9])
    cell = rng.integers(0, 700, 5000)  # 1000 cells: some empty
    fast, ref = _both(numpy_only, lambda: precision.theta_floor(q, cell, 1000))
    _same_bits(fast, ref)
    assert np.isnan(fast).any()
    with pytest.raises(ValueError):
        precision.theta_floor(q[:3], np.array([0, -1, 2]), 4)
    empty = precision.theta_floor(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), 3)
    assert np.isnan(empty).all() and empty.shape == (3,)


_WITHOUT_EXTENSION = r"""
import sys, importlib.abc, pickle


class Block(importlib.abc.MetaPathFinder):  # an install where the extension did not compile
    def find_spec(self, name, path=None, target=None):
        if name == "neqdiag._ext._fastcrit":
            raise ImportError("blocked")


sys.meta_path.insert(0, Block())
sys.path.insert(0, sys.argv[1])
import numpy as np
import test_fastcrit as t
from neqdiag import criteria, gradients, noise
from neqdiag.io import precision

assert gradients._c_grad is None and criteria._c_criteria is None and noise._fastcrit is None
assert precision._c_theta_floor is None
ds = t._fields(23, (6, 5, 4), (True, False, True))
crit = t.nd.compute_criteria(ds, restitution=0.9, criteria=t.CRITERIA)
floors = noise.floor_fields(ds, crit, t.CRITERIA, restitution=0.9)
q = np.full((4, 3), 1e-6)
prec = precision.theta_floor(q, np.array([0, 0, 2, 2]), 3)
sys.stdout.buffer.write(pickle.dumps((crit, floors, prec)))
"""


def test_without_the_extension(tmp_path):
    """With the extension missing (no compiler at install time) the package imports and gives the same bits."""
    import os
    import pickle
    import subprocess
    import sys

    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(here)] + sys.path))
    done = subprocess.run([sys.executable, "-c", _WITHOUT_EXTENSION, here], capture_output=True, env=env, check=True,
                          timeout=120)
    crit_ref, (var_ref, below_ref), prec_ref = pickle.loads(done.stdout)
    ds = _fields(23, (6, 5, 4), (True, False, True))
    crit = nd.compute_criteria(ds, restitution=0.9, criteria=CRITERIA)
    var, below = noise.floor_fields(ds, crit, CRITERIA, restitution=0.9)
    assert crit.identical(crit_ref)
    for name in crit_ref.data_vars:
        _same_bits(crit[name].values, crit_ref[name].values, name)
    for k in var_ref:
        _same_bits(var[k][1], var_ref[k][1], k)
    for k in below_ref:
        _same_bits(below[k], below_ref[k], k)
    _same_bits(precision.theta_floor(np.full((4, 3), 1e-6), np.array([0, 0, 2, 2]), 3), prec_ref)


def test_results_do_not_share_work_memory():
    """The work arrays kept between frames never leak into results: a second frame leaves the first's alone."""
    a, b = _fields(29, (6, 5, 4), (True, False, True)), _fields(31, (6, 5, 4), (True, False, True))
    crit = nd.compute_criteria(a, restitution=0.9, criteria=CRITERIA)
    var, below = noise.floor_fields(a, crit, CRITERIA, restitution=0.9)
    floors = noise.noise_floor(a, crit["g0"].values, quantile=0.95, restitution=0.9)
    kept = ({k: crit[k].values.copy() for k in crit.data_vars}, {k: v[1].copy() for k, v in var.items()},
            {k: v.copy() for k, v in below.items()}, {k: v.copy() for k, v in floors.items()})
    crit_b = nd.compute_criteria(b, restitution=0.9, criteria=CRITERIA)
    noise.floor_fields(b, crit_b, CRITERIA, restitution=0.9)
    noise.noise_floor(b, crit_b["g0"].values, quantile=0.95, restitution=0.9)
    now = ({k: crit[k].values for k in crit.data_vars}, {k: v[1] for k, v in var.items()}, below, floors)
    for before, after in zip(kept, now):
        for k in before:
            _same_bits(after[k], before[k], k)


def test_scratch_is_kept_per_name_and_bounded(monkeypatch):
    """The same name and shape give the same array back; another shape, or past the limit, a fresh one."""
    from neqdiag import _ext

    first = _ext.scratch("test_a", (4, 5))
    assert _ext.scratch("test_a", (4, 5)) is first
    assert _ext.scratch("test_a", (5, 4)) is not first
    assert _ext.scratch("test_a", (4, 5), np.int32).dtype == np.int32
    monkeypatch.setattr(_ext, "SCRATCH_MAX", 0)
    big = _ext.scratch("test_b", (1000,))
    assert _ext.scratch("test_b", (1000,)) is not big  # not kept: over the limit


def test_flag_counts_equal_numpy(monkeypatch):
    """count_flags in one C pass gives numpy's count per flag (integers: exact), every bit exercised."""
    from neqdiag import flags

    rng = np.random.default_rng(5)
    f = rng.integers(0, 1 << len(flags.FLAGS), size=(9, 7, 5)).astype(np.int32)
    f[0, 0, 0], f[0, 0, 1] = 0, (1 << len(flags.FLAGS)) - 1
    fast = flags.count_flags(f)
    monkeypatch.setattr(flags, "_fastcrit", None)
    ref = flags.count_flags(f)
    assert fast == ref and list(fast) == list(flags.FLAGS) and all(0 < c < f.size for c in ref.values())


def test_below_floor_count_equals_numpy(monkeypatch):
    """The accumulator's count of cells below their noise floor: the C pass gives numpy's count, with
    NaN and infinite values and floors, equal values, and cells of 0, 1 and 2 particles."""
    from neqdiag import pipeline

    rng = np.random.default_rng(6)
    n = 4000
    v, f = rng.random(n), rng.random(n)
    v[::7], f[::11], v[::13], f[::17] = np.nan, np.nan, np.inf, np.inf
    f[::5] = v[::5]  # equal: below
    count = rng.integers(0, 4, n).astype(float)
    fast = pipeline._below_count(v, f, count)
    with np.errstate(invalid="ignore"):
        ref = int(np.count_nonzero((count >= 2) & np.isfinite(v) & np.isfinite(f) & (v <= f)))
    assert fast == ref and 0 < ref < n


def test_summary_the_same_without_the_statistics_kernels(monkeypatch):
    """A whole analysis: the JSON summary (counts, p, PDFs, flag and below-floor counts) is the same with
    the statistics' C passes and with numpy's."""
    from neqdiag import flags, pipeline, stats
    from neqdiag.synthetic import Hole

    sc = Hole((10, 8, 6), 12)
    snaps = [sc.sample(seed=k) for k in range(3)]
    kw = dict(cells=(10, 8, 6), restitution=0.9)
    _, fast = pipeline.analyze_frames(snaps, **kw)
    for module, name in ((pipeline, "_below_count"), (stats, "_fastcrit"), (flags, "_fastcrit")):
        monkeypatch.setattr(module, name, None)
    _, ref = pipeline.analyze_frames(snaps, **kw)
    assert fast["criteria"] == ref["criteria"] and fast["flags"] == ref["flags"]
    assert fast == ref


def _one_particle_case(rng):
    """Random inputs of the one-particle neighbour sums: 1-, 2- and longer axes, periodic or not, a leading
    frame axis or none, NaN/inf/-0 in s_u, non-integer and non-finite Nv."""
    shape = tuple([int(rng.integers(1, 4))] * (rng.random() < 0.5) + [int(rng.choice([1, 2, 3, 7])) for _ in range(3)])
    periodic = tuple(bool(rng.random() < 0.5) for _ in range(3))
    Nv = rng.choice([0.0, 1.0, 1.0, 2.0, 3.5, np.nan, np.inf, -1.0], size=shape)
    ok_u = rng.random(shape) < 0.8
    s_u = rng.normal(size=(3,) + shape) * rng.choice([1e-300, 1.0, 1e300], size=(3,) + shape)
    mask = rng.random(s_u.shape) < 0.1
    s_u[mask] = rng.choice([np.nan, np.inf, -np.inf, -0.0], size=int(mask.sum()))
    return shape, periodic, Nv, ok_u, s_u


def test_one_particle_kernel_matches_numpy():
    """fastcrit.one_particle against noise._one_particle_sums (its numpy path), bit for bit, on 400 random
    grids (a reviewer's differential check of 25 000 such cases found no difference)."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(400):
        shape, periodic, Nv, ok_u, s_u = _one_particle_case(rng)
        ok, nv = ok_u.reshape(-1), Nv.reshape(-1)
        at = np.flatnonzero(ok & (nv <= 1))
        su = s_u.reshape(3, -1)
        with np.errstate(all="ignore"):
            ref = noise._one_particle_sums(at, ok, nv, su, shape, len(shape) - 3, periodic)
            total, n = np.empty((3, at.size)), np.empty(at.size)
            assert noise._fastcrit.one_particle(at, ok.view(np.uint8), nv, su, shape, periodic, total, n) == -1
        _same_bits(total, ref[0], f"total {shape} {periodic}")
        _same_bits(n, ref[1], f"n {shape} {periodic}")
        checked += at.size
    assert checked > 5_000  # many cells, not a few (9078 with this seed)


def test_one_particle_kernel_refuses_bad_arguments():
    """Python errors, not a crash: a shape whose product overflows (it would pass the size checks), a
    periodic flag whose truth value raises, a cell index outside the grid (returned)."""

    class Bad:
        def __bool__(self):
            raise ValueError("no truth value")

    at, ok, nv, su = np.array([0, 5]), np.ones(24, np.uint8), np.ones(24), np.ones(72)
    total, n = np.empty((3, 2)), np.empty(2)
    f = noise._fastcrit.one_particle
    with pytest.raises(ValueError, match="product"):
        f(at, ok, nv, su, (6399890262546598184, 1099511627783, 1), (True,) * 3, total, n)
    with pytest.raises(ValueError, match="no truth value"):
        f(at, ok, nv, su, (2, 3, 4), (True, Bad(), True), total, n)
    with pytest.raises(ValueError):
        f(at, ok, nv[:10], su, (2, 3, 4), (True,) * 3, total, n)  # too few values
    assert f(np.array([0, 24]), ok, nv, su, (2, 3, 4), (True,) * 3, total, n) == 1


def test_kn_gran_where_the_squares_of_the_relative_gradient_overflow(numpy_only):
    """A cell whose theta is ~1e157 times below its neighbours' (two particles at +-1e-80 m/s beside a gas of
    0.1 m/s): |grad theta / theta| ~ 1e160 1/m, whose square overflows; Kn_gran came out +inf, unflagged (the
    README's +inf cells are one-particle and zero-theta ones), where eq. 3.9 gives a finite 1.4e157. It is now
    that value, from the scaled norm, in the kernel and the numpy path bit for bit (away from the overflow
    both are the plain sqrt of the sum of squares: the other tests here hold them bit for bit)."""
    import math

    shape = (5, 5, 1)
    ds = _fields(3, shape, (False, False, True))
    count = ds["count"].values
    count[...] = 10.0
    ds["eps_s"].values[...] = 0.2
    theta = ds["theta"].values
    theta[...] = 3e-3 * np.linspace(1.0, 2.0, theta.size).reshape(shape)
    theta[2, 2, 0] = 3.3e-161
    fast, ref = _both(numpy_only, lambda: nd.compute_criteria(ds, restitution=0.9, criteria=["Kn_gran"]))
    _same_bits(fast["Kn_gran"].values, ref["Kn_gran"].values, "Kn_gran")
    kn = float(fast["Kn_gran"].values[2, 2, 0])
    assert np.isfinite(kn) and not fast["flags"].values[2, 2, 0] & (nd.flags.FLAGS["zero_theta"][0]
                                                                     | nd.flags.FLAGS["single_particle"][0])
    # eq. 3.9 with the same central differences (spacing h), the norm by math.hypot (no overflow)
    h = ds.attrs["cell_size_m"]
    gx = (theta[3, 2, 0] - theta[1, 2, 0]) / (2 * h[0]) / theta[2, 2, 0]
    gy = (theta[2, 3, 0] - theta[2, 1, 0]) / (2 * h[1]) / theta[2, 2, 0]
    want = float(ds["d_p"].values[2, 2, 0]) * math.hypot(gx, gy) / (
        6 * math.sqrt(2) * float(fast["g0"].values[2, 2, 0]) * 0.2)
    # a few roundings (the differences, the scaled squares, the quotient): rtol 1e-14
    assert kn == pytest.approx(want, rel=1e-14, abs=0), (kn, want)
