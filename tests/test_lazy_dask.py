"""xarray's dask checks made lazy: no dask import for numpy work, dask arrays still recognised.

Each check runs in a fresh interpreter: the test session itself has imported
dask (the --scheduler tests), and whether a module is imported is
process-wide.
"""

import subprocess
import sys

import pytest

pytest.importorskip("dask.array")  # part of the test extra; without dask there is nothing to be lazy about


def _run(code):
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_an_analysis_does_not_import_dask(tmp_path):
    """A CLI run: read, analyse, write netCDF and JSON (xarray's own to_netcdf does import dask, for its
    scheduler; neqdiag writes through netCDF4)."""
    from neqdiag.io.lammps import write_lammps_dump
    from neqdiag.synthetic import Hole

    write_lammps_dump(tmp_path / "d.dump", [Hole((8, 8, 1), 20).sample(seed=k) for k in range(2)])
    argv = ["analyze", str(tmp_path / "d.dump"), "--cells", "8", "8", "1", "--restitution", "0.9",
            "-o", str(tmp_path / "o.nc"), "--summary", str(tmp_path / "o.json"), "--quiet"]
    got = _run(f"import sys\nfrom neqdiag.cli import main\nrc = main({argv!r})\nprint(rc, 'dask' in sys.modules)\n")
    assert got == ["0", "False"] and (tmp_path / "o.nc").exists()


def test_dask_arrays_are_still_dask_arrays_in_xarray():
    got = _run(
        "import neqdiag, xarray as xr\n"
        "import dask.array as da\n"
        "from xarray.namedarray.pycompat import array_type, mod_version\n"
        "a = xr.DataArray(da.ones(4, chunks=2), dims='x')\n"
        "print(a.chunks == ((2, 2),), isinstance(a.data, da.Array), isinstance(a.data, array_type('dask')),\n"
        "      float((a + 1).sum().compute()) == 8.0, str(mod_version('dask')) != '0.0.0',\n"
        "      xr.DataArray([1.0, 2.0]).chunk(1).chunks == ((1, 1),))\n")
    assert got == ["True"] * 6


def test_nothing_changed_when_dask_came_first():
    got = _run(
        "import dask.array, xarray\n"
        "from neqdiag._lazy_dask import install\n"
        "from xarray.namedarray import utils\n"
        "print(install(), getattr(utils.is_dask_collection, '_neqdiag_lazy', False))\n")
    assert got == ["False", "False"]
