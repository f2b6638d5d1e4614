"""neqdiag._xr: a frame's Datasets assembled directly are the ones xarray's constructor makes."""

import numpy as np
import pytest
import xarray as xr

from neqdiag._xr import grid_axes, on_axes
from neqdiag.grid import Grid

GRID = Grid(((0, 1), (0, 2), (0, 3)), (4, 3, 2))


def _data():
    rng = np.random.default_rng(0)
    return {"a": (("x", "y", "z"), rng.random(GRID.shape), {"units": "m"}),
            "b": xr.Variable(("x", "y", "z"), rng.random(GRID.shape)),
            "surface": (("x", "y"), rng.random(GRID.shape[:2]), {"long_name": "a per-column field"})}


def test_direct_dataset_is_the_constructors():
    like = grid_axes(GRID)
    ds = on_axes(_data(), like, attrs={"k": 1})
    ref = xr.Dataset(_data(), coords={a: like[a] for a in "xyz"}, attrs={"k": 1})
    assert ds.identical(ref) and list(ds.variables) == list(ref.variables)
    assert list(ds.xindexes) == ["x", "y", "z"] and dict(ds.sizes) == dict(ref.sizes)
    assert ds.isel(x=slice(1, 3)).identical(ref.isel(x=slice(1, 3)))  # the indexes work
    ds["y"].attrs["new"] = 2  # coordinates of its own: the cached grid axes stay as they were
    assert "new" not in grid_axes(GRID)["y"].attrs and grid_axes(GRID) is like


@pytest.mark.parametrize("bad", ["size", "dim", "coord name"])
def test_anything_else_goes_through_the_constructor(bad):
    """A wrong size, a dim that is not an axis or a variable named like an axis: xarray's own error or
    result, never a Dataset assembled wrong."""
    like, data = grid_axes(GRID), _data()
    if bad == "size":
        data["a"] = (("x", "y", "z"), np.zeros((5, 3, 2)))
        with pytest.raises(ValueError):
            on_axes(data, like)
    elif bad == "dim":
        data["a"] = (("x", "q"), np.zeros((4, 7)))
        ds = on_axes(data, like)
        assert ds.identical(xr.Dataset(data, coords={a: like[a] for a in "xyz"}))
    else:
        data["x"] = (("x",), np.arange(4.0))
        with pytest.raises(ValueError):
            on_axes(data, like)
