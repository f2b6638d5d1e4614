"""The simplest formats for in-house codes: column tables (CSV / whitespace) and NumPy ``.npz``.

Tables: one header line naming the columns (the LAMMPS names: ``x y z vx vy
vz`` plus ``radius`` or ``diameter``, optionally ``id type mass``; a leading
``#`` is allowed, and ``#`` lines above it), then one row per particle,
separated by commas, semicolons (decimal commas then), tabs or blanks. A
``frame``, ``timestep`` or ``time`` column (any case) splits the rows into
frames (consecutive equal values). Names as other codes export them ('Position X',
'Points:0', 'VX') are recognised where unambiguous, with a warning
(:func:`~neqdiag.io.columns.recognise_columns`). ``--columns`` maps other names, or numbers
the columns (from 1) of a table without a header line. A table is read whole, so keep multi-frame tables small (H5MD is the
format for long runs).

``.npz``: arrays ``positions`` (N, 3) or (F, N, 3), ``velocities`` (same),
``diameters`` (scalar, (N,) or (F, N)), ``box`` (3, 2) or (F, 3, 2),
optional ``periodic`` (3,) bool, ``time`` (F,) [s], ``timestep`` (F,),
``ids``, ``masses``; all SI unless a string array ``units`` names a LAMMPS
unit style.

Neither carries a box unless the npz has one: ``box`` option [m], else the
particles' bounding box with a warning.
"""

import re
import warnings
import zipfile
import zlib

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import NO_VELOCITIES, Snapshot
from ..units import get_units
from . import register
from ._base import IndexedReader
from ._parse import HAVE_FAST_PARSER, TableError, parse_table, quiet, skip_lines
from ._stream import ByteStream
from .box import periodic_flags
from .checks import drifted_in, first_duplicate
from .columns import UNIT_IN_NAME, VELOCITY, apply_mapping, diameters_and_masses, needed_columns, recognise_columns
from .lammps import FrameInfo
from .lammps_index import CR_ONLY, cr_only
from .precision import detect_digits, printed_quanta
from .lammps_block import spread_rows
from .unit_strings import DIMENSIONS, unit_of

__all__ = ["TableReader", "NpzReader"]

_FRAME_KEYS = ("frame", "timestep", "time")

# the kind of quantity of the columns whose names may end in a unit (columns.UNIT_IN_NAME)
_QUANTITY = {**{c: "length" for c in ("x", "y", "z", "xu", "yu", "zu", "radius", "diameter")},
             **{c: "velocity" for c in ("vx", "vy", "vz")}, "mass": "mass", "time": "time", "density": "density"}


def _is_number(token):
    try:
        float(token)
    except ValueError:
        return False
    return True


# a digit and a Fortran double-precision exponent letter before the exponent's sign or digits
_FORTRAN_EXPONENT = re.compile(rb"(\d\.?)[dD](?=[-+]?\d)")

# separators as blanks for the C parser; with ';' a comma is a decimal comma
_BLANKS = {",": bytes.maketrans(b",", b" "), ";": bytes.maketrans(b";,", b" ."), "\t": bytes.maketrans(b"\t", b" ")}


def _separators_fit(body, sep, ncols):
    """Whether every line of ``body`` holds ncols - 1 separators ``sep`` (ncols with one at its end) and no
    empty field: as blanks for the C parser, an empty field would vanish and a blank in place of a
    separator would pass, both read with the row's columns shifted, where the line-by-line path refuses
    them."""
    a = np.frombuffer(body, np.uint8)
    at_sep = a == sep[0]
    # an empty field: a separator first, after another or after a line end (numpy: bytes' two-byte searches
    # ran at 0.8 GB/s here, on text where every tenth byte is the separator)
    if at_sep[0] or np.any(at_sep[1:] & (at_sep[:-1] | (a[:-1] == 10))):
        return False
    if b" " not in body and (sep == b"\t" or b"\t" not in body):
        return True  # no blank to stand for a separator: a lost one joins two numbers, which do not parse
    ends = np.flatnonzero(a == 10)
    if not ends.size or ends[-1] != a.size - 1:
        ends = np.append(ends, a.size)  # an unterminated last line
    at = np.flatnonzero(at_sep)
    count = np.diff(np.searchsorted(at, ends), prepend=0)
    if np.all(count == ncols - 1):
        return True
    if not np.all((count == ncols - 1) | (count == ncols)):
        return False
    # a separator at the end of a line makes no field (spreadsheets write one): lines of ncols end in it
    # (behind up to 3 blanks or a CR; more: the other path)
    j = ends[count == ncols] - 1
    for _ in range(3):
        j = np.where((j > 0) & np.isin(a[np.maximum(j, 0)], (9, 13, 32)), j - 1, j)
    return bool(np.all(a[np.maximum(j, 0)] == sep[0]))


def _sampled(n):
    """The rows (of ``n``) whose printed velocities give their format: the first 200 and SPREAD_LINES
    spread evenly over all (exact speeds first, as moving-wall particles at 0.5 m/s, gave '%.1f' from
    the first rows alone, and the others quanta 10^5 times too large)."""
    return sorted(set(range(min(n, 200))) | set(spread_rows(n).tolist()))


def _lines_at(body, rows):
    """{row: its text} for the sorted line numbers ``rows`` of ``body`` (one pass up to the last)."""
    out, at, j = {}, 0, 0
    for r in rows:
        if r > j:  # to line r: newlines counted by the C parser (this path runs only with it)
            at, found = skip_lines(body, at, r - j)
            if found < r - j or at >= len(body):
                return out
            j = r
        end = body.find(b"\n", at)
        out[r] = body[at:len(body) if end < 0 else end].decode("ascii", "replace")
    return out


def _head_lines(body, n):
    """The first ``n`` lines of ``body`` (bytes.split with a maxsplit copies the whole rest as its last item)."""
    out, at = [], 0
    while len(out) < n and at < len(body):
        end = body.find(b"\n", at)
        end = len(body) if end < 0 else end
        out.append(body[at:end])
        at = end + 1
    return out


def _row_separator(row):
    """The separator of a row of numbers: ';' (decimal commas may follow), ',', else blanks and tabs."""
    return ";" if ";" in row else "," if "," in row else None


def _split(row, sep):
    """The fields of ``row`` at ``sep`` (None: blanks and tabs), stripped; a ',' or ';' at the end of the
    row makes no field (spreadsheets write one)."""
    out = [t.strip() for t in row.split(sep)] if sep else row.split()
    return out[:-1] if sep in (",", ";") and len(out) > 1 and not out[-1] else out


def _fields(row):
    """The fields of a row of numbers, its separator found from the row (decimal commas as points)."""
    sep = _row_separator(row)
    return _split(row.replace(",", ".") if sep == ";" else row, sep)


def _unquoted(body, sep):
    """The rows without their quotes. A quoted field may hold the separator (RFC 4180; pandas quotes a text
    ``"glass, coarse"``, a decimal-comma locale's export with commas between fields quotes ``"0,0062"``): split
    as it stands, it was two fields, and the row was refused. Inside quotes a comma becomes a point (a decimal
    comma's number; in a text column, read as no number, nothing is lost) and another separator a blank."""
    if sep:
        s = sep.encode()
        if re.search(rb'"[^"\n]*' + re.escape(s) + rb'[^"\n]*"', body):
            inner = b"." if s == b"," else b" "
            body = re.sub(rb'"([^"\n]*)"', lambda m: m.group(1).replace(s, inner), body)
    return body.replace(b'"', b"")


def _numbered_example(n):
    names = ["x", "y", "z", "vx", "vy", "vz", "radius"]
    return ",".join(f"{name}={j + 1}" for j, name in enumerate(names[:max(n, 3)]))


def _bounding_box(path, pos, d, frame=None):
    if not len(pos):  # nothing to take a box from
        raise InputError("a frame without particles needs a box, which the file does not give: pass --box XLO XHI "
                         "YLO YHI ZLO ZHI", path=path, frame=frame)
    r = 0.5 * float(np.max(d))
    box = np.column_stack([pos.min(axis=0) - r, pos.max(axis=0) + r])
    warnings.warn(f"{path}: the file carries no box; taking the particles' bounding box "
                  f"{np.round(box, 6).tolist()} m (give --box XLO XHI YLO YHI ZLO ZHI)", stacklevel=4)
    return box


@register
class TableReader(IndexedReader):
    """Column-mapped CSV or whitespace tables."""

    format = "table"
    extensions = (".csv", ".tsv", ".txt", ".dat")
    options = ("box", "periodic", "units", "lj_scales", "diameter", "type_diameter", "type_density", "columns",
               "need_velocity")

    def __init__(self, path, *, box=None, periodic=None, units="si", lj_scales=None, diameter=None,
                 type_diameter=None, type_density=None, columns=None, need_velocity=True):
        self.path = str(path)
        self.box = None if box is None else np.asarray(box, float).reshape(3, 2)
        self.periodic = periodic_flags(periodic) or (False, False, False)
        self.units = get_units(units, lj_scales=lj_scales)
        self.opts = dict(diameter=diameter, type_diameter=type_diameter, type_density=type_density)
        self.columns = {k: str(v) for k, v in (columns or {}).items()}  # a column number may come as an int
        self.need_velocity = need_velocity
        self._frames = None

    @staticmethod
    def guess_can_open(path):
        return False  # by extension only: a table has no signature

    def _load(self):
        if self._frames is not None:
            return self._frames
        with ByteStream(self.path) as s:
            raw = s.readline()
            line = 1
            while raw and not raw.strip():
                raw, line = s.readline(), line + 1
            raw, body = raw.removeprefix(b"\xef\xbb\xbf"), b""  # Excel's "CSV UTF-8" starts with a byte-order mark
            if cr_only(raw):  # no LF: the whole file came as one "line"
                raise InputError(CR_ONLY, path=self.path, line=line)
            if raw.lstrip().startswith(b"#"):
                raw, line, body = self._header_after_comments(s, raw, line)
            body += s.read_lines(1 << 62)[0]
        try:  # the names may be UTF-8 ('µm'); the rows are numbers
            head = raw.decode("utf-8").strip().lstrip("#").strip()
        except UnicodeDecodeError:
            raise InputError("not a text table (binary or content that is not UTF-8 text)", path=self.path,
                             line=line) from None
        if not head:
            raise InputError("empty file: no header line naming the columns", path=self.path)
        head, body, line, unnamed = self._numbered(head, raw, body, line)
        # commas; semicolons (spreadsheets of locales with decimal commas); tabs (names may hold spaces); blanks
        sep = next((c for c in (",", ";", "\t") if c in head), None)
        if sep == "\t" and not any(len(c.split()) > 1 for c in head.split("\t")):
            sep = None  # tabs between names without blanks: any blanks separate (aligned columns, blank rows)
        cols = [c.strip().strip("\"'").strip() for c in head.split(sep)]  # ParaView quotes its names
        if sep in (",", ";") and len(cols) > 1 and not cols[-1]:
            cols = cols[:-1]  # a separator at the end of the header line: no column
        twice = next((c for c in cols if c and cols.count(c) > 1), None)
        if twice is not None:
            raise InputError(f"the header names the column {twice!r} twice", path=self.path, line=line)
        named = list(cols)
        cols = apply_mapping(cols, self.columns, self.path, None, line or None)  # 0: no header line
        if not getattr(self, "_numbered_names", False):
            cols = self._recognised(cols, line)
        self._scales = self._name_units(named, cols, line)
        self._named = dict(zip(cols, named))  # neqdiag's name -> the file's, for messages
        try:
            names, pos_set = needed_columns(cols, need_velocity=self.need_velocity)
        except ValueError as exc:
            hint = ("; a table without a header line: name its columns by number, e.g. --columns "
                    f"{_numbered_example(unnamed)}" if unnamed else "")
            # a table without a header line has no line that names its columns (``line`` is 0 there)
            raise InputError(f"{exc}{hint}", path=self.path, line=line or None) from None
        # frame / timestep / time in any case ('Time', as exports name it); with a step, the time gives times
        lower = [UNIT_IN_NAME.sub("", c).strip().lower() for c in cols]  # 'Time (s)' is a time too
        found = {k: cols[lower.index(k)] for k in _FRAME_KEYS if k in lower}
        if found.get("time", "time") != "time":
            self._scales.update(self._name_units([found["time"]], ["time"], line))
        key = next((k for k in _FRAME_KEYS if k in found), None)
        if key is None:
            like = next((c for c in cols if c.lower().startswith(_FRAME_KEYS)), None)
            if like is not None:  # 'Time (s)', 'Timestep [-]': rows of several frames would be pooled into one
                canon = next(k for k in ("timestep", "frame", "time") if like.lower().startswith(k))
                warnings.warn(f"{self.path}: the column {like!r} is not used to split the rows into frames (read "
                              f"as one frame); to split them: --columns {canon}={like!r}", stacklevel=4)
        times = found.get("time") if key in ("frame", "timestep") else None
        use = [cols.index(c) for c in names] + ([cols.index(found[key])] if key else []) + \
              ([cols.index(times)] if times else [])
        if b'"' in body:  # every field quoted (csv.QUOTE_ALL, some exporters): the numbers inside
            body = _unquoted(body, sep)
        if (b"D" in body or b"d" in body) and _FORTRAN_EXPONENT.search(body):
            # Fortran's 'D' exponent (write(*,'(D24.16)')): 1.5D-03 is 1.5E-03
            body = _FORTRAN_EXPONENT.sub(rb"\1E", body)
        int_at = {j: c for j, c in enumerate(names + ([key] if key else [])) if c in ("id", "frame", "timestep")}
        fast = self._fast_rows(body, sep, len(cols), use, int_at)
        if fast is not None:
            data, ints_at, rows = fast
            data_rows = range(len(data))
        else:
            data, ints_at, rows, data_rows = self._slow_rows(body, sep, cols, use, int_at, line)
        if not len(data):
            raise InputError("no particle rows after the header", path=self.path)
        self._lines = line + 1 + np.asarray(data_rows)  # the file line of each parsed row
        bad = ~np.isfinite(data)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InputError(f"non-finite value in column {(names + [key] + ['time'])[c]}", path=self.path,
                             line=int(self._lines[r]))
        ints = {int_at[j]: v for j, v in ints_at.items()}
        # the printed tokens of each velocity column, by field (an empty field elsewhere keeps its place)
        # the first rows and rows spread evenly over the rest (exact speeds first, as moving-wall
        # particles at 0.5 m/s, read '%.1f' from the first rows alone)
        picked = [data_rows[i] for i in _sampled(len(data_rows))]
        sample = [[t.strip() for t in r.split(sep)] if sep else r.split()
                  for r in (rows[j].split("#", 1)[0] for j in picked)]
        fmts = {c: detect_digits([t[cols.index(c)].encode() for t in sample if len(t) > cols.index(c)])
                for c in VELOCITY if c in cols}
        if key:
            keys = ints.get(key, data[:, len(names)])  # steps and frame numbers exactly (time as read)
            cut = np.flatnonzero(np.diff(keys) != 0) + 1
            if found[key] != key and len(data) > 1 and len(cut) >= len(data) / 2:
                # 'Time' found by its name in another case but changing on most rows: a quantity per particle,
                # not the frame's time (frames of one particle each would mean nothing)
                warnings.warn(f"{self.path}: the column {found[key]!r} changes on most rows: not taken for the "
                              f"frame's {key} (read as one frame; --columns {key}={found[key]!r} splits them)",
                              stacklevel=4)
                key = times = None
        if key:
            starts = np.concatenate([[0], cut])
            ends = np.concatenate([cut, [len(data)]])
            self._grouped(keys, key, starts)
        else:
            starts, ends = np.array([0]), np.array([len(data)])
        ids = ints.get("id")
        self._times = data[starts, -1] if times else None  # a frame's time: that of its first row
        self._frames = [(data[a:b, : len(names)], keys[a] if key else None, int(self._lines[a]),
                         None if ids is None else (ids[a:b], a)) for a, b in zip(starts, ends)]
        self._names, self._pos_set, self._key, self._fmts = names, pos_set, key, fmts
        self._header = " ".join(cols)
        if getattr(self, "_numbered_names", False):
            self._header += " (as --columns names them: the file holds no names)"
        return self._frames

    def _recognised(self, cols, line):
        """``cols`` with the columns named as other codes name them ('Position X', 'Points:0', 'VX') read as
        neqdiag's (:func:`~neqdiag.io.columns.recognise_columns`), said once: a guess the user may overrule."""
        auto = recognise_columns(cols, sizes_given=self.opts["diameter"] is not None or bool(self.opts["type_diameter"]))
        if not auto:
            return cols
        said = ", ".join(f"{name!r} as {canon}" for canon, name in sorted(auto.items(), key=lambda i: cols.index(i[1])))
        warnings.warn(f"{self.path}: reading the column{'s' if len(auto) > 1 else ''} {said} (names as other codes "
                      "write them; --columns NAME=COLUMN maps them otherwise, and --columns other=COLUMN keeps a "
                      "column from being read)", stacklevel=5)
        return apply_mapping(cols, auto, self.path, None, line)

    def _name_units(self, named, cols, line):
        """{canonical column: SI value of its unit} where the header name ends in a unit, as exports write
        them ('Position X (mm)', 'Velocity X [m/s]', 'Diameter (µm)'); those columns are converted by it, the
        others follow --units. A unit of the wrong kind (a position in 'm/s') is refused; one that does not
        read ('x (local)') is said and left to --units."""
        out = {}
        for name, c in zip(named, cols):
            kind = _QUANTITY.get(c)
            m = UNIT_IN_NAME.search(name) if kind else None
            if m is None or not re.search(r"[^\W\d_]", m.group(1)):
                continue  # no unit, or an index ('c_vel[1]', 'v(2)' as LAMMPS-style names write them)
            try:
                factor, dims = unit_of(m.group(1))
            except NeqdiagError:
                warnings.warn(f"{self.path}: the unit {m.group(1)!r} in the column name {name!r} is not read: "
                              f"its values are taken in the --units style ({self.units.name})", stacklevel=5)
                continue
            if dims != DIMENSIONS[kind]:
                raise InputError(f"the column {name!r} is read as {c}, a {kind}, but its name gives the unit "
                                 f"{m.group(1)!r}, not one of {kind}", path=self.path, line=line)
            out[c] = factor
        return out

    def _scale(self, names, base):
        """The SI value of a unit of each column of ``names``: from its header name, else ``base``."""
        return np.array([self._scales.get(c, base) for c in names])

    def _numbered(self, head, raw, body, line):
        """(header, body, its line, unnamed) where the file has no header line naming its columns.

        A first line of numbers is a row: with ``--columns`` by number (``x=1,y=2,...``, as for old
        binary dumps) the columns are named ``1`` to ``N`` and that line is read as data; without, the
        error says how to name them. A comment line above rows of another width (Yade's ``#format
        x_y_z_r``) is no header either where the columns are given by number. ``unnamed``: the width of the
        rows where the header may be no header (the error on missing columns then gives the same hint), else 0.
        """
        rows = _head_lines(body, 64)
        first = next((r.split(b"#", 1)[0].strip() for r in rows if r.split(b"#", 1)[0].strip()), b"")
        fields, head_fields = _fields(first.decode("ascii", "replace")), _fields(head)
        numeric = all(_is_number(t) for t in head_fields) and len(head_fields) > 1
        comment = raw.lstrip().startswith(b"#")
        by_number = bool(self.columns) and all(str(v).isdigit() for v in self.columns.values())
        if numeric and not by_number:
            raise InputError("no header line naming the columns: the first line holds numbers; name the columns "
                             f"by number in their order, e.g. --columns {_numbered_example(len(head_fields))}",
                             path=self.path, line=line)
        other_width = comment and fields and len(fields) != len(head_fields)
        if by_number and (numeric or other_width):
            width = head_fields if numeric else fields
            sep = _row_separator(head if numeric else first.decode("ascii", "replace"))
            names = (sep or " ").join(str(j + 1) for j in range(len(width)))
            self._numbered_names = True
            if numeric:  # that line is the first row
                return names, raw + body, line - 1, False
            return names, body, line, False
        return head, body, line, len(fields) if other_width else 0

    def _fast_rows(self, body, sep, ncols, use, int_at):
        """(values of the ``use`` columns, {index in use: int64 values}, the rows the precision sample reads as text, {row: text}) by the
        C parser, the separators turned into blanks (decimal commas into points); None where the rows need
        the line-by-line path: comments, blank or empty fields, a value that is not a number, an integer
        column beyond 2^53, any row of another field count (that path says which line and why).

        A million rows read in a half to a third of the time of the other path (np.loadtxt, the ints again).
        """
        if not HAVE_FAST_PARSER or not body or b"#" in body:
            return None
        if sep is not None and not _separators_fit(body, sep.encode(), ncols):
            return None
        buf = body.translate(_BLANKS[sep]) if sep in _BLANKS else body
        n = buf.count(b"\n") + (not buf.endswith(b"\n"))
        try:
            table, _ = parse_table(buf, n, ncols)
        except TableError:
            return None
        data = table[:, use]
        ints = {}
        for j in int_at:  # exact where integral below 2^53 (a float64 parse of such a token is exact)
            v = data[:, j]
            if not np.all((v == np.round(v)) & (np.abs(v) < 2.0**53)):
                return None
            ints[j] = v.astype(np.int64)
        # the rows the precision sample reads (_sampled), as printed: {row: text}
        lines = _lines_at(body, _sampled(len(data)))
        return data, ints, {j: r.replace(",", ".") if sep == ";" else r for j, r in lines.items()}

    def _slow_rows(self, body, sep, cols, use, int_at, line):
        """The rows line by line (np.loadtxt): comments, blank lines, and each fault named by its line.
        Returns (values of the ``use`` columns, {index in use: int64}, the rows as text, the indices of
        the rows that hold values)."""
        data_rows = []  # the rows that hold values (loadtxt skips blank lines and whole-line comments)
        try:
            text = body.decode("ascii")
        except UnicodeDecodeError as exc:  # the rows hold numbers: a byte beyond ASCII is damage
            raise InputError(f"byte 0x{body[exc.start]:02x} in a row of numbers (binary data or text that is "
                             "not ASCII)", path=self.path, line=line + 1 + body.count(b"\n", 0, exc.start)) from None
        try:
            if sep == ";":  # '0,25' there is 0.25 (a decimal comma); a comma cannot separate anything else
                text = text.replace(",", ".")
            rows = text.splitlines()
            data_rows = [j for j, r in enumerate(rows) if r.split("#", 1)[0].strip()]
            self._check_fields(rows, data_rows, sep, len(cols), line)
            if not data_rows:
                # said here, not by loadtxt's "input contained no data" warning (which a reader thread's
                # quiet() could not silence)
                raise InputError("no particle rows after the header", path=self.path)
            with quiet():
                data = np.loadtxt(rows, delimiter=sep, usecols=use, ndmin=2, comments="#")
        except (ValueError, UnicodeDecodeError) as exc:
            raise self._parse_error(exc, data_rows, cols, line) from None
        self._lines = line + 1 + np.array(data_rows)  # for the integer checks' lines
        ints = {j: self._integers(rows, sep, use[j], data[:, j], c) for j, c in int_at.items()}
        return data, ints, rows, data_rows

    @staticmethod
    def _header_after_comments(s, raw, line):
        """(header line, its number, the lines read past it) where the file starts with '#' lines: a line
        after them that is not data is the header ('# written by ...' above 'x,y,z,...'); else the last of
        them with as many fields as the first row (np.savetxt's header= of several lines), else the first."""
        block = [(raw, line)]
        nxt, at = s.readline(), line + 1
        while nxt and (not nxt.strip() or nxt.lstrip().startswith(b"#")):
            if nxt.strip():
                block.append((nxt, at))
            nxt, at = s.readline(), at + 1
        first = nxt.split(b"#", 1)[0].strip()
        if first and not _is_number(first.replace(b";", b" ").replace(b",", b" ").split()[0]):
            return nxt, at, b""  # the header itself, after the comments
        if not first:
            return raw, line, b"".join(r for r, _ in block[1:]) + nxt
        for cand, ln in block:  # the first as wide as the rows (names above a units line, say)
            text = cand.lstrip().lstrip(b"#").strip()
            sep = next((c for c in (b",", b";", b"\t") if c in text), None)
            n = len(text.split(sep) if sep else text.split())
            if n > 1 and n == len(first.split(sep) if sep else first.split()):
                # the lines between it and the data are comments too: kept, as loadtxt skips them
                return cand, ln, b"".join(r for r, l2 in block if l2 > ln) + nxt
        return raw, line, b"".join(r for r, _ in block[1:]) + nxt

    def _parse_error(self, exc, data, cols, line):
        """loadtxt's 'at row R, column C' (R among the ``data`` rows from 0, C from 1) as the file line and the
        column's name."""
        m = re.search(r"'(.*)' to \w+ at row (\d+), column (\d+)", str(exc))
        if m is None or int(m.group(2)) >= len(data):
            return InputError(f"rows do not parse as {len(cols)} numeric columns ({exc})", path=self.path)
        c = int(m.group(3))
        name = f" ({cols[c - 1]})" if 0 < c <= len(cols) else ""
        hint = ""
        if 0 < c <= len(cols) and cols[c - 1] == "type":  # a type's name ('glass'): tables take numbers
            hint = (f"; a table's types are integers: write them so, or keep this column out (--columns "
                    f"other={self._named.get('type', 'type')}); XYZ files may name their species")
        elif re.fullmatch(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?", m.group(1)):  # '0,001': a decimal-comma locale's export
            hint = ("; a decimal comma? it is read in ';'-separated tables only (as such locales export CSV): "
                    "save the table with ';', or turn the commas into points (sed 's/,/./g')")
        return InputError(f"column {c}{name} holds {m.group(1)[:40]!r}, not a number{hint}", path=self.path,
                          line=line + 1 + data[int(m.group(2))])

    def _check_fields(self, rows, data, sep, n, line):
        """Refuse a row (of the ``data`` rows) with another number of fields than the header names.

        On the first row: blank-separated names with spaces in them ('Position X') would shift every
        column silently. On any later one: a field too many or too few (a value written twice, a
        line cut and joined) shifts that row's columns, which loadtxt reads without a word where the
        columns it takes are still there.
        """
        if not data:
            return
        # separators counted per row in C; the rows that differ are looked at closely (a separator
        # at the end, '#' comments)
        fields = np.fromiter(((rows[j].count(sep) + 1) if sep else len(rows[j].split()) for j in data),
                             np.int64, len(data))
        for k in np.flatnonzero(fields != n):
            j = data[k]
            got = _split(rows[j].split("#", 1)[0], sep)
            if len(got) == n:
                continue
            hint = ": names with blanks in them? separate the columns by commas or tabs" \
                if sep is None and k == 0 else ""
            raise InputError(f"the header names {n} columns but this row has {len(got)} fields{hint}",
                             path=self.path, line=line + 1 + j)

    def _grouped(self, keys, key, starts):
        """Refuse rows of one frame that are not together (0, 1, 0, 1, ...: every row its own frame).

        A frame number that comes back is such a table; a step or time may come back once (a run
        continued from a restart dumps that step again), but not for most runs.
        """
        values = keys[starts]
        distinct = len(np.unique(values))
        if (key == "frame" and distinct < len(values)) or len(values) > 2 * distinct:
            seen, back = set(), None
            for j, v in enumerate(values.tolist()):
                if v in seen:
                    back = j
                    break
                seen.add(v)
            raise InputError(f"the rows of one {key} are not together: {key} {values[back]} comes back after "
                             f"others ({len(values)} runs of rows for {distinct} values); sort the table by {key}",
                             path=self.path, line=int(self._lines[starts[back]]))

    def _integers(self, rows, sep, at, values, name):
        """Column ``name`` (ids, steps, frame numbers) as exact integers: read again as int64 (through
        float64, ids above 2^53 collapsed into duplicates), or from ``values`` where they are printed as
        floats ("12.0") and are integers below 2^53."""
        try:
            with quiet():
                return np.loadtxt(rows, delimiter=sep, usecols=[at], ndmin=1, comments="#", dtype=np.int64)
        except OverflowError:
            raise InputError(f"column {name} holds integers beyond 64 bits", path=self.path) from None
        except ValueError:
            pass
        wrong = (values != np.round(values)) | (np.abs(values) >= 2.0**53)
        if wrong.any():
            r = int(np.argmax(wrong))
            raise InputError(f"column {name} holds {values[r]:.17g}, not a 64-bit integer (nor, printed as a float, "
                             "an integer below 2^53)", path=self.path, line=int(self._lines[r]))
        return values.astype(np.int64)

    def _unique(self, ids):
        """The frame's ids (given with the table row of the frame's first), refused where one repeats (as
        in text dumps)."""
        if ids is None:
            return None
        ids, a = ids
        if (dup := first_duplicate(ids)) is not None:
            j, first = dup
            raise InputError(f"duplicated particle id {int(ids[j])} (also on line {self._lines[a + first]})",
                             path=self.path, line=int(self._lines[a + j]))
        return ids

    def index(self):
        frames = self._load()
        out = []
        for k, (d, kv, ln, _) in enumerate(frames):
            step = int(kv) if self._key in ("frame", "timestep") else -1
            t = float(kv) if self._key == "time" else float(self._times[k]) if self._times is not None else np.nan
            t *= self._scales.get("time", self.units.time)
            out.append(FrameInfo(self.path, k, -1, ln, step, len(d), t))
        return out

    def _frame(self, info):
        data, _, line, ids = self._load()[info.index]  # a worker's reader has not indexed the file
        ids = self._unique(ids)
        col = {c: data[:, j] for j, c in enumerate(self._names)}
        u, n = self.units, len(data)
        try:
            d, m = diameters_and_masses(col, n, **self.opts)
        except ValueError as exc:
            raise InputError(str(exc), path=self.path, frame=info.index, line=line - 1) from None
        pos = np.column_stack([col[c] for c in self._pos_set]) * self._scale(self._pos_set, u.length)
        v_scale = self._scale(VELOCITY, u.velocity)
        vel = (np.column_stack([col[c] for c in VELOCITY]) if all(c in col for c in VELOCITY)
               else np.zeros((n, 3))) * v_scale
        size = "radius" if "radius" in col else "diameter" if "diameter" in col else None
        d_scale = self._scales.get(size, u.length)
        d = d * d_scale
        if m is not None and "mass" in col:
            m = m * self._scales.get("mass", u.mass)
        elif m is not None:  # from a density (its name's unit, else --units) times the volume of a diameter
            rho_scale = self._scales.get("density", u.mass / u.length**3) if "density" in col else u.mass / u.length**3
            m = m * d_scale**3 * rho_scale
        if self.box is not None:
            box, pos = self.box, drifted_in(pos, self.box, self.periodic, d, self.path, "tables")
        else:
            box = _bounding_box(self.path, pos, d)
        attrs = {"columns": self._header}
        if not all(c in col for c in VELOCITY):
            attrs[NO_VELOCITIES] = True
        if len(self._fmts) == 3 and all(self._fmts.values()):
            q, attrs["printed_precision"] = printed_quanta(np.column_stack([col[c] for c in VELOCITY]),
                                                           [self._fmts[c] for c in VELOCITY])
            attrs["velocity_quantum"] = q * v_scale
            if any(c in self._scales for c in VELOCITY):  # printed in the names' unit, not in --units
                attrs["velocity_printed_in"] = "the column names' units"
        try:
            return Snapshot(positions=pos, velocities=vel, diameters=d, box=box, periodic=self.periodic,
                            time=info.time, timestep=info.timestep, masses=m, ids=ids, units=u.name,
                            source=f"{self.path}, frame {info.index}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {info.index}", ""), path=self.path,
                             frame=info.index) from None


# the arrays an archive may hold (others are left alone)
_NPZ_ARRAYS = ("positions", "velocities", "diameters", "masses", "ids", "box", "time", "timestep", "periodic", "units")


@register
class NpzReader(IndexedReader):
    """NumPy ``.npz`` archives with the arrays listed in the module docstring."""

    format = "npz"
    extensions = (".npz",)
    options = ("box", "periodic", "units", "lj_scales", "need_velocity")

    def __init__(self, path, *, box=None, periodic=None, units="si", lj_scales=None, need_velocity=True):
        self.path = str(path)
        with open(self.path, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04" and magic[:1] != b"\x93":  # a zip archive (.npz) or a .npy array
            raise InputError("not a NumPy .npz archive (not a zip file)", path=self.path)
        try:
            self._z = np.load(self.path, allow_pickle=False)
        except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:  # cut short, a damaged directory
            raise InputError(f"not a NumPy .npz archive, or a damaged one ({exc})", path=self.path) from None
        if not isinstance(self._z, np.lib.npyio.NpzFile):
            raise InputError("a .npy file holds one array; save an .npz archive (np.savez) with positions, "
                             "velocities and diameters", path=self.path)
        try:
            self._check(box, periodic, units, lj_scales, need_velocity)
        except BaseException:
            self._z.close()  # refused: the archive's file is not left open
            raise

    def _array(self, name):
        """The array ``name``: numbers (a clear error for pickled objects and text), ``units`` a string."""
        try:
            self._check_declared(name)
            v = self._z[name]
        except ValueError as exc:  # allow_pickle=False: an object array; else a damaged .npy header
            what = ("holds Python objects (a pickled array); save numbers" if "pickle" in str(exc)
                    else f"cannot be read ({exc})")
            raise InputError(f"'{name}' {what}", path=self.path) from None
        except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as exc:  # a bad CRC, a member cut short
            raise InputError(f"'{name}': damaged archive member ({exc})", path=self.path) from None
        kinds = "US" if name == "units" else "b" if name == "periodic" else "iuf"  # (a boolean box is no box)
        if v.dtype.kind not in kinds:
            want = "a string" if name == "units" else "numbers"
            raise InputError(f"'{name}' holds {v.dtype} values; expected {want}", path=self.path)
        return v

    def _check_declared(self, name):
        """Refuse a member whose .npy header declares more values than the member holds (numpy would
        allocate what it declares before reading: 24 TiB for a damaged 950-byte archive)."""
        zf = self._z.zip
        member = name + ".npy" if name + ".npy" in zf.namelist() else name
        info = zf.getinfo(member)
        fmt = np.lib.format
        with zf.open(info) as fh:
            read = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(fmt.read_magic(fh))
            if read is None:  # a later .npy version: np.load says what it makes of it
                return
            shape, _, dtype = read(fh)
            held = info.file_size - fh.tell()
        count = int(np.prod(shape, dtype=object)) if shape else 1
        if dtype.itemsize and count * dtype.itemsize > held:
            raise InputError(f"'{name}' declares {count} values of {dtype} in shape {shape} but its member holds "
                             f"{held} bytes (a damaged archive)", path=self.path)

    def _check(self, box, periodic, units, lj_scales, need_velocity):
        z = self._z
        missing = [a for a in ("positions", "velocities", "diameters")
                   if a not in z and (a != "velocities" or need_velocity)]
        if missing:
            raise InputError(f"no '{missing[0]}' array; the archive has: {' '.join(z.files)}", path=self.path)
        self._arrays = {a: self._array(a) for a in z.files if a in _NPZ_ARRAYS}
        style = str(self._arrays["units"]) if "units" in self._arrays else units
        try:
            self.units = get_units(style, lj_scales=lj_scales)
        except NeqdiagError as exc:
            where = "its 'units' array: " if "units" in self._arrays else ""
            raise InputError(f"{where}{exc}", path=self.path) from None
        self.box = None if box is None else np.asarray(box, float).reshape(3, 2)
        if box is not None and "box" in self._arrays:
            warnings.warn(f"{self.path}: the archive has its own 'box': --box is not used", stacklevel=4)
        pos = self._arrays["positions"]
        if pos.ndim not in (2, 3) or pos.shape[-1] != 3:
            raise InputError(f"'positions' has shape {pos.shape}; expected (N, 3) or (frames, N, 3)", path=self.path)
        self.nframes = pos.shape[0] if pos.ndim == 3 else 1
        self.need_velocity = need_velocity
        self._check_shapes(pos.shape)
        if periodic is not None and "periodic" in self._arrays:
            warnings.warn(f"{self.path}: the archive has its own 'periodic': --periodic is not used", stacklevel=4)
        try:
            own = periodic_flags(self._arrays["periodic"], "its 'periodic' array") if "periodic" in self._arrays else None
        except NeqdiagError as exc:
            raise InputError(str(exc), path=self.path) from None
        self.periodic = own or periodic_flags(periodic) or (False, False, False)

    def _check_shapes(self, shape):
        """Every array against the positions' (frames, N): per particle, per frame, or one for all."""
        nf, n = (shape[0], shape[1]) if len(shape) == 3 else (1, shape[0])
        frames = len(shape) == 3
        allowed = {"positions": [tuple(shape)], "velocities": [tuple(shape)], "diameters": [(), (n,)] + [(nf, n)] * frames,
                   "masses": [(), (n,)] + [(nf, n)] * frames, "ids": [(n,)] + [(nf, n)] * frames,
                   "box": [(3, 2)] + [(nf, 3, 2)] * frames, "time": [(nf,)] + [()] * (not frames),
                   "timestep": [(nf,)] + [()] * (not frames), "periodic": [(3,)], "units": [()]}
        for name, v in self._arrays.items():
            if v.shape not in allowed[name]:
                want = " or ".join(str(a) for a in allowed[name])
                raise InputError(f"'{name}' has shape {v.shape}; with positions of shape {tuple(shape)} expected "
                                 f"{want}", path=self.path)
        for name in ("ids", "timestep"):
            v = self._arrays.get(name)
            if v is not None and v.dtype.kind not in "iu":
                raise InputError(f"'{name}' holds {v.dtype} values; expected integers", path=self.path)
        steps = self._arrays.get("timestep")
        if steps is not None and steps.size:  # the range every Snapshot takes, said here for the whole index
            bad = np.flatnonzero((steps < -1) | (steps > np.iinfo(np.int64).max)) if steps.dtype.kind == "u" \
                else np.flatnonzero(steps < -1)
            if bad.size:
                k = int(bad[0])
                raise InputError(f"timestep {int(np.ravel(steps)[k])} is not a step within 64 bits (-1 for none; "
                                 "'timestep' of the archive)", path=self.path, frame=k)

    @staticmethod
    def guess_can_open(path):
        return False

    def _unique(self, ids, k):
        """The frame's ids, refused where one repeats (as in every other format)."""
        if ids is not None and (dup := first_duplicate(ids)) is not None:
            j, first = dup
            raise InputError(f"duplicated particle id {int(ids[j])} (particles {first} and {j} of 'ids')",
                             path=self.path, frame=k)
        return ids

    def close(self):
        self._z.close()

    def _get(self, name, k, frame_ndim):
        v = self._arrays.get(name)
        if v is None:
            return None
        return v[k] if v.ndim == frame_ndim else v

    def index(self):
        a = self._arrays
        steps = a["timestep"] if "timestep" in a else np.full(self.nframes, -1)
        times = a["time"] * self.units.time if "time" in a else np.full(self.nframes, np.nan)
        n = a["positions"].shape[-2]
        return [FrameInfo(self.path, k, -1, -1, int(np.atleast_1d(steps)[k]), n, float(np.atleast_1d(times)[k]))
                for k in range(self.nframes)]

    def read(self, frames=None):
        u = self.units
        for info in self.index() if frames is None else frames:
            k = info.index
            pos = self._get("positions", k, 3) * u.length
            vel = self._get("velocities", k, 3)
            absent = vel is None
            vel = np.zeros_like(pos) if absent else vel * u.velocity
            d = np.asarray(self._get("diameters", k, 2), float) * u.length
            box = self._get("box", k, 3)
            box = box * u.length if box is not None else self.box
            if box is None:
                box = _bounding_box(self.path, pos, d, k)
            else:
                said = "periodic" in self._arrays  # the archive's own flags: no advice on --periodic
                pos = drifted_in(pos, box, self.periodic, d, self.path, None if said else "archives without 'periodic'")
            m = self._get("masses", k, 2)
            ids = self._unique(self._get("ids", k, 2), k)
            try:
                yield Snapshot(positions=pos, velocities=vel, diameters=d, box=box, periodic=self.periodic,
                               time=info.time, timestep=info.timestep, masses=None if m is None else m * u.mass,
                               ids=ids, units=u.name, source=f"{self.path}, frame {k}",
                               attrs={NO_VELOCITIES: True} if absent else {})
            except NeqdiagError as exc:
                raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path,
                                 frame=k) from None
