"""Scenes on a real engine (LAMMPS from PyPI, the `dem` extra that `test` installs) against kinetic theory.

Each scene runs once per session at the quick sizes of neqdiag.scenes.validate.QUICK (about 20 s in
all on 2 cores); the tolerances are the ones written beside each check in validate.py (sampling error
from the sample size plus a stated model allowance). The slow variant (FULL) is marked `slow`.
"""

import json
import os

import numpy as np
import pytest

from neqdiag.cli import main
from neqdiag.scenes import validate
from neqdiag.scenes.kinetic import shear_temperature_ratio


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("scenes"))


@pytest.fixture(scope="session")
def collision(workdir):
    return validate.check_collision(workdir, engine="lammps")


@pytest.fixture(scope="session")
def hcs(workdir):
    return validate.check_hcs(workdir, engine="lammps", **validate.QUICK["hcs"])


@pytest.fixture(scope="session")
def shear(workdir):
    return validate.check_shear(workdir, runs=validate.QUICK["shear"])


@pytest.fixture(scope="session")
def bed(workdir):
    return validate.check_bed(workdir, engine="lammps", **validate.QUICK["bed"])


def _rows(rows, text):
    out = [r for r in rows if text in r["quantity"]]
    assert out, f"no row matching {text!r}"
    return out


def test_collision_restitution_matches_the_set_value(collision):
    """LAMMPS two-particle and wall impacts give back e = 0.9 to 1 % (damping from hooke_damping)."""
    rows, meta = collision
    for r in _rows(rows, "restitution"):
        assert abs(r["measured"] - 0.9) <= 0.01, r
    assert meta["engine_version"].startswith("LAMMPS (")


def test_collision_metadata_file(collision, workdir):
    """scene.json records engine, version, particles, stiffness, damping, time step and box."""
    _, meta = collision
    with open(os.path.join(workdir, "collision-lammps", "scene.json")) as fh:
        saved = json.load(fh)
    for key in ("engine", "engine_version", "particles", "contact", "box"):
        assert saved[key] == meta[key]
    assert set(saved["particles"]) >= {"d_p", "rho_p", "restitution", "friction"}
    assert set(saved["contact"]) >= {"k_n", "gamma_n", "dt", "t_c"}
    assert os.path.exists(saved["script"]) and os.path.exists(saved["log"])


def test_hcs_follows_haff_law(hcs):
    """theta(t) follows Haff's law within 3 % at every frame; the fitted t_0 is within 10 % of Enskog's."""
    rows, info = hcs
    t, th = info["times"], info["theta"]
    fit = info["theta0_fit"] / (1 + t / info["t0_fit"]) ** 2
    # 2000 particles: theta has a relative error sqrt(2/(3N)) = 1.8 %; 3 % is 1.6 sigma at worst over 12 frames
    assert np.max(np.abs(th / fit - 1)) < 0.03
    (r,) = _rows(rows, "Haff time")
    assert abs(r["difference"]) <= 0.10, r
    assert th[-1] < th[0] / 10  # cooled by more than a decade


def test_hcs_entropy_at_the_noise_floor(hcs):
    """In a cube below the vortex critical length, before clustering, I_s_T and I_s_vel match the noise
    floor (analytic and synthetic), and I_s exceeds I_s_e by that noise only (its row, within tolerance):
    the cooling term is the larger part of I_s."""
    rows, _ = hcs
    (r,) = _rows(rows, "vortex critical length")
    assert r["passed"] and r["measured"] < 0.8, r  # the quick scene keeps L / L_c = 0.69
    for r in _rows(rows, "t <= t_0"):
        assert abs(r["difference"]) <= r["tolerance"], r
    (r,) = _rows(rows, "(I_s - I_s_e)")
    # the floor's share at 31 particles per cell and e = 0.95 is 0.22 (it grows as 1/(1 - e^2))
    assert r["measured"] < 1.0


def test_shear_eps_dependence_of_kinetic_theory(shear):
    """The ratio of steady theta/(d gamma_dot)^2 between eps_s 0.2 and 0.3 matches seed 001 eq. 14."""
    rows, _ = shear
    (r,) = _rows(rows, "theta ratio")
    assert abs(r["difference"]) <= r["tolerance"], r


def test_shear_criteria_against_theory_with_dem_theta(shear):
    """I_s_vel / I_s_e measured by neqdiag equals eqs. 4.2/4.3 evaluated with the DEM's theta and gamma_dot."""
    rows, _ = shear
    for r in _rows(rows, "(DEM theta)"):
        assert abs(r["difference"]) <= r["tolerance"], r


def test_shear_theta_below_eq_14(shear):
    """Documented discrepancy: the DEM theta sits 15-30 % below eq. 14 at both solid fractions.

    A regression guard, not agreement: without eq. 4's anisotropy factor of J the prediction is
    within 8 % (rows '(eq. 14, J without ...)'); see docs/validation.md.
    """
    rows, runs = shear
    for run in runs:
        m = run["meta"]
        ratio = run["theta_ratio"].mean() / shear_temperature_ratio(m["eps_s"], 0.9)
        assert 0.70 < ratio < 0.85, (m["eps_s"], ratio)
    for r in _rows(rows, "J without"):
        assert abs(r["difference"]) <= r["tolerance"], r


def test_shear_kn_vel_flagged_at_zero_velocity_plane(shear):
    """Kn_vel > 0.1 in the cell on the plane u_x = 0, and equals d/(6 sqrt2 g0 eps |y|) at the edges."""
    rows, runs = shear
    for r in _rows(rows, "mid-plane"):
        assert r["measured"] == 1.0, r
    for r in _rows(rows, "Kn_vel at"):
        assert abs(r["difference"]) <= r["tolerance"], r
    for run in runs:
        assert run["meta"]["engine"] == "lammps"


def test_bed_heterogeneous_and_invalid_regions(bed):
    """Vibrated bed: eps_s and theta vary strongly with height, and p < 1 for Kn_gran and Kn_vel."""
    rows, _ = bed
    for r in _rows(rows, "row"):
        assert r["passed"], r
    for name in ("p(Kn_gran)", "p(Kn_vel)"):
        (r,) = _rows(rows, name)
        assert r["measured"] < 1.0, r


def test_bed_free_surface_cells_counted_like_the_seed(bed):
    """p's denominator is the direct count of cells with solids; one-particle cells are in it, at the cap."""
    rows, _ = bed
    for r in _rows(rows, "direct count"):
        assert r["measured"] == r["predicted"], r


def test_scene_cli_runs_lammps(tmp_path, capsys):
    """`neqdiag scene collision --engine lammps` leaves the script, log and scene.json."""
    out = tmp_path / "col"
    assert main(["scene", "collision", "--engine", "lammps", "-o", str(out)]) == 0
    assert "LAMMPS" in capsys.readouterr().out
    assert {"in.collision", "log.collision", "scene.json", "collision.txt"} <= set(os.listdir(out))
    assert main(["scene", "collision", "--engine", "lammps", "-o", str(out)]) == 2  # refuses to overwrite
    assert "--overwrite" in capsys.readouterr().err


def test_validation_report_written(tmp_path, collision, hcs, shear, bed):
    """The report lists every comparison with measured, predicted, difference and sample."""
    rows = collision[0] + hcs[0] + shear[0] + bed[0]
    path = tmp_path / "validation.md"
    validate.write_report(rows, {"mode": "quick", "engine": "lammps", "wall_s": 1.0}, str(path), "cmd")
    text = path.read_text()
    assert text.count("\n| ") == len(rows) + 2  # header, separator, one line per row
    assert "| measured | predicted | difference |" in text


@pytest.mark.slow
def test_full_validation(tmp_path):
    """The full-size validation (minutes): every row within tolerance except the documented eq. 14 ones."""
    rows, _ = validate.run_validation(str(tmp_path), full=True)
    bad = [r["quantity"] for r in rows if r["passed"] is False]
    assert all("eq. 14" in q for q in bad), bad


def test_friction_and_small_preset_run(tmp_path):
    """LAMMPS accepts the frictional contact (mu = 0.3) and the Geldart A preset (75 um); a head-on
    collision has no tangential motion, so e stays 0.9 to 1 %."""
    from neqdiag.scenes import run_scene

    m = run_scene("collision", str(tmp_path / "c"), engine="lammps", preset="geldart_a", friction=0.3)
    assert m["particles"]["d_p"] == 75e-6 and m["particles"]["friction"] == 0.3
    assert abs(m["measured"]["restitution_pair"] - 0.9) <= 0.01
