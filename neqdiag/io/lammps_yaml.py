"""LAMMPS ``dump yaml`` files (LAMMPS since 2022), plain or compressed.

Each frame is one YAML document, as ``DumpYAML::write_header`` and ``write_data`` print it::

    ---
    creator: LAMMPS
    timestep: 5000
    units: si                        (dump_modify units yes)
    time: 0.005                      (dump_modify time yes)
    natoms: 200
    boundary: [ p, p, p, p, f, f, ]  (lo, hi flag of x, y, z)
    thermo:                          (dump_modify thermo yes)
      - keywords: [ Step, Temp, ]
      - data: [ 5000, 0.1, ]
    box:                             (bounding box, as a text dump's BOX BOUNDS)
      - [ 0, 0.01 ]
      - [ 0, 0.01 ]
      - [ 0, 0.02 ]
      - [ 0.001, 0, 0 ]              (xy, xz, yz: triclinic boxes only)
    keywords: [ id, type, x, y, z, vx, vy, vz, radius,  ]
    data:
      - [ 26 , 1 , 0.000786398 , 0.006987 , ... , 0.0005, ]
    ...

The layout is fixed, so it is parsed as such, not with a YAML library (PyYAML
would take seconds per 100k-atom frame and is no dependency); a document that
does not fit it is refused with the line at fault. The data lines print each
value with the ``dump custom`` formats (``%g`` by default), so after the
brackets and commas are made blanks the block is a text dump's atom block:
the C parser reads it, and the Snapshot is built by the text reader's own code
(columns, units, triclinic boxes, printed velocity precision, checks), so
that the same run dumped as yaml and as ``dump custom`` gives the same
snapshots. The frame index holds each document's header (lines counted, the
data lines skipped unparsed), so ``--frames`` and ``--time-range`` read only
the frames they select.
"""

import re
import warnings

import numpy as np

from ..errors import InputError
from ..snapshot import MAX_LENGTH
from . import register
from ._base import IndexedReader
from ._parse import TableError, strict_float
from ._stream import ByteStream, head_bytes
from .box import triclinic_from_bounds
from .lammps import LammpsDumpReader, neighbour_paths_of
from ..threads import get_threads
from .lammps_block import Block, column_tokens
from .lammps_index import _BINARY, _CUT, _LINE_MAX, CR_ONLY, FrameInfo, cr_only, _Parser, _quote, check_unchanged

__all__ = ["LammpsYamlReader"]

_SIGNATURE = re.compile(rb"---\r?\ncreator: LAMMPS\r?\n")
_BOUNDARY = {"p", "f", "s", "m"}
_REQUIRED = ("timestep", "natoms", "boundary", "box", "keywords")
# brackets and commas to blanks: a data line '  - [ 1 , 2.5, ]' becomes '  -   1   2.5   ', whose
# first token '-' the parser skips as a column of its own
_TO_BLANKS = bytes.maketrans(b"[],", b"   ")
_EMPTY = re.compile(rb",[ \t]*(?=,)")  # a value left empty: ', ,' (LAMMPS 22Jul2025's typelabel in dump yaml)


class _Truncated(Exception):
    """The file ends inside a frame (a killed run)."""


@register
class LammpsYamlReader(IndexedReader):
    """Stream the frames of a LAMMPS ``dump yaml`` file as SI snapshots.

    Parameters
    ----------
    path : str
        Dump file, plain or compressed (.gz, .bz2, .xz, .zst).
    units, lj_scales, diameter, type_diameter, type_density, columns, dt, need_velocity
        As for :class:`~neqdiag.io.lammps.LammpsDumpReader`; a ``units:`` line (``dump_modify units
        yes``) overrides ``units``, a ``time:`` line (``dump_modify time yes``) ``dt``.
    """

    format = "lammps-yaml"
    extensions = (".yaml", ".yml")
    options = LammpsDumpReader.options

    def __init__(self, path, **options):
        self.path = str(path)
        self._frames = _Frames(self, **options)  # refuses a bad unit style or dt before reading
        self.units, self.lj_scales = self._frames.units, self._frames.lj_scales
        self._index = None

    @staticmethod
    def guess_can_open(path):
        """Whether the file starts as LAMMPS starts each document: ``---`` then ``creator: LAMMPS``."""
        head = head_bytes(path, 40)
        if head is None:
            return False
        return _SIGNATURE.match(head) is not None

    def index(self):
        """Frame index (list of :class:`FrameInfo`, headers only); warns about a truncated last frame."""
        if self._index is None:
            self._index = _scan(self.path)
        return self._index

    def first_header(self):
        """The header of the first frame (that frame's data lines counted, the rest of the file unread)."""
        if self._index is not None:
            return self._index[0].header
        with ByteStream(self.path) as s:
            try:
                info = _Scanner(self.path, s).frame(0)
            except _Truncated:
                info = None
        return info.header if info is not None else self.index()[0].header  # index() says what is wrong

    def first_timestep(self):
        """Timestep of the first frame (for the order of several inputs), without indexing the file."""
        return self.first_header()["timestep"]

    def time_of(self, info):
        """Time of an indexed frame [s]; NaN without a ``time:`` line and without ``dt``."""
        return self._frames.time_of(info)

    neighbour_paths = neighbour_paths_of("_frames")
    header_box = LammpsDumpReader.header_box  # from the header items of the index, as for text dumps

    def read(self, frames=None):
        """Yield snapshots: every frame, or the indexed ``frames`` (in file order).

        Before each frame the file is checked to be the one indexed, not replaced or shrunk since
        (as the text reader checks, :func:`~neqdiag.io.lammps_index.check_unchanged`): an error
        naming the frame, not the new file's bytes read at the old file's offsets.
        """
        self._frames._prev_tilt = None
        with ByteStream(self.path) as s:
            for info in self.index() if frames is None else frames:
                check_unchanged(s, info.index, info=info)
                held = [self._frame_in(s, info)]
                yield held.pop()  # not held here while the caller works on it

    def _frame(self, info):
        with ByteStream(self.path) as s:
            return self._frame_in(s, info)

    def _frame_in(self, s, info):
        h, k = info.header, info.index
        s.seek(h["data_offset"])
        raw, found = s.read_lines(info.natoms)
        if found < info.natoms:  # indexed complete: the file changed since
            check_unchanged(s, k, f"frame {k} has {found} of its {info.natoms} data lines", info)
            raise InputError(f"{found} of {info.natoms} data lines: the file is shorter than when it was indexed",
                             path=self.path, frame=k, line=h["data_line"])
        p = _Parser(self.path, s)
        block = self._block(p, raw, h, k)
        snap = self._frames._snapshot(p, h, raw if block is None else None, k, h["data_line"], block=block)
        if "thermo" in h:
            snap.attrs["thermo"] = h["thermo"]
        return snap

    def _block(self, p, raw, h, k):
        """The data lines parsed as a text dump's atom block (:class:`~neqdiag.io.lammps_block.Block`);
        None for a frame without atoms (the text reader's path for an empty block then)."""
        n = h["natoms"]
        if not n:
            return None
        cols, names, pos_set = self._frames._columns(p, h, k)
        # one '- [' and one ']' a line, or some line is not a list of values (checked before it is parsed)
        if raw.count(b"- [") == n == raw.count(b"]"):
            block = Block(n, ["-"] + cols, names, pos_set)  # '-': the list item's dash, a column skipped
            j = self._frames._label(h)
            empty = _EMPTY.search(raw) is not None
            if empty and j is not None and not (self._frames.type_diameter or self._frames.type_density):
                j = None  # the names are not needed: the frame is read without them
            if empty and j is not None:
                raise p.err(f"the {cols[j]} column holds no values (LAMMPS 22Jul2025 writes type labels empty in "
                            "'dump yaml'): the types cannot be read by name; write them with 'dump custom', or "
                            "give per-type values by number with the numeric 'type' column", k, h["data_line"])
            # an empty value in a column not used (that LAMMPS's typelabel): a placeholder keeps the fields
            blanks = (_EMPTY.sub(b", ?", raw) if empty else raw).translate(_TO_BLANKS)
            try:
                block.parse(memoryview(blanks), threads=get_threads())
            except TableError as exc:
                raise _bad_line(p, raw, cols, names, k, h["data_line"], exc.row) from None
            if j is not None:  # type names (typelabel, element): their tokens, as the text reader takes them
                block.labels = column_tokens(blanks, j + 1)
            return block
        raise _bad_line(p, raw, cols, names, k, h["data_line"])


class _Frames(LammpsDumpReader):
    """The text reader's Snapshot code for the yaml reader's frames (not registered: it is no reader of
    files); the next frame's header, for a tilt rate, comes from the yaml index."""

    def __init__(self, owner, **options):
        super().__init__(owner.path, **options)
        self._owner = owner

    def _header_of(self, j):
        """Frame j's header from the owner's index, for the tilt rate; None if none."""
        frames = self._owner.index()
        return frames[j].header if 0 <= j < len(frames) else None

    @staticmethod
    def _edge_header(path, side):
        """The last (side 0) or first (side 1) frame header of another yaml dump, or None."""
        reader = LammpsYamlReader(path)
        return reader.index()[-1].header if side == 0 else reader.first_header()


def _bad_line(p, raw, cols, names, k, start, row=0):
    """The error naming the first data line from ``row`` on that is not ``- [ v1, v2, ... ]`` with one
    number per keyword (for the columns used)."""
    lines = raw.split(b"\n")
    use = [cols.index(c) for c in names]
    for j in range(row, len(lines)):
        text = lines[j].decode("ascii", "replace").strip()
        if j == len(lines) - 1 and not text:
            continue
        if not (text.startswith("- [") and text.endswith("]")):
            raise p.err(f"expected a data line '- [ value, value, ... ]', found {_quote(text)}", k, start + j)
        values = [v.strip() for v in text[3:-1].split(",")]
        if values and not values[-1]:  # LAMMPS ends the list with ', ]'
            values.pop()
        if len(values) != len(cols):
            raise p.err(f"expected {len(cols)} values (keywords: {' '.join(cols)}), found {len(values)} in "
                        f"{_quote(text)}", k, start + j)
        for i in use:
            try:
                strict_float(values[i])
            except ValueError:
                raise p.err(f"value {_quote(values[i], 30)} of column {cols[i]} is not a number", k,
                            start + j) from None
    return p.err("data lines do not parse", k, start)


# ---- the frame index: headers read, data lines counted


def _scan(path):
    """FrameInfo of each complete frame; warns about (and leaves out) a truncated last one."""
    frames, warned = [], False
    with ByteStream(path) as s:
        sc = _Scanner(path, s)
        while True:
            k = len(frames)
            try:
                info = sc.frame(k)
            except _Truncated as exc:
                why = f"{exc}{_CUT if s.cut_short else ''}"
                if not frames:
                    raise InputError(f"{why}: the file holds no complete frame", path=path) from None
                warnings.warn(f"{path}: {why}; ignoring the incomplete last frame", stacklevel=4)
                warned = True
                break
            if info is None:
                break
            frames.append(info)
        if not frames:
            raise InputError("empty file: no frame found", path=path)
        if s.cut_short and not warned:
            warnings.warn(f"{path}: the compressed stream ends early (file cut short) after frame "
                          f"{len(frames) - 1}; analysing the frames before the cut", stacklevel=4)
    return frames


class _Scanner:
    """Reads the documents of a yaml dump one header at a time, counting lines for messages."""

    def __init__(self, path, stream):
        self.path, self.s, self.line = str(path), stream, 0
        self.units, self.units_line = None, None  # carried on: LAMMPS may print them in the first frame only

    def err(self, msg, frame, line=None):
        return InputError(msg, path=self.path, frame=frame, line=self.line if line is None else line)

    def readline(self, frame, inside=True):
        """The next line, stripped of its line end; None at the end of the file (a cut frame ``inside``
        one). A last line without its line end is cut short: LAMMPS ends every line."""
        raw = self.s.readline(_LINE_MAX)
        if not raw:
            if inside:
                raise _Truncated(f"file ends inside the header of frame {frame}")
            return None
        self.line += 1
        if cr_only(raw):
            raise self.err(CR_ONLY, frame)
        if not raw.endswith(b"\n"):
            if len(raw) < _LINE_MAX:
                raise _Truncated(f"file ends inside the header of frame {frame}, in line {self.line}")
            raise self.err(f"a header line of more than {_LINE_MAX} bytes: not a LAMMPS dump yaml", frame)
        if _BINARY.search(raw):
            raise self.err("not a text file (binary or non-ASCII content)", frame)
        return raw.decode("ascii").rstrip("\r\n")

    def frame(self, k):
        """The FrameInfo of the next document; None at a clean end of the file."""
        offset = self.s.tell()
        first = self.readline(k, inside=False)
        while first is not None and not first.strip():  # blank lines between documents
            offset = self.s.tell()
            first = self.readline(k, inside=False)
        if first is None:
            return None
        if first.rstrip() != "---":
            raise self.err(f"expected '---', the start of the YAML document of frame {k}, found {_quote(first)}", k)
        start = self.line
        h = self.header(k, start)
        h["data_offset"], h["data_line"] = self.s.tell(), self.line + 1
        self.data(h, k)
        return FrameInfo(self.path, k, offset, start, h["timestep"], h["natoms"], h.get("time", float("nan")), h,
                         inode=self.s.identity)

    def header(self, k, start):
        """The header's entries up to ``data:``, checked, as the text reader's header dict."""
        h, entries = {}, {}
        pending = None
        while True:
            line = self.readline(k) if pending is None else pending
            pending, at = None, self.line  # the line just read (or read ahead by items())
            if line.startswith(" ") or not line.strip():
                raise self.err(f"expected a 'key: value' line of the frame header, found {_quote(line)}", k)
            key, sep, value = line.partition(":")
            if not sep:
                raise self.err(f"expected a 'key: value' line of the frame header, found {_quote(line)}", k)
            key, value = key.strip(), value.strip()
            if key == "data":
                break
            items, pending = self.items(k)
            entries[key] = (value, items, at)
        self.entries(h, entries, k, start)
        return h

    def items(self, k):
        """The '  - ...' lines after a key (box, thermo), and the first line after them."""
        items = []
        while True:
            line = self.readline(k)
            if not line.startswith("  - "):
                return items, line
            items.append(line[4:].strip())

    def entries(self, h, entries, k, start):
        """Check and convert the header's entries into ``h`` (``entries``: key -> (value, items, line))."""
        missing = [key for key in _REQUIRED if key not in entries]
        if missing:
            raise self.err(f"the header of frame {k} (from line {start}) lacks '{missing[0]}:'", k, self.line)
        creator = entries.get("creator", ("", [], start))
        if creator[0] != "LAMMPS":
            raise self.err(f"expected 'creator: LAMMPS', found 'creator: {_quote(creator[0])}'", k, creator[2])
        h["timestep"] = self.integer(entries["timestep"], "timestep", k)
        h["natoms"] = self.integer(entries["natoms"], "natoms", k)
        if h["natoms"] < 0:
            raise self.err(f"expected a non-negative 'natoms', found {h['natoms']}", k, entries["natoms"][2])
        if "units" in entries:
            self.units, self.units_line = entries["units"][0], entries["units"][2]
        h["units"], h["units_line"] = self.units, self.units_line
        if "time" in entries:
            h["time"] = self.number(entries["time"], "time", k)
        self.boundary(h, entries["boundary"], k)
        self.box(h, entries["box"], k)
        value, _, line = entries["keywords"]
        h["columns"], h["columns_line"] = _flow_list(value), line
        if not h["columns"]:
            raise self.err(f"expected the column names 'keywords: [ id, type, x, ... ]', found {_quote(value)}", k,
                           line)
        if "thermo" in entries:
            h["thermo"] = _thermo(entries["thermo"][1])

    def integer(self, entry, key, k):
        value, _, line = entry
        try:
            v = int(value)
        except ValueError:
            raise self.err(f"expected an integer for '{key}', found {_quote(value)}", k, line) from None
        if not -2**63 <= v < 2**63:  # LAMMPS steps and counts are 64-bit (bigint)
            raise self.err(f"expected a 64-bit integer for '{key}', found {_quote(value)}", k, line)
        return v

    def number(self, entry, key, k):
        value, _, line = entry
        try:
            v = float(value)
        except ValueError:
            v = float("nan")
        if not np.isfinite(v):  # NaN stands for 'no time' inside: a written one is damage
            raise self.err(f"expected a finite number for '{key}', found {_quote(value)}", k, line)
        return v

    def boundary(self, h, entry, k):
        """Six flags (lo, hi of x, y, z) to the text dump's three ('pp', 'fs', ...)."""
        value, _, line = entry
        flags = _flow_list(value)
        if len(flags) != 6 or not set(flags) <= _BOUNDARY:
            raise self.err(f"expected six boundary flags such as '[ p, p, p, p, f, f, ]', found {_quote(value)}",
                           k, line)
        h["boundary"] = [flags[i] + flags[i + 1] for i in (0, 2, 4)]
        h["periodic"] = tuple(f == "pp" for f in h["boundary"])

    def box(self, h, entry, k):
        """Three '[ lo, hi ]' rows (the bounding box) and, for a triclinic box, '[ xy, xz, yz ]'."""
        _, items, line = entry
        if len(items) not in (3, 4):
            raise self.err(f"expected 3 box rows '- [ lo, hi ]' (and '- [ xy, xz, yz ]' for a triclinic box), "
                           f"found {len(items)}", k, line)
        rows = [self.floats(item, 2 if j < 3 else 3, k, line + 1 + j, f"the {'xyz'[j]} bounds" if j < 3
                            else "the tilt factors xy xz yz") for j, item in enumerate(items)]
        for t, name in zip(rows[3] if len(rows) == 4 else (), ("xy", "xz", "yz")):
            if not abs(t) <= MAX_LENGTH:
                raise self.err(f"the tilt factor {name} = {t:g} is not finite or lies beyond {MAX_LENGTH:.0e} "
                               "(wrong units?)", k, line + 4)
        for j, (lo, hi) in enumerate(rows[:3]):
            with np.errstate(over="ignore", invalid="ignore"):
                ok = np.isfinite(hi - lo) and hi - lo > 0 and max(abs(lo), abs(hi)) <= MAX_LENGTH
            if not ok:
                raise self.err(f"the {'xyz'[j]} bounds {lo:g} {hi:g} do not give a finite, positive box length",
                               k, line + 1 + j)
        if len(rows) == 4:
            h["box"], h["tilt"] = triclinic_from_bounds([r + [t] for r, t in zip(rows[:3], rows[3])])
        else:
            h["box"], h["tilt"] = np.array(rows, dtype=np.float64), np.zeros(3)

    def floats(self, item, n, k, line, what):
        parts = _flow_list(item) if item.startswith("[") and item.endswith("]") else []
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            vals = []
        if len(vals) != n:
            raise self.err(f"expected {n} numbers '[ {', '.join(['v'] * n)} ]' for {what}, found "
                           f"{_quote('- ' + item)}", k, line)
        return vals

    def data(self, h, k):
        """Skip the ``natoms`` data lines (counted, not parsed) and the closing '...'."""
        n = h["natoms"]
        found = self.s.skip_lines(n)
        self.line += found
        if found < n:
            raise _Truncated(f"frame {k} is truncated ({found} of {n} data lines)")
        end = self.s.readline(_LINE_MAX)
        if not end or (not end.endswith(b"\n") and end.strip() in (b".", b"..")):
            raise _Truncated(f"frame {k} is truncated (the '...' that closes it is missing)")
        self.line += 1
        text = end.decode("ascii", "replace").strip()
        if text == "...":
            return
        if text.startswith("- ["):
            raise self.err(f"more data lines than 'natoms: {n}' announced: expected the '...' that closes frame "
                           f"{k}, found {_quote(text)}", k)
        short = self.short(h, k)
        if short is not None:
            raise short
        raise self.err(f"expected the '...' that closes frame {k} after its {n} data lines, found {_quote(text)}", k)

    def short(self, h, k):
        """The error for a frame with fewer data lines than ``natoms`` (its '...' and the next frame were
        counted as data lines), naming the first line that is no data line; None if there is none. Only
        on this error path are the lines read again."""
        self.s.seek(h["data_offset"])
        raw, _ = self.s.read_lines(h["natoms"])
        for j, line in enumerate(raw.split(b"\n")[: h["natoms"]]):
            text = line.decode("ascii", "replace").strip()
            if not text.startswith("- ["):
                return self.err(f"fewer data lines than 'natoms: {h['natoms']}' announced: found {_quote(text)} "
                                f"after {j} data line(s)", k, h["data_line"] + j)
        return None


def _flow_list(text):
    """The items of a one-line YAML list '[ a, b, c, ]' (LAMMPS ends it with ', ]'); [] if not one."""
    text = text.strip()
    if not (text.startswith("[") and text.endswith("]")):
        return []
    items = [v.strip() for v in text[1:-1].split(",")]
    return items[:-1] if items and not items[-1] else items


def _thermo(items):
    """{keyword: value} of a 'thermo:' entry ('- keywords: [...]', '- data: [...]'), numbers as floats."""
    got = dict(item.partition(":")[::2] for item in items)
    keys, values = _flow_list(got.get("keywords", "")), _flow_list(got.get("data", ""))
    out = {}
    for key, v in zip(keys, values):
        try:
            out[key] = float(v)
        except ValueError:
            out[key] = v
    return out
