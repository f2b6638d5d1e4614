"""Incremental, atomic netCDF output of per-frame results.

Frames are appended to ``OUT.nc.part`` along an unlimited ``frame``
dimension and flushed after each frame; a variable ``frame_complete`` is
written last, so a run killed mid-frame leaves a file whose complete frames
are known. The finished file is renamed to ``OUT.nc``: a reader never sees a
half-written output under the final name. ``resume=True`` reopens the
``.part`` file and continues after its last complete frame.
"""

import contextlib
import json
import os

import netCDF4
import numpy as np
import xarray as xr

from ._atomic import check_replaceable
from .errors import NeqdiagError, OutputError
from .grid import AXES

__all__ = ["NetCDFFrameWriter", "part_path"]

_DIMS = ("frame",) + AXES


def _frame_chunks(var):
    """Whether ``var`` is stored in one chunk per frame (the layout :meth:`NetCDFFrameWriter._create` gives
    every per-frame field)."""
    chunks = var.chunking()
    return (isinstance(chunks, (list, tuple)) and len(chunks) == len(var.shape) > 1 and chunks[0] == 1
            and var.dimensions[0] == "frame" and tuple(chunks[1:]) == tuple(var.shape[1:]))


def _no_chunk_cache(var):
    """Keep no chunk of a per-frame field in memory; other variables cache one chunk.

    Each frame's chunk is written once, whole, and never reread. A chunk cache
    smaller than one chunk makes HDF5 write it straight from the array (a
    compressed chunk is filtered, written and freed at once) instead of copying
    it into the cache and holding the copy until the next frame's chunk
    evicts it. Those held copies (one frame of every field, ~6 MB at 30^3
    cells) sat in the heap through the next frame's reading and analysis,
    where they raised the peak memory and pinned freed space that the heap
    then could not hand back. A cache of size 0 would not do: netCDF then
    uses its default (tens of MB a variable), which keeps every frame
    written, so memory would grow with the number of frames.
    """
    chunks = var.chunking()
    if not isinstance(chunks, (list, tuple)):
        return
    one = int(np.prod(chunks)) * var.dtype.itemsize
    size = one - 1 if _frame_chunks(var) else one
    var.set_var_chunk_cache(size=max(size, 1), nelems=1, preemption=1.0)


def _in_file_order(var):
    """The values of an xarray Variable with its axes in the file's (x, y, z) order."""
    dims = var.dims
    order = tuple(a for a in AXES if a in dims)
    if dims == order:
        return var.values
    if len(order) != len(dims):  # a dimension the file does not have: xarray's own error
        return var.transpose(*order).values
    return np.transpose(var.values, [dims.index(a) for a in order])


def _put_frame(ncvar, k, values):
    """``ncvar[k] = values``, for plain arrays of the file's dtype, without netCDF4's per-call indexing work.

    ``Variable.__setitem__`` re-derives start/count/stride from the index and
    copies the array on every call (~0.1 ms a variable, most of a frame's
    write). ``_put`` is the method it ends in (present since netCDF4 1.0);
    used with the same start/count the file receives the same bytes (see
    tests/test_output.py). Without it, fall back to the public indexing.
    """
    put = getattr(ncvar, "_put", None)
    data = np.ascontiguousarray(values, dtype=ncvar.dtype).reshape((1,) + np.shape(values))
    if put is None or data.shape[1:] != ncvar.shape[1:]:
        ncvar[k] = values
        return
    start = np.zeros(data.ndim, dtype=np.intp)
    start[0] = k
    put(data, start, np.array(data.shape, dtype=np.intp), np.ones(data.ndim, dtype=np.intp))


_REPLICATE_PARTS = ("valid", "solids", "hist")  # bootstrap_frame's arrays per criterion, in its order


def part_path(path):
    """Name of the in-progress file for ``path``."""
    return os.fspath(path) + ".part"


def _nc_attr(v):
    if isinstance(v, (bool, np.bool_)):
        return np.int8(v)
    if isinstance(v, (list, tuple)):
        return np.asarray(v)
    return v


class NetCDFFrameWriter:
    """Append per-frame Datasets (dims x, y, z) to a netCDF file.

    Parameters
    ----------
    path : str
        Final output name.
    overwrite : bool
        Replace an existing final file.
    resume : bool
        Continue an interrupted run from ``path + '.part'``.
    compress : bool
        zlib-compress the variables (level 1).
    """

    def __init__(self, path, *, overwrite=False, resume=False, compress=False):
        self.path = os.fspath(path)
        # zlib costs ~7x the write time of a frame for ~1.4x smaller files
        # (float fields compress poorly): off unless asked for.
        self.compress = bool(compress)
        self.part = part_path(self.path)
        check_replaceable(self.path)
        check_replaceable(self.part)
        if os.path.exists(self.path) and not overwrite:
            raise NeqdiagError(f"{self.path}: exists; pass --overwrite to replace it")
        directory = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(directory, exist_ok=True)
        self._nc = None
        self.n_done = 0
        # the options the frames are analysed with (a JSON text, set by the pipeline before the first
        # frame): kept in the file, so that a resumed run can refuse other ones
        self.options = None
        if resume and os.path.exists(self.part):
            self._open_existing()
        elif os.path.exists(self.part):
            os.remove(self.part)

    def _open_existing(self):
        try:
            nc = netCDF4.Dataset(self.part, "a")
        except OSError as exc:
            raise NeqdiagError(f"{self.part}: cannot resume, the partial file is unreadable ({exc})") from None
        done = nc.variables["frame_complete"][:] if "frame_complete" in nc.variables else []
        # a frame whose flag was never written (killed inside it) is masked: not complete (np.asarray
        # dropped the mask, and its fill value counted as complete: every later --resume was refused)
        done = np.ma.filled(np.ma.asarray(done), 0)
        # frames are written in order: the complete ones are a prefix
        self.n_done = int(np.argmin(done)) if np.any(done == 0) else int(len(done))
        if not self.n_done:  # killed before its first frame was complete (even while the file was being
            # laid out, its variables not all made): nothing to keep, begin a new file
            nc.close()
            os.remove(self.part)
            return
        for var in nc.variables.values():
            _no_chunk_cache(var)
        self._nc = nc

    def iter_completed(self):
        """The frames already in the file, one Dataset (dims x, y, z) at a time: a resumed run's memory
        does not grow with the frames it reads back."""
        if self.n_done == 0:
            return
        self._nc.sync()
        with xr.open_dataset(self.part, engine="netcdf4", cache=False) as ds:
            for k in range(self.n_done):
                try:
                    frame = ds.isel(frame=k).load()
                except (RuntimeError, OSError, ValueError) as exc:  # netCDF/HDF5's errors on damaged data
                    raise NeqdiagError(
                        f"{self.part}: cannot resume: frame {k}, marked complete, cannot be read back ({exc}); a "
                        "run killed outright (SIGKILL, a crash) can leave HDF5's records of the last frames "
                        "damaged: rerun without --resume") from None
                yield frame

    def stored_replicates(self, frame, criteria):
        """The bootstrap replicates written with a frame read back by :meth:`iter_completed`, as
        :func:`neqdiag.uncertainty.bootstrap_frame` gave them; None where the file holds none."""
        names = [f"bootstrap_{part}_{c}" for c in criteria for part in _REPLICATE_PARTS]
        if not criteria or not all(n in frame.variables for n in names):
            return None
        return {c: tuple(frame.variables[f"bootstrap_{part}_{c}"].values.astype(np.float64)
                         for part in _REPLICATE_PARTS) for c in criteria}

    def written_timesteps(self):
        """The timesteps of the frames already in the file (a resumed run checks that its inputs give the
        same first frames)."""
        if self._nc is None or not self.n_done:
            return []
        return [int(t) for t in np.ma.filled(self._nc.variables["timestep"][: self.n_done], -1)]

    def written_counts(self, k):
        """Frame k's particle count per cell as written (axes in the file's x, y, z order), or None: what a
        resumed run compares its inputs' frame with (the same particles give the same counts, exactly)."""
        if self._nc is None or k >= self.n_done or "count" not in self._nc.variables:
            return None
        return np.ma.filled(self._nc.variables["count"][k], np.nan).astype(np.float64)

    def stored_options(self):
        """The options the file's frames were analysed with (a dict), or None (a file written before they
        were kept, or none yet)."""
        if self._nc is None or "neqdiag_options" not in self._nc.ncattrs():
            return None
        return json.loads(self._nc.getncattr("neqdiag_options"))

    def replicates_stored(self):
        """Bootstrap replicates per frame in the file (0: none)."""
        if self._nc is None or "replicate" not in self._nc.dimensions:
            return 0
        return len(self._nc.dimensions["replicate"])

    def _create_replicates(self, nc, replicates):
        """Variables for a frame's bootstrap replicates (read back by a resumed run: its intervals are
        then those of an uninterrupted run)."""
        sizes = {h.shape for _, _, h in replicates.values()}
        if len(sizes) != 1:  # criteria binned differently: not stored (a resumed run then gives no intervals)
            return
        n_boot, n_bins = sizes.pop()
        nc.createDimension("replicate", n_boot)
        nc.createDimension("pdf_bin", n_bins)
        what = {"valid": "valid cells", "solids": "cells with solids", "hist": "PDF histogram counts"}
        for c in replicates:
            for part in _REPLICATE_PARTS:
                dims = ("frame", "replicate") + (("pdf_bin",) if part == "hist" else ())
                var = nc.createVariable(f"bootstrap_{part}_{c}", "i4", dims, zlib=self.compress, complevel=1,
                                        chunksizes=(1, n_boot) + ((n_bins,) if part == "hist" else ()))
                var.setncatts({"long_name": f"{c}: {what[part]} of each bootstrap replicate of the frame "
                                            "(kept so that a resumed run gives the same confidence intervals)"})

    def _create(self, ds, replicates=None):
        nc = netCDF4.Dataset(self.part, "w", format="NETCDF4")
        nc.createDimension("frame", None)
        for a in AXES:
            nc.createDimension(a, ds.sizes[a])
            var = nc.createVariable(a, "f8", (a,))
            var[:] = ds[a].values
            var.setncatts({k: _nc_attr(v) for k, v in ds[a].attrs.items()})
        for name, dtype, attrs in (("time", "f8", {"units": "s", "long_name": "simulation time"}),
                                   ("timestep", "i8", {"long_name": "integration step"}),
                                   ("frame_complete", "i1", {"long_name": "1 once the frame is fully written"})):
            var = nc.createVariable(name, dtype, ("frame",))
            var.setncatts(attrs)
        for name, da in ds.data_vars.items():
            dtype = "i4" if np.issubdtype(da.dtype, np.integer) else "f8"
            dims = ("frame",) + tuple(a for a in AXES if a in da.dims)  # e.g. a per-column bed surface
            chunks = (1,) + tuple(ds.sizes[a] for a in dims[1:])
            var = nc.createVariable(name, dtype, dims, zlib=self.compress, complevel=1, chunksizes=chunks)
            _no_chunk_cache(var)
            var.setncatts({k: _nc_attr(v) for k, v in da.attrs.items()})
            var.setncattr("coordinates", "time timestep")
        nc.setncatts({k: _nc_attr(v) for k, v in ds.attrs.items()})
        if self.options is not None:
            nc.setncattr("neqdiag_options", self.options)
        if replicates:
            self._create_replicates(nc, replicates)
        self._nc = nc

    def write(self, ds, *, time, timestep, replicates=None):
        """Append one frame; ``replicates`` (:func:`neqdiag.uncertainty.bootstrap_frame`'s result) go with it."""
        try:
            self._write(ds, time, timestep, replicates)
        except (RuntimeError, OSError) as exc:  # netCDF/HDF5's errors: a full disk, a file system gone
            kept = (f"; the {self.n_done} frame(s) written before are kept there: the same command with --resume "
                    "continues once there is room") if self.n_done else ""
            raise OutputError(f"{self.part}: cannot write frame {self.n_done}: {exc} (is the disk full?){kept}") from None

    def _write(self, ds, time, timestep, replicates=None):
        if self._nc is None:
            self._create(ds, replicates)
        nc, k = self._nc, self.n_done
        for name, var in ds.data_vars.variables.items():  # Variables: no DataArray per field
            if name not in nc.variables:
                raise NeqdiagError(f"{self.part}: variable {name} is not in the file being resumed; "
                                   "rerun without --resume")
            _put_frame(nc.variables[name], k, _in_file_order(var))
        for c, parts in (replicates or {}).items():  # a file begun without them (resumed) takes none
            for part, values in zip(_REPLICATE_PARTS, parts):
                var = nc.variables.get(f"bootstrap_{part}_{c}")
                if var is not None and var.shape[1:] == np.shape(values):
                    _put_frame(var, k, np.asarray(values))
        _put_frame(nc.variables["time"], k, np.float64(time))
        _put_frame(nc.variables["timestep"], k, np.int64(timestep))
        _put_frame(nc.variables["frame_complete"], k, np.int8(1))  # written last: marks the frame complete
        nc.sync()
        self.n_done += 1

    def write_static(self, ds):
        """Add variables without a frame dimension (e.g. a table of bubbles) once, at the end."""
        nc = self._nc
        for dim, n in ds.sizes.items():
            if dim not in nc.dimensions:
                nc.createDimension(dim, n)
        for name, da in ds.data_vars.items():
            if name in nc.variables:  # a resumed file written before the end keeps none; be safe
                continue
            dtype = "i4" if np.issubdtype(da.dtype, np.integer) else "f8"
            var = nc.createVariable(name, dtype, da.dims)
            var.setncatts({k: _nc_attr(v) for k, v in da.attrs.items()})
            if da.size:
                var[:] = da.values
        nc.sync()

    def set_attrs(self, attrs):
        if self._nc is not None:
            self._nc.setncatts({k: _nc_attr(v) for k, v in attrs.items()})

    def close(self, *, success, discard=False, rename=True):
        """Close; on success rename the partial file to the final name.

        ``discard`` (a run stopped by bad input, not interrupted) removes the partial file,
        so that a failed run leaves no output behind; an interrupted run keeps it for --resume.
        ``rename=False`` leaves the complete file under its partial name for :meth:`commit`: the
        command line writes the summary and figures first (read from ``part``), so that a run
        stopped before all its outputs exist leaves a ``.part`` that ``--resume`` finishes, not an
        OUT.nc without its summary that only ``--overwrite`` (every frame again) could replace.
        """
        if self._nc is not None:
            nc, self._nc = self._nc, None
            try:
                nc.close()  # flushes what is left: can fail like a write
            except (RuntimeError, OSError) as exc:
                if success:  # the file is not complete: leave nothing behind
                    with contextlib.suppress(OSError):
                        os.remove(self.part)
                    raise NeqdiagError(f"{self.part}: cannot finish the file: {exc} (is the disk full?)") from None
        if not success and discard and os.path.exists(self.part):
            os.remove(self.part)
        if success:
            if not os.path.exists(self.part):
                raise NeqdiagError("no frame was written")
            if rename:
                self.commit()

    def commit(self):
        """Rename the closed, complete partial file to the final name."""
        try:
            os.replace(self.part, self.path)
        except OSError as exc:
            raise NeqdiagError(f"{self.part}: cannot rename it to {self.path}: {exc.strerror or exc}") from None
