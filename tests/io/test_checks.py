import os
"""neqdiag.io.checks: signs in the binned fields that the input's sizes are wrong."""

import warnings

import numpy as np
import pytest

import neqdiag as nd
from neqdiag.errors import InputError, NeqdiagError
from neqdiag.io.checks import check_solid_fraction, check_three_dimensional, geometric_eps_bound


def _fcc(d, reps, rng):
    """Touching spheres of diameter d on a face-centred cubic lattice (the densest packing, 0.7405),
    ``reps`` conventional cells a side, shifted by a random offset; the box is the lattice's."""
    a = d * np.sqrt(2.0)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    idx = np.stack(np.meshgrid(*[np.arange(reps)] * 3, indexing="ij"), -1).reshape(-1, 1, 3)
    pos = ((idx + base) * a).reshape(-1, 3)
    side = reps * a
    pos = (pos + rng.random(3) * a) % side
    return pos, side


def _snapshot(pos, side, d):
    return nd.Snapshot(positions=pos, velocities=np.zeros_like(pos), diameters=d, box=((0, side),) * 3,
                       periodic=(True, True, True))


@pytest.mark.parametrize("cell_d", [1.0, 1.13, 1.26, 1.6, 2.0, 3.0, 5.0])
def test_densest_packing_stays_below_the_bound_and_is_not_refused(cell_d):
    """Non-overlapping spheres in the densest packing, binned by centre on cells 1 to 5 diameters
    wide: cells overfull by geometry alone (eps_s > 1 below ~1.8 d) are not refused as a unit error,
    and no cell exceeds geometric_eps_bound (a bound, so it must hold in every cell and offset)."""
    rng = np.random.default_rng(int(cell_d * 100))
    d = 1e-3
    for _ in range(5):
        pos, side = _fcc(d, 8, rng)
        n = max(1, int(round(side / (cell_d * d))))
        grid = nd.Grid(((0, side),) * 3, (n,) * 3, (True, True, True))
        snap = _snapshot(pos, side, d)
        fields = nd.bin_particles(snap, grid)
        assert float(fields["eps_s"].max()) <= geometric_eps_bound(snap.diameters, grid) / 1.1
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the "may be real" warning where many cells are overfull
            check_solid_fraction(fields, snap, grid)


def test_overfull_cells_of_a_real_packing_warn():
    """Cells of 1.2 d on the densest packing: many cells above eps_s = 1, said as possibly real."""
    rng = np.random.default_rng(1)
    pos, side = _fcc(1e-3, 8, rng)
    grid = nd.Grid(((0, side),) * 3, (9,) * 3, (True, True, True))
    snap = _snapshot(pos, side, 1e-3)
    fields = nd.bin_particles(snap, grid)
    assert np.count_nonzero(fields["eps_s"].values > 1) > 0.1 * np.count_nonzero(fields["count"].values)
    with pytest.warns(UserWarning, match="so this may be real"):
        check_solid_fraction(fields, snap, grid)


def test_diameter_given_as_radius_is_refused():
    """The densest packing with its diameters doubled (a diameter in a radius column: 8 x the volume) on
    cells 3 d wide: eps_s up to ~6, beyond what any packing of spheres that size gives: refused."""
    rng = np.random.default_rng(2)
    pos, side = _fcc(1e-3, 8, rng)
    snap = _snapshot(pos, side, 2e-3)
    grid = nd.Grid(((0, side),) * 3, (4,) * 3, (True, True, True))
    fields = nd.bin_particles(snap, grid)
    with pytest.raises(InputError, match="probably in the wrong unit"):
        check_solid_fraction(fields, snap, grid)


@pytest.mark.parametrize("ids, want", [([], None), ([7], None), ([3, 1, 2], None), ([5, 3, 5], (2, 0)),
                                       ([-1, -1], (1, 0)), ([10**15, 3, 10**15], (2, 0)),
                                       ([4, 2, 9, 2, 4], (3, 1))])
def test_first_duplicate(ids, want):
    """The later of the first repeated pair by value order, and its first occurrence: compact ids through
    the marks, negative and sparse ones through the sort."""
    from neqdiag.io.checks import first_duplicate

    assert first_duplicate(np.array(ids, dtype=np.int64)) == want


DATA_2D = os.path.join(os.path.dirname(__file__), "..", "data", "lammps_2d")


def test_a_real_two_dimensional_lammps_run_is_refused_by_analyze():
    """LAMMPS 'dimension 2' (tests/data/lammps_2d/in.2d: z = 0, vz = 0 exactly, the usual -0.5 0.5 z box):
    analysed as 3-D without a word, its p(I_s) was 0.000 there and 0.998 in a box one diameter deep."""
    from neqdiag.pipeline import analyze

    path = os.path.join(DATA_2D, "dump.2d.lammps")
    with pytest.raises(InputError, match=r"dump.2d.lammps, frame 0: all 800 particles lie at z = 0 in a z-periodic "
                                         r"box and none moves along z \(vz = 0\): a LAMMPS two-dimensional run"):
        analyze(path, cells=(10, 10, 1), restitution=0.9)


def test_three_dimensional_frames_pass_the_two_dimensional_check():
    """Only LAMMPS's 2-D signature is refused (z = 0 for all, vz = 0, z periodic): a layer at rest at
    another height or along another axis (a frozen floor before the insertion, a lattice created at
    rest, a hopper emptied to its floor: the first check refused those 3-D runs as a whole), a layer
    that moves along z, one particle off z = 0, a z that is not periodic, one particle: all analysed."""
    rng = np.random.default_rng(4)
    pos, vel = rng.random((200, 3)), rng.normal(size=(200, 3))
    still = vel.copy()
    still[:, 2] = 0.0
    per = (True, True, True)
    for axis, at in ((2, 0.5), (0, 0.0), (1, 0.0)):
        layer = pos.copy()
        layer[:, axis] = at
        rest = vel.copy()
        rest[:, axis] = 0.0
        with pytest.warns(UserWarning, match=f"all 200 particles lie in the plane {'xyz'[axis]} = {at:g} m and "
                                             f"none moves along {'xyz'[axis]}: a two-dimensional run"):
            check_three_dimensional(nd.Snapshot(layer, rest, 0.01, [(0, 1)] * 3, per))  # analysed, with a word
        with warnings.catch_warnings():  # at rest, or moving as one (a wall layer), or a few: nothing to say
            warnings.simplefilter("error")
            check_three_dimensional(nd.Snapshot(layer, np.zeros_like(vel), 0.01, [(0, 1)] * 3, per))
            wall = np.zeros_like(vel)
            wall[:, (axis + 1) % 3] = 0.5
            check_three_dimensional(nd.Snapshot(layer, wall, 0.01, [(0, 1)] * 3, per))
            check_three_dimensional(nd.Snapshot(layer[:9], rest[:9], 0.01, [(0, 1)] * 3, per))
    flat = pos.copy()
    flat[:, 2] = 0.0
    check_three_dimensional(nd.Snapshot(flat, vel, 0.01, [(0, 1)] * 3, per))  # moves along z
    off = flat.copy()
    off[7, 2] = 1e-9  # not the first, middle or last particle: the full comparison finds it
    check_three_dimensional(nd.Snapshot(off, still, 0.01, [(0, 1)] * 3, per))
    with pytest.warns(UserWarning, match=r"plane z = 0 m .* box's depth along z \(1 m\)"):  # z not periodic
        check_three_dimensional(nd.Snapshot(flat, still, 0.01, [(0, 1)] * 3, (True, True, False)))
    check_three_dimensional(nd.Snapshot(flat[:1], still[:1], 0.01, [(0, 1)] * 3, per))
    with pytest.raises(InputError, match="f.dump, frame 3: all 200 particles lie at z = 0 in a z-periodic box"):
        check_three_dimensional(nd.Snapshot(flat, still, 0.01, [(-0.5, 0.5)] * 3, per, source="f.dump, frame 3"))
    column = flat.copy()  # LAMMPS's signature with another axis in a plane too (one column; two particles
    column[:, 0] = 0.25  # sharing x): refused as before, not warned about along x
    column_v = still.copy()
    column_v[:, 0] = 0.0
    with pytest.raises(InputError, match="all 200 particles lie at z = 0 in a z-periodic box"):
        check_three_dimensional(nd.Snapshot(column, column_v, 0.01, [(-0.5, 0.5)] * 3, per))
    with pytest.raises(InputError, match="all 2 particles lie at z = 0 in a z-periodic box"):
        check_three_dimensional(nd.Snapshot(column[:2], column_v[:2], 0.01, [(-0.5, 0.5)] * 3, per))


def test_a_nan_centre_moves_nothing_and_warns_nothing():
    """A NaN centre made every reader that clips drifted centres (VTK, tables, archives) warn that particles
    less than a diameter outside the box were moved onto its face (advising --periodic) before the reader's
    own non-finite-positions error: NaN failed both tests that leave an axis alone. Nothing is outside here
    but that centre, which the reader then refuses: no warning, nothing moved. (An infinite centre was left
    alone before too: it is farther out than a diameter.)"""
    bad = np.nan
    from neqdiag.io.checks import drifted_in

    pos = np.array([[0.5, 0.5, 0.5], [0.2, 0.3, bad], [0.9, 0.1, 0.4]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = drifted_in(pos, np.array([[0.0, 1.0]] * 3), (False, False, False), np.full(3, 0.05), "f.vtp",
                         "VTK files")
    assert out is pos


def test_a_centre_drifted_beside_finite_ones_is_still_moved():
    """The same check still moves a centre less than a diameter out (the case it is for), with its warning."""
    from neqdiag.io.checks import drifted_in

    pos = np.array([[0.5, 0.5, 0.5], [0.2, 0.3, 1.01]])
    with pytest.warns(UserWarning, match="moved onto its face; VTK files carry no boundary flags"):
        out = drifted_in(pos, np.array([[0.0, 1.0]] * 3), (False, False, False), np.full(2, 0.05), "f.vtp",
                         "VTK files")
    assert out[1, 2] == 1.0 and pos[1, 2] == 1.01


def test_particles_in_a_corner_of_a_box_in_another_unit_are_said(tmp_path):
    """--box given in mm numbers (0 20 ...) for positions in metres: every particle in one corner cell of a
    20 m grid, analysed silently (p = 0 for every gradient criterion). Particles that span under a hundredth
    of the grid along every axis are now said; the same particles in their own box are not."""
    from neqdiag.grid import Grid
    from neqdiag.io.checks import check_span

    rng = np.random.default_rng(5)
    pos = rng.random((200, 3)) * [0.02, 0.01, 0.04]
    s = nd.Snapshot(positions=pos, velocities=np.zeros_like(pos), diameters=1e-3, box=[[0, 20], [0, 10], [0, 40]],
                    source="f.vtp, frame 0")
    with pytest.warns(UserWarning, match=r"f.vtp, frame 0: its 200 particles span at most 0.001 of the grid along "
                                         r"every axis \(.* m in 20 x 10 x 40 m\): are the box \(--box, or the file's\) "
                                         r"and the positions in the same unit\?"):
        check_span(s, Grid(bounds=s.box, shape=(4, 2, 8)))
    s = nd.Snapshot(positions=pos, velocities=np.zeros_like(pos), diameters=1e-3,
                    box=[[0, 0.02], [0, 0.01], [0, 0.04]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_span(s, Grid(bounds=s.box, shape=(4, 2, 8)))
        # a thin bed spans its box along x and y though not along z: not said
        flat = pos * [1, 1, 1e-3]
        check_span(nd.Snapshot(positions=flat, velocities=np.zeros_like(pos), diameters=1e-3,
                               box=[[0, 0.02], [0, 0.01], [0, 0.04]]), Grid(bounds=s.box, shape=(4, 2, 8)))


def test_the_span_check_of_many_particles_decides_on_all_of_them():
    """check_span looks at a sample of ~1000 particles first (its span bounds the whole's from below) and at
    all of them only where the sample is clustered: one particle away from a cluster of 100 000, outside the
    sample, still spans the grid (no warning); without it the cluster is said."""
    from neqdiag.grid import Grid
    from neqdiag.io.checks import check_span

    rng = np.random.default_rng(6)
    pos = rng.random((100_000, 3)) * 1e-4  # 1e-4 m of a 1 m grid
    pos[12_345] = [0.5, 0.5, 0.5]  # not a multiple of the sample's stride (97)
    grid = Grid(bounds=[[0, 1]] * 3, shape=(4, 4, 4))
    s = nd.Snapshot(positions=pos, velocities=np.zeros_like(pos), diameters=1e-5, box=[[0, 1]] * 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_span(s, grid)
    pos[12_345] = pos[0]
    s = nd.Snapshot(positions=pos, velocities=np.zeros_like(pos), diameters=1e-5, box=[[0, 1]] * 3)
    with pytest.warns(UserWarning, match="its 100000 particles span at most 0.0001 of the grid"):
        check_span(s, grid)


def test_the_geometric_bound_of_absurd_sizes_is_infinite_without_a_warning():
    """A radius of 2.2e100 m (a fuzzed dump; its frame is refused as a diameter wider than the box) made the
    bound's product overflow with numpy's RuntimeWarning before that error: the bound is inf, silently."""
    from neqdiag.grid import Grid

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert geometric_eps_bound([4.4e100], Grid(bounds=[[0, 0.01]] * 3, shape=(2, 2, 2))) == np.inf


@pytest.mark.parametrize("name", ["insert_4000.vtp", "insert_4000.vtk", "run.csv"])
def test_periodic_axes_given_as_the_command_line_gives_them(tmp_path, name):
    """``periodic="xy"`` (the letters of --periodic) for readers of files without a boundary: the table, VTK
    XML and legacy VTK readers took the string's characters as its flags, so 'xy' (two) failed deep in the
    drift check with an IndexError (and 'xyz' worked by accident); three flags still work, anything else is a
    NeqdiagError that says what is expected."""
    from neqdiag.io.box import periodic_flags

    if name == "run.csv":
        rng = np.random.default_rng(3)
        path = tmp_path / name
        np.savetxt(path, np.c_[rng.random((20, 3)) * [0.02, 0.01, 0.04], rng.normal(0, 0.1, (20, 3)),
                               np.full(20, 2e-4)], header="x y z vx vy vz radius", comments="")
    else:
        path = os.path.join(os.path.dirname(__file__), "..", "data", "liggghts", "post", name)
    box = [0, 0.02, 0, 0.01, 0, 0.04]
    for given, flags in [("xy", (True, True, False)), ("Z", (False, False, True)), ("", (False,) * 3),
                         ((1, 0, True), (True, False, True)), (np.array([False, True, False]), (False, True, False)),
                         ([1.0, 0.0, 0], (True, False, False))]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the VTK series' bounding-box note
            (s,) = list(nd.io.iter_frames(str(path), box=box, periodic=given))
        assert tuple(s.periodic) == flags == periodic_flags(given)
    for bad in ["xw", (True, False), [True] * 4, 3, ("x", "y", "z")]:
        with pytest.raises(NeqdiagError, match="periodic: expected"):
            list(nd.io.iter_frames(str(path), box=box, periodic=bad))
