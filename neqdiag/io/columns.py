"""From named per-particle columns (file units) to an SI :class:`Snapshot`.

Shared by the text readers (LAMMPS dumps, tables): columns are found by
name, in any order; a user mapping renames custom columns (``vx=c_vel[1]``);
particle diameters and masses come from columns or, when the file lacks
them, from per-type or global values given by the user.
"""

import warnings

import numpy as np

from ..errors import InputError

__all__ = ["POSITION_SETS", "parse_mapping", "apply_mapping", "position_set", "needed_columns",
           "diameters_and_masses"]

POSITION_SETS = (("x", "y", "z"), ("xs", "ys", "zs"), ("xu", "yu", "zu"), ("xsu", "ysu", "zsu"))
VELOCITY = ("vx", "vy", "vz")
OMEGA = ("omegax", "omegay", "omegaz")
OPTIONAL = ("id", "type", "radius", "diameter", "mass", "density", "ix", "iy", "iz") + OMEGA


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
                             f"it has: {' '.join(cols)}", path=path, frame=frame, line=line)
        rename[name] = canon
    return [rename.get(c, c) for c in cols]


def position_set(cols):
    """The first position set (x, xs, xu, xsu) whose three columns are present, or None."""
    return next((s for s in POSITION_SETS if all(c in cols for c in s)), None)


def needed_columns(cols, *, need_velocity=True):
    """Canonical names to parse, checking the required ones; raises with the list the file has.

    Returns (names, position set).
    """
    have = " ".join(cols)
    pos = position_set(cols)
    if pos is None:
        raise ValueError(f"no position columns (x y z, xs ys zs, xu yu zu or xsu ysu zsu); the file has: {have}")
    missing = [c for c in VELOCITY if c not in cols]
    if missing and need_velocity:
        raise ValueError(f"missing velocity column(s) {' '.join(missing)}; the file has: {have}")
    names = list(pos) + [c for c in VELOCITY if c in cols] + [c for c in OPTIONAL if c in cols]
    return names, pos


def _per_type(values, types, what):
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
            raise ValueError("per-type diameters given but the file has no 'type' column")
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
            raise ValueError("per-type densities given but the file has no 'type' column")
        m = _per_type(type_density, col["type"], "density") * _volume(d)
    else:
        m = None
    return d, m
