"""Inputs whose files are not one frame sequence each: pieces of one dump, repeated timesteps.

**Pieces of one dump.** LAMMPS (and LIGGGHTS) write one file per MPI rank
with ``dump ... file.%.dump`` (and fewer, each for a group of ranks, with
``dump_modify nfile`` / ``fileper``): every file holds every frame, each with
only the atoms its rank(s) own. Such files share their timesteps and their
box and hold disjoint particle ids; replicate runs, which are pooled frame by
frame, share the timesteps and the box too, but repeat the ids.
:func:`find_pieces` tells them apart from the files' first headers and the
ids of their first frames (a sample of the first atom lines of a text dump,
enough that replicates share some of them: :func:`_sample_size`), without
parsing any frame twice, and :class:`SeriesReader` reads each set of pieces as
one dump: frame k is the atoms of frame k of every piece, in the pieces'
name order (the order in which LAMMPS gathers them into one file).

A :class:`SeriesReader` has the protocol of the indexed readers (``index()``,
``read(entries)``, ``time_of``, ``first_timestep``), and its ``path`` is a
:class:`SeriesPath`: a string naming the pieces (``run/dump.{0,1,2}.lammps``)
that carries their paths, so that everything that hands readers around by
path (the parallel runner's tasks, which are pickled to worker processes and
opened there with :func:`neqdiag.io.get_reader`) opens the same merged series.

**Repeated timesteps.** A run continued from a restart with ``dump_modify
append yes`` dumps the restart step a second time (in the same file, or in
the next file of a series). :class:`Repeats` collects the timesteps of the
frames of an input and says once which ones occur more than once; frames of
files that begin at the same timestep (replicate runs, or one run given twice under
two names: a copy, a rerun beside the first) share timesteps, which is said once
too, as a note that they are pooled.
"""

import math
import os
import re
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import Snapshot

__all__ = ["SeriesPath", "SeriesInfo", "SeriesReader", "find_pieces", "merge_pieces", "merge_snapshots", "Repeats"]


class SeriesPath(str):
    """The name of a set of pieces of one dump (``run/dump.{0,1,2}.lammps``), carrying their paths.

    A ``str`` so that it goes wherever a path goes (messages, tasks, pickles);
    :func:`neqdiag.io.get_reader` and :func:`neqdiag.io.open_dump` open it
    as a :class:`SeriesReader`. ``formats``: each piece's reader format.
    """

    def __new__(cls, pieces, formats):
        self = super().__new__(cls, _display(pieces))
        self.pieces, self.formats = tuple(str(p) for p in pieces), tuple(formats)
        return self

    def __reduce__(self):
        return (SeriesPath, (self.pieces, self.formats))


def _display(paths):
    """``dir/dump.{0,1,2}.lammps``: the common start and end of the paths around what differs."""
    paths = [str(p) for p in paths]
    pre = os.path.commonprefix(paths)
    pre = pre.rstrip("0123456789")  # not into a number: dump.1{0,1}.x for dump.10.x and dump.11.x
    rest = [p[len(pre):] for p in paths]
    suf = os.path.commonprefix([r[::-1] for r in rest])[::-1]
    suf = suf[len(suf) - len(suf.lstrip("0123456789")):] if suf else ""
    mids = [r[:len(r) - len(suf)] for r in rest]
    inner = ",".join(mids) if len(mids) <= 4 else f"{mids[0]},...,{mids[-1]}"
    return f"{pre}{{{inner}}}{suf}" + ("" if len(mids) <= 4 else f" ({len(mids)} files)")


@dataclass
class SeriesInfo:
    """One merged frame: the index entries of the pieces' frames (``parts``), one per piece."""

    path: str
    index: int
    offset: int
    line: int
    timestep: int
    natoms: int
    time: float = float("nan")
    parts: tuple = field(default=(), repr=False)
    header: dict = field(default_factory=dict, repr=False)  # the first piece's (a text dump's header items)


class SeriesReader:
    """The pieces of one dump (:class:`SeriesPath`) read as one dump: each frame merged from its pieces.

    Parameters
    ----------
    path : SeriesPath
    **options
        Reader options, handed to each piece's reader (those that apply to it).
    """

    format = "pieces"
    extensions = ()
    options = None  # every option goes on to the pieces' readers, which take what applies to them

    def __init__(self, path, strict=True, **options):
        from . import open_dump

        if not isinstance(path, SeriesPath):
            raise NeqdiagError(f"{path}: not a set of pieces of one dump")
        self.path = path
        self.pieces = [open_dump(p, format=f, strict=strict, **options) for p, f in zip(path.pieces, path.formats)]
        self._index = None

    @classmethod
    def of(cls, readers):
        """The series of readers already open (the pieces, in their order)."""
        self = cls.__new__(cls)
        self.path = SeriesPath([r.path for r in readers], [r.format for r in readers])
        self.pieces = list(readers)
        self._index = None
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        for p in self.pieces:
            _close(p)

    @property
    def units(self):
        """The pieces' unit style option (that of the first: they are read with the same options)."""
        return getattr(self.pieces[0], "units", None)

    @property
    def lj_scales(self):
        return getattr(self.pieces[0], "lj_scales", None)

    def first_timestep(self):
        return self.pieces[0].first_timestep()

    def time_of(self, info):
        """Time of a merged frame [s] (that of its first piece: the pieces' headers are one header)."""
        return self.pieces[0].time_of(info.parts[0])

    def header_box(self, info):
        """A merged frame's box from its first piece's index entry (the pieces of a frame share one box; see
        :meth:`LammpsDumpReader.header_box`), None where that piece's reader cannot tell it without the particles."""
        first = self.pieces[0]
        return first.header_box(info.parts[0]) if hasattr(first, "header_box") else None

    def index(self):
        """Merged frame index from the pieces' indexes (headers only); frame k has timestep k of every piece.

        Pieces that end at different frames (a job killed while the ranks
        were writing) give the frames all of them hold, with a warning; pieces
        whose timesteps differ are refused.
        """
        if self._index is None:
            idx = [p.index() for p in self.pieces]
            n = min(len(i) for i in idx)
            out = []
            for k in range(n):
                parts = tuple(i[k] for i in idx)
                self._check_steps([f.timestep for f in parts], k)
                counts = [f.natoms for f in parts]
                natoms = sum(counts) if min(counts) >= 0 else -1
                out.append(SeriesInfo(self.path, k, -1, -1, parts[0].timestep, natoms, parts[0].time, parts,
                                      getattr(parts[0], "header", None) or {}))
            if max(len(i) for i in idx) > n:
                self._warn_uneven([len(i) > n for i in idx], n)
            self._index = out
        return self._index

    def __iter__(self):
        return self.read()

    def read(self, frames=None):
        """Yield merged snapshots: every frame (the pieces streamed side by side), or the index entries
        ``frames``.

        The pieces' files are open side by side; more than ``_OPEN_AT_ONCE``
        of them (the open-file limit is often 1024) are read through the
        frame index instead, each piece's file opened for each frame.
        """
        if len(self.pieces) > _OPEN_AT_ONCE:
            yield from self._read_one_by_one(self.index() if frames is None else frames)
            return
        if frames is None:
            its = [iter(p) for p in self.pieces]
            entries = None
        else:
            frames = list(frames)
            its = [iter(p.read([f.parts[j] for f in frames])) for j, p in enumerate(self.pieces)]
            entries = iter(frames)
        try:
            k = -1
            while True:
                k += 1
                info = None if entries is None else next(entries, None)
                if entries is not None and info is None:
                    return
                parts = [next(it, None) for it in its]
                got = [s is not None for s in parts]
                if not any(got):
                    return
                if not all(got):  # some pieces end here: a killed job, or a piece cut short
                    if frames is None:
                        self._warn_uneven(got, k)
                    return
                held = [self._merged(parts, k if info is None else info.index)]
                del parts
                yield held.pop()  # handed over, not kept while the caller works on it
        finally:
            for it in its:
                _close(it)

    def _read_one_by_one(self, frames):
        for info in frames:
            parts = []
            for p, part in zip(self.pieces, info.parts):
                it = iter(p.read([part]))
                try:
                    parts.append(next(it, None))
                finally:
                    _close(it)
            if any(s is None for s in parts):
                return
            held = [self._merged(parts, info.index)]
            del parts
            yield held.pop()

    def _merged(self, parts, k):
        self._check_steps([s.timestep for s in parts], k)
        return merge_snapshots(parts, f"{self.path}, frame {k}", self.path.pieces)

    def _check_steps(self, steps, k):
        if len(set(steps)) > 1:
            shown = ", ".join(f"{s} in {p}" for s, p in list(zip(steps, self.path.pieces))[:4])
            raise InputError(f"frame {k} has other timesteps in its pieces ({shown}), which began at one "
                             "timestep with one box and no particle id in common: the files are not pieces of "
                             "one dump (each rank's file holds every frame); analyse them one at a time",
                             path=self.path)

    def _warn_uneven(self, more, n):
        ended = [p for p, m in zip(self.path.pieces, more) if not m]
        warnings.warn(f"{self.path}: {', '.join(ended[:3])}{' ...' if len(ended) > 3 else ''} end(s) after "
                      f"frame {n - 1}, the other pieces go on; analysing the {n} frame(s) every piece holds",
                      stacklevel=4)


_OPEN_AT_ONCE = 256  # pieces read side by side, each file open; more are opened one at a time per frame


def _close(it):
    close = getattr(it, "close", None)
    if close is not None:
        close()


# attrs that hold one row per particle (concatenated), or a count (summed); others: the first piece's
_PER_PARTICLE = ("velocity_quantum", "types")
_SUMMED = ("remapped_particles",)


def merge_snapshots(parts, source, names):
    """One Snapshot of the particles of ``parts`` (the pieces of one frame, named ``names``), in order.

    The pieces must agree on timestep, time, box and periodicity, and hold
    no particle id twice.
    """
    a = parts[0]
    for p, name in zip(parts[1:], names[1:]):
        same_time = p.time == a.time or (math.isnan(p.time) and math.isnan(a.time))
        if p.timestep != a.timestep or not same_time or p.periodic != a.periodic \
                or not np.array_equal(p.box, a.box):
            what = "box" if p.timestep == a.timestep and same_time else "timestep or time"
            raise InputError(f"its frame at timestep {p.timestep} differs in {what} from that of {names[0]} "
                             f"(timestep {a.timestep}): the files are not pieces of one dump", path=name)
    sizes = [p.n_particles for p in parts]

    def joined(name):
        """The pieces' arrays end to end; None if a piece with particles lacks it (or all do)."""
        arrays = [getattr(p, name) for p in parts]
        if any(x is None and n for x, n in zip(arrays, sizes)) or all(x is None for x in arrays):
            return None
        like = next(x for x in arrays if x is not None)
        return np.concatenate([x if x is not None else np.zeros((0, *like.shape[1:]), like.dtype) for x in arrays])

    ids = joined("ids")
    if ids is not None and len(ids):
        _check_disjoint(ids.astype(np.int64, copy=False), sizes, names, a.timestep)
    attrs = {}
    for p in parts:
        for key, value in p.attrs.items():
            if key not in attrs and key not in _PER_PARTICLE and key not in _SUMMED:
                attrs[key] = value
    for key in _SUMMED:
        vals = [p.attrs[key] for p in parts if key in p.attrs]
        if vals:
            attrs[key] = sum(vals)
    for key in _PER_PARTICLE:
        vals = [p.attrs.get(key) for p in parts]
        if all(v is not None or not n for v, n in zip(vals, sizes)) and any(v is not None for v in vals):
            like = next(v for v in vals if v is not None)
            attrs[key] = np.concatenate([v if v is not None else np.zeros((0, *like.shape[1:]), like.dtype)
                                         for v in vals])
    return Snapshot(positions=np.concatenate([p.positions for p in parts]),
                    velocities=np.concatenate([p.velocities for p in parts]),
                    diameters=np.concatenate([p.diameters for p in parts]), box=a.box, periodic=a.periodic,
                    time=a.time, timestep=a.timestep, masses=joined("masses"), ids=ids,
                    omegas=joined("omegas"), units=a.units, source=source, attrs=attrs)


def _check_disjoint(ids, sizes, names, timestep):
    """Refuse a merged frame that holds a particle id twice (its pieces were no pieces of one dump)."""
    lo = int(ids.min())
    span = int(ids.max()) - lo + 1
    if span <= 8 * len(ids):  # compact ids: one O(N) count
        if np.bincount(ids - lo).max() <= 1:
            return
    order = np.argsort(ids, kind="stable")
    dup = np.flatnonzero(ids[order][1:] == ids[order][:-1])
    if not len(dup):
        return
    i, j = int(order[dup[0]]), int(order[dup[0] + 1])
    bounds = np.cumsum(sizes)
    first, second = (names[int(np.searchsorted(bounds, x, side="right"))] for x in (i, j))
    raise InputError(f"particle id {int(ids[i])} is in {first} and in {second} at timestep {timestep}, though "
                     "their first frames share no id: they are not pieces of one dump (analyse them one at a "
                     "time), or one of them is corrupt")


# --- telling pieces of one dump from replicate runs -----------------------------------------------------


def _sample_size(n):
    """Ids sampled from a frame of ``n`` atoms: replicate runs (the same n ids in any order) then share
    about k^2 / n = 25 of them (none with probability e^-25); pieces never share one."""
    return n if n <= 256 else min(n, max(256, math.ceil(5 * math.sqrt(n))))


@dataclass
class _Probe:
    kind: str  # what the box is compared as: the text header's numbers, or a Snapshot's SI box
    timestep: int
    natoms: int
    box: tuple
    ids: frozenset = None  # None: the file has no ids


def _probe(reader, info=None):
    """What a frame (the first, or index entry ``info``) says of its file: header box, count, id sample."""
    from .lammps import LammpsDumpReader

    if isinstance(reader, LammpsDumpReader):
        got = _text_probe(reader, 0 if info is None else info.offset)
        if got is not None:
            return got
    s = _snapshot_of(reader, info)
    if s is None:
        return None
    tilt = s.attrs.get("tilt")
    box = (tuple(map(tuple, s.box.tolist())), tuple(s.periodic), None if tilt is None else tuple(tilt))
    ids = None if s.ids is None else frozenset(np.asarray(s.ids).tolist())
    return _Probe(type(reader).__name__, s.timestep, s.n_particles, box, ids)


def _snapshot_of(reader, info=None):
    """The first frame of ``reader`` (or that of index entry ``info``), read quietly: its warnings come
    again when the frame is analysed."""
    from ._parse import quiet

    with quiet():
        it = iter(reader) if info is None else iter(reader.read([info]))
        try:
            return next(it, None)
        finally:
            _close(it)


def _text_probe(reader, offset):
    """:class:`_Probe` of the text-dump frame at byte ``offset``: its header and the ids on its first
    :func:`_sample_size` atom lines, nothing else parsed; None where anything is unusual (the reader
    then reads the frame, and reports what is wrong)."""
    from ._stream import ByteStream
    from .columns import apply_mapping

    try:
        with ByteStream(reader.path) as s:
            s.seek(offset)
            h = {}
            while True:
                ln = s.readline()
                if not ln:
                    return None
                t = ln.strip()
                if not t:
                    continue
                if not t.startswith(b"ITEM:"):
                    return None
                item = t[5:].strip()
                if item.startswith(b"ATOMS"):
                    cols = [c.decode("ascii") for c in item.split()[1:]]
                    break
                if item.startswith(b"BOX BOUNDS"):
                    rows = tuple(tuple(float(x) for x in s.readline().split()) for _ in range(3))
                    h["box"] = (rows, tuple(item.split()[2:]))
                    continue
                value = s.readline().strip()
                if value.startswith(b"ITEM:"):
                    return None
                if item == b"TIMESTEP":
                    h["timestep"] = int(value.split()[0])
                elif item == b"NUMBER OF ATOMS":
                    h["natoms"] = int(value.split()[0])
            if not {"timestep", "natoms", "box"} <= set(h):
                return None
            cols = apply_mapping(cols, reader.columns)
            n = h["natoms"]
            if "id" not in cols:
                return _Probe("text", h["timestep"], n, h["box"], None)
            j = len(cols) - 1 - cols[::-1].index("id")  # a repeated name: its last column, as the reader
            k = _sample_size(n)
            raw, found = s.read_lines(k)
            lines = raw.split(b"\n")[:k]
            if found < k or len(lines) < k:
                return None
            ids = frozenset(int(ln.split()[j]) for ln in lines)
            return _Probe("text", h["timestep"], n, h["box"], ids)
    except (OSError, EOFError, ValueError, IndexError, NeqdiagError):
        return None


class _Prober:
    """Probes of the readers' frames, each made once."""

    def __init__(self):
        self._cache = {}

    def get(self, reader, frame=0):
        key = (id(reader), frame)
        if key not in self._cache:
            info = None if frame == 0 else reader.index()[frame]
            self._cache[key] = (reader, _probe(reader, info))
        return self._cache[key][1]

    def extent(self, reader):
        """(lowest, highest) centre per axis and the largest diameter of ``reader``'s first frame (read
        whole, once: only files without ids need it), or None."""
        key = (id(reader), "extent")
        if key not in self._cache:
            got = None
            try:
                snap = _snapshot_of(reader)
            except NeqdiagError:  # the frame's error comes when it is analysed
                snap = None
            if snap is not None and snap.n_particles:
                got = snap.positions.min(axis=0), snap.positions.max(axis=0), float(snap.diameters.max())
            self._cache[key] = (reader, got)
        return self._cache[key][1]

    def apart(self, a, b):
        """Whether the first frames of ``a`` and ``b`` lie in separate slabs of the box along some axis,
        as the pieces of an MPI run do (each rank its own subdomain; a centre drifts out of it by less
        than a diameter between neighbour-list rebuilds); replicate runs fill the same box. None when
        a frame cannot be read."""
        ea, eb = self.extent(a), self.extent(b)
        if ea is None or eb is None:
            return None
        overlap = np.minimum(ea[1], eb[1]) - np.maximum(ea[0], eb[0])
        return bool(np.any(overlap < max(ea[2], eb[2])))

    def compatible(self, a, b):
        """Whether readers ``a`` and ``b`` may be pieces of one dump: True, False, or None (no ids, and
        their particles not in separate slabs)."""
        pa, pb = self.get(a), self.get(b)
        if pa is None or pb is None or pa.kind != pb.kind or pa.box != pb.box or pa.timestep != pb.timestep:
            return False
        if pa.natoms and pb.natoms:
            if pa.ids is None or pb.ids is None:
                return True if self.apart(a, b) else None
            return pa.ids.isdisjoint(pb.ids)
        # a piece without atoms in its first frame (a rank whose region is empty, or a run before
        # insertion): compare the first frame at which both hold atoms (frame index: headers only)
        ia, ib = a.index(), b.index()
        for k, (fa, fb) in enumerate(zip(ia, ib)):
            if fa.timestep != fb.timestep:
                return False
            if fa.natoms and fb.natoms:
                qa, qb = self.get(a, k), self.get(b, k)
                if qa is None or qb is None:
                    return False
                if qa.ids is None or qb.ids is None:
                    return None
                return qa.ids.isdisjoint(qb.ids)
        return True  # never both with atoms: nothing to tell them apart, nothing lost by merging


def _natural(path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def find_pieces(readers, steps):
    """Sets of readers that are pieces of one dump: lists of positions in ``readers``, in name order.

    ``steps``: each reader's first timestep. Candidates begin at the same
    (known) timestep, in one format; among them, those whose first frames have the same box
    and no particle id in common are pieces (greedily, in name order, so that
    two replicate runs each written per rank give two sets). Files without ids
    are pieces where their particles lie in separate slabs of the box (MPI
    subdomains; replicate runs fill the same box); otherwise they cannot be
    told apart and are left separate, with a warning.
    """
    by_step = {}
    for k, (r, s) in enumerate(zip(readers, steps)):
        if s is not None and s >= 0 and hasattr(r, "index") and hasattr(r, "read"):
            # pieces of one dump share its format: a text dump and its binary twin are two inputs
            by_step.setdefault((int(s), getattr(r, "format", None)), []).append(k)
    prober = _Prober()
    found, unknown = [], []
    for members in by_step.values():
        if len(members) < 2:
            continue
        members = sorted(members, key=lambda k: _natural(readers[k].path))
        sets = []
        for m in members:
            for group in sets:
                verdicts = [prober.compatible(readers[m], readers[x]) for x in group]
                if None in verdicts:
                    unknown.append((readers[group[0]].path, readers[m].path))
                if all(v is True for v in verdicts):
                    group.append(m)
                    break
            else:
                sets.append([m])
        found += [g for g in sets if len(g) > 1]
    if unknown:
        a, b = unknown[0]
        warnings.warn(f"{a} and {b} begin at the same timestep with the same box but hold no particle ids: "
                      "pieces of one dump (one file per MPI rank) cannot be told from replicate runs, so their "
                      "frames are analysed separately; dump an id column to have pieces merged", stacklevel=4)
    return found


def _shape(path):
    """A file's name with its digit runs as '#': the pieces of a dump written per rank and step
    (``dump.%.*``: ``rs.0.300.lammps``, ``rs.1.300.lammps``) share one shape."""
    return re.sub(r"\d+", "#", os.path.basename(str(path)))


def _short_steps(readers, steps, sets):
    """Positions of the files shaped as the pieces of ``sets`` (:func:`_shape`) that are in no set as
    large as the largest: the pieces of a step with one missing (a rank's file deleted, or not written
    by a job killed while dumping) or with another timestep, which would give frames that lack the
    missing pieces' particles. Says which, once."""
    most = max(len(g) for g in sets)
    whole = {k for g in sets if len(g) == most for k in g}
    shapes = {_shape(readers[k].path) for k in whole}
    short = [k for k, r in enumerate(readers) if k not in whole and _shape(r.path) in shapes
             and steps[k] is not None and steps[k] >= 0]
    if short:
        named = ", ".join(os.path.basename(str(readers[k].path)) for k in short[:4])
        more = f" and {len(short) - 4} more" if len(short) > 4 else ""
        at = sorted({int(steps[k]) for k in short})
        are = "are" if len(short) > 1 else "is"
        warnings.warn(f"{named}{more} {are} named as the pieces of a dump written per rank and step, but their "
                      f"timestep{'s' if len(at) > 1 else ''} {', '.join(map(str, at[:6]))}"
                      f"{', ...' if len(at) > 6 else ''} {'have' if len(at) > 1 else 'has'} fewer than the {most} "
                      "pieces the others have (a rank's file missing, or another timestep in it): left out, as "
                      "their frames would lack the missing pieces' particles", stacklevel=5)
    return short


def merge_pieces(readers, steps):
    """``readers`` with each set of pieces of one dump (:func:`find_pieces`) replaced by one
    :class:`SeriesReader` (at the place of its first piece), and their first ``steps``; says which files
    were merged, once. Files named as the pieces of a per-rank, per-step dump whose step lacks a piece
    are left out (:func:`_short_steps`)."""
    sets = find_pieces(readers, steps)
    if not sets:
        return readers, steps
    short = set(_short_steps(readers, steps, sets))
    sets = [g for g in sets if not short.intersection(g)]
    for k in short:
        close = getattr(readers[k], "close", None)
        if close is not None:
            close()
    lead = {g[0]: g for g in sets}
    gone = {k for g in sets for k in g[1:]} | short
    out, out_steps = [], []
    for k, (r, s) in enumerate(zip(readers, steps)):
        if k in gone:
            continue
        out.append(SeriesReader.of([readers[j] for j in lead[k]]) if k in lead else r)
        out_steps.append(s)
    merged = [r for r in out if isinstance(r, SeriesReader)]
    if not merged:
        return out, out_steps
    what = (f"{merged[0].path} are pieces of one dump" if len(merged) == 1 else
            f"{merged[0].path} and {len(merged) - 1} more sets of files are pieces of one dump each")
    warnings.warn(f"{what} (one file per MPI rank, as 'dump ... %' writes them: the same first timestep and "
                  "box, no particle id in common or, without ids, particles in separate slabs of the box): each "
                  "frame is merged from its pieces", stacklevel=4)
    return out, out_steps


# --- repeated timesteps ----------------------------------------------------------------------------------


class Repeats:
    """The timesteps of an input's frames, to say once which occur more than once.

    ``add(name, frame, timestep, first)`` for each frame, ``first`` being the
    first timestep of its file (or series). Two frames with one timestep are a
    repeat when they are in the same file, or in files that begin at
    different timesteps (a run and its continuation); files that begin at the
    same timestep are replicate runs, whose frames share timesteps: pooled, as
    they should be, but said once (:meth:`replicated`), since two copies of one
    run given together (a rerun beside the first, a file under two names) look
    the same and would count every frame twice in p and the PDFs unseen.
    """

    def __init__(self):
        self.seen = {}
        self._firsts = {}

    def add(self, name, frame, timestep, first):
        if timestep is None or timestep < 0:
            return
        self.seen.setdefault(int(timestep), []).append((str(name), int(frame), first))

    def add_source(self, source, timestep):
        """:meth:`add` for a frame known by its source (``'PATH, frame K'``, as the readers name their
        frames), the frames arriving in input order: a file's first frame gives its first timestep."""
        name, _, frame = str(source).rpartition(", frame ")
        if not name or not frame.isdigit():
            name, frame = str(source), -1
        first = self._firsts.setdefault(name, timestep)
        self.add(name, int(frame), timestep, first)

    def repeated(self):
        """{timestep: [(name, frame), ...]} of the repeated timesteps, in input order."""
        out = {}
        for t, occ in self.seen.items():
            if len(occ) < 2:
                continue
            names = [o[0] for o in occ]
            if len(set(names)) < len(names) or len({o[2] for o in occ}) > 1:
                out[t] = [(n, f) for n, f, _ in occ]
        return out

    def replicated(self):
        """{(name, ...): [timestep, ...]} of the timesteps that files beginning at the same timestep share
        (replicate runs), each file once: the files in the order they are analysed (by timestep, then name),
        their shared timesteps in order."""
        out = {}
        for t, occ in self.seen.items():
            names = [o[0] for o in occ]
            if len(occ) > 1 and len(set(names)) == len(names) and len({o[2] for o in occ}) == 1:
                out.setdefault(tuple(names), []).append(t)
        return out

    def replicates_message(self):
        """The note that files share timesteps (see :meth:`replicated`), or None."""
        groups = self.replicated()
        if not groups:
            return None
        (names, steps), more = next(iter(groups.items())), len(groups) - 1
        files = f"{', '.join(names[:-1])} and {names[-1]}"
        held = (f"the same timestep ({steps[0]})" if len(steps) == 1 else
                f"the same timesteps ({min(steps)} to {max(steps)}, {len(steps)} frames)")
        also = f"; so do {more} more set{'s' if more > 1 else ''} of files" if more else ""
        alone = "one run's files" if more else "one file"
        return (f"{files} hold {held}{also}: analysed as separate frames (replicate runs?); give {alone} to "
                "analyse it alone")

    def messages(self):
        """The warnings to give: repeated timesteps (:meth:`message`), timesteps shared by replicate runs."""
        return [m for m in (self.message(), self.replicates_message()) if m is not None]

    def message(self):
        rep = self.repeated()
        if not rep:
            return None

        def where(occ):
            by_name = {}
            for n, f in occ:
                by_name.setdefault(n, []).append(str(f))
            return ", ".join(f"{n} frame{'s' if len(fs) > 1 else ''} {(' and ' if len(fs) < 3 else ', ').join(fs)}"
                             for n, fs in by_name.items())

        steps = list(rep)
        if len(steps) == 1:
            t = steps[0]
            times = {2: "twice"}.get(len(rep[t]), f"{len(rep[t])} times")
            head = f"timestep {t} occurs {times} in the input ({where(rep[t])}): each copy is analysed"
        else:
            shown = "; ".join(f"{t}: {where(rep[t])}" for t in steps[:3])
            more = f"; and {len(steps) - 3} more" if len(steps) > 3 else ""
            head = (f"timesteps {', '.join(str(t) for t in steps[:3])}{', ...' if len(steps) > 3 else ''} occur "
                    f"more than once in the input ({shown}{more}): each copy is analysed")
        return (head + " (a run continued from a restart dumps the restart step again, e.g. with "
                "'dump_modify append yes'); leave the copies out of the input if they should not count twice")

    def warn(self, stacklevel=3):
        for msg in self.messages():
            warnings.warn(msg, stacklevel=stacklevel)
