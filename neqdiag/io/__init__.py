"""Readers of particle dumps, behind a small registry.

Each reader class declares ``format`` and ``extensions`` and registers
itself in :data:`READERS`. Readers stream: iterating yields one
:class:`neqdiag.Snapshot` (SI units) per frame and never holds a whole
trajectory.
"""

import os

from ..errors import NeqdiagError

__all__ = ["READERS", "register", "get_reader", "iter_frames", "open_dump"]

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


def get_reader(path, format=None):
    """The reader class for ``path``: by explicit format, content, then name."""
    if format is not None:
        try:
            return READERS[format.lower()]
        except KeyError:
            raise NeqdiagError(
                f"unknown format {format!r}; known formats: {', '.join(sorted(READERS))}"
            ) from None
    for cls in READERS.values():
        if cls.guess_can_open(path):
            return cls
    name = _strip_compression(path)
    for cls in READERS.values():
        if any(name.endswith(ext) for ext in cls.extensions):
            return cls
    raise NeqdiagError(
        f"{path}: cannot tell the file format; known formats: {', '.join(sorted(READERS))} "
        "(pass format=... / --format)"
    )


def open_dump(path, *, format=None, **options):
    """Open a dump file with the matching reader; returns the reader object."""
    if not os.path.exists(path):
        raise NeqdiagError(f"{path}: no such file")
    if os.path.isdir(path):
        raise NeqdiagError(f"{path}: is a directory, expected a dump file")
    return get_reader(path, format)(path, **options)


def iter_frames(paths, *, format=None, **options):
    """Yield snapshots from one or several files, in the order given."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    for path in paths:
        with open_dump(path, format=format, **options) as reader:
            yield from reader


from . import lammps  # noqa: E402,F401  (registers the reader)
