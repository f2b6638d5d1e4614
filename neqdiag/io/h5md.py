"""H5MD particle files (HDF5 for molecular data, version 1.1): neqdiag's native particle format.

Layout read and written (``<g>`` is the particle group, default ``all``)::

    h5md/                      version = [1, 1]; author/ (name), creator/ (name, version)
    particles/<g>/box/         dimension = 3, boundary = ["periodic" | "none"] x 3
        edges/{value, step, time}          box lengths, time-dependent
        neqdiag_lower/{value, step, time}  lower corner (not defined by H5MD; optional)
    particles/<g>/position/{value, step, time}     value [frame][N][3], unit attribute
    particles/<g>/velocity/{value, step, time}
    particles/<g>/diameter/{value, step, time}     (or radius/...), [frame][N]
    particles/<g>/mass, id, species                 optional, same layout
    particles/<g>/neqdiag_velocity_quantum, box/neqdiag_tilt   provenance (optional)
    particles/<g>/box attribute neqdiag_boundary   LAMMPS boundary flags, e.g. ["pp", "pp", "fm"] (optional)

Per-particle values are written in chunks of one frame and a few thousand to 65536
particles (``_chunk_rows``); the reader takes a frame's slots that hold particles into one
buffer per frame (``_Arena``): uncompressed data with ``pread`` from where HDF5 placed them
(a file that shrinks meanwhile is a clean error, not a signal), anything else (compressed,
filtered, of another type, behind a link) as an HDF5 hyperslab. The elements themselves are opened
with the HDF5 calls h5py's Group and Dataset objects make, less the objects (``_opened``): a file's
first frame made some thirty of them, at 10 to 35 us each; steps that several elements link to
(MDAnalysis, LAMMPS) are read once.

Units come from each dataset's ``unit`` attribute (``m``, ``nm``,
``nm ps-1``, ...), converted to SI here; without one the ``units`` option
applies. A variable particle count is stored H5MD-style: arrays sized for
the largest frame, absent slots with ``id`` = -1 (and NaN values).
Files from other writers (MDAnalysis, LAMMPS ``dump h5md``) need not carry
a diameter: give ``diameter`` or ``type_diameter`` (with ``species``).

H5MD's ``boundary`` says only "periodic" or "none". A file converted from a
LAMMPS dump also keeps the dump's flags (``neqdiag_boundary``: ``f`` fixed,
``s``/``m`` shrink-wrapped), in the snapshot's ``attrs['boundary']`` as the
LAMMPS readers give them: a shrink-wrapped axis is binned on one grid that
covers every frame's box (:meth:`H5mdReader.header_box`), as for the dump.
"""

import errno
import itertools
import math
import os
import re
import warnings
import weakref

import numpy as np

from .. import __version__
from ..errors import InputError, NeqdiagError
from ..snapshot import NO_VELOCITIES, Snapshot
from ..units import get_units
from . import register
from ._base import IndexedReader
from .box import orthogonal_cell, parse_boundary, periodic_flags
from .checks import first_duplicate
from .columns import diameters_and_masses, global_species
from .lammps import FrameInfo
from .precision import float_quantum
from .unit_strings import DIMENSIONS, unit_factor, unit_of

__all__ = ["H5mdReader", "write_h5md", "unit_factor"]

class _Element:
    """An H5MD element opened once per file: its value dataset, and which samples hold a step.

    ``steps`` is None for a time-independent element (a plain dataset). ``value`` and ``time`` are
    given as h5py Datasets or as their low-level ids (``vid``, ``time_id``: all a frame's reads need);
    the Datasets are made on first use (error messages, reads of unusual data): an h5py Dataset
    costs about 15 us to make, which a file's first frame paid for each of its datasets.
    """

    __slots__ = ("vid", "_value", "steps", "time_id", "_time", "shape", "dtype", "_where", "_small", "_raw",
                 "_fill", "_chunks", "_dcpl", "static")

    def __init__(self, value, steps, time, static=False, layout=None):
        self.vid, self._value = _ids_of(value)
        self.time_id, self._time = _ids_of(time)
        self.steps = steps
        self.static = static  # a time-independent position: one configuration, read as one frame at step 0
        # fixed: the file is open read-only (``layout``: both, where the caller looked them up)
        self.shape, self.dtype = layout if layout is not None else (self.vid.shape, self.vid.dtype)
        self._where, self._small, self._raw, self._fill, self._chunks, self._dcpl = None, None, None, None, None, None

    @property
    def value(self):
        """The value dataset (h5py)."""
        if self._value is None:
            self._value = _dataset(self.vid)
        return self._value

    @property
    def time(self):
        """The time dataset (h5py), None where it was not opened."""
        if self._time is None and self.time_id is not None:
            self._time = _dataset(self.time_id)
        return self._time

    def plist(self):
        """The value dataset's creation property list (looked up once)."""
        if self._dcpl is None:
            self._dcpl = self.vid.get_create_plist()
        return self._dcpl

    def rows(self, j, rows, raw=None, out=None):
        """``value[j, :rows]`` of a per-particle dataset [frame][slot](...), into ``out`` or a fresh array.

        Uncompressed data are read from the file where they lie (``raw``: the file's
        descriptor and HDF5 name); anything else is a hyperslab read straight into the
        output through the low-level API (no h5py selection objects, no copy after).
        """
        import h5py

        if out is None:
            out = np.empty((rows, *self.shape[2:]), self.dtype)
        if out.size and not (raw is not None and self._read_raw(raw, j, out)):
            if self.unwritten(j, rows):  # HDF5 would give whatever its buffer held
                raise _Unwritten
            dsid = self.vid
            space = dsid.get_space()
            space.select_hyperslab((j,) + (0,) * (len(self.shape) - 1), (1, *out.shape))
            dsid.read(h5py.h5s.create_simple(out.shape), space, out)
        return out

    def _read_raw(self, raw, j, out):
        """Read the rows of sample ``j`` from the file's bytes into ``out``; False where HDF5 must read.

        A frame of uncompressed values is a run of bytes in the file (contiguous layout) or
        one run per chunk; reading them with ``pread`` skips HDF5's read path, which costs
        about twice as long for the same bytes, and a map's page faults. The bytes are the
        values HDF5 would return, since the array has the dataset's own type (byte order
        included). A file that ends before them (cut short, or rewritten, while read) raises
        :class:`_CutShort`: a read, unlike a map, meets the end of the file without a signal.
        """
        fd, home = raw
        if self._raw is None:
            self._raw = _raw_layout(self, home)
        if not self._raw:
            return False
        runs = self._runs(j, out)
        if runs is None:
            return False
        dst = out.reshape(-1).view(np.uint8)
        rowbytes = out.nbytes // len(out)
        for at, to, n in runs:
            if at is None:  # a chunk never written: HDF5 gives the fill value there
                out[to // rowbytes:(to + n) // rowbytes] = self._fill
            elif not _pread_into(fd, dst[to:to + n], at):
                raise _CutShort
        return True

    def _runs(self, j, out):
        """(file offset, offset in ``out``, bytes) of sample ``j``'s rows, adjacent runs merged; offset
        None for a chunk never written (where the fill value is defined); None if HDF5 must read."""
        kind, where = self._raw
        rowbytes = out.nbytes // len(out)
        if kind == "contiguous":
            return [(where + j * self.shape[1] * rowbytes, 0, out.nbytes)]
        c0, c1 = where[0], where[1]
        chunk_bytes = math.prod(where) * self.dtype.itemsize
        runs, tail = [], (0,) * (len(self.shape) - 2)
        for r0 in range(0, len(out), c1):
            at = self._chunk_offset((j - j % c0, r0, *tail), chunk_bytes)
            to, n = r0 * rowbytes, min(c1, len(out) - r0) * rowbytes
            if at is False:  # stored other than as is: HDF5 reads the sample
                return None
            if at is None:
                if self._fill_value() is None:  # HDF5 would give whatever its buffer held
                    raise _Unwritten
                runs.append((None, to, n))
                continue
            at += (j % c0) * c1 * rowbytes
            last = runs[-1] if runs else None
            if last is not None and last[0] is not None and last[0] + last[2] == at and last[1] + last[2] == to:
                runs[-1] = (last[0], last[1], last[2] + n)  # the next chunk follows in the file
            else:
                runs.append((at, to, n))
        return runs

    def unwritten(self, j, rows=None):
        """Whether slots ``0 .. rows - 1`` (default: all) of sample ``j`` of a chunked dataset lie (in part)
        in a chunk never written where HDF5 defines no fill value: HDF5 then returns whatever its buffer
        held there, not data."""
        if self._fill_value() is not None or len(self.shape) < 2:  # the usual case: a fill value (cached)
            return False
        chunks = self.value.chunks
        if chunks is None or not hasattr(self.vid, "get_chunk_info_by_coord"):
            return False
        rows = self.shape[1] if rows is None else min(int(rows), self.shape[1])
        nbytes = math.prod(chunks) * self.dtype.itemsize
        tails = list(itertools.product(*(range(0, n, c) for n, c in zip(self.shape[2:], chunks[2:]))))
        return any(self._chunk_offset((j - j % chunks[0], r0, *t), nbytes) is None
                   for r0 in range(0, rows, chunks[1]) for t in tails)

    def _fill_value(self):
        """The value HDF5 gives where a chunk was never written, or None where that is not defined.

        With a fill value the writer defined and fill time other than never, HDF5 fills the
        unwritten chunks it reads with it. HDF5's own default (0, where the writer set none) is
        no such mark: a chunk never written there is refused as unwritten.
        """
        if self._fill is None:
            import h5py

            # only a fill value the writer chose marks "no value here" (NaN, id -1): HDF5's default 0 would
            # read as particles at the origin at rest
            fill = _user_fill(self)
            never = self.plist().get_fill_time() == h5py.h5d.FILL_TIME_NEVER
            self._fill = False if fill is None or never else fill
        return None if self._fill is False else self._fill

    def _chunk_offset(self, coord, nbytes):
        """File offset of the chunk at ``coord``: None if never written, False if not stored as is.

        The places of a dataset's chunks are listed once per file where they are few enough
        (one pass over HDF5's chunk index; a frame is then dictionary look-ups), else looked
        up one by one (about 2 us each), so that the list never grows with a long file.
        """
        if self._chunks is None:
            dsid, listed = self.vid, []
            self._chunks = False
            if hasattr(dsid, "chunk_iter") and dsid.get_num_chunks() <= _LISTED_CHUNKS:  # HDF5 >= 1.14
                dsid.chunk_iter(listed.append)  # then one pass over them here: no Python call per chunk there
                self._chunks = {tuple(c.chunk_offset): None if c.byte_offset is None else
                                c.byte_offset if c.size == nbytes and not c.filter_mask else False for c in listed}
        if self._chunks is False:
            return _stored_as_is(self.vid.get_chunk_info_by_coord(coord), nbytes)
        return self._chunks.get(coord)

    def hits(self, step):
        """Indices of the samples taken at ``step`` (in file order)."""
        steps = np.asarray(self.steps)
        if steps.ndim != 1 or steps.dtype.kind not in "iu":
            return np.flatnonzero(steps == step).tolist()
        if self._where is None:  # built once: a lookup per frame instead of a scan of every step
            where = {}
            for j, s in enumerate(steps.tolist()):
                where.setdefault(s, []).append(j)
            self._where = where
        return self._where.get(step, ())

    def sample(self, j):
        """``value[j]`` (a fresh array); a small dataset (box edges, corners) is read once per file."""
        if self._small is None:
            shape = self.shape
            small = shape and 0 < shape[0] and math.prod(shape) <= _SMALL
            self._small = _whole(self.vid, lambda: self.value) if small else False
        if self._small is False or j >= len(self._small):  # out of range: h5py's own error
            return self.value[j]
        return self._small[j].copy()


class _Arena:
    """One buffer for the per-particle arrays a frame's snapshot keeps, carved into regions.

    A frame's arrays (positions, velocities, diameters, ids, ...) are read into one allocation
    instead of one each: at 10^5 particles that is one 9 MB block, which numpy backs with huge
    pages (it asks for them from 4 MB on), where separate 2 MB arrays take four times as long to
    fault in. Each region is handed out once per frame. ``buf``: the previous frame's block, to be
    filled again (see :meth:`H5mdReader._arena`), else a fresh one.

    The arrays are views of ``top``, an array over ``buf`` through a memoryview: numpy refers
    every view, and every view of a view, to the nearest array up the chain that does not get its
    memory from another array, here ``top``, so ``top`` lives exactly as long as some array of this
    frame does (and keeps ``buf`` alive meanwhile). A weak reference to it tells the reader when
    the block is free again, with no assumption about reference counts.
    """

    __slots__ = ("buf", "top", "regions", "taken")

    def __init__(self, regions, nbytes, buf=None):
        self.buf = np.empty(nbytes, np.uint8) if buf is None else buf
        self.top = np.frombuffer(memoryview(self.buf), np.uint8)
        self.regions, self.taken = regions, set()

    def take(self, name, dtype, shape):
        """An uninitialised array for ``name`` in its region, or a fresh one where it has none."""
        region = self.regions.get(name)
        nbytes = dtype.itemsize * math.prod(shape)
        if region is None or nbytes > region[1] or name in self.taken:
            return np.empty(shape, dtype)
        self.taken.add(name)
        return self.top[region[0]:region[0] + nbytes].view(dtype).reshape(shape)


# per-particle elements a snapshot keeps as read, given the type it keeps them in (None: any number)
_KEPT = {"id": np.dtype(np.int64), "position": np.dtype(np.float64), "velocity": np.dtype(np.float64),
         "diameter": np.dtype(np.float64), "mass": np.dtype(np.float64),
         "neqdiag_angular_velocity": np.dtype(np.float64), "neqdiag_velocity_quantum": None}


def _user_fill(el):
    """The fill value the writer set on the value dataset of ``el`` (None where it set none: HDF5's default 0)."""
    import h5py

    dcpl = el.plist()
    if dcpl.fill_value_defined() != h5py.h5d.FILL_VALUE_USER_DEFINED:
        return None
    fill = np.zeros((1,), el.dtype)
    dcpl.get_fill_value(fill)
    return fill[0]


def _stored_as_is(info, nbytes):
    """A chunk's file offset (HDF5 StoreInfo): None if never written, False if filtered or resized."""
    if info.byte_offset is None:
        return None
    return info.byte_offset if info.size == nbytes and not info.filter_mask else False


# chunks per dataset listed at once (about 160 bytes each in the list); more are looked up one by one
_LISTED_CHUNKS = 1 << 14


class _Unwritten(Exception):
    """A sample lies in a chunk never written, where the dataset defines no fill value."""


class _CutShort(Exception):
    """The file ends before bytes its HDF5 layout places (cut short, or rewritten, while read)."""


def _pread_into(fd, dst, at):
    """Fill the bytes ``dst`` from offset ``at`` of the file ``fd``; False if the file ends first.

    ``os.preadv`` reads into the array itself (``os.pread`` returns bytes, copied once more);
    neither moves the descriptor's offset, which HDF5 shares.
    """
    done, n = 0, len(dst)
    while done < n:
        if _PREADV:
            got = os.preadv(fd, [dst[done:]], at + done)
        else:
            data = os.pread(fd, n - done, at + done)
            got = len(data)
            dst[done:done + got] = np.frombuffer(data, np.uint8)
        if got <= 0:
            return False
        done += got
    return True


_PREADV = hasattr(os, "preadv")
_PREAD = _PREADV or hasattr(os, "pread")


def _raw_layout(el, home):
    """('contiguous', byte offset) or ('chunked', chunk shape) where a frame's bytes can be copied, else False.

    Only for data stored as is: no filter (compression, shuffle, checksums), a type that is
    exactly the array's, the whole of the trailing axes in each chunk, and the dataset in the
    file named ``home`` (not behind an external link). ``el``: the :class:`_Element`.
    """
    import h5py

    dsid = el.vid
    if (len(el.shape) < 2 or el.dtype.kind not in "biuf" or h5py.h5f.get_name(dsid) != home
            or not dsid.get_type().equal(h5py.h5t.py_create(el.dtype))):
        return False
    dcpl = el.plist()
    layout = dcpl.get_layout()
    if layout == h5py.h5d.CONTIGUOUS:
        offset = dsid.get_offset()
        return ("contiguous", offset) if offset is not None else False
    if layout == h5py.h5d.CHUNKED and dcpl.get_nfilters() == 0:
        chunks = dcpl.get_chunk()
        return ("chunked", chunks) if tuple(chunks[2:]) == tuple(el.shape[2:]) else False
    return False


# datasets of at most this many values (box elements: 3 or 9 per frame) are read whole, once per file
_SMALL = 1 << 16


def _element(group, name, with_time=False, names=None, shared=None):
    """The H5MD element ``name`` of ``group`` as an :class:`_Element`, or None.

    Its ``time`` dataset is opened only ``with_time``: the frame times are the position's (another element's
    ``time`` is never read, so neither opened nor checked: 0.05 ms an element, ~10 % of a small file's read).
    ``names``: the names in ``group``, listed once (a lookup per name costs as much as a listing).
    ``shared``: steps read before in this file (see :func:`_opened`).

    A well-formed element is opened through HDF5's low-level calls (:func:`_opened`); another
    layout, or an object of another kind, by the h5py objects below, which say what is wrong.
    """
    import h5py

    if name not in (group if names is None else names):
        return None
    el = _opened(group, name, with_time, shared)
    if el is not _OTHER:
        return el
    obj = group[name]
    if isinstance(obj, h5py.Dataset):  # a plain dataset: time-independent
        return _Element(obj, None, None)
    if not isinstance(obj, h5py.Group):
        raise InputError(f"{obj.name} is an HDF5 {type(obj).__name__}; expected an H5MD element (a group with "
                         "value, step and time, or a dataset)", path=obj.file.filename)
    members = set(obj)
    if "value" not in members:
        return None
    parts = {n: obj[n] for n in ("value", "step", "time") if n in members and (n != "time" or with_time)}
    for n, ds in parts.items():
        if not isinstance(ds, h5py.Dataset):
            raise InputError(f"{obj.name}/{n} is {'a group' if isinstance(ds, h5py.Group) else 'no dataset'}; "
                             f"expected a dataset (an H5MD element's {n})", path=obj.file.filename)
    value = parts["value"]
    step = _steps(parts["step"], value) if "step" in parts else None
    return _Element(value, step, parts.get("time"))


_OTHER = object()  # an element that _opened leaves to h5py's objects



def _opened(group, name, with_time, shared=None):
    """:func:`_element` through HDF5's low-level calls: the element ``name`` of ``group``, None where it has
    no value, or ``_OTHER`` where h5py's objects are to say what it is (another layout: a fixed sampling
    interval, float steps, a part that is no dataset).

    The HDF5 calls are those h5py's ``group[name]``, ``set(element)``, ``element["value"]`` and the Datasets'
    ``shape`` and ``dtype`` make, in the same order, less the objects h5py makes around them, so that a
    damaged file fails where it did, with the same error; ``_reading`` says what h5py's object there
    would name (see :func:`_hdf5_object`).

    ``shared``: the steps read so far in this file, by the address of their dataset ([(the element's group,
    its steps)]). A ``step`` that is a hard link to one of them (MDAnalysis and LAMMPS link every element's
    ``step`` to one dataset) is opened but not read again: the same dataset holds the same steps.
    """
    from h5py import h5f, h5i, h5l, h5o, h5s

    _reading = ("member", group.id, name)
    oid = h5o.open(group.id, name.encode("utf8"))
    kind = h5i.get_type(oid)
    if kind == h5i.DATASET:  # a plain dataset: time-independent
        _reading = ("object", oid)
        return _Element(oid, None, None, layout=(oid.shape, oid.dtype))
    if kind != h5i.GROUP:
        return _OTHER
    _reading = ("object", oid)
    members = list(oid.__iter__())  # the calls of set(element): its GroupIter, less the decoding
    if b"value" not in members:
        return None
    parts = {}
    for n in (b"value", b"step", b"time") if with_time else (b"value", b"step"):
        if n in members:
            _reading = ("member", oid, n.decode())
            part = h5o.open(oid, n)
            parts[n] = part, h5i.get_type(part)
    if any(part_kind != h5i.DATASET for _, part_kind in parts.values()):
        return _OTHER
    steps = address = None
    if b"step" in parts and shared is not None:
        _reading = ("member", oid, "step")
        info = oid.links.get_info(b"step")  # the link just opened: where it leads
        if info.type == h5l.TYPE_HARD:
            address = info.u
            # the same address in the same file (an element behind an external link is in another)
            home = h5f.get_name(oid) if address in shared else None
            steps = next((s for g, s in shared.get(address, ()) if h5f.get_name(g) == home), None)
    if b"step" in parts and steps is None:
        sid = parts[b"step"][0]
        _reading = ("object", sid)
        shape = sid.shape
        if shape == ():
            return _OTHER  # a fixed interval: _steps
        dtype = sid.dtype
        if shape is None or dtype.kind not in "iu" or dtype.metadata is not None or not math.prod(shape):
            return _OTHER  # float steps, none, ...: _steps reads and checks them
        steps = np.empty(shape, np.dtype(dtype.str))
        _reading = None  # as _whole's read: no h5py object names it
        sid.read(h5s.ALL, h5s.ALL, steps)
        if address is not None:
            shared.setdefault(address, []).append((oid, steps))
    vid = parts[b"value"][0]
    _reading = ("object", vid)
    layout = vid.shape, vid.dtype
    return _Element(vid, steps, parts[b"time"][0] if b"time" in parts else None, layout=layout)


def _h5_name(oid):
    """The name h5py's object of ``oid`` has (its ``.name``)."""
    import h5py

    return _decoded(h5py.h5i.get_name(oid))


def _decoded(name):
    """A name from HDF5 as h5py gives it: text where it is UTF-8, else the bytes (None as None)."""
    if name is None:
        return None
    try:
        return name.decode("utf8")
    except UnicodeDecodeError:
        return name


def _contains(gid, name):
    """h5py's ``name in group`` (Group.__contains__) on the low-level group id ``gid``."""
    from h5py import h5g

    if hasattr(h5g, "_path_valid"):
        if not gid:
            return False
        return h5g._path_valid(gid, name, None)
    return name in gid


def _ids_of(obj):
    """(low-level id, h5py object or None) of an h5py object or of its low-level id (or (None, None))."""
    if obj is None:
        return None, None
    import h5py

    return (obj.id, obj) if isinstance(obj, h5py.HLObject) else (obj, None)


def _dataset(dsid):
    """The h5py Dataset of the low-level ``dsid``, as ``group[name]`` makes it in a file open read-only."""
    import h5py

    return h5py.Dataset(dsid, readonly=True)


class _Bind:
    """An object h5py's AttributeManager can be made on from a low-level id (it takes ``parent.id``)."""

    __slots__ = ("id",)

    def __init__(self, oid):
        self.id = oid


def _steps(dataset, value):
    """The step of each sample of ``value``: the ``step`` dataset, or, where that is a scalar (H5MD 1.1:
    sampling at a fixed interval), its ``offset`` attribute (default 0) plus the sample number times it."""
    steps = _whole(dataset) if dataset.shape != () else _fixed_interval(dataset, value.shape[0] if value.shape else 0)
    steps = np.asarray(steps)
    if steps.dtype.kind == "f":  # H5MD steps are integers: an integral float list is taken as such
        with np.errstate(invalid="ignore"):
            odd = ~(np.isfinite(steps) & (steps == np.round(steps)) & (np.abs(steps) < 2.0**63))
        if np.any(odd):
            raise InputError(f"{dataset.name} holds {float(steps[np.argmax(odd)]):g}, not an integer step (H5MD "
                             "steps are integers; the time of a sample goes in 'time')", path=dataset.file.filename)
        return steps.astype(np.int64)
    if steps.dtype.kind not in "iu":
        raise InputError(f"{dataset.name} holds {steps.dtype} values; expected integer steps",
                         path=dataset.file.filename)
    return steps


def _fixed_interval(dataset, n):
    """``offset + i * increment`` for samples i < n of a scalar ``step`` or ``time`` dataset (H5MD 1.1)."""
    increment = dataset[()]
    offset = dataset.attrs.get("offset", 0)
    if np.ndim(offset):  # an offset stored as a one-element array
        offset = np.asarray(offset).reshape(-1)[0] if np.size(offset) == 1 else offset
    if np.ndim(increment) or np.ndim(offset) or np.asarray(increment).dtype.kind not in "iuf" \
            or np.asarray(offset).dtype.kind not in "iuf":
        raise InputError(f"{dataset.name} is a scalar (a fixed sampling interval, H5MD 1.1) but it or its offset "
                         f"attribute is not a number: {increment!r}, offset {offset!r}", path=dataset.file.filename)
    if np.asarray(increment).dtype.kind in "iu" and np.asarray(offset).dtype.kind in "iu":
        # integer arithmetic (uint64 with int64 would go through float64, merging steps above 2^53)
        first, inc = int(offset), int(increment)
        if not all(-2**63 <= v < 2**63 for v in (first, first + inc * max(n - 1, 0))):
            raise InputError(f"{dataset.name}: the steps from offset {first} by {inc} leave the 64-bit range",
                             path=dataset.file.filename)
        return np.arange(n, dtype=np.int64) * np.int64(inc) + np.int64(first)
    return float(offset) + np.arange(n, dtype=float) * float(increment)


def _whole(dataset, h5=None):
    """All values of a dataset (numbers through the low-level read: a fraction of ``dataset[()]``'s cost).

    ``dataset``: an h5py Dataset, or its low-level id; for the latter anything but an array of numbers goes
    through h5py's ``dataset[()]`` (the Dataset ``h5()`` gives, where given).
    """
    import h5py

    if isinstance(dataset, h5py.Dataset):
        if dataset.dtype.kind not in "iuf" or not dataset.size or dataset.dtype.metadata is not None:
            return dataset[()]
        out = np.empty(dataset.shape, np.dtype(dataset.dtype.str))
        dataset.id.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
        return out
    _reading = ("object", dataset)  # what h5py's dataset[()] names in an error (see _hdf5_object)
    shape, dtype = dataset.shape, dataset.dtype
    if shape and dtype.kind in "iuf" and dtype.metadata is None and math.prod(shape):
        out = np.empty(shape, np.dtype(dtype.str))
        dataset.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
        return out
    _reading = None
    return (h5() if h5 is not None else _dataset(dataset))[()]


@register
class H5mdReader(IndexedReader):
    """Stream the frames of an H5MD file as SI snapshots.

    Parameters
    ----------
    path : str
    group : str, optional
        Particle group under ``/particles``; default ``all`` or the only one.
    units : str, default 'si'
        LAMMPS unit style for datasets without a ``unit`` attribute.
    diameter, type_diameter, type_density : optional
        As for :class:`neqdiag.io.lammps.LammpsDumpReader` (file units).
    """

    format = "h5md"
    extensions = (".h5", ".h5md", ".hdf5")
    options = ("units", "lj_scales", "diameter", "type_diameter", "type_density", "group", "need_velocity", "box",
               "periodic", "dt")
    # read per-particle samples as hyperslabs of the present slots only; False reads each sample whole
    # and selects the present slots in numpy (the plain reference the fast path is tested against)
    fast = True

    def __init__(self, path, *, group=None, units="si", lj_scales=None, diameter=None, type_diameter=None,
                 type_density=None, need_velocity=True, box=None, periodic=None, dt=None):
        import h5py

        self.path = str(path)
        # [s] a step: the time of frames whose time the file leaves NaN (converted from a LIGGGHTS dump, which
        # holds steps only), as for the dump itself
        self.dt = None if dt is None else float(dt)
        # for a file that stores no box (MDAnalysis writes none for a system without one): [m], and the
        # periodic axes where the file says nothing of its boundary
        self.user_box = None if box is None else np.asarray(box, dtype=float).reshape(3, 2)
        self.user_periodic = periodic_flags(periodic)
        self.units = get_units(units, lj_scales=lj_scales)
        self.diameter, self.type_diameter, self.type_density = diameter, type_diameter, type_density
        self.need_velocity = need_velocity
        try:
            self._f = h5py.File(self.path, "r")
        except Exception as exc:  # OSError; others from a damaged superblock
            if not _from_hdf5(exc):
                raise
            if _locked(exc):
                raise InputError("locked by another process (a simulation or converter still writing it?): wait "
                                 "until it closes the file, or set HDF5_USE_FILE_LOCKING=FALSE to read it anyway, "
                                 f"at the risk of reading a frame half written ({_one_line(exc)})",
                                 path=self.path) from None
            raise InputError(f"not an HDF5 file ({_one_line(exc)})", path=self.path) from None
        try:
            self._open(group)
        except BaseException as exc:
            said = None  # named while the file is open
            if isinstance(exc, Exception) and not isinstance(exc, NeqdiagError) and _from_hdf5(exc):
                said = self._damaged(exc)
            try:
                self._f.close()
            except Exception:  # a damaged file may fail to close as well: the first error is the one to say
                pass
            if said is not None:
                raise said from None
            raise

    def _open(self, group):
        """Find the particle group and check the position element (from ``__init__``; HDF5 errors there
        are said by it)."""
        if "h5md" not in self._f or "particles" not in self._f:
            missing = [repr(n) for n in ("h5md", "particles") if n not in self._f]
            raise InputError(f"not an H5MD file: no {' and '.join(missing)} group{'s' * (len(missing) > 1)}",
                             path=self.path)
        self._g, self.group = self._particle_group(group)
        self._elements, self._scales, self._units_of, self._units_text = {}, {}, {}, None
        self._names = {}  # names in the particle group (True) and in the box group (False), listed once
        self._shared = {}  # steps read, by the address of their dataset (see _opened)
        self._box_g = self._boundary = None
        self._lammps_flags = False  # neqdiag_boundary not read yet (see _lammps_boundary)
        self._box_told = self._placeholder_told = False
        self._edges_unit_told = set()  # the box datasets without a unit said (see _edges_scale)
        self._early_told = set()
        self._id_fill = False  # not looked up yet (see _absent_id)
        self._box_has = {}
        self._regions = self._spare = None
        self._prec = False  # neqdiag_printed_precision not read yet (see _printed_precision)
        self._pos = self._check_position()
        # HDF5's own descriptor of the file, for reading uncompressed frames with pread: with the
        # plain POSIX driver and no user block, HDF5's addresses are offsets in that file
        self._raw = None
        if self._f.driver == "sec2" and not self._f.userblock_size and _PREAD:
            self._raw = (self._f.id.get_vfd_handle(), self._f.id.name)

    def _particle_group(self, group):
        """(the particle group, its name): ``group``, else ``all`` or the only one; the version said."""
        import h5py
        from h5py import h5i, h5o

        # the HDF5 calls of self._f.get(name), self._f[...].attrs, list(self._f["particles"]) and its [group],
        # less the opening again and the objects h5py makes there (_reading: see _hdf5_object)
        fid, ids = self._f.id, []
        for name in ("h5md", "particles"):
            _reading = ("member", fid, name)
            try:
                oid = h5o.open(fid, name.encode("utf8"))
                kind = h5i.get_type(oid)
            except KeyError:  # as File.get
                oid = kind = None
            if oid is not None and kind not in (h5i.GROUP, h5i.DATASET, h5i.DATATYPE):
                self._f.get(name, getlink=False)  # h5py's own error
            _reading = None
            if kind != h5i.GROUP:
                raise InputError(f"not an H5MD file: '{name}' is not a group", path=self.path)
            ids.append(oid)
        version = h5py.AttributeManager(_Bind(ids[0])).get("version")
        if version is not None and np.size(version) >= 1 and np.asarray(version).dtype.kind in "iu" \
                and int(np.ravel(version)[0]) != 1:
            warnings.warn(f"{self.path}: H5MD version {'.'.join(str(int(v)) for v in np.ravel(version))}: read as "
                          "H5MD 1.x (a new major version may change what the file means)", stacklevel=5)
        _reading = ("object", ids[1])
        groups = [_decoded(x) for x in ids[1].__iter__()]
        _reading = None
        if group is None and "all" not in groups and len(groups) > 1:
            raise InputError(f"the file has several particle groups ({' '.join(groups)}): pick one with --group",
                             path=self.path)
        if group is None:
            group = "all" if "all" in groups else (groups[0] if groups else None)
            if len(groups) > 1:  # H5MD's 'all' usually holds every particle, the others subsets of it: said
                others = " ".join(x for x in groups if x != "all")
                warnings.warn(f"{self.path}: particles/all is read; the file also has the particle groups {others}, "
                              "not read (--group picks another)", stacklevel=5)
        if group not in groups:
            raise InputError(f"particle group {group!r} not found; the file has: {' '.join(groups) or 'none'} "
                             "(--group)", path=self.path)
        try:
            g = h5py.Group(ids[1])[group]
        except (KeyError, OSError) as exc:
            raise InputError(f"particles/{group} cannot be opened ({exc}): a link to something that is not there?",
                             path=self.path) from None
        if not isinstance(g, h5py.Group):
            raise InputError(f"particles/{group} is a dataset; expected a particle group (position, velocity, box, "
                             "...)", path=self.path)
        return g, group

    def _check_position(self):
        """The position element, its layout checked: value [frame][N][3], numeric, one step per frame."""
        import h5py
        from h5py import h5i, h5o

        where = f"particles/{self.group}/position"
        # the HDF5 calls of self._g.get("position"), "value" in it, "step" in it, with no h5py object made
        # where they find the usual time-dependent element (_reading: see _hdf5_object)
        gid = self._g.id
        _reading = ("member", gid, "position")
        try:
            oid = h5o.open(gid, b"position")
            kind = h5i.get_type(oid)
        except KeyError:  # as Group.get
            oid = None
        obj = _reading = None
        if oid is not None:
            if kind == h5i.GROUP:
                _reading = ("member", oid, "value")
                has = _contains(oid, b"value")
                if has:
                    _reading = ("member", oid, "step")
                    has = _contains(oid, b"step")
                _reading = None
                if has:
                    return self._position_element(where)
                obj = h5py.Group(oid)
                missing = " and ".join(repr(n) for n in ("value", "step") if n not in obj) + " missing"
                raise InputError(f"{where} is not a time-dependent H5MD element ({missing})", path=self.path)
            obj = (_dataset(oid) if kind == h5i.DATASET else h5py.Datatype(oid) if kind == h5i.DATATYPE
                   else self._g.get("position"))  # the last: h5py's own error
        if obj is None:
            raise InputError(f"particles/{self.group} has no 'position' element; it has: {' '.join(self._g)}",
                             path=self.path)
        if hasattr(obj, "shape"):  # time-independent (H5MD allows it): one configuration
            _check_numeric(obj, where, self.path)
            if obj.ndim != 2 or obj.shape[1] != 3:
                raise InputError(f"{where} is a dataset of shape {obj.shape}; expected (particles, 3) for one "
                                 "configuration (or a time-dependent group)", path=self.path)
            return _Element(obj, np.zeros(1, np.int64), None, static=True)
        if not isinstance(obj, h5py.Group):  # a named datatype, ...: neither an element nor a dataset
            raise InputError(f"{where} is a {type(obj).__name__}, not an H5MD element (a group with 'value' and "
                             "'step', or a dataset)", path=self.path)
        if "value" not in obj or "step" not in obj:
            missing = " and ".join(repr(n) for n in ("value", "step") if n not in obj) + " missing"
            raise InputError(f"{where} is not a time-dependent H5MD element ({missing})", path=self.path)
        return self._position_element(where)

    def _position_element(self, where):
        """The time-dependent position element, its layout checked (from ``_check_position``)."""
        el = self._open_element("position")
        time, shape = el.time_id, el.shape
        _check_numeric(el, f"{where}/value", self.path)
        if shape is None or len(shape) != 3 or shape[2] != 3:
            raise InputError(f"{where}/value has shape {shape}; expected (frames, particles, 3)",
                             path=self.path)
        _check_lengths(el, where, self.path, "frame")
        if time is not None and time.dtype.kind not in "iuf":  # strings would reach float() in the index
            raise InputError(f"{where}/time holds {time.dtype} values; expected numbers (the frames' times)",
                             path=self.path)
        return el

    def _open_element(self, name, parent=None):
        """Element ``name`` of the particle group (or of ``parent``), opened once per file."""
        key = (name, parent is None)
        if key not in self._elements:
            group, own = (self._g, True) if parent is None else (parent, False)
            if own not in self._names:
                _reading = ("object", group.id)  # set(group), less its generator (see _hdf5_object)
                self._names[own] = {_decoded(x) for x in group.id.__iter__()}
                _reading = None
            try:
                el = _element(group, name, name == "position", self._names[own], self._shared)
            except (KeyError, OSError) as exc:  # a soft link to nothing, an external file that is not there
                raise InputError(f"{group.name}/{name} cannot be opened ({exc}): a link to an object or a file that "
                                 "is not there?", path=self.path) from None
            if el is not None and el.steps is not None and name != "position" and not self._slot_ids(el, name):
                _check_lengths(el, f"particles/{self.group}/{'' if own else 'box/'}{name}", self.path)
            self._elements[key] = el
        return self._elements[key]

    def _slot_ids(self, el, name):
        """Whether ``el`` is an id element whose value is one frame's ids, without the frame axis (shape (slots,)
        beside steps): refused at the first frame by ``_id_shape_error``, which says so, not by its length
        (position's ``_check_position`` is done: its slots are known)."""
        return name == "id" and len(el.shape) == 1 and el.shape[0] == self._n_slots() > 0

    def _per_particle(self, name, v, n_slots, k, tail=()):
        """A per-particle array read for frame k, its shape checked against the position's."""
        v = np.asarray(v)
        if v.ndim and v.shape != (n_slots, *tail):
            raise InputError(f"particles/{self.group}/{name} has {v.shape} values in this frame; position has "
                             f"{n_slots} particles, so expected {(n_slots, *tail)}", path=self.path, frame=k)
        if v.dtype.kind not in "biuf":
            raise InputError(f"particles/{self.group}/{name} holds {v.dtype} values; expected numbers",
                             path=self.path, frame=k)
        return v

    @staticmethod
    def guess_can_open(path):
        with open(path, "rb") as fh:
            return fh.read(8) == b"\x89HDF\r\n\x1a\n"

    def close(self):
        if self._f:
            self._f.close()

    def _by_code(self, values):
        """Per-type values with species names ('Fe') as the codes the file's ``neqdiag_species_names`` gives
        them (a file neqdiag converted from named species); others as they are (numbers: the codes)."""
        if not values or all(isinstance(k, (int, np.integer)) for k in values):
            return values
        el = self._g.get("species")
        names = el.attrs.get("neqdiag_species_names") if el is not None else None
        if names is None:
            return values  # refused by name where the types are numbers (columns._per_type)
        code = {(n.decode() if isinstance(n, bytes) else str(n)): j + 1 for j, n in enumerate(names)}
        unknown = [k for k in values if not isinstance(k, (int, np.integer)) and k not in code]
        if unknown:
            raise ValueError(f"no species {' '.join(map(str, unknown))} in particles/{self.group}/species (it names: "
                             f"{' '.join(code)})")
        return {code.get(k, k): v for k, v in values.items()}

    def _scale(self, dataset, dim):
        """SI factor of a dataset (its low-level id): its unit attribute, else the unit style's (looked up once
        per file)."""
        key = (id(dataset), dim)
        if key not in self._scales:
            unit = self._unit(dataset)
            if unit is None:
                self._scales[key] = self._style_scale(dim)
            else:
                try:
                    factor, dims = unit_of(unit)
                except NeqdiagError as exc:
                    raise InputError(f"{_dataset(dataset).name}: its unit attribute: {exc}", path=self.path) from None
                if dims == (0, 0, 0) and factor == 1.0:  # '1': reduced units, as without a unit attribute
                    self._scales[key] = self._style_scale(dim)
                elif dims != DIMENSIONS[dim]:
                    raise InputError(f"{_dataset(dataset).name}: its unit {unit!r} is not a unit of {dim} "
                                     f"({'dimensionless' if not any(dims) else _dims_text(dims)})", path=self.path)
                else:
                    self._scales[key] = factor
        return self._scales[key]

    def _style_scale(self, dim):
        return {"length": self.units.length, "velocity": self.units.velocity, "mass": self.units.mass,
                "time": self.units.time}[dim]

    def _unit(self, dataset):
        """The ``unit`` attribute of a dataset (its low-level id), or None (read once per file, by h5py's
        ``dataset.attrs``, less the Dataset)."""
        import h5py

        if id(dataset) not in self._units_of:  # keeps the dataset alive, so that its id stays its own
            self._units_of[id(dataset)] = dataset, h5py.AttributeManager(_Bind(dataset)).get("unit")
        return self._units_of[id(dataset)][1]

    def _damaged(self, exc, frame=None):
        """The one-line InputError for an error HDF5 (h5py) raised while reading: a damaged file."""
        what = _hdf5_object(exc)
        return InputError(f"HDF5 error reading {what or 'the file'}: {_one_line(exc)} ({type(exc).__name__}: a "
                          "damaged file, or one not completely written)", path=self.path, frame=frame)

    def index(self):
        try:
            return self._index()
        except NeqdiagError:
            raise
        except Exception as exc:
            if not _from_hdf5(exc):
                raise
            raise self._damaged(exc) from None

    def _index(self):
        step, time = self._pos.steps, self._pos.time_id
        back = np.flatnonzero(np.diff(np.asarray(step)) < 0) if len(step) > 1 else ()
        if len(back):  # H5MD requires increasing steps: a file written out of order, or appended to
            j = int(back[0])
            warnings.warn(f"{self.path}: particles/{self.group}/position/step decreases ({int(step[j])} then "
                          f"{int(step[j + 1])} at sample {j + 1}; H5MD requires increasing steps): the frames are "
                          "analysed in the file's order", stacklevel=3)
        if time is None:
            times = np.full(len(step), np.nan)
        else:
            raw = (_fixed_interval(self._pos.time, len(step)) if time.shape == ()
                   else _whole(time, lambda: self._pos.time))
            times = np.asarray(raw, float) * self._scale(time, "time")
        if self.dt is not None:
            times = self._with_dt(times, np.asarray(step))
        return [FrameInfo(self.path, k, -1, -1, int(step[k]), self._n_slots(), float(times[k]))
                for k in range(len(step))]

    def _with_dt(self, times, steps):
        """``times`` [s] with step x dt where the file gives none (NaN); a dt that contradicts the file's own
        times is said once, as for a LAMMPS dump with ITEM: TIME."""
        known = np.isfinite(times)
        own = known & (steps != 0)
        if np.any(own) and not np.allclose(times[own], steps[own] * self.dt, rtol=1e-6, atol=0):
            j = int(np.argmax(own))
            warnings.warn(f"{self.path}: --dt {self.dt:g} s is not used for the times the file gives "
                          f"(particles/{self.group}/position/time, {times[j] / steps[j]:g} s a step)", stacklevel=4)
        return np.where(known | (steps < 0), times, steps * self.dt)

    def first_timestep(self):
        return int(self._pos.steps[0])

    def _n_slots(self):
        """Particle slots per frame: the position value's second axis (its first for one configuration)."""
        return int(self._pos.shape[0] if self._pos.static else self._pos.shape[1])

    def _at(self, name, step, k_pos, required):
        """(element, sample index) of ``name`` at ``step``; index None if time-independent; None if absent.

        An element the file has but not at ``step`` is an error if ``required`` (the callers: sizes and masses
        where the frame holds particles, velocities where they are needed, species where they give sizes or
        masses): H5MD lets each element have its own steps, but a per-particle value is not carried over from
        another step (its slots may hold other particles there), and a frame read without the sizes or masses
        the others have was analysed differently, without a word. What the analysis does not take (ids,
        angular velocities, the velocity quantum) is left out of a frame without its sample.
        """
        el = self._open_element(name)
        if el is None:
            return None
        if el.steps is None:
            return el, None
        hit = el.hits(step)
        if not len(hit):
            if required:
                raise _no_sample_error(f"particles/{self.group}/{name}", el.steps, step, self.path, k_pos)
            return None
        j = int(hit[0])
        if len(hit) > 1:
            # the same step written more than once (a rerun appended to a file): take the
            # occurrence with the rank of this position frame among the position frames of that step
            pos_steps = self._pos.steps
            rank = int(np.count_nonzero(np.asarray(pos_steps[:k_pos]) == step))
            j = int(hit[min(rank, len(hit) - 1)])
        return el, j

    def _slots(self, name, at, n_slots, k, present, tail=(), scalar=False, arena=None):
        """Values of element ``name`` (located by ``_at``) in the present slots, shape and type checked.

        ``present`` (from ``_present``) is a slice of slots, their indices or a boolean mask. A
        time-dependent sample of the expected shape is read as a hyperslab of the sliced slots;
        anything else is read whole, checked (``_per_particle`` names what is wrong) and then
        selected. A single value (0-d) is returned as such if ``scalar``.
        """
        el, j = at
        if (self.fast and j is not None and isinstance(present, slice) and el.dtype.kind in "biuf"
                and el.shape[1:] == (n_slots, *tail) and j < el.shape[0]):
            rows = _rows_needed(present, n_slots)
            out = None if arena is None else arena.take(name, el.dtype, (rows, *tail))
            try:
                return el.rows(j, rows, self._raw, out)
            except _CutShort:
                raise InputError(f"the file ends inside particles/{self.group}/{name}: cut short or rewritten "
                                 "while read", path=self.path, frame=k) from None
            except _Unwritten:
                raise _unwritten_error(f"particles/{self.group}/{name}", j, self.path, k) from None
        if j is not None and el.unwritten(j, _rows_needed(present, n_slots)):
            raise _unwritten_error(f"particles/{self.group}/{name}", j, self.path, k)
        value = el.value
        v = self._per_particle(name, value[()] if j is None else value[j], n_slots, k, tail)
        if scalar and not v.ndim:
            return v
        if v.ndim and isinstance(present, np.ndarray) and present.dtype.kind == "i":
            return v.take(present, axis=0)  # the same values as a boolean mask gives, faster
        return v[present]

    def _present(self, ids, k=None):
        """The slots holding a particle: those whose id is neither -1 (neqdiag's and the usual marker of
        an empty slot) nor the id dataset's own fill value (H5MD: "when the identifier of a particle is
        equal to this user-defined value, the particle is considered non-existing"; other writers any
        number). Any other id must be a non-negative integer: another negative one, NaN or 2.5 is
        refused, naming the slot (it emptied the slot without a word).

        A slice where they lead (H5MD pads a frame at the end), else their indices; the
        boolean mask itself where ``fast`` is off.
        """
        fill = self._absent_id()
        if ids is None:
            return slice(None)
        if ids.dtype.kind == "f":
            present = self._present_float(ids, fill, k)
        else:
            lo = ids.min() if ids.size else 0
            if self.fast and lo >= 0 and (fill is None or not np.any(ids == fill)):
                return slice(None)  # one pass (or two), no mask
            if lo < -1 and np.any(bad := (ids < -1) & (ids != fill if fill is not None else True)):
                raise self._bad_id_error(ids, int(np.argmax(bad)), fill, k)
            present = ids >= 0  # -1 and the fill value are the only negative ids left
            if fill is not None:
                present &= ids != fill
        if present.all():
            return slice(None)  # every slot filled: views, not copies
        if self.fast and present.ndim == 1:
            n = int(np.count_nonzero(present))
            return slice(0, n) if present[:n].all() else np.flatnonzero(present)
        return present

    def _present_float(self, ids, fill, k):
        """The mask of the slots of float ids that hold a particle; any id but -1 and the fill value must be
        an integer >= 0 (NaN is not, unless the fill value is NaN)."""
        absent = ids == -1
        if fill is not None:
            absent |= np.isnan(ids) if fill != fill else ids == fill  # a NaN fill: NaN ids are empty slots
        present = ~absent
        with np.errstate(invalid="ignore"):
            bad = present & ~((ids >= 0) & (ids < 2.0**63) & (ids == np.floor(ids)))
        if bad.any():
            raise self._bad_id_error(ids, int(np.argmax(bad)), fill, k)
        return present

    def _absent_id(self):
        """The id that marks an empty slot beside -1: the fill value the writer gave the id dataset
        (None where it gave none, or -1; looked up once per file)."""
        if self._id_fill is False:
            el = self._open_element("id")
            fill = None if el is None or el.dtype.kind not in "biuf" else _user_fill(el)
            self._id_fill = None if fill is None or fill == -1 else fill
        return self._id_fill

    def _id_where(self):
        el = self._open_element("id")
        return f"particles/{self.group}/id" + ("/value" if el is not None and el.steps is not None else "")

    def _bad_id_error(self, ids, i, fill, k):
        marks = "-1" + (f" or the dataset's fill value {np.asarray(fill).item()!r}" if fill is not None else "")
        return InputError(f"{self._id_where()}: slot {i} holds id {ids[i].item()!r}; expected a particle id (an "
                          f"integer >= 0), or {marks} for an empty slot", path=self.path, frame=k)

    def _id_shape_error(self, el, n_slots, k):
        if el.steps is None:
            return InputError(f"particles/{self.group}/id has shape {el.shape}; expected ({n_slots},), one id per "
                              "particle slot", path=self.path, frame=k)
        return InputError(f"particles/{self.group}/id/value has shape {el.shape}: one value per sample, not one "
                          f"per particle; expected (samples, {n_slots}) (ids that never change may be a plain "
                          f"dataset particles/{self.group}/id of shape ({n_slots},), time-independent)",
                          path=self.path, frame=k)

    def _arena(self, k):
        """A fresh :class:`_Arena` for frame ``k`` (its regions laid out once per file), or None."""
        if self._regions is None:
            n, regions, end = self._n_slots(), {}, 0
            sizes = []
            for name, kept in _KEPT.items():
                el = self._open_element(name)
                per_frame = el is not None and el.steps is not None and not el.static and len(el.shape) >= 2
                if per_frame and el.shape[1] != n and name != "position":  # refused before n is allocated for
                    tail = tuple(int(v) for v in el.shape[2:])  # (a count declared 2^34: 512 GiB asked for)
                    raise InputError(f"particles/{self.group}/{name} has {tuple(el.shape[1:])} values in this frame; "
                                     f"position has {n} particles, so expected {(n, *tail)}", path=self.path,
                                     frame=k)
                if per_frame and el.shape[1] == n and el.dtype.kind in "biuf" and (kept is None or el.dtype == kept):
                    sizes.append((name, n * el.dtype.itemsize * int(np.prod(el.shape[2:], dtype=np.int64))))
            sp = self._open_element("species")
            if sp is not None and sp.dtype.kind in "biu" and sp.dtype.itemsize <= 4:
                sizes.append(("types", 8 * n))  # the species as int64 (_types)
            for name, size in sizes:
                regions[name] = (end, size)
                end += -(-size // 64) * 64  # each array aligned to a cache line
            self._regions = regions, end
        regions, end = self._regions
        if not end:
            return None
        # the previous frame's block again where no array of that frame is left (the caller dropped
        # that snapshot and every view of its arrays: each refers to the frame's ``top``, see _Arena):
        # a block above glibc's mmap threshold (at most 32 MB, from about 3.5 * 10^5 particles; 1 MiB
        # under the command line, see neqdiag._alloc) is otherwise mapped afresh for every frame, and
        # faulting in and zeroing its pages costs up to a third of the frame's read
        buf = None
        if self._spare is not None:
            spare, top = self._spare
            buf = spare if top() is None else None
        try:
            arena = _Arena(regions, end, buf)
        except MemoryError:  # a count the file declares that no memory holds: said with the file's name
            raise InputError(f"a frame of {self._n_slots()} particles ({end} bytes) does not fit in memory",
                             path=self.path) from None
        self._spare = arena.buf, weakref.ref(arena.top)
        return arena

    def _boundary_flags(self):
        """The box group's boundary attribute as strings, None without a box group (both looked up once)."""
        if self._box_g is None:
            self._box_g = self._child("box", False)
        if self._box_g is not False and self._boundary is None:
            self._boundary = [b.decode(errors="replace") if isinstance(b, bytes) else str(b)
                              for b in self._box_g.attrs.get("boundary", [])]
        return self._boundary

    def _box_group(self, k):
        """The box group and its boundary (looked up once per file; errors name the frame)."""
        boundary = self._boundary_flags()
        if self._box_g is False:
            raise InputError(f"particles/{self.group} has no 'box' group (give the box: --box XLO XHI YLO YHI "
                             "ZLO ZHI, and --periodic AXES)", path=self.path, frame=k)
        if len(boundary) != 3 or any(b not in ("periodic", "none") for b in boundary):
            raise InputError(f"box boundary attribute must be three of 'periodic'/'none', found {boundary}",
                             path=self.path, frame=k)
        return self._box_g, boundary

    def _lammps_boundary(self, periodic):
        """The box group's ``neqdiag_boundary`` (the LAMMPS boundary flags of the dump the file was converted
        from) as three flags, None without one (read once per file).

        One that is not three flags of ``pfsm`` agreeing with the boundary attribute (``pp`` exactly where
        it says "periodic") is left out with a warning: the box is then read as H5MD says it.
        """
        if self._lammps_flags is False:
            self._boundary_flags()
            raw = self._box_g.attrs.get("neqdiag_boundary") if self._box_g is not False else None
            flags = None
            if raw is not None:
                vals = np.ravel(raw).tolist() if isinstance(raw, np.ndarray) else raw
                flags = parse_boundary(vals[0] if isinstance(vals, list) and len(vals) == 1 else vals, periodic)
                if flags is None:
                    said = [v.decode(errors="replace") if isinstance(v, bytes) else v for v in
                            (vals if isinstance(vals, list) else [vals])]
                    warnings.warn(f"{self.path}: particles/{self.group}/box attribute neqdiag_boundary is {said}; "
                                  "expected three LAMMPS boundary flags such as ['pp', 'pp', 'fm'] (pp exactly "
                                  f"where the boundary attribute {self._boundary} says 'periodic'): not used",
                                  stacklevel=5)
            self._lammps_flags = flags
        return self._lammps_flags

    def header_box(self, info):
        """The box of an indexed frame from the box group alone (no particle read), as the frame's snapshot
        has it: {'box': (3, 2) [m], 'tilt': xy xz yz [m], 'periodic', 'boundary': the LAMMPS flags of
        ``neqdiag_boundary``, or None}; None where the box needs the particles (no lower corner, placeholder
        edges) or --box gives it.

        As :meth:`LammpsDumpReader.header_box`: for the grid of a shrink-wrapped box, and ``neqdiag info``.
        """
        try:
            return self._header_box(info)
        except NeqdiagError:
            raise
        except Exception as exc:
            if not _from_hdf5(exc):
                raise
            raise self._damaged(exc, info.index) from None

    def _header_box(self, info):
        if self.user_box is not None:
            return None
        k, step = info.index, info.timestep
        edges, tilt, lower, periodic = self._box(step, k)
        if lower is None or not all(periodic[a] or (np.isfinite(edges[a]) and edges[a] > 0) for a in range(3)):
            return None
        if self._in_box("neqdiag_tilt"):  # as _read_frame: the tilt of the dump the file was converted from
            tilt = self._box_length(self._box_g, "neqdiag_tilt", "the tilt xy xz yz", step, k)
        return {"box": np.column_stack([lower, lower + edges]), "tilt": np.asarray(tilt, float),
                "periodic": periodic, "boundary": self._lammps_boundary(periodic)}

    def _given_box(self):
        """(edges, tilt, lower, periodic) from --box (SI) for a file without box edges; the periodic axes
        from its boundary attribute where it has one, else from --periodic (default none)."""
        flags = self._boundary_flags() or []
        if len(flags) == 3 and all(b in ("periodic", "none") for b in flags):
            periodic = tuple(b == "periodic" for b in flags)
        else:
            periodic = self.user_periodic or (False, False, False)
        lo, hi = self.user_box[:, 0], self.user_box[:, 1]
        return hi - lo, np.zeros(3), lo, periodic

    def _child(self, name, default=None):
        """``self._g.get(name, default)``: the HDF5 calls of h5py's Group.get, less its wrapping (see
        :func:`_hdf5_object` for ``_reading``)."""
        import h5py
        from h5py import h5i, h5o

        gid = self._g.id
        _reading = ("member", gid, name)
        try:
            oid = h5o.open(gid, name.encode("utf8"))
            kind = h5i.get_type(oid)
        except KeyError:
            return default
        if kind == h5i.GROUP:
            return h5py.Group(oid)
        if kind == h5i.DATASET:
            return _dataset(oid)
        if kind == h5i.DATATYPE:
            return h5py.Datatype(oid)
        _reading = None
        return self._g.get(name, default)  # h5py's own error

    def _in_box(self, name):
        """Whether the box group holds ``name`` (asked once per file)."""
        import h5py

        if name not in self._box_has:
            self._boundary_flags()  # the box group looked up (not yet where --box gave the box)
            box = self._box_g
            if isinstance(box, h5py.Group):  # name in box, less h5py's wrapping (_reading: see _hdf5_object)
                _reading = ("member", box.id, name)
                self._box_has[name] = _contains(box.id, name.encode("utf8"))
            else:
                self._box_has[name] = box is not False and name in box
        return self._box_has[name]

    def _box(self, step, k):
        if self.user_box is not None and (self._g.get("box") is None or "edges" not in self._g["box"]):
            return self._given_box()
        box_g, boundary = self._box_group(k)
        if self.user_box is not None and not self._box_told:
            self._box_told = True
            along = [a for a, b in zip("xyz", boundary) if b == "periodic"]
            if along:  # H5MD: edges of the axes that are not periodic are placeholders, --box sets those
                warnings.warn(f"{self.path}: the file gives its box (particles/{self.group}/box/edges): --box is "
                              f"not used along the periodic {' '.join(along)}", stacklevel=4)
        edges, ds = self._at_group(box_g, "edges", step, k)
        edges = np.asarray(edges)
        if edges.dtype.kind not in "biuf" or edges.shape not in ((3,), (3, 3)):
            raise InputError(f"particles/{self.group}/box/edges is {edges.dtype} of shape {edges.shape} in this "
                             "frame; expected 3 numbers (or a 3 x 3 matrix)", path=self.path, frame=k)
        scale = self._edges_scale(ds, "edges")
        edges = edges.astype(float) * scale
        tilt = np.zeros(3)
        if edges.shape == (3, 3):
            if np.any(np.triu(edges, 1)):
                raise InputError("box edges matrix is not in restricted form (a along x, b in the xy plane)",
                                 path=self.path, frame=k)
            tilt = np.array([edges[1, 0], edges[2, 0], edges[2, 1]])
            edges = np.diag(edges).copy()
        lower = None
        if self._in_box("neqdiag_lower"):
            lower = self._box_length(box_g, "neqdiag_lower", "the lower corner", step, k)
        return edges, tilt, lower, tuple(b == "periodic" for b in boundary)

    def _box_length(self, box_g, name, what, step, k):
        """The three lengths of the box element ``name`` (neqdiag's lower corner, tilt) in frame ``k``, SI."""
        v, ds = self._at_group(box_g, name, step, k)
        return np.asarray(_box_vector(v, f"particles/{self.group}/box/{name}", what, self.path, k),
                          float) * self._edges_scale(ds, name)

    def _edges_scale(self, ds, name="edges"):
        """SI factor of the box dataset ``name`` (its low-level id ``ds``): its unit, else, where ``position``
        has one, that unit (a box without a unit beside positions in mm was taken in the unit style's metres:
        a box 1000 times too large, every particle in one cell, silently), with a warning once; else the unit
        style's."""
        if self._unit(ds) is not None or self._unit(self._pos.vid) is None:
            return self._scale(ds, "length")
        scale = self._scale(self._pos.vid, "length")
        if scale == self._style_scale("length"):  # the same either way: nothing to say
            return scale
        if name not in self._edges_unit_told:
            self._edges_unit_told.add(name)
            warnings.warn(f"{self.path}: particles/{self.group}/box/{name} has no unit attribute: taken in the unit "
                          f"of position ({self._unit(self._pos.vid)!r})", stacklevel=5)
        return scale

    def _at_group(self, parent, name, step, k):
        el = self._open_element(name, parent)
        if el is None:
            raise InputError(f"particles/{self.group}/box has no '{name}'"
                             + (" (give the box: --box XLO XHI YLO YHI ZLO ZHI)" if name == "edges" else ""),
                             path=self.path, frame=k)
        steps = el.steps
        if steps is None:
            return el.value[()], el.vid
        if not len(steps):  # no sample to take the box from
            raise _no_sample_error(f"particles/{self.group}/box/{name}", steps, step, self.path, k)
        hit = el.hits(step)
        # no sample at this step: the latest before it holds (a box sampled less often than the particles)
        j = int(hit[0]) if len(hit) else int(np.searchsorted(steps, step, side="right") - 1)
        if j < 0:
            if name not in self._early_told:
                self._early_told.add(name)
                warnings.warn(f"{self.path}, frame {k}: particles/{self.group}/box/{name} has no sample at or before "
                              f"step {step} (its first is at step {int(steps[0])}): taking that first one",
                              stacklevel=5)
            j = 0
        return el.sample(j), el.vid

    def _frame(self, info):
        try:
            return self._read_frame(info)
        except NeqdiagError:
            raise
        except Exception as exc:  # costs nothing where nothing is raised
            if not _from_hdf5(exc):
                raise
            raise self._damaged(exc, info.index) from None

    def _read_frame(self, info):
        k, step = info.index, info.timestep
        value = self._pos.vid
        n_slots = self._n_slots()
        arena = self._arena(k) if self.fast else None
        at = self._at("id", step, k, False)  # ids only check the frame (no repeat): sampled less often, left out
        ids = None if at is None else self._slots("id", at, n_slots, k, slice(None), scalar=True, arena=arena)
        if ids is not None and ids.ndim != 1:  # one id for all slots: no H5MD layout
            raise self._id_shape_error(at[0], n_slots, k)
        present = self._present(ids, k)
        pos = _si(self._slots("position", (self._pos, None if self._pos.static else k), n_slots, k, present, (3,),
                              arena=arena),
                  self._scale(value, "length"))
        at = at_v = self._at("velocity", step, k, self.need_velocity)
        if at is None:
            if self.need_velocity:
                raise InputError(f"particles/{self.group} has no 'velocity' element", path=self.path, frame=k)
            vel_si, quantum = np.zeros_like(pos), None
        else:
            raw_v = self._slots("velocity", at, n_slots, k, present, (3,), arena=arena)
            scale = self._scale(at[0].vid, "velocity")
            if raw_v.dtype.kind in "iu":  # integers (a unit of mm/s, say): their resolution is one unit
                quantum = np.full(raw_v.shape, scale)
            else:  # float32 (and float16): one ulp of each value; float64: none worth stating
                quantum = float_quantum(raw_v) * scale if raw_v.dtype.itemsize < 8 else None
            vel_si = _si(raw_v, scale)
        col, scales, species = {}, {}, None
        held = len(pos) > 0  # else a sample missing here loses nothing
        sized = self.diameter is not None or bool(self.type_diameter)  # sizes the user gives
        typed = bool(self.type_diameter or self.type_density)  # the species give sizes or masses
        for name in ("diameter", "radius", "mass", "species"):
            # sizes and masses change the analysis: a frame with particles needs them where the file has them (an
            # empty frame needs none, but its sizes need a source: without one given, it is said that the diameter
            # has no value here, not "no 'diameter' column" beside a list that holds it); the species only where
            # they give sizes or masses (LAMMPS's dump h5md samples species every N frames where asked)
            need = (held and typed) if name == "species" else held or (name in ("diameter", "radius") and not sized)
            at = self._at(name, step, k, need)
            if at is not None:
                v = self._slots(name, at, n_slots, k, present, scalar=True, arena=arena)
                v = v if v.ndim else np.full(len(pos), v)
                if name == "species":
                    # as numbers only for per-type sizes and densities: the only use of col['type']
                    species = v
                    col["type"] = v.astype(float) if self.type_diameter or self.type_density else v
                    continue
                col[name] = v.astype(float, copy=False)
                scales[name] = self._scale(at[0].vid, "mass" if name == "mass" else "length")
        try:
            d, m = diameters_and_masses(col, len(pos), diameter=self.diameter,
                                        type_diameter=self._by_code(self.type_diameter),
                                        type_density=self._by_code(self.type_density))
        except ValueError as exc:
            raise InputError(f"{exc}; particles/{self.group} has: {' '.join(self._g)}", path=self.path,
                             frame=k) from None
        # sizes given by the user (--diameter, --type-diameter) are in the length unit of the positions,
        # as for text dumps (an MDAnalysis file holds nm or Angstrom)
        d = _si(d, scales["radius" if "radius" in col else "diameter"] if "radius" in col or "diameter" in col
                else self._scale(value, "length"))
        if m is not None:
            m = _si(m, scales["mass"] if "mass" in col else self.units.mass)
        edges, tilt, lower, periodic = self._box(step, k)
        edges, fixed = self._non_periodic(edges, tilt, periodic, pos, d, k)
        lower = self._lower(pos, edges, lower, periodic, k, d, fixed)
        box = np.column_stack([lower, lower + edges])
        attrs, bad_q = {"file_units": self._file_units()}, False
        if at_v is None:
            attrs[NO_VELOCITIES] = True
        flags = self._lammps_boundary(periodic)
        if flags is not None:  # as the LAMMPS readers give them (shrink-wrapped axes: see header_box)
            attrs["boundary"] = " ".join(flags)
        if np.any(tilt):
            pos, vel_si, _ = orthogonal_cell(pos, vel_si, box, tilt, periodic)
            attrs["tilt"] = tilt
        if quantum is not None:
            attrs["velocity_quantum"] = quantum
        # the printed resolution of the velocities: neqdiag's own metadata, not the particles' state; a frame without
        # it (empty, or converted from a binary dump beside text ones) has its precision not known (theta_floor NaN)
        at = self._at("neqdiag_velocity_quantum", step, k, False)
        if at is not None:
            q = self._slots("neqdiag_velocity_quantum", at, n_slots, k, present, (3,), arena=arena)
            # its unit attribute (neqdiag writes m s-1), else the unit style's, as for the velocities
            q = _si(q, self._scale(at[0].vid, "velocity"))
            # said once the snapshot has checked the particles (NaN positions say more of a frame than its quanta)
            bad_q = not _quanta_ok(q)
            attrs["velocity_quantum"] = q
            prec = self._printed_precision()
            if prec is not None:
                attrs["printed_precision"] = dict(prec)
        if self._in_box("neqdiag_tilt"):
            attrs["tilt"] = self._box_length(self._box_g, "neqdiag_tilt", "the tilt xy xz yz", step, k)
        if species is not None:
            attrs["types"] = _types(species, arena)
        at = self._at("neqdiag_angular_velocity", step, k, False)  # not in the criteria: sampled less often, left out
        omegas = None if at is None else self._slots("neqdiag_angular_velocity", at, n_slots, k, present,
                                                     (3,), arena=arena).astype(float, copy=False)
        ids = None if ids is None else _ids(ids, present)
        if ids is not None and len(ids) > 1 and not np.all(ids[1:] > ids[:-1]):  # sorted: unique, one pass
            if (dup := first_duplicate(ids)) is not None:
                raise InputError(f"particles/{self.group}/id: particle id {int(ids[dup[0]])} twice (entries "
                                 f"{dup[1]} and {dup[0]})", path=self.path, frame=k)
        try:
            snap = Snapshot(positions=pos, velocities=vel_si, diameters=d, box=box, periodic=periodic,
                            time=info.time, timestep=step, masses=m,
                            ids=ids,
                            omegas=omegas, units=self.units.name, source=f"{self.path}, frame {k}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path, frame=k) from None
        if bad_q:  # a NaN there gave theta_floor NaN in its cell
            raise self._bad_quantum_error(attrs["velocity_quantum"], present, k)
        return snap

    def _bad_quantum_error(self, q, present, k):
        with np.errstate(invalid="ignore"):
            row, col = np.argwhere(~((q >= 0) & (q < np.inf)))[0]  # NaN fails
        slot = int(np.arange(self._n_slots())[present][row])
        return InputError(f"particles/{self.group}/neqdiag_velocity_quantum: slot {slot} holds "
                          f"{q[row, col].item()!r} for v{'xyz'[col]}; expected the velocity's resolution, a finite "
                          "number >= 0 (it sets theta_floor)", path=self.path, frame=k)

    def _printed_precision(self):
        """The particle group's ``neqdiag_printed_precision`` as {column: format}, or None (read once per file).

        Only a label (``neqdiag info``, formats kept by ``convert``): one that is not text of the form
        ``vx=%.6g vy=%.6g vz=%.6g`` is left out with a warning.
        """
        if self._prec is False:
            prec = self._g.attrs.get("neqdiag_printed_precision")
            if isinstance(prec, bytes):
                prec = prec.decode(errors="replace")
            elif isinstance(prec, np.generic):  # said as 3, not np.int64(3)
                prec = prec.item()
            parts = prec.split() if isinstance(prec, str) else None
            if prec is not None and (not parts or not all(re.fullmatch(r"[^=]+=[^=]+", p) for p in parts)):
                warnings.warn(f"{self.path}: particles/{self.group} attribute neqdiag_printed_precision is "
                              f"{prec!r}; expected text such as 'vx=%.6g vy=%.6g vz=%.6g': not used",
                              stacklevel=5)
                parts = None
            self._prec = dict(p.split("=", 1) for p in parts) if parts else None
        return self._prec

    def _file_units(self):
        """The unit attributes found, e.g. 'position nm, velocity nm ps-1, time ps' (once per file)."""
        if self._units_text is None:
            out = []
            for name in ("position", "velocity", "diameter", "radius", "mass"):
                el = self._open_element(name)
                if el is not None:
                    unit = self._unit(el.vid)
                    unit = unit.decode(errors="replace") if isinstance(unit, bytes) else unit
                    out.append(f"{name} {unit if unit is not None else '(none: --units ' + self.units.name + ')'}")
            t = self._pos.time_id
            if t is not None and self._unit(t) is not None:
                out.append(f"time {self._unit(t)}")
            self._units_text = ", ".join(out)
        return self._units_text

    def _non_periodic(self, edges, tilt, periodic, pos, d, k):
        """(edges, {axis: lower corner}) with the axes that are not periodic settled.

        H5MD: "for those components where boundary is set to none, the corresponding values of edges
        serve as placeholders". There --box holds where given; a placeholder that is no length (0,
        NaN: nothing to take) becomes the particles' extent widened by a radius each side, with a
        warning; a positive length is taken as the box (LAMMPS and neqdiag write the true box there).
        """
        fixed, none = {}, [a for a in range(3) if not periodic[a]]
        if not none or np.any(tilt):
            return edges, fixed
        edges = np.array(edges, dtype=float)
        if self.user_box is not None:
            for a in none:
                fixed[a], edges[a] = self.user_box[a, 0], self.user_box[a, 1] - self.user_box[a, 0]
            return edges, fixed
        bad = [a for a in none if not (np.isfinite(edges[a]) and edges[a] > 0)]
        if not bad:
            return edges, fixed
        if not len(pos) or not np.all(np.isfinite(pos)):
            raise InputError(f"the box edges along the non-periodic {' '.join('xyz'[a] for a in bad)} are "
                             f"placeholders ({', '.join(f'{edges[a]:g}' for a in bad)}) and no particle sets the "
                             "extent: give the box (--box XLO XHI YLO YHI ZLO ZHI)", path=self.path, frame=k)
        r = 0.5 * float(np.max(d, initial=0.0)) if d is not None else 0.0
        for a in bad:
            lo, hi = float(pos[:, a].min()), float(pos[:, a].max())
            fixed[a], edges[a] = lo - r, hi - lo + 2 * r
        if not self._placeholder_told:
            self._placeholder_told = True
            warnings.warn(f"{self.path}, frame {k}: the box edges along the non-periodic "
                          f"{' '.join('xyz'[a] for a in bad)} are placeholders (boundary 'none'): taking the "
                          "particles' extent in each frame, widened by a radius (give --box to set the box)",
                          stacklevel=4)
        return edges, fixed

    def _lower(self, pos, edges, lower, periodic, k, d=None, fixed=None):
        """Lower box corner: stored, else 0 if the particles fit [0, L], else -L/2 if they fit [-L/2, L/2],
        else the particles' minimum (with a warning).

        On a periodic axis centres may lie outside the box by up to a diameter (drift between
        neighbour-list rebuilds) or by many box lengths (unwrapped coordinates): the binning wraps them,
        so the origin stays 0 (or -L/2) there, and for coordinates spread over more than a box length
        it is 0, with a warning (taking their minimum shifted the grid: one particle at -1e-4 m in a
        0.04 m box moved every cell boundary).
        """
        fixed = fixed or {}
        if lower is not None:
            lower = np.array(lower, dtype=float)
            for a, v in fixed.items():
                lower[a] = v
            return lower
        lo = np.zeros(3)
        for a, v in fixed.items():
            lo[a] = v
        if not len(pos):  # no particle to place the box by: the H5MD default origin
            return lo
        tol = 1e-6 * edges
        drift = float(np.max(d, initial=0.0)) if d is not None else 0.0
        # column by column: a reduction over a strided column is several times faster than over axis 0
        pmin = np.array([pos[:, a].min() for a in range(3)])
        pmax = np.array([pos[:, a].max() for a in range(3)])
        if not (np.all(np.isfinite(pmin)) and np.all(np.isfinite(pmax))):
            return lo  # NaN or inf positions: the snapshot's check refuses them, with no guess said first
        for a in range(3):
            if a in fixed:
                continue
            slack = tol[a] + (drift if periodic[a] else 0.0)
            if pmin[a] >= -slack and pmax[a] <= edges[a] + slack:
                continue
            if pmin[a] >= -edges[a] / 2 - slack and pmax[a] <= edges[a] / 2 + slack:
                lo[a] = -edges[a] / 2
                continue
            axis = "xyz"[a]
            if periodic[a] and pmax[a] - pmin[a] > edges[a] + 2 * slack:
                warnings.warn(f"{self.path}, frame {k}: the file gives no box origin and along the periodic {axis} "
                              f"the particles span {(pmax[a] - pmin[a]) / edges[a]:.3g} box lengths (unwrapped "
                              "coordinates?): taking the box from 0 and wrapping them into it", stacklevel=4)
                continue
            lo[a] = pmin[a]
            warnings.warn(f"{self.path}, frame {k}: the file gives no box origin and the particles do not "
                          f"fit [0, L] along {axis}; taking the box from their minimum", stacklevel=4)
        return lo


def _quanta_ok(q):
    """Whether every velocity quantum is a finite number >= 0 (NaN, inf or a negative one are not).

    Float64 values in one pass over their bits: as unsigned integers the non-negative finite
    doubles are exactly those below the bits of +inf (a sign bit makes them larger, and NaN's
    exponent too); only -0.0, which is fine, fails that and is looked at again.
    """
    if not q.size:
        return True
    if q.dtype == np.float64 and q.flags.c_contiguous and q.view(np.uint64).max() < _INF_BITS:
        return True
    with np.errstate(invalid="ignore"):
        return bool(q.min() >= 0 and q.max() < np.inf)  # NaN fails both


_INF_BITS = np.uint64(0x7FF0000000000000)


def _box_vector(v, where, what, path, k):
    """A box sample that must be 3 numbers (lower corner, tilt), checked."""
    v = np.asarray(v)
    if v.dtype.kind not in "biuf" or v.shape != (3,):
        raise InputError(f"{where} is {v.dtype} of shape {v.shape} in this frame; expected 3 numbers ({what})",
                         path=path, frame=k)
    return v


_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _from_hdf5(exc):
    """Whether ``exc`` comes from reading the file: an OSError, or an error h5py (HDF5) raised below
    this package's code (its first frame after the package's last one is h5py's)."""
    if isinstance(exc, OSError):
        return True
    files, tb = [], exc.__traceback__
    while tb is not None:
        files.append(tb.tb_frame.f_code.co_filename)
        tb = tb.tb_next
    ours = [i for i, f in enumerate(files) if f.startswith(_PACKAGE + os.sep)]
    below = files[ours[-1] + 1:] if ours else files
    return bool(below) and "h5py" in below[0].replace("\\", "/").split("/")


def _hdf5_object(exc):
    """What h5py was reading when it raised ``exc`` ('/particles/all', "attribute 'unit' of ..."), or None.

    Where this module makes h5py's HDF5 calls itself, a local ``_reading`` of the calling frame says what
    h5py's object would have named: ("member", group id, name) as ``group[name]``, ("object", id) as the
    object's own methods.
    """
    import h5py

    frames, tb = [], exc.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    for fr in reversed(frames):  # the innermost object first
        obj, name = fr.f_locals.get("self"), fr.f_locals.get("name")
        name = name.decode(errors="replace") if isinstance(name, bytes) else name
        reading = fr.f_locals.get("_reading")
        try:
            if reading is not None:
                owner = _h5_name(reading[1])
                if reading[0] == "object":
                    return owner
                return reading[2] if reading[2].startswith("/") else f"{owner.rstrip('/')}/{reading[2]}"
            if isinstance(obj, h5py.AttributeManager):
                owner = h5py.h5i.get_name(obj._id)
                owner = owner.decode(errors="replace") if owner else "an object"
                return f"attribute {name!r} of {owner}" if isinstance(name, str) else f"the attributes of {owner}"
            if isinstance(obj, h5py.Group) and isinstance(name, str):
                return name if name.startswith("/") else f"{obj.name.rstrip('/')}/{name}"
            if isinstance(obj, h5py.HLObject):
                return obj.name
            if isinstance(obj, _Element):
                return obj.value.name
        except Exception:  # the damaged file cannot even name it: look further out
            continue
    return None


def _locked(exc):
    """Whether HDF5 refused to open the file because another process holds its lock (a writer has it open:
    HDF5 locks a file while it is open for writing, and refuses readers meanwhile)."""
    if not isinstance(exc, OSError):
        return False
    msg = str(exc).lower()
    # h5py gives the errno of HDF5's flock() (EWOULDBLOCK), and HDF5's text says which call failed
    return "unable to lock file" in msg or (exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK) and "lock" in msg)


def _one_line(exc):
    """An exception's message on one line (a KeyError's without its quotes)."""
    msg = exc.args[0] if len(exc.args) == 1 and isinstance(exc.args[0], str) else str(exc)
    return " ".join(msg.split())


def _dims_text(dims):
    return " ".join(f"{s}^{p}" if p != 1 else s for s, p in zip(("length", "mass", "time"), dims) if p)


def _si(x, scale):
    """``x`` as float64 times an SI factor; ``x`` is a fresh array, so it is scaled in place."""
    x = x.astype(np.float64, copy=False)
    if scale != 1.0:  # x * 1.0 is x, bit for bit
        x *= scale
    return x


def _ids(ids, present):
    """Particle ids of the present slots as int64."""
    ids = np.asarray(ids)
    out = ids.take(present) if isinstance(present, np.ndarray) and present.dtype.kind == "i" else ids[present]
    return out.astype(np.int64, copy=False)  # read afresh for each frame: nothing else holds them


def _types(species, arena=None):
    """Species numbers as int64, as if through float64 (what the per-type lookups use)."""
    if species.dtype.kind in "biu" and species.dtype.itemsize <= 4:
        # float64 holds every such integer exactly: the same numbers
        if arena is None:
            return species.astype(np.int64)
        out = arena.take("types", np.dtype(np.int64), species.shape)
        np.copyto(out, species)
        return out
    return species.astype(float).astype(np.int64)


def _check_lengths(el, where, path, per="sample"):
    """Refuse a time-dependent element whose ``step`` or ``time`` has other than one entry per sample of its
    ``value`` (H5MD: entry i of each is sample i's): a value longer than its steps lost its last samples
    silently, steps longer than it named samples that are not there, a time list of another length gave
    samples another's time (checked where opened: position's; another element's time is never read). From the
    shapes read at open (no read), once per element and file."""
    n = el.shape[0] if el.shape else 0
    steps = el.steps
    if np.ndim(steps) != 1 or len(steps) != n:
        raise InputError(f"{where}/step has shape {np.shape(steps)}; expected ({n},), one step per {per} of value",
                         path=path)
    time = el.time_id
    if time is not None and time.shape not in ((n,), ()):
        raise InputError(f"{where}/time has shape {time.shape}; expected ({n},), or a scalar (a fixed interval)",
                         path=path)


def _no_sample_error(where, steps, step, path, k):
    """The element ``where`` has no sample at ``step`` (frame ``k``); ``steps``: those it has."""
    steps = np.asarray(steps)
    n = len(steps)
    held = ("it holds no sample" if not n else f"its one sample is at step {steps[0]}" if n == 1
            else f"its {n} samples are at steps {steps.min()} to {steps.max()}")
    return InputError(f"{where} has no value at step {step} ({held}): every frame of position needs one",
                      path=path, frame=k)


def _rows_needed(present, n_slots):
    """Slots 0 .. n - 1 hold every present particle (``present`` as :meth:`H5mdReader._present` gives it)."""
    if isinstance(present, slice):
        return n_slots if present.stop is None else present.stop
    present = np.asarray(present)
    if present.dtype == bool:
        at = np.flatnonzero(present)
        return int(at[-1]) + 1 if at.size else 0
    return int(present.max()) + 1 if present.size else 0


def _unwritten_error(where, j, path, k):
    return InputError(f"{where}/value: sample {j} lies (in part) in a chunk that was never written, and the "
                      "dataset defines no fill value of its own (HDF5 would give its default 0, or whatever its "
                      "buffer held): its values are unknown (a writer stopped before this frame's data?)",
                      path=path, frame=k)


def _check_numeric(dataset, where, path):
    if dataset.dtype.kind not in "biuf":
        raise InputError(f"{where} holds {dataset.dtype} values; expected numbers", path=path)


def _chunk_rows(n):
    """Particles per chunk of a per-particle dataset whose first frame holds ``n``.

    A chunk holds slots of one frame only, so that a frame reads as a few whole chunks
    straight into its array (HDF5 costs about 2.5 us per chunk read here). The count may
    grow (insertion starts from 0 particles) and chunks are allocated whole: an eighth of
    the first frame per chunk keeps the space left empty in a frame's last chunk to about
    1/8 of the frame; at least 4096 slots (a count grown from a few particles to 10^5 still
    reads in tens of chunks; a frame of 100 particles takes 4096 slots), at most 65536
    (1.5 MB for 3 float64).
    """
    return int(min(max(-(-n // 8), 4096), 65536))


def _td(group, name, shape_tail, dtype, unit=None, fill=np.nan, n=0):
    g = group.create_group(name)
    per_particle = len(shape_tail) >= 1 and shape_tail[0] == 0
    chunks = (1, _chunk_rows(n), *shape_tail[1:]) if per_particle else (256, *shape_tail)
    maxshape = (None, None, *shape_tail[1:]) if per_particle else (None, *shape_tail)
    v = g.create_dataset("value", shape=(0, *shape_tail), maxshape=maxshape, dtype=dtype, chunks=chunks,
                         fillvalue=fill)
    if unit:
        v.attrs["unit"] = unit
    g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
    t = g.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
    t.attrs["unit"] = "s"
    return g


def _append(g, value, step, time):
    """Append one sample to a time-dependent element (its own step/time: H5MD allows any sampling)."""
    v = g["value"]
    k = v.shape[0]
    n = value.shape[0] if value.ndim else 0
    if value.ndim and n > v.shape[1]:
        v.resize(n, axis=1)
    v.resize(k + 1, axis=0)
    if value.ndim:
        v[k, :n] = value
    else:
        v[k] = value
    for name, x in (("step", step), ("time", time)):
        g[name].resize(k + 1, axis=0)
        g[name][k] = x


# element name -> (parent, H5MD name, per-particle shape tail, dtype, unit, fill)
_ELEMENTS = {
    "edges": ("box", "edges", (3,), np.float64, "m", np.nan),
    "lower": ("box", "neqdiag_lower", (3,), np.float64, "m", np.nan),
    "tilt": ("box", "neqdiag_tilt", (3,), np.float64, "m", np.nan),
    "position": ("g", "position", (0, 3), np.float64, "m", np.nan),
    "velocity": ("g", "velocity", (0, 3), np.float64, "m s-1", np.nan),
    "diameter": ("g", "diameter", (0,), np.float64, "m", np.nan),
    "id": ("g", "id", (0,), np.int64, None, -1),
    "mass": ("g", "mass", (0,), np.float64, "kg", np.nan),
    "species": ("g", "species", (0,), np.int32, None, -1),
    "omega": ("g", "neqdiag_angular_velocity", (0, 3), np.float64, "s-1", np.nan),
    "quantum": ("g", "neqdiag_velocity_quantum", (0, 3), np.float64, "m s-1", np.nan),
}


_EVERY_FRAME = {"mass": "masses", "species": "species", "omega": "angular velocities"}  # values of write_h5md


def _check_kept(values, s, held):
    """Refuse a frame with particles that has masses, species or angular velocities where the frames with
    particles before it had none, or the reverse (inputs of different columns converted into one file): the
    reader refuses a frame without the masses the file has (and without its species, with per-type sizes or
    densities), and leaves the angular velocities out of such a frame; one file holds one kind of input
    (``held``: which the first frame with particles had)."""
    if not s.n_particles:
        return
    for name, what in _EVERY_FRAME.items():
        have = values[name] is not None
        if held.setdefault(name, have) != have:
            raise NeqdiagError(f"{s.source}: {'has' if have else 'has no'} {what}, the frames before it "
                               f"{'none' if have else 'had'}: an H5MD file holds each per-particle element at every "
                               "frame; convert inputs of different columns into separate files")


def write_h5md(path, snapshots, *, group="all", author="neqdiag user", overwrite=True):
    """Write snapshots to an H5MD 1.1 file, SI units, streaming (one frame in memory).

    Positions, velocities, diameters, box (edges, boundary and the lower
    corner), ids, species, masses and angular velocities are stored, so that
    reading the file back gives the same snapshots. The LAMMPS boundary flags
    a snapshot was read with (``attrs['boundary']``, e.g. ``pp pp fm``) go to
    the box group's ``neqdiag_boundary`` (H5MD's own ``boundary`` says only
    "periodic" or "none"): a shrink-wrapped axis stays one, and the file is
    analysed on the same grid as the dump (one per group: the first frame's,
    as the analysis of the dump takes them). Written atomically.

    Returns the number of frames written.
    """
    import h5py

    from .._atomic import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp, h5py.File(tmp, "w") as f:
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1], dtype=np.int32)
        h.create_group("author").attrs["name"] = author
        c = h.create_group("creator")
        c.attrs["name"], c.attrs["version"] = "neqdiag", __version__
        g = f.create_group("particles").create_group(group)
        box = g.create_group("box")
        box.attrs["dimension"] = np.int32(3)
        made, k, names, lammps, said, held = {}, -1, {}, None, False, {}
        for k, s in enumerate(snapshots):
            flags = parse_boundary(s.attrs.get("boundary"), s.periodic)
            if k == 0:
                box.attrs["boundary"] = np.array(["periodic" if p else "none" for p in s.periodic], dtype="S8")
                lammps = flags
                if flags is not None:
                    box.attrs["neqdiag_boundary"] = np.array(flags, dtype="S2")
            elif tuple(s.periodic) != tuple(b == b"periodic" for b in box.attrs["boundary"]):
                raise NeqdiagError(f"{s.source}: boundary changes between frames; H5MD stores one per group")
            elif flags != lammps and not said:
                said = True
                warnings.warn(f"{s.source}: boundary flags {' '.join(flags or ('none',))} differ from the first "
                              f"frame's {' '.join(lammps or ('none',))}: H5MD stores one set per group, "
                              "box/neqdiag_boundary keeps the first frame's", stacklevel=2)
            if "printed_precision" in s.attrs:
                g.attrs["neqdiag_printed_precision"] = " ".join(
                    f"{c}={f}" for c, f in s.attrs["printed_precision"].items())
            step, t = (s.timestep if s.timestep >= 0 else k), s.time
            ids = s.ids if s.ids is not None else np.arange(1, s.n_particles + 1)
            values = {"edges": s.box[:, 1] - s.box[:, 0], "lower": s.box[:, 0], "position": s.positions,
                      "velocity": None if s.attrs.get(NO_VELOCITIES) else s.velocities, "diameter": s.diameters, "id": ids, "mass": s.masses,
                      "species": global_species(s, names), "omega": s.omegas,
                      "quantum": s.attrs.get("velocity_quantum"), "tilt": s.attrs.get("tilt")}
            _check_kept(values, s, held)
            if values["tilt"] is None and "tilt" in made:
                values["tilt"] = np.zeros(3)  # an orthogonal frame of a sheared run: 0, not the last frame's tilt
            for name, v in values.items():
                if v is None:
                    continue  # not sampled at this step
                if name not in made:
                    parent, h5name, tail, dtype, unit, fill = _ELEMENTS[name]
                    v = np.asarray(v)
                    made[name] = _td(box if parent == "box" else g, h5name, tail, dtype, unit, fill,
                                     v.shape[0] if v.ndim else 0)
                    if name == "tilt":  # the frames before the first tilted one were orthogonal: tilt 0 at
                        # their steps (a shear started from rest: the reader took step 0's tilt as the first sample's)
                        edges = made["edges"]  # sampled every frame, this one's included
                        for st, tt in zip(edges["step"][:-1], edges["time"][:-1]):
                            _append(made[name], np.zeros(3), st, tt)
                _append(made[name], np.asarray(v), step, t)
        if not made:
            raise NeqdiagError("no frame to write")
        if names and "species" in made:  # code i is names[i - 1]: the species' names survive (XYZ 'Fe', 'Si')
            made["species"].attrs["neqdiag_species_names"] = np.array(
                sorted(names, key=names.get), dtype=h5py.string_dtype())
        return k + 1
