"""The whole analysis: dumps -> cell fields -> criteria -> statistics -> files."""

import glob
import hashlib
import json
import os
import warnings

import numpy as np
import xarray as xr

from . import __version__
from ._atomic import atomic_path
from ._xr import on_axes
from .binning import bin_particles, bin_with_cells
from .criteria import compute_criteria, expand_criteria
from .errors import NeqdiagError
from .flags import FLAGS, count_flags
from .grid import AXES, Grid
from .io import iter_frames, iter_resumed
from .io.checks import cell_theta_floor, check_solid_fraction, check_span, check_three_dimensional
from .noise import FLOOR_CRITERIA, FLOOR_QUANTILE, floor_fields, method_kappa
from .stats import CAP, THRESHOLD, CriterionStats
from .threads import limited
from .uncertainty import CI_METHOD, bootstrap_frame, combine_replicates

try:  # the statistics' count of cells below the noise floor in one pass (built where a compiler exists)
    from ._ext._fastcrit import below_count as _below_count
except ImportError:  # pragma: no cover - exercised where the extension is not built
    _below_count = None

__all__ = ["analyze", "analyze_frame", "analyze_frames", "write_netcdf", "write_summary", "expand_inputs"]


def _run_options(options):
    """The options that decide a frame's values, as plain JSON values (kept in a written file)."""
    def plain(v):
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple, np.ndarray)):
            return [plain(x) for x in v]
        if isinstance(v, (np.integer, np.floating, np.bool_)):
            return v.item()
        return v if v is None or isinstance(v, (bool, int, float, str)) else str(v)

    return plain(options)


def _check_resumed_options(writer, options, keys=None):
    """Refuse to resume a file whose frames were analysed with other options (their frames and these
    would be pooled as one run); a file written before the options were kept is not checked. ``keys``: only
    those options (the grid and the mapping, before the frames' contents are compared)."""
    stored = writer.stored_options()
    if stored is None:
        return
    differ = [k for k in sorted(set(stored) | set(options)) if stored.get(k) != options.get(k)
              and (keys is None or k in keys)]
    if differ:
        said = "; ".join(f"{k}: {stored.get(k)!r} there, {options.get(k)!r} now" for k in differ[:4])
        raise NeqdiagError(f"{writer.part}: its frames were analysed with other options ({said}); resume with "
                           "the options of that run, or start again without --resume")


def expand_inputs(inputs):
    """Expand globs; keep explicit names in the order given. A file named twice (``a.dump ./a.dump``, or
    by a glob and by name) is read once, with a warning: its frames would count twice in p. A name that is
    an existing path is that path, though it holds ``*?[`` (``run[1].dump``, as a shell's expansion passes
    it; as a pattern it matched nothing, or other files)."""
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    out, seen = [], {}
    for item in inputs:
        item = os.fspath(item)
        pattern = any(ch in item for ch in "*?[") and not os.path.lexists(item)
        matches = sorted(glob.glob(item)) if pattern else [item]
        if not matches:
            raise NeqdiagError(f"{item}: no file matches")
        for path in matches:
            real = os.path.realpath(path)
            if real in seen:
                warnings.warn(f"{path}: given twice (also as {seen[real]}): read once", stacklevel=2)
                continue
            seen[real] = path
            out.append(path)
    if not out:
        raise NeqdiagError("no input files given")
    return out


# bytes a cell of the grid takes in one process's analysis (fields, criteria, noise floors, statistics and
# their work arrays): measured 380-450 on grids of 120^3 to 250^3 cells (more on small ones, where the
# process's own ~130 MB dominate). A grid refused needs about that much more than the machine has, where
# numpy would otherwise allocate until the system kills the process; one just below may still not fit
BYTES_PER_CELL = 400


def check_grid_memory(grid, processes=1):
    """Refuse a grid whose analysis cannot fit in this machine's memory (``processes`` each hold one).

    Below :data:`~neqdiag.grid.MAX_CELLS` a grid may still need more than the machine has: 400^3 cells
    take ~26 GB, which grew until the system killed the process on a 24 GB machine.
    """
    from .binning import _memory_bytes

    total = _memory_bytes()
    need = grid.n_cells * BYTES_PER_CELL * max(1, int(processes))
    if need <= total:
        return
    nx, ny, nz = grid.shape
    each = f" in each of {processes} processes" if processes > 1 else ""
    fewer = "fewer cells or fewer --workers" if processes > 1 else "fewer cells"
    raise NeqdiagError(f"cells {nx} x {ny} x {nz} ({grid.n_cells:.3g}): the analysis holds about "
                       f"{BYTES_PER_CELL / 1000:.1f} kB a cell{each}, {need / 2**30:.1f} GiB, more than this "
                       f"machine's {total / 2**30:.1f} GiB of memory; use {fewer}")


def _grid_for(snapshot, cells, bounds, processes=1):
    grid = _bounded_grid(snapshot, cells, bounds)
    check_grid_memory(grid, processes)
    return grid


def _bounded_grid(snapshot, cells, bounds):
    if bounds is not None:
        b = np.asarray(bounds, dtype=float).reshape(3, 2)
        for a in range(3):
            # a periodic axis wraps particles by the grid's length: the grid must be the period itself
            # (narrower bounds folded every particle into them, as if the box were that short)
            if snapshot.periodic[a] and not np.allclose(b[a], snapshot.box[a], rtol=1e-6, atol=0):
                raise NeqdiagError(
                    f"{snapshot.source}: --bounds along {AXES[a]} [{b[a][0]:.6g}, {b[a][1]:.6g}] m differ from "
                    f"the periodic box [{snapshot.box[a][0]:.6g}, {snapshot.box[a][1]:.6g}] m: along a periodic "
                    "axis the grid must span the box (bounds select no sub-region); give the box's bounds there")
        return Grid(tuple(map(tuple, b.tolist())), cells, snapshot.periodic, source=snapshot.source)
    return Grid.from_box(snapshot.box, cells, snapshot.periodic, source=snapshot.source)


def _covering_bounds(paths, format, frames, time_range, opts):
    """Grid bounds [m] covering every selected frame's box along the axes a LAMMPS dump shrink-wraps
    (boundary ``s`` or ``m``), the first frame's box along the others; None for other inputs.

    A shrink-wrapped box follows the particles from frame to frame: a grid on the first frame's
    box would miss them later (a growing box), or bin them on another grid than a longer run (a
    shrinking one). The readers' ``header_box`` (LAMMPS text, binary and yaml dumps: the frame index,
    headers only, no atom line parsed; H5MD files neqdiag converted from such a dump: the box group
    and its ``neqdiag_boundary``) gives every frame's box; the index is built only where the first
    input's first frame shows such an axis.
    """
    from .io import open_dump, order_by_timestep, selected
    from .io.box import shrink_wrapped

    head = _first_box(paths, format, opts)
    if head is None or not shrink_wrapped(head["boundary"], head["periodic"]):
        return None
    wrapped = shrink_wrapped(head["boundary"], head["periodic"])
    # the tilts that move a wrapped axis's coordinates (xy and xz move x, yz moves y; none moves z): the
    # union of such boxes is no box of the frames' cells. A sheared layer with a free surface (xy tilt,
    # z shrink-wrapped) keeps its z bounds as an orthogonal box does.
    moving = [t for t, axis in enumerate((0, 0, 1)) if axis in wrapped]
    readers = [open_dump(p, format=format, strict=len(paths) == 1, **opts) for p in paths]
    try:
        if not all(hasattr(r, "header_box") for r in readers):
            return None
        boxes = []
        with warnings.catch_warnings():  # the analysis itself says what reading these inputs warns about
            warnings.simplefilter("ignore")
            flat = selected(order_by_timestep(readers), frames, time_range)
            for reader, info in flat:
                b = reader.header_box(info)
                sheared = b is not None and np.any(np.asarray(b["tilt"])[moving])
                if b is None or sheared or tuple(b["periodic"]) != tuple(head["periodic"]):
                    return None  # a box sheared along a wrapped axis, a changing one, or one from the particles:
                    # left to the frames' checks
                boxes.append(b["box"])
    finally:
        for r in readers:
            _close_reader(r)
    if not boxes:
        return None
    boxes = np.array(boxes)
    out = boxes[0].copy()
    for a in wrapped:
        out[a] = boxes[:, a, 0].min(), boxes[:, a, 1].max()
    return out


def _close_reader(reader):
    close = getattr(reader, "close", None)
    if close is not None:
        close()


def _first_box(paths, format, opts):
    """The first input's first frame's box from its header alone (the readers' ``header_box``: LAMMPS
    dumps, H5MD), None for other inputs or where that box needs the particles."""
    from .io import open_dump
    from .io.h5md import H5mdReader
    from .io.lammps_index import FrameInfo

    if not paths:
        return None
    reader = open_dump(paths[0], format=format, strict=len(paths) == 1, **opts)
    try:
        if isinstance(reader, H5mdReader):  # its index is cheap: the position element's steps
            try:
                infos = reader.index()
                return reader.header_box(infos[0]) if infos else None
            except NeqdiagError:  # a box group that cannot be read: the frames' own reading says so
                return None
        h = _lammps_first_header(reader, paths[0])
        return None if h is None else reader.header_box(FrameInfo(reader.path, 0, -1, -1, h["timestep"], -1, header=h))
    finally:
        _close_reader(reader)


def _lammps_first_header(reader, path):
    """The header of the first frame of ``reader`` (of ``path``) when it reads a LAMMPS dump (text, binary or
    yaml), read alone, else None."""
    from .io.lammps import LammpsDumpReader
    from .io.lammps_binary import LammpsBinaryReader
    from .io.lammps_index import scan_index
    from .io.lammps_yaml import LammpsYamlReader

    if isinstance(reader, (LammpsBinaryReader, LammpsYamlReader)):
        return reader.first_header()
    if not isinstance(reader, LammpsDumpReader):
        return None
    first, _ = scan_index(path, limit=1)
    return first[0].header if first else None


def _first_header(paths, format, opts):
    """The header of the first input's first frame when it is a LAMMPS dump (text, binary or yaml), else None."""
    from .io import open_dump

    if not paths:
        return None
    reader = open_dump(paths[0], format=format, strict=len(paths) == 1, **opts)
    try:
        return _lammps_first_header(reader, paths[0])
    finally:
        _close_reader(reader)


def _frames_expected(paths, format, opts):
    """(frames the inputs hold, whether estimated), for the progress display's time left; (None, False)
    where that would cost a read (compressed or per-rank dumps).

    Counted from the index where that is cheap (H5MD, VTK, tables: their layout lists the frames);
    estimated for a plain text dump from its size over its first frame's bytes (a run's frames are
    about equally long), since counting them is a scan of the whole file.
    """
    from .io import open_dump
    from .io._stream import compression_of
    from .io.lammps import LammpsDumpReader
    from .io.lammps_index import scan_index

    total, estimated = 0, False
    for path in paths:
        if not isinstance(path, (str, os.PathLike)) or compression_of(os.fspath(path)) is not None:
            return None, False
        reader = open_dump(path, format=format, strict=len(paths) == 1, **opts)
        try:
            if isinstance(reader, LammpsDumpReader):
                first, _ = scan_index(path, limit=2)
                if len(first) == 2 and first[1].offset > first[0].offset:
                    per = first[1].offset - first[0].offset
                    total += max(2, round((os.path.getsize(path) - first[0].offset) / per))
                    estimated = True
                else:
                    total += len(first)
            elif hasattr(reader, "index"):
                total += len(reader.index())
            else:
                return None, False
        finally:
            _close_reader(reader)
    return total, estimated


def _check_box(snapshot, grid, frame):
    box = snapshot.box
    for a in range(3):
        if grid.periodic[a] and not np.allclose(box[a], grid.bounds[a], rtol=1e-6, atol=0):
            raise NeqdiagError(
                f"{snapshot.source}: the periodic box along {'xyz'[a]} is "
                f"[{box[a][0]:.6g}, {box[a][1]:.6g}] m but the grid (from {grid.source or 'the first frame'}) spans "
                f"[{grid.bounds[a][0]:.6g}, {grid.bounds[a][1]:.6g}] m: one grid cannot follow a periodic box "
                "that changes (fix deform, a box relaxation); analyse the frames of each box apart (--frames "
                "START:STOP, or the files separately)"
            )


def analyze_frame(snapshot, grid, *, restitution, criteria, method="centre", width=None, weighting="number",
                  unbiased=False, closure=None, closure_kwargs=None, floor_quantile=FLOOR_QUANTILE,
                  floor_positions="poisson", bootstrap=0, seed=0, threshold=THRESHOLD, cap=CAP, source_base=None):
    """Fields, criteria and noise floors of one snapshot on ``grid``, as one Dataset (dims x, y, z).

    Cells whose gradient criteria are not above their floor get the flag
    ``below_noise_floor``. With ``bootstrap`` > 0 the per-replicate counts
    and histograms of :func:`neqdiag.uncertainty.bootstrap_frame` ride along
    in ``ds.attrs['_bootstrap']`` (removed by :func:`analyze_frames`); the
    replicates of a frame are seeded by (seed, its timestep and source: file and
    frame number, see ``_bootstrap_seed``; ``source_base``: the folder it names the files from), so
    serial, parallel and resumed runs draw the same ones.
    """
    opts = dict(restitution=restitution, criteria=criteria, method=method, width=width, weighting=weighting,
                unbiased=unbiased, closure=closure, closure_kwargs=closure_kwargs, floor_quantile=floor_quantile,
                floor_positions=floor_positions, bootstrap=bootstrap, seed=seed, threshold=threshold, cap=cap,
                source_base=source_base)
    return _cell_part(_particle_part(snapshot, grid, **opts), grid, **opts)


def _source_base(paths):
    """The folder holding all the inputs (their real paths), from which :func:`_bootstrap_seed` names each file:
    ``../in/m0.dump``, its absolute path (as ``--scheduler`` wants it) and a copy of the folder elsewhere seed
    the same replicates, and a run resumed with another spelling of its inputs carries on with the same ones
    (with the name as given they differed: a probe); files of one name in two folders of a batch stay apart.
    None where there is none (paths on different drives)."""
    real = [os.path.dirname(os.path.realpath(os.fspath(p))) for p in paths]
    try:
        return os.path.commonpath(real) if real else None
    except ValueError:  # paths on different drives (Windows)
        return None


def _bootstrap_seed(seed, snapshot, source_base=None):
    """Entropy for a frame's bootstrap generator: ``seed`` and a 128-bit BLAKE2 digest of the frame's
    timestep and source (its file, by its real path relative to ``source_base`` (:func:`_source_base`) where
    given, else as given, and its frame number there).

    The same in serial, parallel and resumed runs of the same inputs. No two frames of a run share a
    generator: identical draws in two frames would correlate their replicates, and the intervals of
    p would not narrow with more frames as they should. The timestep alone repeats (files without
    timesteps: -1; replicate runs, restarts; one file name in several folders), the source alone
    repeats where a collection lists one file twice.
    """
    source = snapshot.source or ""
    if source_base is not None and source:
        path, sep, frame = source.rpartition(", frame ")
        path = path if sep else source
        name = os.path.relpath(os.path.realpath(path), source_base)
        source = f"{name}{sep}{frame}" if sep else name
    key = f"{int(snapshot.timestep)}\n{source}".encode("utf-8", "surrogateescape")
    return [int(seed), int.from_bytes(hashlib.blake2b(key, digest_size=16).digest(), "little")]


def _particle_part(snapshot, grid, *, restitution, criteria, method, width, weighting, unbiased, closure,
                   closure_kwargs, bootstrap, seed, threshold, cap, source_base=None, **_):
    """What :func:`analyze_frame` needs of the particles: the binned fields, the precision floor, the
    bootstrap replicates and the source; after it the snapshot can go (the next one may be read)."""
    bin_kw = {"method": method, "width": width, "weighting": weighting, "unbiased": unbiased}
    check_three_dimensional(snapshot)  # a 2-D run's results would depend on the box's depth
    check_span(snapshot, grid)  # a box in another unit than the positions shows here
    fields, cells = bin_with_cells(snapshot, grid, **bin_kw)
    check_solid_fraction(fields, snapshot, grid)  # a radius in the wrong unit shows here
    precision = cell_theta_floor(snapshot, grid, cells)  # from the printed/stored velocity precision
    del cells
    replicates = None
    if bootstrap:  # its own generator, seeded by (seed, frame): independent of the rest of the frame
        from .stats import default_edges

        rng = np.random.default_rng(_bootstrap_seed(seed, snapshot, source_base))
        replicates = bootstrap_frame(
            snapshot, grid, criteria, n_boot=int(bootstrap), rng=rng, restitution=restitution,
            threshold=threshold, cap=cap, edges={c: default_edges(cap) for c in criteria},
            bin_kw=bin_kw, crit_kw={"closure": closure, "closure_kwargs": closure_kwargs})
    return fields, precision, replicates, snapshot.source, snapshot.units


def _cell_part(part, grid, *, restitution, criteria, closure, closure_kwargs, floor_quantile, floor_positions,
               **_):
    """The rest of :func:`analyze_frame`, on the cells: criteria, noise floors, the frame's Dataset."""
    fields, precision, replicates, source, units = part
    crit = compute_criteria(fields, restitution=restitution, criteria=criteria, theta_floor=precision,
                            closure=closure, closure_kwargs=closure_kwargs)
    floor_attrs = {"units": "m2 s-2", "long_name": "bias of theta from the velocities' printed/stored precision "
                   "(NaN: not known, e.g. float64 input)"}
    if "comment" in fields["theta"].attrs:  # no velocities in the input: NaN for that reason, said as for theta
        floor_attrs["comment"] = fields["theta"].attrs["comment"]
    theta_floor = xr.Variable(AXES, np.full(grid.shape, np.nan) if precision is None else precision, floor_attrs)
    kappa = method_kappa(fields)
    floors, low = floor_fields(fields, crit, criteria, restitution=float(restitution), quantile=floor_quantile,
                               positions=floor_positions, kappa=kappa)
    if low:
        crit["flags"].values[np.logical_or.reduce(list(low.values()))] |= FLAGS["below_noise_floor"][0]
    ds = _frame_dataset(fields, crit, floors, theta_floor)
    ds.attrs["noise_floor_kappa"] = np.array([kappa["theta"], kappa["u"], kappa["eps_s"]])
    ds.attrs["_source"] = source  # for messages; removed by the accumulator
    ds.attrs["_units"] = units  # the unit style the frame was read in (its ITEM: UNITS may override --units)
    if replicates is not None:
        ds.attrs["_bootstrap"] = replicates
    return ds


def _frame_dataset(fields, crit, floors, theta_floor):
    """``xr.merge([fields, crit + theta_floor, floors], combine_attrs='override')``, built directly when
    nothing can conflict.

    The parts share the grid's coordinates and have disjoint names, so the
    merge only concatenates their variables (in this order) under the
    fields' attributes; skipping its alignment and conflict checks (see
    :mod:`neqdiag._xr`) saves ~1.5 ms a frame. Anything else goes through the
    merge.
    """
    names = set(fields.data_vars)
    disjoint = not (names & set(crit.data_vars) or (names | set(crit.data_vars)) & (set(floors) | {"theta_floor"}))
    plain = all(isinstance(spec, (tuple, xr.Variable)) for spec in floors.values())
    same_coords = set(crit.coords) == set(fields.coords) and all(
        crit.variables[c] is fields.variables[c] or crit.variables[c].identical(fields.variables[c])
        for c in crit.coords)
    if not (disjoint and same_coords and plain):
        crit = crit.assign(theta_floor=theta_floor)
        coords = {a: fields[a] for a in AXES}
        return xr.merge([fields, crit, xr.Dataset(floors, coords=coords)], combine_attrs="override")
    variables = dict(fields.variables)  # the merge's order: the fields' variables (coordinates among them) first
    variables.update(crit.data_vars.variables)
    variables["theta_floor"] = theta_floor
    variables.update(floors)
    return on_axes(variables, fields, attrs=fields.attrs)


class _OtherCounts(ValueError):
    """Counts of other criteria, threshold, cap or PDF bins: not added."""


class _Numbers:
    """The additive statistics of one or more frames: per-criterion counts and PDFs, flag counts, cells
    below their noise floor, cells with solids. Sums of integers, so the frames' order and grouping do
    not change them: a worker counts its frames (:func:`frame_numbers`), the parent adds the counts."""

    def __init__(self, criteria, threshold, cap):
        self.stats = {c: CriterionStats(threshold=threshold, cap=cap) for c in criteria}
        self.flags = None
        self.below = {c: 0 for c in criteria if c in FLOOR_CRITERIA}
        self.flagged_floor = 0
        self.solids = 0

    def count(self, ds):
        """Add one frame's cells; returns how many of them hold solids."""
        var = ds.variables  # plain arrays: no DataArray (coordinates, indexes) per lookup
        count, flags = var["count"].values, var["flags"].values
        solids = count > 0
        for c, st in self.stats.items():
            st.add(var[c].values, solids)
        self._add_flags(count_flags(flags))
        enough = None
        for c in self.below:
            if f"{c}_floor" in var:
                v, f = var[c].values, var[f"{c}_floor"].values
                if _below_count is not None and v.dtype == f.dtype == count.dtype == np.float64:
                    self.below[c] += _below_count(np.ascontiguousarray(v), np.ascontiguousarray(f),
                                                  np.ascontiguousarray(count))  # one pass in C
                    continue
                enough = count >= 2 if enough is None else enough
                with np.errstate(invalid="ignore"):
                    self.below[c] += int(np.count_nonzero(enough & np.isfinite(v) & np.isfinite(f) & (v <= f)))
        self.flagged_floor += int(np.count_nonzero(flags & FLAGS["below_noise_floor"][0]))
        n = int(np.count_nonzero(solids))
        self.solids += n
        return n

    def adds(self, other):
        """Whether ``other`` counts what this counts: the same criteria, threshold, cap and PDF bins."""
        return (isinstance(other, _Numbers) and other.stats.keys() == self.stats.keys()
                and other.below.keys() == self.below.keys()
                and all(st.adds(other.stats[c]) for c, st in self.stats.items()))

    def merge(self, other):
        """Add the counts of ``other`` (see :meth:`adds`); returns its cells with solids."""
        if not self.adds(other):
            raise _OtherCounts("statistics of other criteria, threshold, cap or PDF bins")
        for c, st in self.stats.items():
            st.merge(other.stats[c])
        if other.flags is not None:
            self._add_flags(other.flags)
        for c, k in other.below.items():
            self.below[c] += k
        self.flagged_floor += other.flagged_floor
        self.solids += other.solids
        return other.solids

    def _add_flags(self, counts):
        self.flags = dict(counts) if self.flags is None else {k: self.flags[k] + v for k, v in counts.items()}


def frame_numbers(ds, criteria, threshold, cap):
    """One frame's :class:`_Numbers`, to travel with it from a worker (``ds.attrs['_numbers']``)."""
    part = _Numbers(criteria, threshold, cap)
    part.count(ds)
    return part


class _Accumulator(_Numbers):
    """Statistics pooled over frames: the :class:`_Numbers`, and what the summary says of the frames."""

    def __init__(self, criteria, threshold, cap):
        super().__init__(criteria, threshold, cap)
        self.frames = 0
        self.no_particles = 0  # frames without a particle (before insertion, after all left)
        self.first_empty = ""
        self.replicates = []
        self.first_attrs = None
        self.units = set()  # unit styles the frames were read in

    def add(self, ds):
        """Add one frame: its counts as a worker made them (``ds.attrs['_numbers']``), else counted here."""
        part = ds.attrs.pop("_numbers", None)
        try:
            solids = self.count(ds) if part is None else self.merge(part)
        except _OtherCounts:  # counted for other criteria, threshold or bins (merge checks before it adds)
            solids = self.count(ds)
        self.frames += 1
        source = ds.attrs.pop("_source", "")
        units = ds.attrs.pop("_units", None)
        if units:
            self.units.add(units)
        if not solids:
            self.no_particles += 1
            self.first_empty = self.first_empty or source
        rep = ds.attrs.pop("_bootstrap", None)
        if rep is not None:
            self.replicates.append(rep)
        if self.first_attrs is None:
            self.first_attrs = dict(ds.attrs)


def _serial_results(snapshots, cells, bounds, opts, skip, read_ahead=True, skipped=0):
    """Yield (grid, frame Dataset, time, timestep) for each snapshot after the first ``skip``.

    With ``read_ahead`` the next snapshot is read and binned in a thread while
    this one's cells are analysed (:class:`neqdiag.parallel.ReadAhead` over
    :func:`_particle_parts`: the thread reads frame k + 1 only once frame k
    is binned and its particles are dropped, so that the particles of two
    frames are never in memory at once). ``skipped`` frames are already left
    out of ``snapshots`` after its first (see :func:`neqdiag.io.iter_resumed`):
    the frames after the first are numbered from ``skipped + 1``.
    """
    from .parallel import ReadAhead

    parts = _particle_parts(snapshots, cells, bounds, opts, skip, skipped)
    source = ReadAhead(parts) if read_ahead else parts
    try:
        for grid, part, time, timestep in source:
            if part is None:  # every frame was written already (a resumed run): the grid only
                yield grid, None, None, None
                continue
            ds = _cell_part(part, grid, **opts)
            del part
            yield grid, ds, time, timestep
            del ds
    finally:
        if read_ahead:
            source.close()
        else:
            parts.close()


def _particle_parts(snapshots, cells, bounds, opts, skip, skipped=0):
    """(grid, :func:`_particle_part`'s result, time, timestep) of each snapshot after the first ``skip``,
    each snapshot dropped before the next is read; (grid, None, None, None) at the end where every
    frame was skipped (a resumed run whose frames are all written)."""
    grid = None
    k = -1
    source = iter(snapshots)
    try:
        for snap in source:  # not enumerate: its reused result tuple keeps the previous snapshot
            # alive while the next one is read (two frames of particles in memory at once)
            k = skipped + 1 if k == 0 else k + 1  # after the first, the frames may start later
            if grid is None:
                grid = _grid_for(snap, cells, bounds)
            else:
                _check_box(snap, grid, k)
            if k >= skip:
                item = grid, _particle_part(snap, grid, **opts), snap.time, snap.timestep
                del snap  # this frame's particles are done with: the next frame is read from here on
                yield item
                del item
            else:
                del snap
        if grid is not None and k < skip:
            yield grid, None, None, None
    finally:  # closed (an interrupted or failed run): close the input now, as ReadAhead did before
        _close_reader(source)


def analyze_frames(snapshots, *, cells, restitution, criteria=None, threshold=THRESHOLD, cap=CAP,
                   method="centre", width=None, weighting="number", unbiased=False, closure=None,
                   closure_kwargs=None, bounds=None, floor_quantile=FLOOR_QUANTILE, floor_positions="poisson",
                   bootstrap=0, confidence=0.95, seed=0, writer=None, progress=None, results=None,
                   structures=None, bubble_threshold=None, height_axis=None, read_ahead=False,
                   input_options=None, source_base=None):
    """Analyse an iterable of snapshots on one grid.

    Parameters
    ----------
    snapshots : iterable of Snapshot
        Frames in SI units (from :func:`neqdiag.io.iter_frames` or synthetic).
    cells : tuple of 3 int
        Cells along x, y, z; the grid spans the first frame's box unless
        ``bounds`` (3 x (lo, hi) [m]) is given.
    restitution : float
        Normal restitution coefficient [-].
    criteria : str or list, optional
        Criteria to evaluate (default I_s, Kn_frac, Kn_gran, Kn_vel).
    threshold, cap : float
        Validity threshold (0.1) and PDF cap (10) of the seed [-].
    method, width, weighting, unbiased
        Particle-to-cell mapping and theta estimator, see
        :func:`neqdiag.bin_particles` (default: the seed's centre binning
        and number average).
    floor_quantile : float
        Noise level a gradient criterion must exceed not to be flagged
        ``below_noise_floor`` (see :mod:`neqdiag.noise`).
    floor_positions : {'poisson', 'hard_sphere'}
        Count statistics assumed for the solid-fraction noise (Kn_frac).
    bootstrap : int
        Bootstrap replicates for the confidence intervals of p and the PDFs
        (:mod:`neqdiag.uncertainty`); 0 (the default, also of ``neqdiag
        analyze --bootstrap B``) skips them. Each replicate costs one more binning
        and evaluation of every frame. The writer stores each frame's
        replicates with it, so that a resumed run gives the intervals of an
        uninterrupted one (it must ask for the same B).
    confidence : float
        Confidence level of the intervals.
    seed : int
        Seed of the bootstrap's random generator.
    writer : NetCDFFrameWriter, optional
        Stream each frame to this writer instead of keeping frames in memory
        (memory then stays flat in the number of frames). Frames the writer
        already holds (a resumed run) are skipped and their statistics read
        back from it.
    progress : Progress, optional
        Updated once per frame.
    results : callable, optional
        ``results(opts, skip)`` yielding (grid, frame Dataset, time, timestep)
        in frame order, replacing the serial loop over ``snapshots`` (used
        by :mod:`neqdiag.parallel`); (grid, None, None, None) where no frame
        is left after the ``skip`` already written.
    structures : {None, 'bubbles'}
        ``'bubbles'`` classifies the cells of each frame (bubble interior and
        edge, emulsion, freeboard, empty), finds bubbles and splits the
        statistics by class (:mod:`neqdiag.structures`). Off by default, and
        then it costs nothing.
    bubble_threshold : float, optional
        Gas fraction above which a cell is dilute (default 0.8) [-].
    height_axis : {'x', 'y', 'z'}, optional
        Axis opposite gravity (default ``'z'``).
    read_ahead : bool
        Read and bin the next snapshot in a thread while this one's cells are
        analysed: the thread reads a snapshot once it has binned and dropped
        the last, so the particles of two frames are never in memory at once,
        but the next frame's (being parsed) are there beside this frame's
        cells: about 10 % more peak memory at 100k particles on 30^3 cells,
        for 1.53-1.67x the speed on 50 such frames on two cores (docs/benchmarks.md).
        Off by default.
        ``snapshots`` is then iterated in that thread; for H5MD input, h5py
        there and netCDF4 in the writer share HDF5 where both use one
        libhdf5 (a conda environment), which may not be thread-safe.
    source_base : str, optional
        The folder the bootstrap's seeds name each input file from (its real path
        relative to it; :func:`analyze` gives the folder of all its inputs);
        default: the files' paths as given.

    Returns
    -------
    ds : xarray.Dataset or None
        Fields, criteria and flags with dims (frame, x, y, z); None when a
        writer received them.
    summary : dict
        The JSON summary (see :func:`write_summary`).
    """
    wanted = expand_criteria(criteria)
    acc = _Accumulator(wanted, threshold, cap)
    per_class = _structure_stats(structures, wanted, threshold, cap, bubble_threshold, height_axis)
    skip = 0
    untimed = 0  # frames whose input gives no time (NaN in the output), those read back included
    if writer is not None:
        options = _run_options(dict(
            cells=cells, bounds=bounds, restitution=restitution, criteria=wanted, threshold=threshold, cap=cap,
            method=method, width=width, weighting=weighting, unbiased=unbiased, closure=closure,
            closure_kwargs=closure_kwargs, floor_quantile=floor_quantile, floor_positions=floor_positions,
            bootstrap=bootstrap, confidence=confidence, seed=seed, structures=structures,
            bubble_threshold=bubble_threshold, height_axis=height_axis, **(input_options or {})))
        writer.options = json.dumps(options, sort_keys=True)
    if writer is not None and writer.n_done:
        stored = writer.replicates_stored()
        if stored and stored != bootstrap:  # a frame without them would keep netCDF's fill value as counts
            raise NeqdiagError(f"{writer.part}: its frames carry {stored} bootstrap replicates; resume with "
                               f"--bootstrap {stored}, or start again without --resume")
        _check_resumed_options(writer, options)
        for frame in writer.iter_completed():  # one frame at a time: memory stays flat
            untimed += "time" in frame.variables and bool(np.isnan(frame.variables["time"].values))
            acc.add(frame)
            if bootstrap:
                rep = writer.stored_replicates(frame, wanted)
                if rep is not None:
                    acc.replicates.append(rep)
            if per_class is not None:
                per_class.add(frame)
            del frame
        skip = writer.n_done
    frames, grid, times, steps = [], None, [], []
    opts = dict(restitution=restitution, criteria=wanted, method=method, width=width, weighting=weighting,
                unbiased=unbiased, closure=closure, closure_kwargs=closure_kwargs, floor_quantile=floor_quantile,
                floor_positions=floor_positions, bootstrap=bootstrap, seed=seed, threshold=threshold, cap=cap)
    if bootstrap and source_base is not None:
        opts["source_base"] = source_base
    stream = (results(opts, skip) if results is not None
              else _serial_results(snapshots, cells, bounds, opts, skip, read_ahead=read_ahead))
    try:
        for grid, ds, time, timestep in stream:
            if ds is None:  # nothing left to analyse (a resumed run): the stream gives the grid only
                continue
            untimed += bool(np.isnan(time))
            if per_class is not None:
                ds = ds.merge(per_class.add(ds), combine_attrs="override")
            rep = ds.attrs.get("_bootstrap")  # acc.add takes it out of the attrs
            acc.add(ds)
            if writer is not None:
                writer.write(ds, time=time, timestep=timestep, replicates=rep)
            else:
                frames.append(ds)
                times.append(time)
                steps.append(timestep)
            del rep
            if progress is not None:
                progress.update()
            del ds  # streamed: keep nothing of this frame while the next one is read
    finally:
        if hasattr(stream, "close"):
            stream.close()  # stop reading ahead and close the input now, also on an error
    if grid is None or acc.frames == 0:
        raise NeqdiagError("no complete frame to analyse")
    if acc.no_particles:
        first = f" (the first: {acc.first_empty})" if acc.first_empty else ""
        warnings.warn(f"{acc.no_particles} of {acc.frames} frame(s) hold no particle in the grid{first}: all "
                      "their cells are flagged 'empty'", stacklevel=2)
    if acc.flags.get("theta_unresolved"):
        warnings.warn(f"theta is not resolved by the velocities' precision in {acc.flags['theta_unresolved']} "
                      "cell(s) (flag theta_unresolved; see the theta_floor variable)", stacklevel=2)
    attrs = dict(
        title="neqdiag cell fields and continuum-validity criteria",
        Conventions="CF-1.8",  # units, long_name, flag_masks / flag_meanings as CF defines them
        neqdiag_version=__version__,
        restitution=float(restitution),
        threshold=float(threshold),
        cap=float(cap),
        binning_method=method,
        g0_closure=closure or "gidaspow_1994",
        cells=np.array(grid.shape, dtype=np.int32),
        noise_floor_quantile=float(floor_quantile),
        references="Zhao & Wang, J. Fluid Mech. (seed 002), eqs. 3.4-3.10, 4.1-4.3",
    )
    if per_class is not None:
        attrs.update(per_class.attrs())
    out = None
    if writer is None:
        out = xr.concat(frames, dim="frame", combine_attrs="override", data_vars="all")
        out = out.assign_coords(time=("frame", np.array(times, float)), timestep=("frame", np.array(steps, np.int64)))
        out["time"].attrs.update(units="s", long_name="simulation time")
        out["timestep"].attrs.update(long_name="integration step")
        out.attrs.update(attrs)
        if per_class is not None:
            out = out.merge(per_class.bubble_table())
    else:
        writer.set_attrs(attrs)
        if per_class is not None:
            writer.write_static(per_class.bubble_table())
    summary = {
        "frames": acc.frames,
        "cells_per_frame": int(grid.n_cells),
        "grid": {"cells": list(grid.shape), "bounds_m": [list(b) for b in grid.bounds],
                 "periodic": list(grid.periodic), "cell_size_m": grid.spacing.tolist()},
        "method": method,
        "restitution": float(restitution),
        "threshold": float(threshold),
        "cap": float(cap),
        "g0_closure": closure or "gidaspow_1994",
        "criteria": {c: acc.stats[c].summary() for c in wanted},
        "flags": acc.flags,
        "frames_without_time": untimed,  # NaN 'time' in the output (analyze() says so)
        "neqdiag_version": __version__,
    }
    if acc.units:  # the frames analysed here (not those a resumed run read back) were in these styles
        summary["input_units"] = ", ".join(sorted(acc.units))
    if per_class is not None:
        for c in wanted:
            summary["criteria"][c]["by_class"] = per_class.by_class(c)
        summary["structures"] = per_class.summary()
    _add_accuracy_summary(summary, acc, wanted, floor_quantile=floor_quantile, floor_positions=floor_positions,
                          bootstrap=bootstrap, confidence=confidence, seed=seed)
    return out, summary


def _structure_stats(structures, wanted, threshold, cap, bubble_threshold, height_axis):
    """The per-class accumulator of :mod:`neqdiag.structures`, or None when structures are off."""
    if structures is None:
        return None
    from .structures import BUBBLE_THRESHOLD, STRUCTURE_KINDS, StructureStats

    if structures not in STRUCTURE_KINDS:
        raise NeqdiagError(f"unknown structures {structures!r}; expected one of {', '.join(STRUCTURE_KINDS)}")
    return StructureStats(wanted, threshold=threshold, cap=cap, height_axis=height_axis,
                          bubble_threshold=BUBBLE_THRESHOLD if bubble_threshold is None else bubble_threshold)


def _add_accuracy_summary(summary, acc, wanted, *, floor_quantile, floor_positions, bootstrap, confidence,
                          seed):
    """Mapping, noise-floor fractions and bootstrap intervals in the JSON summary."""
    first = acc.first_attrs or {}
    summary["mapping"] = {k: first[k] for k in ("binning_method", "weighting", "theta_estimator",
                                                "kernel_width_m", "kernel_cutoff_widths") if k in first}
    method = first.get("binning_method", "centre")
    summary["noise_floor"] = {
        "quantile": float(floor_quantile),
        "positions": floor_positions,
        "method": "analytic, independent cells (leading order in 1/N)" if method == "centre"
                  else "analytic variances x neighbour-correlation factors kappa measured by resampling "
                       "equilibrium samples through the same mapping",
        "kappa": dict(zip(("theta", "u", "eps_s"), np.atleast_1d(first.get("noise_floor_kappa", [1.0] * 3))
                          .astype(float).tolist())),
        "flagged_cells": acc.flagged_floor,
        "flagged_fraction": acc.flagged_floor / acc.solids if acc.solids else None,
        "criteria": list(acc.below),
    }
    for c, k in acc.below.items():
        n = acc.stats[c].n_solids
        summary["criteria"][c]["noise_floor"] = {"below_floor": k, "below_floor_fraction": k / n if n else None}
    if not bootstrap:
        summary["confidence"] = {"replicates": 0, "note": "no intervals: pass bootstrap=B (--bootstrap B); "
                                 "each replicate re-bins every frame, about a sixth of its analysis a replicate"}
        return
    summary["confidence"] = {"level": float(confidence), "replicates": int(bootstrap), "method": CI_METHOD,
                             "seed": int(seed)}
    if len(acc.replicates) != acc.frames:
        summary["confidence"]["note"] = ("no intervals: frames read back from a resumed run carry no replicates "
                                         "(the run was begun without --bootstrap, or by an older version)")
        return
    est = {c: (summary["criteria"][c]["p"], np.asarray(summary["criteria"][c]["pdf"]["density"]),
               np.diff(acc.stats[c].edges)) for c in wanted}
    rng = np.random.default_rng([int(seed), 0x5EED])
    for c, ci in combine_replicates(acc.replicates, est, confidence=confidence, rng=rng).items():
        if c == "Kn_frac" and acc.frames == 1 and ci["p_ci"] is not None and ci["p_ci"][0] == ci["p_ci"][1]:
            # the resampling keeps each cell's count: one frame of one particle size gives every replicate the
            # same eps_s, and [p, p] labelled with the confidence level would claim what it cannot know
            ci = {"p_ci": None, "pdf_density_ci": None}
            summary["criteria"][c]["p_ci_note"] = (
                "no interval: with one frame the replicates keep every cell's count and so its eps_s (the "
                "Poisson noise of eps_s is in the noise floor, Kn_frac_floor); analyse several frames")
        summary["criteria"][c]["p_ci"] = ci["p_ci"]
        summary["criteria"][c]["p_ci_method"] = CI_METHOD
        summary["criteria"][c]["pdf"]["density_ci"] = ci["pdf_density_ci"]


def analyze(inputs, *, cells, restitution, units=None, format=None, diameter=None, frames=None,
            time_range=None, reader_options=None, workers=1, scheduler=None, threads=None, **kwargs):
    """Analyse dump files: read, bin, evaluate criteria, pool statistics.

    ``inputs`` is a path, a glob or a list of them; frames are streamed in
    order. Reader options: ``units`` (LAMMPS unit style of the files, None: si; a file's ITEM: UNITS
    overrides it, with a warning where it differs from one given),
    ``format``, ``diameter`` (for dumps without radius/diameter columns, in
    the file's length unit), ``frames`` ('START:STOP:STEP'), ``time_range``
    ('T0:T1' [s]) and ``reader_options`` (see :mod:`neqdiag.io`: box,
    columns, type_diameter, ...). ``workers`` > 1 spreads frames (or files) over
    that many processes, this one included (``workers - 1`` worker processes;
    this one analyses frames too while the next result is not back);
    ``scheduler`` (an address, or a dask.distributed Client) runs them on a
    dask cluster. Results are identical to the serial run.
    ``threads``: the text reader's threads per frame (:mod:`neqdiag.threads`;
    None: the process's setting, 1 by default, in a serial run; 1 in each
    worker; 0: the usable CPUs up to 4). Other keywords go to :func:`analyze_frames`
    (``read_ahead=True``: parse the next frame in a thread, see there).
    """
    paths = expand_inputs(inputs)
    given, units = units is not None, units or "si"
    opts = {"units": units, **{k: v for k, v in (reader_options or {}).items() if v is not None}}
    if diameter is not None:
        opts["diameter"] = diameter
    if not set(expand_criteria(kwargs.get("criteria"))) - {"Kn_frac"}:
        opts.setdefault("need_velocity", False)  # e.g. a 'dump atom' file: positions only
    writer = kwargs.get("writer")
    written = writer.written_timesteps() if writer is not None and writer.n_done else None
    progress = kwargs.get("progress")
    if (getattr(progress, "enabled", False) and getattr(progress, "total", 0) is None and frames is None
            and time_range is None):
        progress.total, progress.estimated = _frames_expected(paths, format, opts)  # on a terminal only
        if progress.total is not None and written:
            progress.total -= len(written)  # a resumed run analyses the rest
    if kwargs.get("bounds") is None:
        kwargs["bounds"] = _covering_bounds(paths, format, frames, time_range, opts)
    if written:
        _check_resumed_content(paths, format, frames, time_range, opts, cells, kwargs, writer, written)
    if workers > 1 or scheduler is not None:
        from .parallel import parallel_results

        kwargs["results"] = parallel_results(paths, format=format, reader_options=opts,
                                             cells=cells, bounds=kwargs.get("bounds"),
                                             workers=workers, scheduler=scheduler, frames=frames,
                                             time_range=time_range, written=written,
                                             part=writer.part if writer is not None else "", threads=threads)
    elif written:  # resumed: the frames written are checked against the inputs, not parsed again
        read_ahead = kwargs.pop("read_ahead", False)

        def resumed(opts_, skip):
            frames_ = iter_resumed(paths, skip, format=format, frames=frames, time_range=time_range,
                                   written=written, part=writer.part, **opts)
            return _serial_results(frames_, cells, kwargs.get("bounds"), opts_, skip, read_ahead=read_ahead,
                                   skipped=skip - 1)

        kwargs["results"] = resumed
    kwargs.setdefault("input_options", dict(opts, format=format))
    if kwargs.get("bootstrap"):
        kwargs.setdefault("source_base", _source_base(paths))
    with limited(threads):
        ds, summary = analyze_frames(iter_frames(paths, format=format, frames=frames, time_range=time_range,
                                                 **opts), cells=cells, restitution=restitution, **kwargs)
    # the styles used: a file's ITEM: UNITS overrides --units (a resumed run that found every frame
    # written analysed none: the first input's header says)
    read = summary.get("input_units") or (_first_header(paths, format, opts) or {}).get("units") or units
    styles = read.split(", ")
    if len(styles) > 1:  # a batch of files in several styles: each converted to SI, said (they may be a mistake)
        warnings.warn(f"the inputs were read in more than one unit style ({read}: their ITEM: UNITS"
                      f"{f', else the {units} of --units' if given else ''}); each is converted to SI", stacklevel=2)
    elif given and read != units:
        warnings.warn(f"the inputs were read in {read} units (their ITEM: UNITS), not the {units} of --units",
                      stacklevel=2)
    if summary["frames_without_time"]:
        warnings.warn(f"{summary['frames_without_time']} frame(s) have no time (their input holds none: no ITEM: "
                      "TIME in a LAMMPS dump, no time column in a table, no Time= in an XYZ comment line, no .pvd "
                      "timestep, time comment or TimeValue field for a VTK file): 'time' is NaN in the output, "
                      "'timestep' is kept; --dt DT gives time = step x DT for LAMMPS dumps, XYZ files with a "
                      "Timestep, VTK files with a LIGGGHTS boundingBox file and H5MD files", stacklevel=2)
    provenance = {"source": " ".join(os.path.basename(p) for p in paths), "input_units": read}
    if ds is not None:
        ds.attrs.update(provenance)
    elif kwargs.get("writer") is not None:
        kwargs["writer"].set_attrs(provenance)
    summary["inputs"] = paths
    summary["input_units"] = read
    return ds, summary


def _check_resumed_content(paths, format, frames, time_range, opts, cells, kwargs, writer, written):
    """Refuse to resume ``writer``'s file from inputs whose first or last written frame holds other particles
    than it was analysed from: the timesteps alone (checked by :func:`neqdiag.io.check_resumed`) are those of
    any run dumped at the same interval (another seed, another restitution from the same start), and its
    frames and the new run's would be mixed in one output without a word. The two frames are read again
    through the index and binned as the run bins (their particle counts per cell, exact for the same input)."""
    from .io import check_resumed, link_neighbours, open_dump, order_by_timestep, selected

    # another grid or mapping bins the same particles to other counts: said as such, not as other particles
    binning = {"cells": cells, "bounds": kwargs.get("bounds"),
               **{k: kwargs.get(k, d) for k, d in (("method", "centre"), ("width", None), ("weighting", "number"),
                                                   ("unbiased", False))}}
    _check_resumed_options(writer, _run_options(binning), keys=set(binning))
    readers = order_by_timestep([open_dump(os.fspath(p), format=format, strict=len(paths) == 1, **opts)
                                 for p in paths])
    try:
        link_neighbours(readers)
        flat = selected(readers, frames, time_range)
        check_resumed(flat, written, writer.part)  # the timesteps first: another selection is said as such
        n = len(written)
        _compare_resumed(flat, [0, n - 1] if n > 1 else [0], cells, kwargs, writer)
    finally:
        for r in readers:
            _close_reader(r)


def _compare_resumed(flat, picks, cells, kwargs, writer):
    """The frames ``picks`` of ``flat`` binned as the run bins, against the counts ``writer``'s file holds."""
    from .io import grouped
    from .output import _in_file_order

    bin_kw = {key: kwargs[key] for key in ("method", "width", "weighting", "unbiased") if kwargs.get(key) is not None}
    grid, k = None, 0
    for r, infos in grouped([flat[j] for j in picks]):
        with r:
            for snap in r.read(infos):
                if grid is None:  # the run's grid: the first frame's box, or the bounds over all frames
                    grid = _grid_for(snap, cells, kwargs.get("bounds"))
                stored = writer.written_counts(picks[k])
                got = _in_file_order(bin_particles(snap, grid, **bin_kw)["count"].variable)
                if stored is not None and (stored.shape != got.shape or not np.array_equal(stored, got, equal_nan=True)):
                    differ = int(np.count_nonzero(stored != got)) if stored.shape == got.shape else got.size
                    raise NeqdiagError(f"{writer.part}: its frame {picks[k]} (timestep {snap.timestep}) was analysed "
                                       f"from other particles than {snap.source} holds (their counts differ in "
                                       f"{differ} of {got.size} cells): not the run that was interrupted; resume with "
                                       "its inputs, or start again without --resume")
                k += 1


def write_netcdf(ds, path, *, overwrite=False):
    """Write the analysis Dataset to netCDF atomically (temporary name, then rename)."""
    enc = {v: {"zlib": True, "complevel": 1} for v in ds.data_vars}
    with atomic_path(path, overwrite=overwrite) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=enc)


def write_summary(summary, path, *, overwrite=False):
    """Write the JSON summary atomically; NaN is written as null."""
    def clean(o):
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        if isinstance(o, float) and not np.isfinite(o):
            return None
        if isinstance(o, np.generic):
            return clean(o.item())
        return o

    with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "w") as fh:
        json.dump(clean(summary), fh, indent=1, allow_nan=False)
        fh.write("\n")
