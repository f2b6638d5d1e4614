"""From named per-particle columns (file units) to an SI :class:`Snapshot`.

Shared by the text readers (LAMMPS dumps, tables): columns are found by
name, in any order; a user mapping renames custom columns (``vx=c_vel[1]``);
particle diameters and masses come from columns or, when the file lacks
them, from per-type or global values given by the user.
"""

import re
import warnings

import numpy as np

from ..errors import InputError

__all__ = ["POSITION_SETS", "parse_mapping", "apply_mapping", "position_set", "needed_columns",
           "recognise_columns", "diameters_and_masses", "global_species"]

POSITION_SETS = (("x", "y", "z"), ("xs", "ys", "zs"), ("xu", "yu", "zu"), ("xsu", "ysu", "zsu"))
VELOCITY = ("vx", "vy", "vz")
OMEGA = ("omegax", "omegay", "omegaz")
OPTIONAL = ("id", "type", "radius", "diameter", "mass", "density", "ix", "iy", "iz") + OMEGA
_OWN = frozenset(sum(POSITION_SETS, ()) + VELOCITY + OPTIONAL + ("frame", "timestep", "time"))


def parse_mapping(text, what="--columns"):
    """Parse ``'vx=c_vel[1],vy=c_vel[2]'`` (or a dict) into {canonical: file column}."""
    if text is None:
        return {}
    if isinstance(text, dict):
        return dict(text)
    out = {}
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"{what}: expected NAME=COLUMN pairs separated by commas, found {item!r}")
        out[key.strip()] = value.strip()
    return out


def apply_mapping(cols, mapping, path=None, frame=None, line=None):
    """Rename file columns to canonical names following ``mapping`` {canonical: file name}."""
    if not mapping:
        return list(cols)
    rename = {}
    for canon, name in mapping.items():
        if name not in cols:
            raise InputError(f"--columns {canon}={name}: the file has no column {name!r}; "
                             f"it has: {listing(cols)}", path=path, frame=frame, line=line)
        rename[name] = canon
    return [rename.get(c, c) for c in cols]


# Names other codes give neqdiag's columns, compared as a *key*: lower case, blanks, '_', '-' and '.'
# removed, a unit in brackets at the end dropped. Vectors: a base and a component, as exports write them:
# 'Position X' (EDEM, Rocky), 'Points:0' / 'v:0' (ParaView's CSV export, components from 0), 'pos_x',
# 'vel[1]' (from 1), 'X' and 'VX' (upper case). Bases that may name another vector in a CFD-DEM export
# ('u', 'U': the fluid's velocity) are not taken. Chrono's DEM-Engine writes 'x,y,z,r,v_x,v_y,v_z,w_x,w_y,w_z'
# (r the radius, w the angular velocity).
_BASES = {
    ("x", "y", "z"): {"", "points", "point", "position", "positions", "pos", "coordinates", "coordinate",
                      "coords", "coord", "location", "centre", "center", "particleposition"},
    VELOCITY: {"v", "vel", "velo", "velocity", "velocities", "linvel", "linearvel", "linearvelocity",
               "translationalvelocity", "particlevelocity"},
    OMEGA: {"omega", "w", "angularvelocity", "angvel", "rotationalvelocity", "particleangularvelocity"},
}
_SCALARS = {
    "radius": {"radius", "r", "rad", "radii", "particleradius"},
    "diameter": {"diameter", "diam", "dia", "dp", "particlediameter"},
    "id": {"id", "ids", "particleid", "pid", "particleidentifier", "identifier"},
    "mass": {"mass", "particlemass"},
    "density": {"density", "particledensity", "rho"},
    "timestep": {"timestep", "step"},
}
# ('type' is not among them: exports often hold a type's name there, text the numeric columns cannot take)
# a unit at the end of a name ('(mm)', '[m/s]'): brackets holding a letter (an index such as '[1]' stays)
UNIT_IN_NAME = re.compile(r"[\[(]\s*([^\[\]()]+?)\s*[\])]\s*$")
_COMPONENT = (  # (pattern on the key, style): the component's letter or number
    (re.compile(r"^(.*):([0-2])$"), "0"),       # ParaView: from 0
    (re.compile(r"^(.*)\[([0-3])\]$"), "n"),    # brackets, from 0 or from 1
    (re.compile(r"^(.*)\(([0-3])\)$"), "n"),
    (re.compile(r"^(.*?)([xyz])$"), "xyz"),
    (re.compile(r"^(.*?)([0-3])$"), "n"),
)


def _key(name):
    m = UNIT_IN_NAME.search(name)
    if m is not None and re.search(r"[^\W\d_]", m.group(1)):
        name = name[: m.start()]
    return re.sub(r"[\s_.\-]+", "", name).lower()


def _component(key):
    """(base, style, component 0-2 or index as written) of a vector component's key, or None."""
    for pattern, style in _COMPONENT:
        m = pattern.match(key)
        if m is not None:
            c = m.group(2)
            if style != "xyz" and not m.group(1):
                return None  # a number alone ('1', '2', '3': a table's columns named by number) is no vector
            return m.group(1).rstrip(":"), style, "xyz".index(c) if style == "xyz" else int(c)
    return None


def _vectors(cols):
    """{(base, style): [the three names x, y, z]} of the complete vectors among ``cols``."""
    found = {}
    for c in cols:
        got = _component(_key(c))
        if got is not None:
            found.setdefault(got[:2], {}).setdefault(got[2], []).append(c)
    out = {}
    for (base, style), parts in found.items():
        if any(len(v) > 1 for v in parts.values()):
            continue  # two columns for one component ('X' and 'x (m)'): not guessed
        for first in (0, 1):  # numbered from 0 (ParaView) or from 1 (LAMMPS-style brackets, 'v1 v2 v3')
            if set(parts) == {first, first + 1, first + 2}:
                out[(base, style)] = [parts[first + i][0] for i in range(3)]
    return out


def recognise_columns(cols, sizes_given=False):
    """{neqdiag name: file column} for columns named as other codes name them (see ``_BASES``), where the
    file has no column of neqdiag's own name and exactly one column (or vector) matches. Sizes are not
    guessed where one is named or ``sizes_given`` (--diameter, --type-diameter).

    >>> recognise_columns(["ID", "Position X (mm)", "Position Y (mm)", "Position Z (mm)", "Radius"])
    {'x': 'Position X (mm)', 'y': 'Position Y (mm)', 'z': 'Position Z (mm)', 'radius': 'Radius', 'id': 'ID'}
    """
    cols = list(cols)
    out = {}
    vectors = _vectors(c for c in cols if c not in _OWN)
    for names, bases in _BASES.items():
        if any(n in cols for n in names) or (names[0] == "x" and position_set(cols) is not None):
            continue  # one of them named already: a guess would give it twice
        hits = [v for (base, _), v in vectors.items() if base in bases]
        if len(hits) == 1:
            out.update(zip(names, hits[0]))
    taken = set(out.values())
    keys_of = {c: _key(c) for c in cols}
    for canon, keys in _SCALARS.items():
        if canon in ("radius", "diameter") and (sizes_given or "radius" in cols or "diameter" in cols):
            continue  # a size named (or given by --diameter) already: a guessed one would override it
        if canon == "radius" and {"theta", "phi"} & set(keys_of.values()):
            keys = keys - {"r"}  # r beside theta: a cylindrical or spherical coordinate (a drum), not a size
        hits = [c for c in cols if c not in _OWN and c not in taken and keys_of[c] in keys]
        if canon not in cols and len(hits) == 1:
            out[canon] = hits[0]
    return out


def position_set(cols):
    """The first position set (x, xs, xu, xsu) whose three columns are present, or None."""
    return next((s for s in POSITION_SETS if all(c in cols for c in s)), None)


LISTING = 200  # characters of the file's column names a message lists (a LIGGGHTS dump's are ~90)


def listing(cols):
    """The column names, space-separated, cut after about :data:`LISTING` characters (a header of thousands
    of names, or a whole file read as one line, is not quoted whole)."""
    text = " ".join(cols)
    return text if len(text) <= LISTING else f"{text[:LISTING]}... ({len(cols)} columns)"


def needed_columns(cols, *, need_velocity=True):
    """Canonical names to parse, checking the required ones; raises with the list the file has.

    Returns (names, position set).
    """
    have = listing(cols)
    pos = position_set(cols)
    if pos is None:
        raise ValueError(f"no position columns (x y z, xs ys zs, xu yu zu or xsu ysu zsu); the file has: {have}")
    missing = [c for c in VELOCITY if c not in cols]
    if missing and need_velocity:
        raise ValueError(f"missing velocity column(s) {' '.join(missing)}; the file has: {have}")
    names = list(pos) + [c for c in VELOCITY if c in cols] + [c for c in OPTIONAL if c in cols]
    return names, pos


def _per_type(values, types, what):
    named = [k for k in values if not isinstance(k, (int, np.integer))]
    if named:  # a species name ('Fe=0.001'): only XYZ files name their species (they pass codes here)
        raise ValueError(f"{what} given for the species {' '.join(map(str, named))} by name, but this file's "
                         "particle types are numbers: give TYPE=VALUE with an integer type")
    table = {int(k): float(v) for k, v in values.items()}
    if len(types) == 0:
        return np.zeros(0)
    uniq = np.unique(types)
    missing = [int(t) for t in uniq if int(t) not in table]
    if missing:
        raise ValueError(f"no {what} given for particle type(s) {' '.join(map(str, missing))}; "
                         f"given for: {' '.join(map(str, sorted(table))) or 'none'}")
    lut = np.zeros(int(uniq.max()) + 1)
    for t, v in table.items():
        if 0 <= t < len(lut):
            lut[t] = v
    return lut[types.astype(np.int64)]


def diameters_and_masses(col, n, *, diameter=None, type_diameter=None, type_density=None):
    """Diameters and masses (file units) from columns or user values.

    ``col`` maps canonical names to arrays. Diameter: ``radius`` or
    ``diameter`` column, else per-type values (needs a ``type`` column),
    else the global ``diameter``. Mass: ``mass`` column, else ``density``
    column or per-type density times pi d^3 / 6, else None.
    Raises ValueError with the reason.
    """
    with np.errstate(over="ignore"):  # an overflowing size becomes inf, refused with its line by the caller
        return _diameters_and_masses(col, n, diameter, type_diameter, type_density)


def _agree(radius, diameter):
    """Warn where a radius and a diameter column both given disagree (the radius is used)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = 2.0 * np.asarray(radius, float) / np.asarray(diameter, float)
    if ratio.size and not np.all(np.abs(ratio - 1.0) <= 1e-6):  # printed digits agree far better
        lo, hi = np.nanmin(ratio), np.nanmax(ratio)
        warnings.warn(f"the radius and diameter columns disagree (2 radius / diameter from {lo:.4g} to {hi:.4g}): "
                      "the radius is used (map another with --columns radius=...)", stacklevel=5)


def _volume(d):
    """pi d^3 / 6 (only where a density needs it: the cube is the costly part of this module)."""
    return np.pi * d**3 / 6.0


def _diameters_and_masses(col, n, diameter, type_diameter, type_density):
    if ("radius" in col or "diameter" in col) and (diameter is not None or type_diameter):
        given = "--diameter" if diameter is not None else "--type-diameter"
        warnings.warn(f"an input's {'radius' if 'radius' in col else 'diameter'} column gives its particle sizes: "
                      f"{given} is not used for it (only for inputs without sizes)", stacklevel=4)
    if "radius" in col and "diameter" in col:
        _agree(col["radius"], col["diameter"])
    if "radius" in col:
        d = 2.0 * col["radius"]
    elif "diameter" in col:
        d = col["diameter"]
    elif type_diameter:
        if "type" not in col:
            raise ValueError("per-type diameters given but the file has no 'type' column (name the file's type column "
                             "with --columns type=NAME)")
        d = _per_type(type_diameter, col["type"], "diameter")
    elif diameter is not None:
        d = np.full(n, float(diameter))
    else:
        raise ValueError("no 'radius' or 'diameter' column and no diameter given "
                         "(--diameter D or --type-diameter TYPE=D)")
    if "mass" in col:
        m = col["mass"]
    elif "density" in col:
        m = col["density"] * _volume(d)
    elif type_density:
        if "type" not in col:
            raise ValueError("per-type densities given but the file has no 'type' column (name the file's type column "
                             "with --columns type=NAME)")
        m = _per_type(type_density, col["type"], "density") * _volume(d)
    else:
        m = None
    return d, m


_INTEGER = re.compile(r"[+-]?\d+$")


def species_codes(tokens, known):
    """(integer types of the species ``tokens`` (bytes), whether they are names): the integers they are, or
    codes 1, 2, ... in order of first appearance (``known``, {name: code}, updated: the reader's, so that
    codes hold over its frames). For the species columns that print names (XYZ's species, LAMMPS's
    ``typelabel`` and ``element``)."""
    arr = np.array(tokens)
    if arr.size and all(_INTEGER.match(t.decode("ascii", "replace")) for t in np.unique(arr)):
        try:
            codes = arr.astype(np.int64)
        except OverflowError:  # integers beyond 64 bits: names, then
            codes = None
        if codes is not None and codes.min() >= 0:
            return codes, False
    uniq, first, inverse = np.unique(arr, return_index=True, return_inverse=True)
    for u in uniq[np.argsort(first)]:
        known.setdefault(u.decode("ascii", "replace"), len(known) + 1)
    lut = np.array([known[u.decode("ascii", "replace")] for u in uniq], dtype=np.int64)
    return lut[inverse.reshape(-1)], True


def per_species(opts, code_of, types):
    """Size options ``opts`` with per-type values given by species name ('Fe=0.001') as the codes a reader
    gave the names (``code_of``, {name: code}): the codes depend on where reading starts (``--frames``, a
    worker, another file of the run), the names do not. An integer TYPE beside named species is refused;
    raises ValueError with the reason."""
    opts = dict(opts)
    for key in ("type_diameter", "type_density"):
        given = opts.get(key)
        if not given:
            continue
        what = "--" + key.replace("_", "-")
        numbers = [k for k in given if isinstance(k, (int, np.integer))]
        if numbers:
            raise ValueError(f"{what} {numbers[0]}=...: the file names its species "
                             f"({' '.join(code_of)}), and their numbers depend on the order they appear in: "
                             f"give them by name, e.g. {what} {next(iter(code_of), 'Si')}=VALUE")
        present = {name for name, c in code_of.items() if np.any(types == c)}
        missing = sorted(present - set(given))
        if missing:
            raise ValueError(f"no {key.split('_')[1]} given for the species {' '.join(missing)} ({what} given "
                             f"for: {' '.join(map(str, given))})")
        opts[key] = {code_of[name]: v for name, v in given.items() if name in code_of}
    return opts


def global_species(s, names):
    """A snapshot's species codes, renumbered by name where its reader named them (``attrs['species']``,
    name -> code, as the XYZ reader's codes follow the order each file's species appear in): one code per
    name over all frames and files written, ``names`` (name -> code) updated."""
    types = s.attrs.get("types")
    local = s.attrs.get("species")
    if types is None or not local:
        return types
    lut = np.zeros(max(local.values()) + 1, dtype=np.int64)
    for name, code in local.items():
        lut[code] = names.setdefault(name, len(names) + 1)
    return lut[np.asarray(types, dtype=np.int64)]
