"""A frame's Datasets on the grid's axes, built without xarray's merge.

The pipeline makes several Datasets a frame (binned fields, criteria, the
frame's result), all on the same x, y, z coordinates. ``xr.Dataset(data,
coords=...)`` aligns and merges its arguments and makes new indexes every
time: about a quarter of a frame's time outside the C kernels at 30^3 cells.
Where nothing can conflict (new names, dims among the axes, sizes of the
axes) the Dataset is assembled directly from its variables, the axes'
coordinate variables and their indexes, which is what the constructor would
produce; anything else goes through the constructor, which raises its own
errors. tests/test_xr.py checks both give identical Datasets.
"""

import functools

import xarray as xr

from .grid import AXES

__all__ = ["on_axes", "grid_axes"]

# Dataset._construct_direct (variables, coord names, dims, attrs, indexes) has been xarray's own way of
# assembling a Dataset from parts since 0.16; without it, the public constructor.
_DIRECT = hasattr(xr.Dataset, "_construct_direct")


def _variable(spec):
    return spec if isinstance(spec, xr.Variable) else xr.Variable(*spec)


@functools.lru_cache(maxsize=16)
def grid_axes(grid):
    """A Dataset holding only the cell-centre coordinates of ``grid`` (made once per grid).

    Every frame's Dataset shares these coordinates' values and indexes (their attrs are copied): like
    xarray's own indexes, they are not to be changed in place."""
    return xr.Dataset(coords=grid.coords())


def on_axes(data, like, attrs=None):
    """``xr.Dataset(data, coords={a: like[a] for a in AXES}, attrs=attrs)``.

    Parameters
    ----------
    data : dict
        Name -> xr.Variable or (dims, values[, attrs]) on some of the axes x, y, z.
        It may hold ``like``'s own coordinate variables (``like.variables['x']``):
        they keep their place among the variables, as in a merge with ``like``;
        otherwise the coordinates come last, as the constructor puts them.
    like : xarray.Dataset
        Whose x, y, z coordinates (with their indexes) the result takes.
    attrs : dict, optional
    """
    variables = {name: _variable(spec) for name, spec in data.items()}
    sizes = {a: like.sizes.get(a) for a in AXES}
    plain = _DIRECT and all(a in like.xindexes for a in AXES)
    plain = plain and all(variables[a] is like.variables[a] for a in AXES if a in variables)
    plain = plain and all(d in sizes and n == sizes[d] for v in variables.values() for d, n in v.sizes.items())
    if not plain:
        variables = {k: v for k, v in variables.items() if not (k in AXES and v is like.variables.get(k))}
        return xr.Dataset(variables, coords={a: like[a] for a in AXES}, attrs=attrs)
    for a in AXES:  # a shallow copy: the new Dataset's coordinates have attrs of their own
        variables[a] = like.variables[a].copy(deep=False)
    return xr.Dataset._construct_direct(variables, set(AXES), dims=dict(sizes), attrs=dict(attrs or {}),
                                        indexes={a: like.xindexes[a] for a in AXES})
