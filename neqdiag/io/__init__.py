"""Readers of particle dumps, behind a small registry.

Each reader class declares ``format`` and ``extensions`` and registers
itself in :data:`READERS`. Readers stream: iterating yields one
:class:`neqdiag.Snapshot` (SI units) per frame and never holds a whole
trajectory. Every reader also offers ``index()`` (cheap per-frame
descriptors with ``timestep`` and ``natoms``), ``time_of(info)`` [s] and
``read(infos)``, so :func:`iter_frames` can select frames by number or time
without parsing the frames it skips.
"""

import contextlib
import math
import os
import re
import stat
import warnings

import numpy as np

from ..errors import NeqdiagError

__all__ = ["READERS", "register", "get_reader", "iter_frames", "open_dump", "parse_frames",
           "parse_time_range", "order_by_timestep", "select", "selected", "iter_resumed", "check_resumed"]

READERS = {}


def register(cls):
    """Class decorator adding a reader to :data:`READERS` under its ``format``."""
    READERS[cls.format] = cls
    return cls


_COMPRESSED = (".gz", ".bz2", ".xz", ".zst")


def _strip_compression(path):
    name = os.path.basename(str(path)).lower()
    for ext in _COMPRESSED:
        if name.endswith(ext):
            return name[: -len(ext)]
    return name


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a pipe or FIFO"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def check_regular_file(path, what="a dump file"):
    """Refuse a missing path and anything but a regular file (after links) with a one-line error.

    The readers index a file before they read its frames, so they open it more than once and seek:
    a FIFO (``<(zcat dump.gz)``) would block or lose its start, a device never ends.
    """
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise NeqdiagError(f"{path}: no such file") from None
    except OSError as exc:
        raise NeqdiagError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    kind = next((name for test, name in _KINDS if test(mode)), None)
    if kind is not None:
        hint = ": write it to a file first (the readers index a file, then seek in it)" if "pipe" in kind else ""
        raise NeqdiagError(f"{path}: is {kind}, expected {what}{hint}")


def get_reader(path, format=None):
    """The reader class for ``path``: by explicit format, content, then name.

    A :class:`~neqdiag.io.series.SeriesPath` (the pieces of one dump, see
    :func:`order_by_timestep`) is read by :class:`~neqdiag.io.series.SeriesReader`.
    """
    if isinstance(path, SeriesPath):
        return SeriesReader
    if format is not None:
        try:
            return READERS[format.lower()]
        except KeyError:
            raise NeqdiagError(
                f"unknown format {format!r}; known formats: {', '.join(sorted(READERS))}"
            ) from None
    for cls in READERS.values():
        try:
            if cls.guess_can_open(path):
                return cls
        except OSError as exc:  # EIO of /proc files, a file gone or unreadable since the check
            raise NeqdiagError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    # a file that says what it is, before its name (a LAMMPS data file 'gran.data' is no MercuryDPM .data)
    what = _known_other(path)
    name = _strip_compression(path)
    # the longest extension that matches: '.pvtp' before '.vtp'
    matches = [(len(ext), cls) for cls in READERS.values() for ext in cls.extensions if name.endswith(ext)]
    if matches and what is None:
        return max(matches, key=lambda m: m[0])[1]
    if what is None and os.path.getsize(path) == 0:
        raise NeqdiagError(f"{path}: empty file: no frame found")
    if what is not None:
        raise NeqdiagError(f"{path}: {what}: not a format neqdiag reads; write the particles with LAMMPS/LIGGGHTS "
                           "'dump custom' (id type x y z vx vy vz radius) or 'dump yaml', or in one of: "
                           f"{', '.join(sorted(READERS))}")
    raise NeqdiagError(
        f"{path}: cannot tell the file format; known formats: {', '.join(sorted(READERS))} "
        "(pass format=... / --format)"
    )


# Files DEM users have beside their dumps that no reader takes, told by their first bytes (after any
# compression): said by name, not as a file of unknown format.
_OTHER_FORMATS = (
    (lambda h: h.startswith(b"Number of particles ="), "a LAMMPS 'dump cfg' file (AtomEye extended CFG)"),
    (lambda h: h[4:8] == b"CORD", "a DCD trajectory (LAMMPS 'dump dcd': positions only)"),
    (lambda h: h[:4] == b"\x00\x00\x07\xcb", "a GROMACS XTC trajectory (LAMMPS 'dump xtc': positions only)"),
    (lambda h: h.lstrip().startswith(b"solid") and b"facet" in h, "an STL surface mesh (LIGGGHTS 'dump mesh/stl'), "
                                                                    "not particles"),
    (lambda h: h[:3] == b"CDF", "a netCDF-3 file (LAMMPS 'dump netcdf', or an analysis output)"),
    (lambda h: h[:8] == b"\x89PNG\r\n\x1a\n" or h[:3] == b"\xff\xd8\xff" or h[:2] in (b"P6", b"P3"),
     "an image (LAMMPS 'dump image'?)"),
    # write_data's first line ("LAMMPS data file via write_data, version ..."; OVITO: "... written by OVITO"), or
    # a data file's header: a count of atoms and the box's 'xlo xhi' line in its first lines
    (lambda h: b"LAMMPS data file" in h.split(b"\n", 1)[0] or (re.search(rb"\n\s*\d+\s+atoms\s*\r?\n", h) is not None
                                                             and re.search(rb"\sxlo\s+xhi\b", h) is not None),
     "a LAMMPS data file (read_data's input, as write_data writes it), not a dump of frames"),
)


def _known_other(path):
    """What ``path`` is where it is a known format that no reader takes (see _OTHER_FORMATS), else None."""
    from ._stream import head_bytes

    try:
        head = head_bytes(path, 512)
    except OSError:
        return None
    if not head:
        return None
    if _strip_compression(path).endswith(".stl") and len(head) >= 84:  # binary STL: 80-byte header, a count
        return "an STL surface mesh (LIGGGHTS 'dump mesh/stl'), not particles"
    return next((what for test, what in _OTHER_FORMATS if test(head)), None)


def open_dump(path, *, format=None, strict=True, **options):
    """Open a dump file with the matching reader; returns the reader object.

    ``strict``: an option its reader does not take is an error (one input); False drops it, for an input
    of a batch whose options :func:`check_options` found each to apply to some input (``--dt`` for the
    LAMMPS dumps beside an H5MD file).
    """
    if isinstance(path, SeriesPath):  # pieces of one dump: each opened with its own reader
        return SeriesReader(path, strict=strict, **options)
    check_regular_file(path)
    cls = get_reader(path, format)
    accepted = getattr(cls, "options", None)
    if accepted is not None:
        extra = sorted(k for k, v in options.items() if k not in accepted and v is not None)
        if extra and strict:
            hint = ("; frames and time_range are arguments of analyze() and iter_frames(), not reader options"
                    if {"frames", "time_range"} & set(extra) else "")
            raise NeqdiagError(f"{path}: option(s) {', '.join(extra)} do not apply to {cls.format} files{hint}")
        options = {k: v for k, v in options.items() if k in accepted}
    return cls(path, **options)


def check_options(paths, format=None, options=None):
    """Refuse reading options that apply to none of ``paths`` (one input: to it), naming them and the
    formats; an option that applies to some inputs of a batch goes to those only."""
    paths = [p.pieces[0] if isinstance(p, SeriesPath) else p for p in paths]  # pieces share one format
    given = {k for k, v in (options or {}).items() if v is not None}
    if len(paths) < 2 or not given:
        return
    classes = {get_reader(os.fspath(p), format) for p in paths if os.path.exists(os.fspath(p))}
    if any(getattr(c, "options", None) is None for c in classes):
        return  # a reader that takes anything
    extra = sorted(given - set().union(*(c.options for c in classes)))
    if extra:
        raise NeqdiagError(f"option(s) {', '.join(extra)} apply to none of the inputs "
                           f"({', '.join(sorted(c.format for c in classes))} files)")


def parse_frames(spec):
    """``'START:STOP:STEP'`` (any part optional, negatives count from the end) or an int, to a slice.

    >>> parse_frames("10:200:5"), parse_frames("3"), parse_frames("-5:")
    (slice(10, 200, 5), slice(3, 4, None), slice(-5, None, None))
    """
    if spec is None or isinstance(spec, slice):
        return spec
    text = str(spec).strip()
    parts = text.split(":")
    try:
        vals = [int(p) if p.strip() else None for p in parts]
    except ValueError:
        raise NeqdiagError(f"--frames: expected START:STOP:STEP of integers, found {text!r}") from None
    if len(vals) == 1 and vals[0] is not None:
        k = vals[0]
        return slice(k, k + 1 if k != -1 else None)
    if not 2 <= len(vals) <= 3 or (len(vals) == 3 and vals[2] is not None and vals[2] <= 0):
        raise NeqdiagError(f"--frames: expected START:STOP:STEP with a positive STEP, found {text!r}")
    return slice(*vals)


def parse_time_range(spec):
    """``'T0:T1'`` in seconds (either side optional, inclusive) to (t0, t1)."""
    if spec is None or isinstance(spec, tuple):
        return spec
    text = str(spec).strip()
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        t0 = float(parts[0]) if parts[0].strip() else float("-inf")
        t1 = float(parts[1]) if parts[1].strip() else float("inf")
    except ValueError:
        raise NeqdiagError(f"--time-range: expected T0:T1 in seconds, found {text!r}") from None
    if t1 < t0:
        raise NeqdiagError(f"--time-range: T1 ({t1:g} s) is before T0 ({t0:g} s)")
    return (t0, t1)


# a number in a file name: digits, with a fraction ('0.0015') or an exponent ('1e-05') where they follow
_NAME_NUMBER = re.compile(r"(\d+(?:\.\d+)?(?:[eE][+-]?\d+)?)")


def _natural_key(path):
    """The order of a file name among others: its numbers by value (``PART_2`` before ``PART_10``, a time
    ``out_0.0015`` between ``out_0.001`` and ``out_0.002``, ``1e-05`` before ``1e-04``), the rest as text.
    Integers alone read 0.001 and 0.01 as a tie (the digits after the point) and put 0.0015 after 0.002:
    files named by their time (exports without a timestep) were analysed out of order, without a word."""
    parts = _NAME_NUMBER.split(os.path.basename(path))
    return [(float(t) if any(c in t for c in ".eE") else int(t)) if k % 2 else t for k, t in enumerate(parts)]


def order_by_timestep(readers):
    """Order readers of one-frame-per-file dumps by the timestep of their first frame.

    Files whose first frame has no timestep keep a natural name order
    (``PART_2`` before ``PART_10``); where only some have one, all are
    ordered by name, with a warning (sorting those with a timestep first
    would move the others to the end: a LIGGGHTS VTK series with one
    bounding-box file missing, say).

    Files that are pieces of one dump (one file per MPI rank: the same first
    timestep and box, no particle id in common in their first frames; see
    :mod:`neqdiag.io.series`) are replaced by one reader that merges each
    frame from its pieces, with a warning that names them; replicate runs
    (the same timesteps and ids) stay separate readers.
    """
    return _arranged(readers)[0]


def _arranged(readers):
    """(readers in order, pieces of one dump merged; the first timestep of each, or None for one input)."""
    if len(readers) < 2:
        return readers, [None] * len(readers)
    steps = [r.first_timestep() for r in readers]
    readers, steps = merge_pieces(readers, steps)
    known = [s is not None and s >= 0 for s in steps]
    if all(known):
        order = sorted(range(len(readers)), key=lambda k: (steps[k], _natural_key(readers[k].path), k))
    else:
        if any(known):
            missing = [readers[k].path for k in range(len(readers)) if not known[k]]
            warnings.warn(f"{len(missing)} of {len(readers)} inputs have no timestep (the first: {missing[0]}): "
                          "all are ordered by their names", stacklevel=4)
        order = sorted(range(len(readers)), key=lambda k: (_natural_key(readers[k].path), k))
    return [readers[k] for k in order], [steps[k] for k in order]


def neighbour_paths(paths):
    """{path: (the path before it, the path after it)} in the run's order (None at the ends): a sheared
    frame at the edge of a file takes its tilt rate from the neighbouring file (one file per step)."""
    out = {}
    for j, p in enumerate(paths):
        if isinstance(p, (str, os.PathLike)):
            out[os.fspath(p)] = (paths[j - 1] if j > 0 else None, paths[j + 1] if j + 1 < len(paths) else None)
    return out


def link_neighbours(readers, neighbours=None):
    """Give each reader that takes them (LAMMPS text, binary and yaml dumps) its neighbouring files: from
    ``neighbours`` (:func:`neighbour_paths`, as a worker gets them) or from the order of ``readers``."""
    if neighbours is None:
        neighbours = neighbour_paths([r.path for r in readers])
    for r in readers:
        if hasattr(r, "neighbour_paths") and isinstance(r.path, (str, os.PathLike)):
            got = neighbours.get(os.fspath(r.path))
            if got is not None:
                r.neighbour_paths = tuple(None if q is None or not isinstance(q, (str, os.PathLike))
                                          else os.fspath(q) for q in got)


def _slack(t):
    """Rounding room at a --time-range bound [s]: a frame at 0.0004 s is one whether its time is printed
    (16 digits: 0.0004) or stored (LAMMPS's double step * dt: 0.00039999999999999996); 1e-12 of the
    bound, far below any interval between frames."""
    return 1e-12 * abs(t) if np.isfinite(t) else 0.0


def selected(readers, frames=None, time_range=None):
    """(reader, FrameInfo) of each frame selected over all readers, in order (every frame by default).

    ``frames`` and ``time_range`` as :func:`iter_frames` takes them (text, or already parsed). Warns once
    if the selected frames repeat a timestep (:class:`~neqdiag.io.series.Repeats`).
    """
    frames, time_range = parse_frames(frames), parse_time_range(time_range)
    flat = [(r, info) for r in readers for info in r.index()]
    if frames is None and time_range is None:
        _warn_repeats(flat, flat)
        return flat
    chosen = range(len(flat))
    if frames is not None:
        chosen = chosen[frames]
    chosen = list(chosen)
    if time_range is not None:
        t0, t1 = time_range
        keep = []
        for k in chosen:
            r, info = flat[k]
            t = r.time_of(info)
            if t != t:  # NaN
                how = {"lammps": "ITEM: TIME in the dump (dump_modify time yes) or --dt",
                       "lammps-binary": "the time in the dump (dump_modify time yes; LAMMPS since 2019) or --dt",
                       "lammps-yaml": "a 'time:' line in the dump (dump_modify time yes) or --dt",
                       "h5md": "a time dataset in the position element",
                       "table": "a time column",
                       "xyz": "Time= in the comment lines, or Timestep= there and --dt",
                       }.get(getattr(r, "format", None), "frame times in the file")
                raise NeqdiagError(f"{r.path}: frame {info.index} has no time; --time-range needs {how}; or select "
                                   "frames by number: --frames START:STOP")
            if math.isinf(t):  # a damaged time: not one of the frames after every other
                raise NeqdiagError(f"{r.path}: frame {info.index} has time {t} s, not a finite number")
            if t0 - _slack(t0) <= t <= t1 + _slack(t1):
                keep.append(k)
        chosen = keep
    if flat and not chosen:  # a user's selection beyond the inputs: say so, not "no frame to analyse"
        asked = [f"--frames {_slice_text(frames)}" if frames is not None else "",
                 f"--time-range {time_range[0]:g}:{time_range[1]:g} s" if time_range is not None else ""]
        raise NeqdiagError(f"{' with '.join(a for a in asked if a)} selects none of the {len(flat)} frame(s) "
                           f"of the input(s)")
    chosen = [flat[k] for k in chosen]
    _warn_repeats(flat, chosen)
    return chosen


def _warn_repeats(flat, chosen):
    """Warn once about the timesteps that the ``chosen`` frames repeat (``flat``: every frame, from which each
    reader's first timestep comes)."""
    first = {}
    for r, info in flat:
        first.setdefault(id(r), info.timestep)
    repeats = Repeats()
    for r, info in chosen:
        repeats.add(r.path, info.index, info.timestep, first[id(r)])
    repeats.warn(stacklevel=4)
    _warn_backwards(chosen)  # the frames analysed: a fall outside a --frames selection is not its concern


def _warn_backwards(flat):
    """Warn once where a file's timestep goes down from one frame to the next (two runs appended, a
    restart from an earlier step): its frames are analysed in file order, not in time. H5MD says so itself."""
    for r, infos in grouped(flat):
        if getattr(r, "format", None) == "h5md":
            continue
        steps = [i.timestep for i in infos]
        if all(step < 0 for step in steps):  # no timesteps (MercuryDPM, a table keyed by time): by the times
            if _warn_times(r, infos):
                return
            continue
        k = next((k for k in range(1, len(steps)) if 0 <= steps[k] < steps[k - 1]), None)
        if k is not None:
            _tell_backwards(r.path, steps[k - 1], infos[k].index, steps[k], infos[k - 1].index)
            return


class TimeOrder:
    """Frames with times but no timesteps (MercuryDPM, a table keyed by its time column) whose time repeats
    or goes down within a file (a file written twice, two runs appended): the first such frame, told once,
    as repeated or falling timesteps are."""

    def __init__(self):
        self.found, self._path, self._seen, self._prev = None, None, {}, None

    def add(self, path, k, t):
        if self.found is not None or not math.isfinite(t):
            return
        if path != self._path:
            self._path, self._seen, self._prev = path, {}, None
        if t in self._seen:
            self.found = (f"{path}: time {t:g} s occurs twice (frames {self._seen[t]} and {k}): the frames are "
                          "analysed as they are, each once")
        elif self._prev is not None and t < self._prev[1]:
            self.found = (f"{path}: the time goes down from {self._prev[1]:g} s (frame {self._prev[0]}) to {t:g} s "
                          f"(frame {k}): frames are analysed in file order, not in time order")
        else:
            self._seen[t], self._prev = k, (k, t)

    def warn(self, stacklevel=2):
        if self.found is not None:
            warnings.warn(self.found, stacklevel=stacklevel + 1)
        return self.found is not None


def _warn_times(r, infos):
    """:class:`TimeOrder` over the indexed frames of one file without timesteps; True if it warned."""
    order = TimeOrder()
    for info in infos:
        order.add(r.path, info.index, r.time_of(info))
    return order.warn(stacklevel=5)


def _tell_backwards(path, before, k, step, k_before=None):
    """The warning for a timestep that goes down from ``before`` (frame ``k_before``, default the one before)
    to ``step`` (frame ``k``)."""
    k_before = k - 1 if k_before is None else k_before
    warnings.warn(f"{path}: the timestep goes down from {before} (frame {k_before}) to {step} (frame {k}): frames "
                  "are analysed in file order, not in time order", stacklevel=5)


def _slice_text(s):
    text = ("" if s.start is None else str(s.start)) + ":" + ("" if s.stop is None else str(s.stop))
    return text if s.step is None else f"{text}:{s.step}"


def grouped(flat):
    """(reader, [infos]) runs of consecutive entries of one reader, from (reader, info) pairs."""
    groups = []
    for r, info in flat:
        if groups and groups[-1][0] is r:
            groups[-1][1].append(info)
        else:
            groups.append((r, [info]))
    return groups


def iter_frames(paths, *, format=None, frames=None, time_range=None, **options):
    """Yield snapshots from one or several files.

    Several files are ordered by the timestep of their first frame (per-step
    dumps ``dump.*.liggghts`` are not ordered by name). ``frames``
    (``'START:STOP:STEP'`` or a slice, over all files together) and
    ``time_range`` (``'T0:T1'`` in seconds) select frames from a frame index
    without parsing the skipped ones.

    Per-rank pieces of one dump are read as one dump (see
    :func:`order_by_timestep`), and frames that repeat a timestep (a run
    continued from a restart) are all yielded, with one warning that names
    them (at the end when every frame is streamed, before the first frame
    when frames are selected).
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    frames, time_range = parse_frames(frames), parse_time_range(time_range)
    check_options(paths, format, options)
    readers = [open_dump(os.fspath(p), format=format, strict=len(paths) == 1, **options) for p in paths]
    readers, firsts = _arranged(readers)
    link_neighbours(readers)
    if frames is None and time_range is None:  # streamed: the repeated timesteps are told at the end
        repeats, back, times = Repeats(), None, TimeOrder()
        for r, first in zip(readers, firsts):
            with r:
                k, prev = -1, -1
                for held in _handed(r):
                    k += 1
                    step = held[0].timestep
                    repeats.add(r.path, k, step, first)
                    if back is None and 0 <= step < prev and getattr(r, "format", None) != "h5md":
                        back = (r.path, prev, k, step)
                    if step < 0:  # no timesteps: the times say the order
                        times.add(r.path, k, held[0].time)
                    prev = step
                    yield held.pop()
        repeats.warn(stacklevel=3)
        if back is not None:
            _tell_backwards(*back)
        else:
            times.warn(stacklevel=2)
        return
    for r, infos in select(readers, frames, time_range):
        with r:
            for held in _handed(r, infos):
                yield held.pop()


@contextlib.contextmanager
def _gone(path):
    """A file of the run removed, moved or made unreadable since it was indexed (a later input of a batch is
    opened only when the earlier ones are read) as one line naming it, not Python's traceback."""
    try:
        yield
    except FileNotFoundError:
        raise NeqdiagError(f"{path}: no such file (removed or moved since the run began?)") from None
    except (PermissionError, IsADirectoryError, NotADirectoryError) as exc:
        raise NeqdiagError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _handed(reader, infos=None):
    """Each frame of ``reader`` (its indexed ``infos`` only, where given) in a one-item list, to be popped: no
    name here keeps the frame alive while the caller works on it and the next one is read. The reading is
    closed when this is (its file now, not when it is collected)."""
    it = iter(reader) if infos is None else reader.read(infos)
    try:
        while True:
            with _gone(reader.path):
                held = [next(it, None)]
            if held[0] is None:
                return
            yield held
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()


def select(readers, frames=None, time_range=None):
    """Yield (reader, [infos]) of the frames selected over all readers, in order."""
    return grouped(selected(readers, frames, time_range))


def check_resumed(flat, written, part):
    """Refuse to resume ``part`` when its frames (timesteps ``written``) are not the first of the frames
    selected now (``flat``, from :func:`selected`): other inputs, or another --frames / --time-range."""
    if not written:
        return
    now = [info.timestep for _, info in flat[:len(written)]]
    same = len(now) == len(written) and all(a is None or b is None or int(a) == int(b) for a, b in zip(now, written))
    if not same:
        show = lambda steps: ", ".join(str(t) for t in steps[:4]) + (", ..." if len(steps) > 4 else "")
        k = next((k for k, (a, b) in enumerate(zip(now, written))
                  if a is not None and b is not None and int(a) != int(b)), None)
        # where they part: the lists' first four may be the same (a selection that is a prefix of those written)
        where = (f"frame {k} is timestep {now[k]} now, {written[k]} there" if k is not None else
                 f"{len(now)} frame(s) are selected now, {len(written)} were written")
        raise NeqdiagError(f"{part}: its {len(written)} frame(s) (timesteps {show(written)}) are not the first "
                           f"frames selected now (timesteps {show(now) or 'none'}; {where}): resume with the inputs, "
                           "--frames and --time-range of the run that wrote it, or start again without --resume")


def iter_resumed(paths, skip, *, format=None, frames=None, time_range=None, written=None, part="", **options):
    """The first selected frame, then the selected frames from number ``skip`` on.

    For a resumed run: frames 1 .. skip - 1 are already analysed, and are
    left out through the frame index without being parsed; the first is
    read again because the grid comes from it. ``written``: the timesteps
    of the frames in the file being resumed (``part``), checked against the
    selection (:func:`check_resumed`).
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    frames, time_range = parse_frames(frames), parse_time_range(time_range)
    check_options(paths, format, options)
    readers = order_by_timestep([open_dump(os.fspath(p), format=format, strict=len(paths) == 1, **options)
                                 for p in paths])
    link_neighbours(readers)
    flat = selected(readers, frames, time_range)
    check_resumed(flat, written, part)
    for r, infos in grouped(flat[:1] + flat[max(skip, 1):]):
        with r:
            yield from r.read(infos)


from . import h5md, lammps, lammps_binary, lammps_yaml, mercury, table, vtk, xyz  # noqa: E402,F401  (register the readers)
from .series import Repeats, SeriesPath, SeriesReader, merge_pieces  # noqa: E402
