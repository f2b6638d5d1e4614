"""Snapshot validation: each refusal names the first offending particle; valid extremes pass.

The checks run as reductions first (a finite sum, the extreme values) and
fall back to the element-wise test only on failure; these cases sit on both
sides of each shortcut.
"""

import numpy as np
import pytest

from neqdiag import Snapshot
from neqdiag.errors import NeqdiagError
from neqdiag.snapshot import SPEED_OF_LIGHT

BOX = [[0, 1], [0, 1], [0, 1]]


def snap(n=4, **kw):
    rng = np.random.default_rng(0)
    args = dict(positions=rng.random((n, 3)), velocities=rng.standard_normal((n, 3)), diameters=0.01, box=BOX,
                periodic=(True, True, False), source="f.dump, frame 3")
    args.update(kw)
    return Snapshot(**args)


@pytest.mark.parametrize("name", ["positions", "velocities", "omegas"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_vector_names_first_particle(name, bad):
    arr = np.zeros((4, 3))
    arr[2, 1] = bad
    arr[3, 0] = bad
    with pytest.raises(NeqdiagError, match=rf"non-finite {name} in f.dump, frame 3 \(first at particle index 2\)"):
        snap(**{name: arr})


def test_finite_values_whose_sum_overflows_are_accepted():
    masses = np.full(4, 1e308)  # every mass finite, their sum is not
    s = snap(masses=masses)
    assert np.array_equal(s.masses, masses)


def test_inf_minus_inf_in_one_array_is_refused():
    m = np.array([1.0, np.inf, -np.inf, 1.0])  # the sum is NaN: refused as non-finite, first at index 1
    with pytest.raises(NeqdiagError, match=r"non-finite masses .*index 1\)"):
        snap(masses=m)


def test_non_positive_diameter_and_mass():
    d = np.array([0.01, 0.01, 0.0, -1.0])
    with pytest.raises(NeqdiagError, match="particle index 2 has 0.0"):
        snap(diameters=d)
    with pytest.raises(NeqdiagError, match="masses must be positive"):
        snap(masses=np.array([1.0, 1.0, 1.0, 0.0]))


def test_speed_of_light_boundary():
    v = np.zeros((4, 3))
    v[1] = [0.9 * SPEED_OF_LIGHT, 0, 0]  # one component up to 0.9 c: a speed below c, accepted
    snap(velocities=v)
    v[1] = [0.6 * SPEED_OF_LIGHT] * 3  # each component below c, the speed sqrt(3) * 0.6 c = 1.04 c is not
    with pytest.raises(NeqdiagError, match="velocity of particle index 1 in f.dump, frame 3"):
        snap(velocities=v)
    v[1] = [SPEED_OF_LIGHT, 0, 0]
    with pytest.raises(NeqdiagError, match="particle index 1"):
        snap(velocities=v)


def test_volume_overflow():
    d = np.array([0.01, 1e100, 1e103, 0.01])  # (1e100)^3 is finite, (1e103)^3 overflows
    with pytest.raises(NeqdiagError, match="diameter of particle index 2 .* volume overflows"):
        snap(diameters=d)
    snap(diameters=np.array([0.01, 1e100, 0.01, 0.01]), periodic=(False,) * 3)


def test_periodic_reach():
    pos = np.full((4, 3), 0.5)
    pos[3, 0] = 2e9  # more than 1e9 box lengths from a periodic box
    pos[1, 0] = -2e9
    with pytest.raises(NeqdiagError, match=r"x = -2e\+09 m \(particle index 1"):
        snap(positions=pos)
    pos[1, 0] = pos[3, 0] = 0.9e9  # within reach: accepted (the reader wraps it)
    snap(positions=pos)
    pos = np.full((4, 3), 0.5)
    pos[0, 2] = 5e9  # z is not periodic: the snapshot leaves it to the box check of the readers
    snap(positions=pos)


def test_empty_snapshot():
    s = snap(n=0, positions=np.zeros((0, 3)), velocities=np.zeros((0, 3)), masses=np.zeros(0))
    assert s.n_particles == 0


def test_several_faults_give_the_first_check_s_error():
    """The checks run on extremes first; which error a frame with several faults gets is unchanged:
    non-finite (positions, velocities, diameters, masses, omegas in turn), diameter sign, speed,
    volume, box, periodic reach, mass sign."""
    v = np.zeros((4, 3))
    v[1, 2] = np.nan
    with pytest.raises(NeqdiagError, match="non-finite velocities"):
        snap(velocities=v, diameters=np.array([0.01, -1, 0.01, 0.01]))
    with pytest.raises(NeqdiagError, match=r"non-finite diameters .*index 3\)"):
        snap(diameters=np.array([0.01, 0.0, 0.01, np.inf]))
    fast = np.zeros((4, 3))
    fast[2, 0] = SPEED_OF_LIGHT
    with pytest.raises(NeqdiagError, match="velocity of particle index 2"):
        snap(velocities=fast, diameters=np.array([0.01, 1e103, 0.01, 0.01]), box=[[0, 1], [0, 1], [1, 0]])
    far = np.full((4, 3), 0.5)
    far[1, 1] = 3e9
    with pytest.raises(NeqdiagError, match=r"y = 3e\+09 m \(particle index 1"):
        snap(positions=far, masses=np.array([1.0, 0.0, 1.0, 1.0]))


def test_periodic_reach_on_a_thin_axis():
    """The extremes of all coordinates do not settle a thin periodic axis: the axis itself decides."""
    box = [[0, 1], [0, 1e-10], [0, 1]]  # reach along y: 1e9 x 1e-10 m = 0.1 m
    pos = np.column_stack([np.full(4, 0.9), np.full(4, 5e-11), np.full(4, 0.5)])
    snap(positions=pos, box=box, periodic=(True, True, True))  # x = 0.9 m is far for y, not for x
    pos[2, 1] = 0.2  # 2e9 box lengths along y
    with pytest.raises(NeqdiagError, match=r"y = 0.2 m \(particle index 2"):
        snap(positions=pos, box=box, periodic=(True, True, True))
    snap(positions=pos, box=box, periodic=(True, False, True))  # y not periodic: no reach to keep


@pytest.mark.parametrize("where", [10, 2730, 4999])  # in the first block, where a block ends, in the rest
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_large_arrays_non_finite_and_extremes(where, bad):
    """5000 x 3 values: the checks of positions and velocities run on sums of squares of 8192-value
    blocks (and the 2808 left over); each fault is still found, each extreme still passes."""
    n = 5000
    for name in ("positions", "velocities"):
        arr = np.random.default_rng(1).random((n, 3))
        arr[where, 1] = bad
        with pytest.raises(NeqdiagError, match=rf"non-finite {name} .*\(first at particle index {where}\)"):
            snap(n=n, **{name: arr})
    v = np.zeros((n, 3))
    v[where] = [0.6 * SPEED_OF_LIGHT] * 3  # each component below c, the speed is not
    with pytest.raises(NeqdiagError, match=f"velocity of particle index {where} in"):
        snap(n=n, velocities=v)
    v[where] = [0.55 * SPEED_OF_LIGHT, 0, 0]  # a speed of 0.55 c: its square alone is above (c/2)^2, accepted
    snap(n=n, velocities=v)
    pos = np.full((n, 3), 0.5)
    pos[where, 2] = 1e200  # finite, its square overflows: z is not periodic, accepted here
    snap(n=n, positions=pos)
    pos[where, 0] = -1e200
    with pytest.raises(NeqdiagError, match=rf"x = -1e\+200 m \(particle index {where}"):
        snap(n=n, positions=pos)
    pos = np.full((n, 3), 0.5)
    pos[where, 0] = 1e-170  # its square underflows to 0: still a position inside the box
    snap(n=n, positions=pos)
