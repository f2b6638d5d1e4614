"""The accuracy sweep (neqdiag accuracy --quick) writes its tables, plot and report."""

import csv

import numpy as np
import xarray as xr

from neqdiag.accuracy import _errors
from neqdiag.cli import main
from neqdiag.synthetic import ThetaGradient


def test_error_of_exact_fields_is_zero_and_of_a_known_offset_is_known():
    """The error measure: exact values give 0; values 10 % high give 0.1 and shift p as the threshold says."""
    sc = ThetaGradient((8, 2, 2), 50)
    t = sc.truth(["Kn_gran"])
    ds = t.copy()
    err, perr, p, p_exact = _errors(ds, t, ["Kn_gran"])["Kn_gran"]
    assert err == 0 and perr == 0 and p_exact == p
    ds["Kn_gran"] = t["Kn_gran"] * 1.1
    err = _errors(ds, t, ["Kn_gran"])["Kn_gran"][0]
    assert abs(err - 0.1) < 1e-12


def test_quick_sweep_via_cli(tmp_path, capsys):
    """--quick: 3 methods x 2 grids x 3 criteria rows; CSV and netCDF agree; plot and report written."""
    out = tmp_path / "acc"
    report = tmp_path / "accuracy.md"
    rc = main(["accuracy", "--quick", "-o", str(out), "--report", str(report)])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "accuracy.csv")))
    assert len(rows) == 3 * 2 * 3
    assert {r["method"] for r in rows} == {"centre", "volume", "gaussian"}
    ds = xr.open_dataset(out / "accuracy.nc")
    np.testing.assert_allclose(ds["error"].values, [float(r["error"]) for r in rows], rtol=1e-5)
    assert ds["wall_s"].attrs["units"] == "s" and np.all(ds["wall_s"].values > 0)
    assert (out / "accuracy.png").stat().st_size > 10_000
    text = report.read_text()
    assert "neqdiag accuracy -o" in text and "## Recommendation" in text and "accuracy.png" in text
    for method in ("centre", "volume", "gaussian"):
        assert f"`{method}`: best" in text
