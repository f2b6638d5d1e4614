"""Unit strings of H5MD files (``unit`` attributes): their SI factor and their dimension.

The H5MD units module writes a unit as factors separated by spaces (UDUNITS also takes ``.``,
``*`` and the middle dot): a number, or a unit symbol optionally followed by a non-zero signed integer power
(``nm ps-1``, ``10+3 m`` for a kilometre), with at most one ``/``. Powers may also be written
``^-1`` or ``**-1``. Symbols: ``m``, ``s``, ``g`` with an SI prefix (``a f p n u µ m c d da h
k M G``), the Angstrom (``Angstrom``, ``Ang``, ``Å``, and ``A``, which H5MD reserves for the
ampere but molecular tools write for the Angstrom: no current enters a particle file), ``micron``,
``amu`` / ``u`` / ``Da``, ``min``, ``h``, the names ``meter`` / ``metre``, ``second``, ``gram``, ``kilogram``
and the dimensionless ``1``. A factor that is not positive (``m s -1``,
where ``-1`` stands apart from its symbol) is refused rather than read as a sign.
"""

import re

from ..errors import NeqdiagError

__all__ = ["unit_factor", "unit_of", "DIMENSIONS"]

# SI factor and (length, mass, time) exponents of the symbols
_SYMBOLS = {"m": (1.0, (1, 0, 0)), "s": (1.0, (0, 0, 1)), "g": (1e-3, (0, 1, 0)),
            "A": (1e-10, (1, 0, 0)), "Ang": (1e-10, (1, 0, 0)), "Angstrom": (1e-10, (1, 0, 0)),
            "angstrom": (1e-10, (1, 0, 0)), "Å": (1e-10, (1, 0, 0)), "micron": (1e-6, (1, 0, 0)),
            "amu": (1.66053906660e-27, (0, 1, 0)), "u": (1.66053906660e-27, (0, 1, 0)),
            "Da": (1.66053906660e-27, (0, 1, 0)), "1": (1.0, (0, 0, 0)),
            # UDUNITS names
            "meter": (1.0, (1, 0, 0)), "metre": (1.0, (1, 0, 0)), "second": (1.0, (0, 0, 1)),
            "gram": (1e-3, (0, 1, 0)), "kilogram": (1.0, (0, 1, 0)), "min": (60.0, (0, 0, 1)),
            "h": (3600.0, (0, 0, 1))}
_PREFIXES = {"a": 1e-18, "f": 1e-15, "p": 1e-12, "n": 1e-9, "u": 1e-6, "µ": 1e-6, "μ": 1e-6, "m": 1e-3,
             "c": 1e-2, "d": 1e-1, "da": 1e1, "h": 1e2, "k": 1e3, "M": 1e6, "G": 1e9}
_PREFIXED = ("m", "s", "g")

# what each kind of quantity must be, as (length, mass, time) exponents
DIMENSIONS = {"length": (1, 0, 0), "velocity": (1, 0, -1), "mass": (0, 1, 0), "time": (0, 0, 1),
              "density": (-3, 1, 0)}

_POWER = r"(?:\^|\*\*)?(?P<{}>[-+]?\d+)"
_TOKEN = re.compile(r"(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(?:(?:\^|\*\*)(?P<npow1>[-+]?\d+)|"
                    r"(?P<npow2>[-+]\d+))?(?![A-Za-z\d])"
                    r"|(?P<name>[^\W\d_]+)" + "(?:" + _POWER.format("pow") + ")?", re.UNICODE)


def _symbol(name, text):
    if name in _SYMBOLS:
        return _SYMBOLS[name]
    for n in (2, 1):  # 'da' before 'd'
        if len(name) > n and name[:n] in _PREFIXES and name[n:] in _PREFIXED:
            factor, dims = _SYMBOLS[name[n:]]
            return _PREFIXES[name[:n]] * factor, dims
    raise NeqdiagError(f"unknown unit {name!r} in {text!r}")


def _side(side, text):
    """(factor, dims) of the product of the factors of one side of the '/'."""
    factor, dims, at = 1.0, [0, 0, 0], 0
    side = side.strip()
    while at < len(side):
        m = _TOKEN.match(side, at)
        if m is None or m.end() == at:
            if side[at] in " .*\t\u00b7":  # a product ('.' here is no decimal point: no number starts at it)
                at += 1
                continue
            raise NeqdiagError(f"cannot read the unit {text!r} (at {side[at:]!r})")
        if m.group("num") is not None:
            power = int(m.group("npow1") or m.group("npow2") or 1)
            value = float(m.group("num")) ** power
            if not value > 0:
                raise NeqdiagError(f"cannot read the unit {text!r}: the factor {m.group(0)!r} is not positive")
            factor *= value
        else:
            power = int(m.group("pow") or 1)
            if power == 0:
                raise NeqdiagError(f"cannot read the unit {text!r}: a power of 0 in {m.group(0)!r}")
            f, d = _symbol(m.group("name"), text)
            factor *= f ** power
            dims = [a + power * b for a, b in zip(dims, d)]
        at = m.end()
    return factor, dims


_SUPERSCRIPTS = str.maketrans({"⁰": "0", "¹": "1", "²": "2", "³": "3", "⁴": "4", "⁵": "5", "⁶": "6", "⁷": "7",
                               "⁸": "8", "⁹": "9", "⁻": "-", "⁺": "+", "·": " ", "⋅": " "})


def unit_of(unit):
    """(SI factor, (length, mass, time) exponents) of a unit string.

    >>> unit_of("nm ps-1")
    (1000.0, (1, 0, -1))
    >>> unit_of("10+3 m"), unit_of("m s**-1")
    ((1000.0, (1, 0, 0)), (1.0, (1, 0, -1)))
    """
    if isinstance(unit, bytes):
        try:
            text = unit.decode()
        except UnicodeDecodeError:  # a damaged or mis-encoded attribute: no unit can be read from it
            raise NeqdiagError(f"cannot read the unit {bytes(unit)!r}: its bytes are not UTF-8 text") from None
    else:
        text = str(unit)
    # superscript powers, as spreadsheets and exports write them ('kg/m³', 'm·s⁻¹')
    text = text.translate(_SUPERSCRIPTS)
    num, slash, den = text.partition("/")
    if "/" in den:
        raise NeqdiagError(f"cannot read the unit {text!r} (more than one '/')")
    factor, dims = _side(num, text)
    if slash:
        f, d = _side(den, text)
        factor, dims = factor / f, [a - b for a, b in zip(dims, d)]
    return factor, tuple(dims)


def unit_factor(unit, dimension=None):
    """SI value of one ``unit`` (H5MD / UDUNITS-style string such as ``'nm ps-1'``); with ``dimension``
    (``'length'``, ``'velocity'``, ``'mass'``, ``'time'``) a unit of another dimension is refused.

    >>> unit_factor("nm ps-1"), unit_factor("mm"), unit_factor("m/s")
    (1000.0, 0.001, 1.0)
    >>> unit_factor("1e-3 m"), unit_factor("nm.ps-1"), unit_factor("m s^-1")
    (0.001, 1000.0, 1.0)
    """
    factor, dims = unit_of(unit)
    if dimension is not None and dims != DIMENSIONS[dimension]:
        raise NeqdiagError(f"the unit {unit!r} is not a unit of {dimension} ({_describe(dims)})")
    return factor


def _describe(dims):
    parts = [f"{s}^{p}" if p != 1 else s for s, p in zip(("length", "mass", "time"), dims) if p]
    return " ".join(parts) if parts else "dimensionless"
