"""The scenes on LIGGGHTS-PUBLIC 3.8.0 (`liggghts`, Debian/Ubuntu package), the default engine where installed.

Marked `liggghts` and deselected by default because the CI machine installs engines with pip only
(LAMMPS); run with `python -m pytest -m liggghts`. Without the executable these tests fail with the
install command (they never skip).
"""

import numpy as np
import pytest

from neqdiag.scenes import validate
from neqdiag.scenes.contact import contact_time

pytestmark = pytest.mark.liggghts


def test_liggghts_collision_restitution(tmp_path):
    """LIGGGHTS hooke from material constants gives e = 0.9 to 1 % for pair and wall impacts, and the k_n asked."""
    rows, meta = validate.check_collision(str(tmp_path), engine="liggghts")
    assert meta["engine_version"].startswith("LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0")
    for r in rows[:2]:
        assert abs(r["measured"] - 0.9) <= 0.01, r
    # the pair contact time is that of the requested k_n: Young's modulus was inverted correctly (+-1 step)
    c = meta["contact"]
    t_c = contact_time(c["k_n"], meta["particles"]["mass"] / 2, 0.9)
    assert abs(meta["measured"]["t_c_pair"] - t_c) <= c["dt"]


def test_liggghts_hcs_haff(tmp_path):
    """LIGGGHTS cooling: Haff's law within 3 % per frame, t_0 within 10 % of Enskog."""
    rows, info = validate.check_hcs(str(tmp_path), engine="liggghts", **validate.QUICK["hcs"])
    fit = info["theta0_fit"] / (1 + info["times"] / info["t0_fit"]) ** 2
    assert np.max(np.abs(info["theta"] / fit - 1)) < 0.03
    assert abs(rows[0]["difference"]) <= 0.10, rows[0]


def test_liggghts_bed(tmp_path):
    """LIGGGHTS bed (mesh floor on move/mesh wiggle): p < 1 for Kn_gran and Kn_vel; solids counted directly."""
    rows, _ = validate.check_bed(str(tmp_path), engine="liggghts", **validate.QUICK["bed"])
    for r in rows:
        if r["quantity"] in ("p(Kn_gran)", "p(Kn_vel)"):
            assert r["measured"] < 1.0
        if "direct count" in r["quantity"]:
            assert r["measured"] == r["predicted"], r
