"""Invariances: Galilean (for I_s, Kn_frac, Kn_gran), rotation, unit system; 2-D and 3-D."""

import numpy as np
import pytest

import neqdiag as nd
from neqdiag.io.lammps import write_lammps_dump
from neqdiag.pipeline import analyze
from neqdiag.synthetic import Hole

INVARIANT = ["I_s", "I_s_T", "I_s_vel", "I_s_e", "Kn_frac", "Kn_gran"]


def _crit(snap, grid):
    return nd.compute_criteria(nd.bin_particles(snap, grid), restitution=0.9, criteria=list(nd.CRITERIA))


@pytest.mark.parametrize("cells", [(12, 12, 1), (8, 8, 8)])
def test_galilean_invariance(cells):
    """A uniform velocity 50 sqrt(theta) added to every particle changes neither I_s nor Kn_frac/Kn_gran."""
    sc = Hole(cells, 40)
    s = sc.sample(seed=1)
    a = _crit(s, sc.grid)
    s.velocities = s.velocities + np.array([5.0, -3.0, 2.0])
    b = _crit(s, sc.grid)
    for name in INVARIANT:
        # two-pass theta: round-off grows like (U / sqrt(theta))^2 * 1e-16 ~ 1e-12
        np.testing.assert_allclose(b[name].values, a[name].values, rtol=1e-8, err_msg=name)
    assert not np.allclose(b["Kn_vel"].values, a["Kn_vel"].values)  # Kn_vel is not invariant


@pytest.mark.parametrize("cells", [(10, 6, 1), (6, 8, 4)])
def test_rotation_by_90_degrees_about_z(cells):
    """x' = L_y - y, y' = x (velocities alike): values are permuted, not changed."""
    sc = Hole(cells, 40)
    s = sc.sample(seed=2)
    a = _crit(s, sc.grid)
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = sc.grid.bounds
    pos = np.column_stack([yhi - s.positions[:, 1], s.positions[:, 0], s.positions[:, 2]])
    vel = np.column_stack([-s.velocities[:, 1], s.velocities[:, 0], s.velocities[:, 2]])
    box = [(0.0, yhi - ylo), (xlo, xhi), (zlo, zhi)]
    r = nd.Snapshot(positions=pos, velocities=vel, diameters=s.diameters, box=box, periodic=(True,) * 3)
    grid = nd.Grid(box, (cells[1], cells[0], cells[2]), (True,) * 3)
    b = _crit(r, grid)
    for name in list(nd.CRITERIA):
        expected = a[name].values.transpose(1, 0, 2)[::-1]
        np.testing.assert_allclose(b[name].values, expected, rtol=1e-9, err_msg=name)


def test_cgs_input_gives_si_result(tmp_path):
    """The same particles dumped in cgs and read with --units cgs give the SI answer."""
    sc = Hole((8, 8, 1), 30)
    s = sc.sample(seed=3)
    write_lammps_dump(tmp_path / "si.dump", s, units="si")
    write_lammps_dump(tmp_path / "cgs.dump", s, units="cgs")
    a, _ = analyze(tmp_path / "si.dump", cells=(8, 8, 1), restitution=0.9)
    b, _ = analyze(tmp_path / "cgs.dump", cells=(8, 8, 1), restitution=0.9, units="cgs")
    for name in ["eps_s", "n", "theta", "u_x"] + list(nd.CRITERIA):
        # both files print 9 significant digits: values agree to ~1e-8
        np.testing.assert_allclose(b[name].values, a[name].values, rtol=1e-6, err_msg=name)
