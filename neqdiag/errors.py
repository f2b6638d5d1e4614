"""Exceptions for problems a user can fix (bad files, bad options)."""

__all__ = ["NeqdiagError", "InputError", "WorkerDied", "OutputError"]


class NeqdiagError(Exception):
    """A problem the user can fix: bad input file, invalid option, missing units.

    The command-line interface prints the message on one line and exits with
    status 2; it never shows a traceback for these.
    """


class InputError(NeqdiagError):
    """A file that cannot be read as what it claims to be.

    The message names the file, and where known the frame and line.
    """

    def __init__(self, message, *, path=None, frame=None, line=None):
        where = []
        if path is not None:
            where.append(str(path))
        if frame is not None:
            where.append(f"frame {frame}")
        if line is not None:
            where.append(f"line {line}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
        self.path, self.frame, self.line = path, frame, line


class WorkerDied(NeqdiagError):
    """A worker process of ``--workers`` (or a dask worker) ended without an answer: killed (the
    out-of-memory killer, a ``kill`` of its pid) or crashed. Not the input's fault: the command line
    keeps ``OUT.nc.part`` for ``--resume``, as after an interrupt."""


class OutputError(NeqdiagError):
    """Writing the output failed (a full disk, a file system gone): not the input's fault either, so the
    command line keeps the frames already complete in ``OUT.nc.part`` for ``--resume`` once the cause is
    mended, as after an interrupt."""
