"""Keep xarray from importing dask to learn that a numpy array is not a dask array.

xarray (2023 onwards) asks, for every array it wraps, whether it is a dask
array: ``isinstance(data, array_type("dask"))`` and ``is_dask_collection``.
Where dask is installed, the first such question imports dask and
dask.array, ~0.4 s of every fresh process (a third of a short CLI run)
spent on data that never is a dask array.

:func:`install` answers both questions without the import while dask has
not been imported, with dask's own answers: no object can be a dask array
before dask.array is imported, and dask calls an object without a callable
``__dask_graph__`` no collection. Once the program imports dask (a
``--scheduler`` run, a user's notebook) the questions go to dask as before.
Anything else xarray asks about dask (its version, the module) imports it
for real. Where xarray's internals differ from what this expects, nothing
is changed.
"""

import sys

__all__ = ["install"]


class _LazyArrayMeta(type):
    def __instancecheck__(cls, obj):
        array = getattr(sys.modules.get("dask.array"), "Array", None)  # None while dask.array imports
        return array is not None and isinstance(obj, array)

    def __subclasscheck__(cls, sub):
        array = getattr(sys.modules.get("dask.array"), "Array", None)
        return array is not None and issubclass(sub, array)


class _LazyDaskArray(metaclass=_LazyArrayMeta):
    """Stands for dask.array.Array in isinstance checks, without importing it."""


class _LazyDaskModule:
    """xarray's cached record of the dask module: the array type is lazy, the rest imports dask."""

    type = (_LazyDaskArray,)

    def __init__(self, pycompat):
        self._pycompat = pycompat

    def __getattr__(self, name):  # module, version, available: the real record, made once
        real = self._pycompat.DuckArrayModule("dask")
        self._pycompat._cached_duck_array_modules["dask"] = real
        return getattr(real, name)


def install():
    """Make xarray's dask checks lazy (see the module docstring); True if installed."""
    if "dask" in sys.modules:
        return False  # already paid for
    try:
        from xarray.namedarray import pycompat, utils
    except ImportError:
        return False
    cache = getattr(pycompat, "_cached_duck_array_modules", None)
    original = getattr(utils, "is_dask_collection", None)
    if not (isinstance(cache, dict) and hasattr(pycompat, "DuckArrayModule") and callable(original)):
        return False
    if "dask" in cache or getattr(original, "_neqdiag_lazy", False):
        return False

    def is_dask_collection(x):
        if "dask" not in sys.modules and not callable(getattr(x, "__dask_graph__", None)):
            return False  # dask.base.is_dask_collection's answer, without importing dask
        return original(x)

    is_dask_collection._neqdiag_lazy = True
    cache["dask"] = _LazyDaskModule(pycompat)
    utils.is_dask_collection = is_dask_collection
    return True
