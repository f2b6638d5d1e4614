"""XYZ and extended XYZ trajectories: OVITO's and ASE's exporters, GPUMD, LAMMPS ``dump xyz``, in-house codes.

The layout (the libAtoms extended XYZ specification, https://github.com/libAtoms/extxyz, its README's
"Extended XYZ specification"; OVITO's manual, "XYZ file reader",
https://ovito.org/manual/reference/file_formats/input/xyz.html): per frame a line holding the particle
count N, a comment line, then N lines of fields separated by blanks or tabs. Frames follow each other.

Extended XYZ writes ``key=value`` pairs in the comment line (values bare, ``"quoted"`` with backslash
escapes, or arrays in ``{}`` / ``[]``; blanks allowed around ``=``; keys read in any case here):

- ``Properties=name:T:m:...`` names the columns: triples of a name, a type (``S`` string, ``R`` real,
  ``I`` integer, ``L`` logical) and a count of consecutive columns. Read here (names in any case):
  ``pos``/``positions`` (x y z), ``velo``/``vel``/``velocity``/``velocities`` (vx vy vz), ``momenta``
  (ASE's name for ``Atoms.get_momenta()``: velocities once divided by a ``mass``/``masses`` column),
  ``radius``/``radii``, ``diameter``, ``mass``/``masses``, ``id``/``ids``/``Particle Identifier``,
  ``species``/``type``/``Particle Type``/``Z`` and ``omega``/``angular_velocity`` (rad per --units
  time). Other properties (forces, logical flags) are skipped.
- ``Lattice="ax ay az bx by bz cx cy cz"`` (or ``[[ax, ay, az], ...]``): the cell vectors a, b, c as rows,
  from ``Origin="x y z"`` (OVITO writes it; 0 0 0 otherwise). A diagonal lattice is the box Origin ..
  Origin + diagonal; a lower-triangular one (a along x, b in the xy plane: LAMMPS's restricted
  triclinic cell) is a sheared box, mapped into its orthogonal cell as for LAMMPS dumps
  (:mod:`neqdiag.io.box`); any other orientation is refused (neqdiag bins in axis-aligned cells).
- ``pbc="T T F"``: the periodic axes; without it ``--periodic``, else the specification's default
  (periodic along every axis with a Lattice, along none without).
- ``Time=`` (in the ``--units`` time unit) and ``Timestep=`` / ``step=``; without a time, ``--dt`` gives
  step x dt, as for LAMMPS dumps.

Without ``Properties`` the file is plain XYZ: ``species x y z`` per line, later fields not read (as the
specification says), and a comment that is free text (LAMMPS's ``Atoms. Timestep: 100`` gives the step).
Plain XYZ holds no velocities: reading it for an analysis that needs them is refused as for other
readers (``convert`` too: its outputs hold velocities); ``info`` reads it (``--diameter`` or
``--type-diameter`` give sizes). Without a
Lattice the box is ``--box``, else the particles' bounding box with a warning (as for tables).

Species given as names (``Fe``, ``glass``) become integer types 1, 2, ... in the order this reader first
meets them (``attrs['species']`` maps names to types, ``attrs['types']`` holds them per particle; they are
the TYPE of ``--type-diameter``); species that are integers (LAMMPS's ``dump xyz`` writes its types) are
the types themselves. Velocities get the precision floor of their printed digits, as for text dumps.

Frames stream: the index holds the byte offset of each frame's particle lines (counted, not parsed; the
comment lines parsed for the times), through the readers' :class:`~neqdiag.io._stream.ByteStream` (a mapped
plain file, or ``.gz``/``.bz2``/``.xz``/``.zst`` read on). The numeric columns are parsed by the C
parser, which skips the string columns (species), straight into the arrays used.
"""

import math
import re
import warnings

import numpy as np

from ..errors import InputError, NeqdiagError
from ..snapshot import NO_VELOCITIES, Snapshot
from ..units import get_units
from . import register
from ._base import IndexedReader
from ._parse import HAVE_FAST_PARSER, TableError, parse_columns, quiet, strict_float
from ._stream import ByteStream, head_bytes, nul_tail
from .box import RESTRICTED_TOLERANCE, GeneralBoxError, orthogonal_cell, periodic_flags, restricted_from_general
from .checks import first_duplicate
from .columns import diameters_and_masses, per_species, species_codes
from .lammps import FrameInfo
from .lammps_index import _CUT, CR_ONLY, cr_only
from .lammps_index import _LINE_MAX as _LINE_LIMIT  # the longest count or comment line read
from .lammps_block import _check_inside, _column_sample, column_tokens
from .precision import detect_digits, format_name, printed_quanta, velocity_quantum

__all__ = ["XyzReader", "parse_comment", "parse_properties"]

# property names (lower case, blanks and underscores dropped) -> (role, columns, types allowed)
_ROLES = {}
for _names, _role, _m, _types in (
        (("pos", "positions", "position"), "pos", 3, "RI"),
        (("velo", "vel", "velocity", "velocities"), "vel", 3, "RI"),
        (("momenta", "momentum"), "momenta", 3, "RI"),
        (("omega", "angularvelocity", "angularvelocities"), "omega", 3, "RI"),
        (("radius", "radii"), "radius", 1, "RI"),
        (("diameter", "diameters"), "diameter", 1, "RI"),
        (("mass", "masses"), "mass", 1, "RI"),
        (("id", "ids", "particleidentifier"), "id", 1, "IR"),
        (("species", "type", "types", "particletype", "z"), "type", 1, "SI")):
    for _n in _names:
        _ROLES[_n] = (_role, _m, _types)

_COUNT = re.compile(rb"\s*(\d+)\s*$")
_CONTROL = re.compile(rb"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")  # control bytes no text line holds
_DIGITS_MAX = 18  # digits of a count or step int() is given (Python refuses strings over 4300 digits)
_LAMMPS_STEP = re.compile(r"\bTimestep:\s*(\d+)")  # LAMMPS 'dump xyz': "Atoms. Timestep: 100"
_TRUE, _FALSE = ("T", "True", "true", "TRUE"), ("F", "False", "false", "FALSE")
_INTEGER = re.compile(r"[+-]?\d+$")
_SAMPLE_BYTES = 1 << 16  # what guess_can_open looks at
_BINARY = re.compile(rb"[^\x20-\x7e\t\r\n]")  # bytes no text line holds
_BARE_KEY = re.compile(r'[^\s="{}\[\],]+')  # the specification's bare string
_BARE_VALUE = re.compile(r"\S+")


def _key_of(text, i):
    """(key, index after it) of a bare or quoted key at ``text[i]``."""
    if text[i] in "\"'":
        return _quoted(text, i)
    m = _BARE_KEY.match(text, i)
    if m is None:
        raise ValueError(f"expected a key at {text[i:i + 20]!r}")
    return m.group(0), m.end()


def _quoted(text, i):
    """(the string of the quoted value at ``text[i]`` (a double quote, or a single one as ASE also reads),
    unescaped; the index after it)."""
    out, j, quote = [], i + 1, text[i]
    while j < len(text):
        c = text[j]
        if c == "\\" and j + 1 < len(text):
            out.append("\n" if text[j + 1] == "n" else text[j + 1])
            j += 2
            continue
        if c == quote:
            return "".join(out), j + 1
        out.append(c)
        j += 1
    raise ValueError(f"a quote that is not closed: {text[i:i + 40]!r}")


def _bracketed(text, i):
    """(the text inside the ``{...}`` or ``[...]`` (nested) at ``text[i]``, the index after it)."""
    close = {"{": "}", "[": "]"}[text[i]]
    depth, j = 0, i
    while j < len(text):
        if text[j] == text[i]:
            depth += 1
        elif text[j] == close:
            depth -= 1
            if depth == 0:
                return text[i + 1:j], j + 1
        j += 1
    raise ValueError(f"a {text[i]!r} that is not closed: {text[i:i + 40]!r}")


def parse_comment(text):
    """The ``key=value`` pairs of an extended XYZ comment line, as {lower-case key: (key, value text)}.

    Values come as text: quotes removed (escapes resolved), arrays without their brackets. A key
    without ``=`` is a flag (value ``'T'``), as ASE reads it.

    Raises
    ------
    ValueError
        Where the line does not parse (an unclosed quote or bracket, a key missing).

    Examples
    --------
    >>> d = parse_comment('Lattice="1 0 0 0 2 0 0 0 3" Properties=species:S:1:pos:R:3 pbc = [T, T, F] big '
    ...                   "t='a b'")
    >>> d["lattice"][1], d["pbc"][1], d["big"], d["t"]
    ('1 0 0 0 2 0 0 0 3', 'T, T, F', ('big', 'T'), ('t', 'a b'))
    """
    out, i, n = {}, 0, len(text)
    while True:
        while i < n and text[i] in " \t\r\n":
            i += 1
        if i >= n:
            return out
        key, i = _key_of(text, i)
        j = i
        while j < n and text[j] in " \t":
            j += 1
        if j >= n or text[j] != "=":
            out[key.lower()] = (key, "T")
            continue
        j += 1
        while j < n and text[j] in " \t":
            j += 1
        if j >= n:
            raise ValueError(f"no value after {key}=")
        if text[j] in "\"'":
            value, i = _quoted(text, j)
        elif text[j] in "{[":
            value, i = _bracketed(text, j)
        else:
            m = _BARE_VALUE.match(text, j)
            if m is None:  # a blank other than a space or tab (a CR, a form feed) after '='
                raise ValueError(f"no value after {key}=")
            value, i = m.group(0), m.end()
        out[key.lower()] = (key, value)


def parse_properties(value):
    """The (name, type, count) triples of a ``Properties`` value.

    >>> parse_properties("species:S:1:pos:R:3")
    [('species', 'S', 1), ('pos', 'R', 3)]
    """
    parts = value.split(":")
    if len(parts) % 3 or not value.strip():
        raise ValueError(f"{len(parts)} fields separated by ':', not name:type:count triples")
    out = []
    for k in range(0, len(parts), 3):
        name, kind, count = parts[k:k + 3]
        if not name or kind.upper() not in ("S", "R", "I", "L") or not count.isdigit() or int(count) < 1:
            raise ValueError(f"the triple {':'.join(parts[k:k + 3])!r} is not name:type:count (type S, R, I or L; "
                             "count a positive integer)")
        if any(name == p[0] for p in out):
            raise ValueError(f"the property {name!r} is named twice")
        out.append((name, kind.upper(), int(count)))
    return out


def _numbers(value, what):
    """The numbers of an array value ('1 0 0', '1, 0, 0', '[1, 0], [0, 1]')."""
    tokens = value.replace("[", " ").replace("]", " ").replace(",", " ").split()
    try:
        out = [float(t) for t in tokens]
    except ValueError:
        raise ValueError(f"{what}={value!r}: not numbers") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what}={value!r}: a value that is not finite")
    return out


def _logicals(value, what):
    """Three logicals ('T T F', '[T, T, F]'); one stands for all three."""
    tokens = value.replace("[", " ").replace("]", " ").replace(",", " ").split()
    if len(tokens) not in (1, 3) or any(t not in _TRUE + _FALSE for t in tokens):
        raise ValueError(f"{what}={value!r}: expected three logicals (T or F)")
    return tuple(t in _TRUE for t in tokens) * (3 // len(tokens))


class _Plan:
    """What a frame's columns are: ``ncols`` fields (None: from the first line, plain XYZ), the first
    column of each role ({role: column}), the type of the species column, and the text that names them."""

    def __init__(self, ncols, roles, species_type, text):
        self.ncols, self.roles, self.species_type, self.text = ncols, roles, species_type, text


_PLAIN = _Plan(None, {"type": 0, "pos": 1}, "S", "species x y z (plain XYZ: no Properties)")


def _plan(props):
    """The :class:`_Plan` of a ``Properties`` value (raises ValueError with what is wrong)."""
    triples = parse_properties(props)
    roles, species_type, col, seen = {}, None, 0, {}
    for name, kind, m in triples:
        found = _ROLES.get(re.sub(r"[\s_-]", "", name.lower()))
        if found is not None:
            role, want, kinds = found
            if role == "type" and role in roles:
                col += m
                continue  # 'species' and 'Z' both (ASE can write both): the first names the types
            if role in roles:
                raise ValueError(f"the properties {seen[role]!r} and {name!r} both give the {role}")
            if m != want or kind not in kinds:
                raise ValueError(f"the property {name}:{kind}:{m}: expected {want} column(s) of type "
                                 f"{' or '.join(kinds)}")
            roles[role], seen[role] = col, name
            if role == "type":
                species_type = kind
        col += m
    if "pos" not in roles:
        raise ValueError("no positions (a 'pos' property of 3 real columns)")
    return _Plan(col, roles, species_type, props)


def _header(comment, plans=None):
    """(the :class:`_Plan`, {'lattice', 'origin', 'pbc', 'time', 'step'}) of a frame from its comment line
    (text); raises ValueError naming what does not parse. ``plans``: {Properties text: plan} of the frames
    before (the frames of a file usually name the same columns)."""
    extended = re.search(r"(?i)\b(properties|lattice)\s*=", comment) is not None
    try:
        kv = parse_comment(comment)
    except ValueError:
        if extended:
            raise
        kv = {}  # a free comment (plain XYZ): its text is not key=value pairs
    try:
        h = _values(kv, comment)
    except ValueError:
        if extended:
            raise
        h = _values({}, comment)  # free text that only looks like 'time=...' in part
    if "properties" not in kv:
        return _PLAIN, h
    props = kv["properties"][1]
    # LAMMPS's dump extxyz (DumpExtXYZ): 'Timestep=N Time=T pbc=... Lattice=...', species and pos first
    h["lammps"] = comment.lstrip().startswith("Timestep=") and props.startswith("species:S:1:pos:R:3")
    plan = plans.get(props) if plans is not None else None
    if plan is None:
        plan = _plan(props)
        if plans is not None:
            plans[props] = plan
    return plan, h


def _values(kv, comment):
    """{'lattice', 'origin', 'pbc', 'time', 'step'} from the comment's pairs ``kv`` (raises ValueError)."""
    h = {"lattice": None, "origin": None, "pbc": None, "time": math.nan, "step": -1}
    if "lattice" in kv:
        v = _numbers(kv["lattice"][1], "Lattice")
        if len(v) != 9:
            raise ValueError(f"Lattice holds {len(v)} numbers; expected 9 (the cell vectors a, b, c: "
                             "\"ax ay az bx by bz cx cy cz\")")
        h["lattice"] = np.array(v).reshape(3, 3)
    if "origin" in kv:
        v = _numbers(kv["origin"][1], "Origin")
        if len(v) != 3:
            raise ValueError(f"Origin holds {len(v)} numbers; expected 3")
        h["origin"] = np.array(v)
    if "pbc" in kv:
        h["pbc"] = _logicals(kv["pbc"][1], kv["pbc"][0])
    if "time" in kv:
        key, v = kv["time"]
        try:
            h["time"] = float(v)
        except ValueError:
            raise ValueError(f"{key}={v!r}: not a number") from None
        if not math.isfinite(h["time"]):
            raise ValueError(f"{key}={v!r}: not a finite time")
        # the last printed digit (LAMMPS's dump extxyz prints Time with %f: 1e-6 in its time unit)
        m = re.fullmatch(r"\s*[-+]?\d*\.(\d+)\s*", v)
        h["time_digit"] = 10.0 ** -len(m.group(1)) if m else 0.0
    step = kv.get("timestep") or kv.get("step")
    if step is not None:
        key, text = step
        h["step"] = _step(text, key)
    elif (m := _LAMMPS_STEP.search(comment)) is not None:
        h["step"] = _step(m.group(1), "Timestep")
    return h


def _step(text, key):
    """A comment's step as an integer (raises ValueError): non-negative, below 2^63 as LAMMPS's bigint
    (and the output's int64 ``timestep``) holds it."""
    shown = text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"
    digits = text.lstrip("+-").lstrip("0") or "0"
    if not _INTEGER.match(text) or (text.startswith("-") and digits != "0"):
        raise ValueError(f"{key}={shown!r}: not a non-negative integer step")
    if len(digits) > 19 or int(digits) >= 2**63:  # (int() refuses strings over 4300 digits)
        raise ValueError(f"{key}={shown!r}: a step outside 64 bits")
    return int(digits)


def _looks_like_xyz(head, complete):
    """Whether the bytes ``head`` (the whole file if ``complete``) begin an XYZ frame: a count line, a
    comment, then particle lines of one field count (4 or more; as many as Properties names), and after
    the frame, where the sample reaches it, the end or another count line."""
    lines = head.split(b"\n")
    if not complete:
        lines = lines[:-1]  # the last one may be cut by the sample
    m = _COUNT.match(lines[0]) if len(lines) >= 2 else None
    if m is None or len(m.group(1)) > _DIGITS_MAX:  # no count of particles a file can hold
        return False
    n = int(m.group(1))
    body = lines[2:2 + n]
    if n and not body:
        return False
    try:
        plan, _ = _header(lines[1].decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        return False
    widths = {len(ln.split()) for ln in body}
    if len(widths) > 1 or (body and (min(widths) < 4 or (plan.ncols is not None and widths != {plan.ncols}))):
        return False
    if plan is _PLAIN and body:
        try:
            [float(t) for t in body[0].split()[1:4]]
        except ValueError:
            return False
    after = lines[2 + n:]
    if len(body) == n and after and after[0].strip() and _COUNT.match(after[0]) is None:
        return False
    return bool(body) or (len(lines) > 2 or complete)


@register
class XyzReader(IndexedReader):
    """Stream the frames of an XYZ or extended XYZ file as SI snapshots.

    Parameters
    ----------
    path : str
        The file, plain or compressed.
    box : array_like (3, 2), optional
        Box bounds [m] for frames without a Lattice; default the particles' bounding box (warning).
    periodic : tuple of 3 bool, optional
        Periodic axes for frames without ``pbc``.
    units : str, default 'si'
        Unit style of the values (``lj`` with ``lj_scales``).
    diameter, type_diameter, type_density : optional
        Particle sizes and densities (file units) for files without radius / diameter / mass columns.
    dt : float, optional
        Time step [s]: the time of frames with a Timestep and no Time.
    need_velocity : bool, default True
        Whether velocities are required.
    """

    format = "xyz"
    extensions = (".xyz", ".extxyz")
    options = ("box", "periodic", "units", "lj_scales", "diameter", "type_diameter", "type_density", "dt",
               "need_velocity")

    def __init__(self, path, *, box=None, periodic=None, units="si", lj_scales=None, diameter=None,
                 type_diameter=None, type_density=None, dt=None, need_velocity=True):
        self.path = str(path)
        self.box = None if box is None else np.asarray(box, float).reshape(3, 2)
        self.periodic = periodic_flags(periodic)
        self.units = get_units(units, lj_scales=lj_scales)
        self.opts = dict(diameter=diameter, type_diameter=type_diameter, type_density=type_density)
        if dt is not None and not (dt > 0 and np.isfinite(dt)):
            raise NeqdiagError(f"dt must be a time step > 0 [s], got {dt}")
        self.dt = dt
        self.need_velocity = need_velocity
        self._species = {}  # species name -> type code, in order of first appearance
        self._plans = {}  # Properties text -> _Plan (frames repeat it)
        self._said = set()  # warnings given once per file
        self._index = None

    @staticmethod
    def guess_can_open(path):
        head = head_bytes(path, _SAMPLE_BYTES + 1)
        if head is None:
            return False
        return _looks_like_xyz(head[:_SAMPLE_BYTES], len(head) <= _SAMPLE_BYTES)

    # -- the frame index ------------------------------------------------------------------------------------

    def index(self):
        """Frame index: each count and comment line read, the particle lines counted (not parsed); warns
        about a cut last frame."""
        if self._index is not None:
            return self._index
        frames, line = [], 1
        with ByteStream(self.path) as s:
            while True:
                raw = s.readline(_LINE_LIMIT)  # bounded: a binary file has no line ends to stop at
                if not raw:
                    break
                if not raw.strip():  # blank lines after the last frame (the specification allows them)
                    line += 1
                    continue
                k = len(frames)
                if self._nul_cut(s, raw, k, line, frames):
                    break
                n = self._count(raw, k, line, frames)
                comment = s.readline(_LINE_LIMIT)
                if self._nul_cut(s, comment, k, line + 1, frames):
                    break
                if len(comment) == _LINE_LIMIT and not comment.endswith(b"\n"):
                    raise InputError(f"the comment line is longer than {_LINE_LIMIT >> 20} MiB: not an XYZ comment "
                                     "line (a binary file?)", path=self.path, frame=k, line=line + 1)
                start = s.tell()
                found = s.skip_lines(n) if comment else 0
                if not comment or found < n:
                    self._cut(k, n, found, frames, s.cut_short)
                    break
                plan, h = self._parsed_header(comment, k, line + 1)
                frames.append(FrameInfo(self.path, k, start, line + 2, h["step"], n, self._time(h, k),
                                        {"plan": plan, **h, "comment_line": line + 1}))
                line += 2 + n
        if not frames:
            raise InputError("empty file: no frame found", path=self.path)
        frames[-1].header["last"] = True  # the file may end inside its last line (see _frame_in)
        self._tell_coarse_times(frames)
        self._index = frames
        return frames

    def _nul_cut(self, s, raw, k, line, frames):
        """Whether the file ends in NUL bytes from ``raw`` (line ``line``, just read from ``s``) on: a crashed
        file system's unwritten blocks, a cut (:meth:`_cut` warns, or refuses a file without a whole frame)."""
        nul = raw.find(b"\0")
        if nul < 0 or not nul_tail(s, raw, nul, _LINE_LIMIT):
            return False
        self._cut(k, None, 0, frames, s.cut_short, f"the file ends in NUL bytes from line {line} on")
        return True

    def _count(self, raw, k, line, frames):
        m = _COUNT.match(raw)
        if m is None and cr_only(raw):
            raise InputError(CR_ONLY, path=self.path, frame=k, line=line)
        if m is None:
            text = raw[:80].decode("ascii", "replace").strip()
            if _BINARY.search(raw[:80]):
                raise InputError(f"expected the particle count of frame {k} (one integer on its line), found "
                                 "binary content: not a text XYZ file", path=self.path, frame=k, line=line)
            hint = (f" (frame {k - 1} holds more than the {frames[-1].natoms} particle lines its count says?)"
                    if frames else "")
            raise InputError(f"expected the particle count of frame {k} (one integer on its line), found "
                             f"{text!r}{hint}", path=self.path, frame=k, line=line)
        digits = m.group(1)
        if len(digits) > _DIGITS_MAX or int(digits) > 2**53:
            shown = digits.decode() if len(digits) <= 40 else f"{digits[:20].decode()}... ({len(digits)} digits)"
            raise InputError(f"particle count {shown}: not a count", path=self.path, frame=k, line=line)
        return int(digits)

    def _cut(self, k, n, found, frames, compressed_cut, why=None):
        """A frame cut short by the end of the file: the end of a killed run (a warning), or an error
        when it is the first; ``compressed_cut``: a compressed stream that ended before its end marker;
        ``why``: how it was cut, where not by missing lines."""
        why = why or f"frame {k} is cut short ({found} of {n} particle lines)"
        what = f"{why}{_CUT if compressed_cut else ''}"
        if not frames:
            raise InputError(f"{what}: the file holds no complete frame", path=self.path)
        warnings.warn(f"{self.path}: {what}; ignoring the incomplete last frame", stacklevel=4)

    def _parsed_header(self, comment, k, line):
        try:
            text = comment.decode("ascii").rstrip("\r\n")
        except UnicodeDecodeError:
            raise InputError("the comment line is not ASCII text (a binary file?)", path=self.path, frame=k,
                             line=line) from None
        try:
            return _header(text, self._plans)
        except ValueError as exc:
            what = " as extended XYZ" if "=" in text else ""
            raise InputError(f"the comment line does not parse{what}: {exc}", path=self.path, frame=k,
                             line=line) from None

    def _time(self, h, k):
        """The frame's time [s]: its step x --dt where both are known (the user's; LAMMPS prints Time with 6
        decimals only: a frame every 3 steps of 2e-7 s read 0, 1e-6, 1e-6, 2e-6), else its Time, else NaN."""
        by_step = h["step"] * self.dt if self.dt is not None and h["step"] >= 0 else math.nan
        if not math.isfinite(h["time"]):
            return by_step
        if math.isfinite(by_step):
            t = h["time"] * self.units.time
            if abs(t - by_step) > (h.get("time_digit", 0.0) * self.units.time + 1e-12 * abs(by_step)):
                self._once("dt", f"{self.path}, frame {k}: Time={h['time']:g} but Timestep x --dt = {by_step:g} s: "
                                 "the times are step x --dt")
            return by_step
        return h["time"] * self.units.time

    def _tell_coarse_times(self, frames):
        """Frames of different steps printed with one Time: the times hold too few digits (LAMMPS's dump
        extxyz prints 6 decimals) and --dt, which gives them as step x dt, was not given."""
        for a, b in zip(frames, frames[1:]):
            if a.timestep >= 0 and b.timestep > a.timestep and a.time == b.time and self.dt is None:
                self._once("coarse", f"{self.path}: frames {a.index} and {b.index} (steps {a.timestep} and "
                                     f"{b.timestep}) have one Time={a.header['time']:g}: it is printed with too few "
                                     "digits (LAMMPS's dump extxyz prints 6 decimals); give --dt DT for time = step x DT")
                return

    # -- frames ---------------------------------------------------------------------------------------------

    def read(self, frames=None):
        with ByteStream(self.path) as s:
            for info in self.index() if frames is None else frames:
                held = [self._frame_in(s, info)]
                if held[0] is None:  # a last frame cut inside its last line
                    return
                yield held.pop()  # handed over, not kept here while the caller works on it

    def _frame(self, info):
        with ByteStream(self.path) as s:
            return self._frame_in(s, info)

    def _frame_in(self, s, info):
        """The frame's Snapshot; None where it is the file's last and ends inside its last line (a run
        killed while writing it: a warning), which its lines' count could not tell."""
        s.seek(info.offset)
        raw, _ = s.read_lines(info.natoms)
        try:
            snap = self._parsed(raw, info)
            if info.natoms and not raw.endswith(b"\n"):  # it reads, but its last number may be cut (1.23 of 1.2345)
                warnings.warn(f"{self.path}: frame {info.index}'s last particle line (line "
                              f"{info.line + info.natoms - 1}) has no line end: the file may be cut inside its last "
                              "value (a run killed while writing); read as it is", stacklevel=3)
            return snap
        except InputError as exc:
            if (not info.header.get("last") or raw.endswith(b"\n") or not info.natoms or info.index == 0
                    or exc.line not in (None, info.line + info.natoms - 1)):
                raise  # not the cut line's: the file's own error (a radius -0.5 on the frame's first line)
        warnings.warn(f"{self.path}: frame {info.index} is cut short (its last particle line is incomplete); "
                      "ignoring the incomplete last frame", stacklevel=3)
        return None

    def _parsed(self, raw, info):
        n, k, plan = info.natoms, info.index, info.header["plan"]
        ncols = plan.ncols if plan.ncols is not None else self._plain_width(raw, n, info)
        self._check_velocities(plan, info)
        numeric = self._numeric_columns(plan)
        data, ints = self._parse(raw, n, ncols, numeric, plan, info)
        col = {name: data[:, j] for j, (name, _, _) in enumerate(numeric)}
        attrs = {"columns": plan.text}
        types, named_species = ints.get("type"), False
        if "type" in plan.roles and plan.species_type == "S":
            if not self._species and k > 0:
                self._seed_species()
            types, named = species_codes(column_tokens(raw, plan.roles["type"])[:n], self._species)
            named_species = named
            if named:
                attrs["species"] = dict(self._species)
                attrs["columns"] += " (species as types: " + \
                    " ".join(f"{a}={b}" for a, b in self._species.items()) + ")"
        if types is not None:
            attrs["types"] = types
            col["type"] = types.astype(np.float64)
        ids = ints.get("id")
        if ids is not None and (dup := first_duplicate(ids)) is not None:
            j, first = dup
            raise InputError(f"duplicated particle id {int(ids[j])} (also on line {info.line + first})",
                             path=self.path, frame=k, line=info.line + j)
        for name in ("radius", "diameter", "mass"):
            if name in col and not np.all(col[name] > 0):
                j = int(np.argmax(~(col[name] > 0)))
                raise InputError(f"{name} must be positive, found {float(col[name][j])!r}", path=self.path,
                                 frame=k, line=info.line + j)
        try:
            opts = per_species(self.opts, self._species, types) if named_species else self.opts
            d, m = diameters_and_masses(col, n, **opts)
        except ValueError as exc:
            raise InputError(f"{exc}; the file has: {plan.text}", path=self.path, frame=k,
                             line=info.header["comment_line"]) from None
        pos = np.column_stack([col[c] for c in ("x", "y", "z")])
        vel, q = self._velocities(raw, n, plan, col, m, attrs)
        return self._snapshot(info, pos, vel, q, d, m, ids, col, attrs)

    def _seed_species(self):
        """Give the species of the file's first frame their types first, in their order there (that frame's
        comment and species column only: nothing else is parsed), so that a reader starting at a later frame
        (``--frames``, a worker process) numbers those as one reading from the start does. Species that first
        appear between frame 0 and that frame may get other numbers: the codes are labels only (sizes go by
        name, :func:`~neqdiag.io.columns.per_species`; ``convert`` renumbers by name, :func:`~neqdiag.io.columns.global_species`)."""
        with ByteStream(self.path) as s:
            raw = s.readline()
            while raw and not raw.strip():
                raw = s.readline()
            m, comment = _COUNT.match(raw), s.readline()
            try:
                plan, _ = _header(comment.decode("ascii").rstrip("\r\n"), self._plans)
            except (ValueError, UnicodeDecodeError):
                return  # frame 0's own reading says what is wrong with it
            if m is None or len(m.group(1)) > _DIGITS_MAX or "type" not in plan.roles or plan.species_type != "S":
                return
            n = int(m.group(1))
            lines, found = s.read_lines(n)
        if found == n and n:
            species_codes(column_tokens(lines, plan.roles["type"])[:n], self._species)

    def _plain_width(self, raw, n, info):
        """Fields of a plain XYZ frame's lines: those of its first line, 4 or more (species x y z)."""
        nl = raw.find(b"\n")
        width = len(raw[:nl if nl >= 0 else len(raw)].split()) if n else 4
        if width < 4:
            raise InputError(f"a plain XYZ particle line of {width} field(s); expected species x y z",
                             path=self.path, frame=info.index, line=info.line)
        return width

    def _check_velocities(self, plan, info):
        if not self.need_velocity or "vel" in plan.roles or ("momenta" in plan.roles and "mass" in plan.roles):
            return
        if plan is _PLAIN:
            why = "a plain XYZ file (no Properties in its comment line) holds species and positions only"
        elif "momenta" in plan.roles:
            why = "momenta without masses (a 'mass' or 'masses' property) do not give velocities"
        else:
            why = "no velocity property (velo, vel, velocity, velocities, or momenta with masses)"
        raise InputError(f"missing velocities: {why}; the file has: {plan.text}", path=self.path,
                         frame=info.index, line=info.header["comment_line"])

    @staticmethod
    def _numeric_columns(plan):
        """(name, file column, integer check) of each numeric column to parse: 1 integers, 2 non-negative."""
        out = []
        for role, names in (("pos", ("x", "y", "z")), ("vel", ("vx", "vy", "vz")), ("momenta", ("px", "py", "pz")),
                            ("omega", ("omegax", "omegay", "omegaz")), ("radius", ("radius",)),
                            ("diameter", ("diameter",)), ("mass", ("mass",)), ("id", ("id",)), ("type", ("type",))):
            if role not in plan.roles or (role == "type" and plan.species_type == "S"):
                continue
            check = {"id": 1, "type": 2}.get(role, 0)
            out += [(name, plan.roles[role] + j, check) for j, name in enumerate(names)]
        return out

    def _parse(self, raw, n, ncols, numeric, plan, info):
        """(the numeric columns as an (n, K) array, {'id'/'type': int64}) of the frame's lines ``raw``."""
        data = np.empty((n, len(numeric)))
        ints = {name: np.empty(n, dtype=np.int64) for name, _, check in numeric if check}
        if n == 0:
            return data, ints
        if HAVE_FAST_PARSER:
            targets = [None] * ncols
            for j, (name, c, check) in enumerate(numeric):
                targets[c] = (data, j, len(numeric), check, None, 0, 1, ints.get(name), False)
            try:
                _, nonfinite, bad, _, _ = parse_columns(raw, n, ncols, targets)
            except TableError:
                pass  # the slow path names the line and what is wrong with it
            else:
                self._checked(data, nonfinite, bad, numeric, info)
                return data, ints
        return self._parse_slow(raw, n, ncols, numeric, plan, info)

    def _checked(self, data, nonfinite, bad, numeric, info):
        """Refuse non-finite values and ids / types that are not integers, naming their lines."""
        if nonfinite:
            r, j = np.argwhere(~np.isfinite(data))[0]
            raise InputError(f"non-finite value {float(data[r, j])!r} in column {numeric[j][1] + 1} ({numeric[j][0]})",
                             path=self.path, frame=info.index, line=info.line + int(r))
        for name, c, check in numeric:
            r = bad[c] if check else -1
            if r >= 0:
                kind = "a non-negative integer" if check == 2 else "an integer"
                raise InputError(f"{name} (column {c + 1}) must be {kind}, found {self._field(info, r, c)!r}",
                                 path=self.path, frame=info.index, line=info.line + r)

    def _field(self, info, r, c):
        """The text of field ``c`` of the frame's line ``r`` (for a message)."""
        with ByteStream(self.path) as s:
            s.seek(info.offset)
            s.skip_lines(r)
            fields = s.readline(4096).split()
        return fields[c].decode("ascii", "replace")[:40] if c < len(fields) else ""

    def _parse_slow(self, raw, n, ncols, numeric, plan, info):
        """The numpy path: every line's fields counted, then the columns converted; names the first line
        at fault (the C parser's error, or its absence, brought the frame here)."""
        lines = raw.split(b"\n")[:n]
        for r, ln in enumerate(lines):
            got = len(ln.split())
            if got != ncols:
                what = f"Properties {plan.text}" if plan.ncols is not None else "the frame's first line"
                raise InputError(f"expected {ncols} fields (as {what} gives), found {got}: "
                                 f"{ln[:80].decode('ascii', 'replace').strip()!r}", path=self.path,
                                 frame=info.index, line=info.line + r)
        # bytes objects in an object array: a fixed-width one ('S<longest>') took particles x columns x the
        # longest token (one 2 MB token in a 200-particle frame: 4 GB)
        tokens = np.empty(n * ncols, dtype=object)
        tokens[:] = raw.split()[:n * ncols]
        tokens = tokens.reshape(n, ncols)
        data = np.empty((n, len(numeric)))
        ints = {}
        for j, (name, c, check) in enumerate(numeric):
            try:
                if any(b"_" in t for t in tokens[:, c]):  # numpy, as Python, reads '1_0' as 10; C does not
                    raise ValueError
                with quiet():
                    data[:, j] = tokens[:, c].astype(np.float64)
            except ValueError:
                r = next(r for r in range(n) if not _is_float(tokens[r, c]))
                raise InputError(f"{name} (column {c + 1}) holds {tokens[r, c][:40].decode('ascii', 'replace')!r}, "
                                 "not a number", path=self.path, frame=info.index, line=info.line + r) from None
            if check:
                ints[name] = self._integers(tokens[:, c], data[:, j], name, c, check, info)
        bad = ~np.isfinite(data)
        if bad.any():
            self._checked(data, True, None, numeric, info)
        # a string field (a species name) would keep a NUL or another control byte here: refused with its line
        # (UTF-8 names, bytes from 0x80 on, are read as before)
        if (m := _CONTROL.search(raw, 0, sum(len(ln) + 1 for ln in lines))) is not None:
            r = raw.count(b"\n", 0, m.start())
            raise InputError(f"not a text XYZ file: byte {raw[m.start():m.start() + 1]!r} in a particle line",
                             path=self.path, frame=info.index, line=info.line + r)
        return data, ints

    def _integers(self, tokens, values, name, c, check, info):
        try:
            out = tokens.astype(np.int64)
        except (ValueError, OverflowError):
            out = None
        ok = (np.isfinite(values) & (values == np.round(values)) & (np.abs(values) < 2.0**63)) if out is None \
            else np.ones(len(values), bool)
        if check == 2:
            ok &= values >= 0
        if not ok.all():
            r = int(np.argmax(~ok))
            kind = "a non-negative integer" if check == 2 else "an integer"
            raise InputError(f"{name} (column {c + 1}) must be {kind}, found "
                             f"{tokens[r][:40].decode('ascii', 'replace')!r}", path=self.path, frame=info.index,
                             line=info.line + r)
        return out if out is not None else values.astype(np.int64)

    def _velocities(self, raw, n, plan, col, m, attrs):
        """(velocities [file units] or zeros, their printed quanta [file units] or None)."""
        if "vel" in plan.roles:
            names, c0, mass = ("vx", "vy", "vz"), plan.roles["vel"], None
        elif "momenta" in plan.roles and m is not None:
            names, c0, mass = ("px", "py", "pz"), plan.roles["momenta"], m
        else:
            attrs[NO_VELOCITIES] = True
            return np.zeros((n, 3)), None
        vel = np.column_stack([col[c] for c in names])
        if mass is not None:
            vel = vel / mass[:, None]
        if not n:
            return vel, None
        fmts = [detect_digits(_column_sample(raw, c0 + j)) for j in range(3)]  # ~700 lines, not the frame
        if any(f is None for f in fmts):
            return vel, None
        q, attrs["printed_precision"] = printed_quanta(np.column_stack([col[c] for c in names]), fmts)
        if mass is not None:
            q = self._momentum_quanta(raw, plan, vel, q, mass, attrs)
        return vel, q

    @staticmethod
    def _momentum_quanta(raw, plan, vel, q_p, mass, attrs):
        """The quanta of v = p / m from those of the printed momenta ``q_p`` and masses.

        Both roundings move v: dv = dp / m - v dm / m. They are independent, each uniform over its
        quantum (variance q^2 / 12), so the quanta add in quadrature: q_v^2 = (q_p / m)^2 + (|v| q_m / m)^2.
        The masses' term matters: ASE prints both as ``%16.8f``, which leaves a 1 mm grain's mass
        (~5e-7 kg) two or three digits, and in a fast flow |v| q_m / m outweighs the momenta's own. It is
        taken for fixed-point mass columns only, whose decimals show the format whatever the value: a
        ``%g``-style column shows exact values short (masses of 1 in reduced units, printed ``1``, whose
        one digit would make the quantum v itself) and rounded ones at full width (``%g``: 6 digits,
        |v| q_m / m below 1e-5 |v|, nothing beside theta's floor). Likewise a fixed-point column whose
        every value ends in a 0 (``1.0`` as Python prints an exact 1, ``1.00000000``) holds values exact
        at fewer decimals, not rounded to its last one.
        """
        q = q_p / mass[:, None]
        attrs["velocity_printed_as"] = "momenta (quanta divided by the masses)"
        if "mass" not in plan.roles:  # masses from --type-density: computed, not printed
            return q
        fmt = detect_digits(_column_sample(raw, plan.roles["mass"]))
        if fmt is None or fmt[0] != "fixed":
            return q
        tenths = mass * 10.0 ** (fmt[1] - 1)  # whole numbers where the last decimal printed is a 0
        if np.all(np.abs(tenths - np.round(tenths)) <= 1e-6 * np.maximum(1.0, np.abs(tenths))):
            return q
        attrs["velocity_printed_as"] = "momenta over masses (quanta of both)"
        attrs["printed_precision"]["mass"] = format_name(fmt)
        rel = velocity_quantum(mass, fmt) / mass
        return np.hypot(q, np.abs(vel) * rel[:, None])

    def _snapshot(self, info, pos, vel, q, d, m, ids, col, attrs):
        k, u, h = info.index, self.units, info.header
        box, tilt = self._box(info, pos, d)
        periodic = self._periodic(h)
        if tilt is not None and np.any(tilt):
            rate = self._tilt_rate(info, tilt)
            try:
                pos, vel, shifted = orthogonal_cell(pos, vel, box, tilt, periodic, rate)
            except NeqdiagError as exc:
                raise InputError(str(exc), path=self.path, frame=k, line=h["comment_line"]) from None
            attrs["tilt"], attrs["remapped_particles"] = tilt * u.length, shifted
            if rate is not None:
                attrs["tilt_rate"] = np.asarray(rate) * u.velocity
            elif shifted:
                warnings.warn(f"{self.path}, frame {k}: {shifted} particle(s) lie outside the sheared cell and were "
                              "shifted by a lattice vector without the velocity change of LAMMPS's 'remap v': the "
                              "tilt rate needs a neighbouring frame with a time (Time=, or Timestep= and --dt)",
                              stacklevel=4)
        if h["lattice"] is not None or self.box is not None:
            # as in a text dump: centres up to a diameter outside a closed face (between neighbour-list
            # rebuilds) are moved onto it, farther ones refused with their line
            try:
                pos = _check_inside(_Where(self.path), pos, box, periodic, k, info.line, d)
            except InputError as exc:
                if h["lattice"] is None or h["origin"] is not None or self.box is not None or not h.get("lammps"):
                    raise
                # LAMMPS's dump extxyz writes a Lattice without an Origin: its box need not start at 0 0 0
                raise InputError(f"{str(exc)}; the Lattice has no Origin, so the box was taken from 0 0 0 (LAMMPS's "
                                 "dump extxyz writes none): give the box with --box XLO XHI YLO YHI ZLO ZHI [m]") from None
        if q is not None:
            attrs["velocity_quantum"] = q * u.velocity
        omegas = None
        if all(c in col for c in ("omegax", "omegay", "omegaz")):
            omegas = np.column_stack([col[c] for c in ("omegax", "omegay", "omegaz")]) / u.time
        try:
            return Snapshot(positions=pos * u.length, velocities=vel * u.velocity, diameters=d * u.length,
                            box=box * u.length, periodic=periodic, time=info.time, timestep=info.timestep,
                            masses=None if m is None else m * u.mass, ids=ids, omegas=omegas, units=u.name,
                            source=f"{self.path}, frame {k}", attrs=attrs)
        except NeqdiagError as exc:
            raise InputError(str(exc).replace(f" in {self.path}, frame {k}", ""), path=self.path,
                             frame=k) from None

    def _tilt_rate(self, info, tilt):
        """d(xy, xz, yz)/dt [file length / file time] from this frame's Lattice and a neighbour's (the previous,
        else the next, from the index: the same wherever reading starts), or None without times. A tilt
        LAMMPS flipped between the two (by lx, or ly for yz) is unflipped, as for sheared text dumps."""
        frames = self.index()
        k = info.index
        for j in (k - 1, k + 1):  # frames k - 1 and k (frame 0: 0 and 1), as for LAMMPS text dumps
            other_tilt = self._neighbour_tilt(frames, j, info)
            if other_tilt is not None:
                other = frames[j]
                break
        else:
            return None
        lengths = np.diag(info.header["lattice"])
        d = np.asarray(tilt, float) - np.asarray(other_tilt, float)
        period = np.array([lengths[0], lengths[0], lengths[1]])
        d = d - period * np.round(d / period)
        return d / ((info.time - other.time) / self.units.time)

    def _neighbour_tilt(self, frames, j, info):
        """Frame j's tilts (0 0 0 for a diagonal Lattice: a shear passing through zero tilt) where it can give
        a rate with ``info``'s frame (a Lattice, a time other than its own), else None."""
        if not 0 <= j < len(frames):
            return None
        other = frames[j]
        if (other.header["lattice"] is None or not math.isfinite(info.time) or not math.isfinite(other.time)
                or other.time == info.time):
            return None
        try:
            _, tilt = self._lattice_box(other.header, other)
        except InputError:
            return None  # that frame's own reading says what is wrong with it
        return np.zeros(3) if tilt is None else tilt

    def _periodic(self, h):
        if h["pbc"] is not None:
            if self.periodic is not None and self.periodic != h["pbc"]:
                self._once("periodic", f"{self.path}: the file's pbc gives the periodic axes: --periodic is not "
                                       "used")
            return h["pbc"]
        if self.periodic is not None:
            return self.periodic
        return (h["lattice"] is not None,) * 3  # the specification's default

    def _box(self, info, pos, d):
        """(box (3, 2), tilts (xy, xz, yz) or None) in file units (--box: in m, returned divided back)."""
        h = info.header
        if h["lattice"] is not None:
            if self.box is not None and h["origin"] is None and self._diagonal(h["lattice"]):
                return self._given_with_lattice(h), None
            if self.box is not None and h["origin"] is None:  # sheared: --box's lower corner is the Origin
                return self._lattice_box(h, info, origin=self.box[:, 0] / self.units.length)
            if self.box is not None:
                self._once("box", f"{self.path}: the file's Lattice gives the box: --box is not used")
            elif h["origin"] is None and h.get("lammps"):
                # the specification has no Origin (OVITO's addition) and ASE's cells start at 0 0 0, but LAMMPS's
                # dump extxyz writes none even where its box starts elsewhere: the positions then lie against a
                # box they do not belong to, which nothing in the file can tell
                self._once("origin", f"{self.path}: LAMMPS's dump extxyz writes no Origin: the box is taken from "
                                     "0 0 0 (give --box XLO XHI YLO YHI ZLO ZHI where the run's box starts elsewhere)")
            return self._lattice_box(h, info)
        if self.box is not None:
            return self.box / self.units.length, None
        if not len(pos):
            raise InputError("no particles and no box (no Lattice in the comment line: give --box)",
                             path=self.path, frame=info.index, line=h["comment_line"])
        r = 0.5 * float(np.max(d))
        box = np.column_stack([pos.min(axis=0) - r, pos.max(axis=0) + r])
        with np.errstate(over="ignore"):  # a wild coordinate: the Snapshot's box check names it
            shown = " x ".join(f"[{lo:.6g}, {hi:.6g}]" for lo, hi in box * self.units.length)
        self._once("bbox", f"{self.path}: the file carries no box (no Lattice); taking the particles' bounding "
                           f"box {shown} m (give --box XLO XHI YLO YHI ZLO ZHI)")
        return box, None

    @staticmethod
    def _diagonal(v):
        return bool(np.all(np.abs(v[~np.eye(3, dtype=bool)]) <= RESTRICTED_TOLERANCE * np.max(np.abs(v))))

    def _given_with_lattice(self, h):
        """--box where the Lattice has no Origin (LAMMPS's ``dump extxyz`` writes none: its box need not start
        at 0); edges that differ from the Lattice's are said."""
        box = self.box / self.units.length
        edges = np.diag(h["lattice"])
        if not np.allclose(box[:, 1] - box[:, 0], edges, rtol=1e-6, atol=0):
            self._once("box-edges", f"{self.path}: --box has the edges {(box[:, 1] - box[:, 0]).tolist()}, the "
                                    f"file's Lattice {edges.tolist()}: --box is used")
        return box

    def _lattice_box(self, h, info, origin=None):
        v = h["lattice"]
        if origin is None:
            origin = h["origin"] if h["origin"] is not None else np.zeros(3)
        if self._diagonal(v):
            diag = np.diag(v)
            if not np.all(diag > 0) or not np.all(np.isfinite(v)) or not np.all(np.isfinite(origin)):
                raise InputError(f"Lattice with the cell edges {diag.tolist()}: expected positive lengths",
                                 path=self.path, frame=info.index, line=h["comment_line"])
            return np.column_stack([origin, origin + diag]), None
        try:
            return restricted_from_general(v, origin)
        except GeneralBoxError as exc:
            row = exc.row
        raise InputError(f"Lattice cell vector {'abc'[row]} = ({v[row, 0]:g}, {v[row, 1]:g}, {v[row, 2]:g}): the "
                         "cell is neither orthogonal nor LAMMPS's restricted triclinic one (a along +x, b in the xy "
                         "plane with b_y > 0, c_z > 0); neqdiag bins in axis-aligned cells and does not rotate "
                         "particles: rotate the system into that orientation before exporting it",
                         path=self.path, frame=info.index, line=h["comment_line"])

    def _once(self, key, message):
        if key not in self._said:
            self._said.add(key)
            warnings.warn(message, stacklevel=5)


class _Where:
    """What the text-dump checks (:mod:`neqdiag.io.lammps_block`) name a file's lines through."""

    def __init__(self, path):
        self.path = path

    def err(self, message, frame, line):
        return InputError(message, path=self.path, frame=frame, line=line)


def _is_float(token):
    try:
        strict_float(token)
    except ValueError:
        return False
    return True
